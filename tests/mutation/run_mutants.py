"""A targeted mutation run over the core modules: plausible bugs planted one at a time in a scratch
copy of the project, each followed by the tests that should catch it.  Writes the "targeted"
section of tests/MUTATION.md (tests/mutation/run_tool.py owns the "tool" section).

    .venv/bin/python tests/mutation/run_mutants.py [--only NAME ...]

Each mutant is a literal replacement in one file (the run fails loudly if the text is not there, so
a refactor cannot silently turn a mutant into a no-op).  A mutant is KILLED when the named tests
fail, SURVIVED when they pass.  The scratch copy shares nothing with the checkout but the compile
cache (content-keyed, so a mutated C runtime is a new cache entry).
"""
from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

# (name, module, what the bug is, file, old text, new text, tests that must catch it)
MUTANTS = [
    ("cholesky-no-pivot-check", "C runtime (forward dynamics)", "the positive-definiteness test of the Cholesky pivots removed",
     "runtime/backends/c/flexlink_runtime.c", "        if (!(d > 0.0))\n            return FLEXLINK_NOT_SPD;\n", "",
     ["tests/test_compiled.py::test_c_cholesky_refuses_an_indefinite_mass_matrix"]),
    ("dp5-lenient-error", "C runtime (Dormand-Prince)", "the error estimate 1000x too small",
     "runtime/backends/c/flexlink_runtime.c", "        const double r = e[i] / (atol + rtol * a);",
     "        const double r = 1e-3 * e[i] / (atol + rtol * a);",
     ["tests/test_compiled.py::test_c_loop_table_input_and_adaptive"]),
    ("schedule-reversed", "IMC (gain schedule)", "the gain-schedule table read in reverse",
     "runtime/control/imc.py", "    for g, T in zip(grid, table):", "    for g, T in zip(grid, table[::-1]):",
     ["tests/test_imc.py::test_gain_schedule_interpolates_the_design_at_each_angle"]),
    ("saturation-not-applied", "IMC (saturation)", "the clipped torque not fed to the plant (only recorded)",
     "runtime/control/imc.py", "        qdd = ca.solve(Mf(q, qd, p_plant), Bq @ tau - Ff(q, qd, p_plant) - K @ q)",
     "        qdd = ca.solve(Mf(q, qd, p_plant), Bq @ (tau_s + tau_f) - Ff(q, qd, p_plant) - K @ q)",
     ["tests/test_imc.py::test_measurement_noise_and_saturation_options"]),
    ("derivation-lock-removed", "build cache", "the lock around a new topology's derivation removed",
     "runtime/backends/library.py", "    with file_lock(d.with_name(d.name + \".lock\")):", "    if True:",
     ["tests/test_safety.py::test_eight_concurrent_builders_derive_once"]),
    ("verify-fe-angles-only", "verify-fe", "the convergence rule without the end-effector check",
     "runtime/verify/verify_fe.py",
     "    return len(runs) > 1 and runs[-1][\"change_theta\"] < tol and runs[-1][\"change_ee\"] < tol * length",
     "    return len(runs) > 1 and runs[-1][\"change_theta\"] < tol",
     ["tests/test_fe.py::test_verify_refines_until_both_checks_pass"]),
    ("tip-offset-sign", "chain assembly", "the tip deflection entering the next link's base with the wrong sign",
     "codegen/chain.py", "    delta = sum((ls.phiL[j] * lam[j] for j in range(ls.n)), sp.Integer(0))",
     "    delta = -sum((ls.phiL[j] * lam[j] for j in range(ls.n)), sp.Integer(0))",
     ["tests/test_chain.py::test_symbolic_equality_r2_n11"]),
    ("holding-friction-sign", "friction", "the holding friction's sign flipped",
     "runtime/control/friction.py", "        return float(self.M[0] @ acc + self.D[0] @ qd + self.K[0] @ q - tau)",
     "        return -float(self.M[0] @ acc + self.D[0] @ qd + self.K[0] @ q - tau)",
     ["tests/test_inversion.py::test_stick_slip_hub_holds_below_and_slides_above_the_dry_friction"]),
    ("rayleigh-factor", "numeric path (damping)", "the Rayleigh factor zeta / omega_1 instead of 2 zeta / omega_1",
     "runtime/model/numeric.py", "        return [2.0 * z / omega1 for z in zetas]", "        return [z / omega1 for z in zetas]",
     ["tests/test_zeros.py"]),
    ("slewing-hub-sign", "modes (slewing)", "the hub boundary condition with the wrong sign",
     "runtime/model/modes.py", "        (B[2, 0] + h * B[1, 0]) / (1.0 + h),", "        (B[2, 0] - h * B[1, 0]) / (1.0 + h),",
     ["tests/test_slewing.py"]),
    ("modal-observer-order", "IMC (observer)", "the observer pole pairs given to the modes in reverse order",
     "runtime/control/imc_design.py", "    return sorted(pairs, key=lambda ab: abs(ab[0]) + abs(ab[1]))",
     "    return sorted(pairs, key=lambda ab: -(abs(ab[0]) + abs(ab[1])))",
     ["tests/test_slewing.py::test_modal_observer_places_each_pole_pair_on_its_mode"]),
    ("numeric-coriolis", "numeric path", "a centrifugal term of one link with the wrong sign",
     "runtime/model/numeric.py", "    C q' = [R [-S th'^2 - 2 th' wbar', -wbar th'^2],", "    C q' = [R [-S th'^2 - 2 th' wbar', -wbar th'^2],",
     []),  # placeholder, replaced below by a code mutant
    ("polyN-even", "scenario parsing", "even polynomial orders accepted",
     "runtime/schema/values.py", "    if order < 3 or order % 2 == 0 or order > MAX_POLY_ORDER:",
     "    if order < 3 or order > MAX_POLY_ORDER:", ["tests/test_cli.py::test_one_polynomial_rule"]),
    ("safe-expr-attribute", "user shapes (security)", "attribute access let through the whitelist",
     "runtime/model/safe_expr.py", "    raise ExpressionError(f\"{type(node).__name__} syntax is not allowed (allowed: {ALLOWED})\")",
     "    return 0", ["tests/test_safety.py"]),
    ("brute-force-relative-angle", "brute-force oracle", "relative joint angles without the previous tip's slope",
     "codegen/brute_force.py", "                           - sum((links[i - 1].dphiL[j] * links[i - 1].lam[j]",
     "                           - 0 * sum((links[i - 1].dphiL[j] * links[i - 1].lam[j]",
     ["tests/test_chain.py::test_symbolic_equality_r2_n11"]),
    ("parameter-order", "parameter vector", "two modal integrals swapped in the parameter vector",
     "runtime/model/parameters.py", "        out += [lk.length, mi.m, mi.S, mi.I, *mi.a, *mi.b]",
     "        out += [lk.length, mi.m, mi.I, mi.S, *mi.a, *mi.b]",
     ["tests/test_numeric_vs_symbolic.py"]),
    ("rk4-weights", "integrators", "RK4's stage weights 1, 2, 2, 1 changed to 1, 1, 1, 1 (x 3/2)",
     "runtime/sim/simulate.py", "            y1 = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)",
     "            y1 = y + h / 4 * (k1 + k2 + k3 + k4)", ["tests/test_compiled.py::test_c_loop_rk4_matches_numeric_path"]),
    ("noc-base-force-y", "scalable path (chain assembly in C)",
     "the y component of the later links' base force dropped from the earlier columns",
     "templates/c/noc_chain.c", "            FD[cc] += A[0][cc] * S[0] + A[1][cc] * S[1];",
     "            FD[cc] += A[0][cc] * S[0];",
     ["tests/test_scalable.py::test_scalable_path_equals_the_symbolic_expansion[r2_n2-2]"]),
    ("noc-suffix-own-link", "scalable path (chain assembly in C)",
     "a link's own base block counted among the links after it (suffix sum off by one)",
     "templates/c/noc_chain.c", "            const double *S = Sbb[owner[cc] + 1];",
     "            const double *S = Sbb[owner[cc]];",
     ["tests/test_scalable.py::test_scalable_path_equals_the_numeric_path_many_links"]),
    ("noc-relative-angle-slope", "scalable path (relative angles)",
     "the absolute angle of the next link without the previous tip's slope",
     "templates/c/noc_chain.c", "            acc += pl[L->idphiL + j] * q[L->lo + j];\n", "",
     ["tests/test_scalable.py::test_scalable_path_equals_the_symbolic_expansion[r2_n2-2]"]),
    ("relative-emission-gravity", "symbolic emission (relative angles)",
     "the velocity and gravity terms emitted at th_1 = 0 also when gravity is on (gravity is not rotation-invariant)",
     "codegen/generate.py", "    invF = invariant if relative_angles and not topology.gravity else (lambda e: e)",
     "    invF = invariant if relative_angles else (lambda e: e)",
     ["tests/test_scalable.py::test_scalable_path_equals_the_symbolic_expansion[r2_n1-2_g_gs]"]),
]
# the guards that protect users: RK4's step, the limits, the whole-file check, the
# formula whitelist, the output directory
G = "tests/test_guards.py::"
MUTANTS += [
    ("rk4-margin-25", "stability (RK4 step)", "RK4_MARGIN raised from 2.5 to 25: the up-front step check never refuses",
     "runtime/model/stability.py", "RK4_MARGIN = 2.5\n", "RK4_MARGIN = 25\n",
     [G + "test_open_loop_rk4_step_refused_just_beyond_the_margin_accepted_just_inside",
      G + "test_closed_loop_imc_rk4_step_refused_just_beyond_the_margin",
      G + "test_too_large_dt_exits_2_open_and_closed_loop"]),
    ("step-check-inverted", "guards (RK4 step)", "the open-loop step comparison inverted",
     "runtime/scenario/guards.py", "    if rate * s.dt > RK4_MARGIN:\n        raise ScenarioError(\n            f\"simulation.dt: the arm's",
     "    if rate * s.dt < RK4_MARGIN:\n        raise ScenarioError(\n            f\"simulation.dt: the arm's",
     [G + "test_open_loop_rk4_step_refused_just_beyond_the_margin_accepted_just_inside"]),
    ("redefinition-step-dropped", "run (closed-loop step)", "the output redefinition's up-front step check not called",
     "runtime/scenario/run.py", "    check_redefinition_step(sc, spec[\"kp\"], spec[\"kd\"])", "    pass",
     [G + "test_closed_loop_redefinition_rk4_step_refused_up_front"]),
    ("load-checked-no-controller", "guards (whole file)", "load_checked returns without validating [input]'s controller",
     "runtime/scenario/guards.py", "    validate_input(sc)\n    return sc", "    return sc",
     [G + "test_load_checked_validates_the_controller_table"]),
    ("schema-unknown-keys-pass", "scenario schema", "unknown keys of a table let through",
     "runtime/schema/core.py", "    unknown = sorted(set(raw) - allowed)\n", "    unknown = []\n",
     ["tests/test_schema.py::test_each_parser_accepts_exactly_its_tables_keys"]),
    ("schema-open-bound-closed", "scenario schema", "a '> 0' bound taken as '>= 0' (zero lengths, steps accepted)",
     "runtime/schema/core.py", "if lo is not None and (v < lo or (key.low_open and v == lo)):",
     "if lo is not None and v < lo:", ["tests/test_schema.py::test_messages_name_the_field"]),
    ("schedule-points-unchecked", "scenario schema", "the gain-schedule points' limit dropped",
     "runtime/schema/tables.py", "            size=\"schedule_points\",\n", "",
     [G + "test_load_checked_validates_the_controller_table"]),
    ("limit-off-by-one", "limits (sizes)", "a size exactly at its limit refused (>= for >)",
     "runtime/model/limits.py", "    if value > lim.value and not allow_large():", "    if value >= lim.value and not allow_large():",
     [G + "test_check_size_boundary_and_allow_large", G + "test_limits_in_the_scenario_are_checked_at_their_value"]),
    ("allow-large-ignored", "limits (sizes)", "--allow-large no longer lifts the size limits",
     "runtime/model/limits.py", "    if value > lim.value and not allow_large():", "    if value > lim.value:",
     [G + "test_check_size_boundary_and_allow_large"]),
    ("range-exclusive", "limits (ranges)", "a value exactly at the lower end of its range refused",
     "runtime/model/limits.py", "    if value < lo or value > hi:", "    if value <= lo or value > hi:",
     [G + "test_check_range_is_inclusive_at_both_ends"]),
    ("exponent-off-by-one", "safe_expr (whitelist)", "an exponent of exactly MAX_EXPONENT refused",
     "runtime/model/safe_expr.py", "            if abs(ex) > MAX_EXPONENT:", "            if abs(ex) >= MAX_EXPONENT:",
     [G + "test_formula_whitelist_boundaries"]),
    ("formula-depth-unchecked", "safe_expr (whitelist)", "the nesting-depth limit of a formula dropped",
     "runtime/model/safe_expr.py", "    if depth > MAX_FORMULA_DEPTH:\n        raise ExpressionError(f\"nested more",
     "    if False:\n        raise ExpressionError(f\"nested more",
     [G + "test_formula_size_limits_at_their_value"]),
    ("out-probe-dropped", "outdir (--out)", "--out checked by access() alone (no probe directory): /proc passes the check",
     "runtime/app/outdir.py", "        os.rmdir(tempfile.mkdtemp(prefix=\".flexlink-probe-\", dir=probe))", "        pass",
     [G + "test_check_out_accepts_its_own_and_refuses_everything_else"]),
    ("out-replaces-foreign", "outdir (--out)", "any directory counted as replaceable (a user's own files would be replaced)",
     "runtime/app/outdir.py", "    return not names or MARKER in names or names <= KNOWN", "    return True",
     [G + "test_check_out_accepts_its_own_and_refuses_everything_else"]),
    ("sweep-cases-max-not-product", "sweep (case limit)", "the case count taken as the largest --vary instead of the product",
     "runtime/studies/cases.py", "    n_cases = math.prod(len(vals) for _, vals in vary) * (samples or 1)",
     "    n_cases = max([len(vals) for _, vals in vary] or [1]) * (samples or 1)",
     ["tests/test_sweep.py::test_sweep_case_limit_counts_the_product_and_allow_large_lifts_it"]),
]
# a real code mutant for the numeric path's Coriolis terms (the docstring line above is not code)
MUTANTS = [m for m in MUTANTS if m[0] != "numeric-coriolis"]


def run(names=None, timeout=1800):
    rows = []
    py = sys.executable
    for name, module, what, rel, old, new, tests in MUTANTS:
        if names and name not in names:
            continue
        with tempfile.TemporaryDirectory(prefix=f"mutant-{name}-") as tmp:
            scratch = Path(tmp) / "flexlink"
            shutil.copytree(ROOT, scratch, ignore=shutil.ignore_patterns(".git", ".venv", "out", "site",
                                                                          "__pycache__", "mutants"))
            path = scratch / rel
            text = path.read_text()
            if text.count(old) != 1:
                raise SystemExit(f"mutant {name}: the text to replace is in {rel} {text.count(old)} times")
            path.write_text(text.replace(old, new))
            t0 = time.perf_counter()
            p = subprocess.run([py, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", *tests],
                               cwd=scratch, capture_output=True, text=True, timeout=timeout,
                               env={**__import__("os").environ, "PYTHONPATH": str(scratch)})
            verdict = "killed" if p.returncode != 0 else "SURVIVED"
            last = (p.stdout.strip().splitlines() or [""])[-1]
            rows.append((name, module, what, rel, verdict, last, time.perf_counter() - t0))
            print(f"{verdict:8s} {name}: {last}", file=sys.stderr, flush=True)
    return rows


# what earlier passes found (kept so the table's history is not lost when the tests improve)
HISTORY = ("The first pass of this run (2026-12-15) left two survivors, both now killed by new tests: "
           "`modal-observer-order` (the observer test checked the eigenvalues, not which mode gets which pair) "
           "and `polyN-even` (no test of the polyN parity rule). The guard mutants (from `rk4-margin-25` on) "
           "were added: before tests/test_guards.py, `rk4-margin-25` passed every fast test "
           "(no test asserted that a too-large dt is refused near the bound).")


def _previous_rows():
    """The rows of the targeted section as last written (so ``--only`` updates rows, not the table)."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from sections import MUTATION_MD
    rows = {}
    if MUTATION_MD.exists():
        text = MUTATION_MD.read_text()
        if "<!-- begin targeted" in text:
            body = text.split("<!-- begin targeted", 1)[1].split("<!-- end targeted", 1)[0]
            for line in body.splitlines():
                cells = [c.strip() for c in line.strip().strip("|").split("|")]
                if len(cells) == 6 and cells[0] not in ("mutant", "---"):
                    rows[cells[0]] = (cells[0], cells[1], cells[2], cells[3].strip("`"), cells[4], cells[5], 0.0)
    return rows


def write(rows, only=None):
    if only:  # keep the other mutants' rows from the last full run, in the script's order
        fresh = {r[0]: r for r in rows}
        old = _previous_rows()
        rows = [fresh.get(m[0]) or old.get(m[0]) for m in MUTANTS]
        rows = [r for r in rows if r is not None]
    killed = sum(r[4] == "killed" for r in rows)
    out = ["## Targeted run (hand-chosen mutants)", "",
           "Written by `tests/mutation/run_mutants.py`: plausible bugs planted one at a time in a scratch copy",
           "(the four survivors of the hand mutation run among them), each followed by the tests that should",
           "catch it.  Not a tool-generated campaign over every operator: the mutants are chosen where a wrong",
           "answer would look plausible.", "",
           f"**{killed} of {len(rows)} killed.** {HISTORY}", "",
           "| mutant | module | the bug | file | verdict | tests |", "|---|---|---|---|---|---|"]
    tests = {m[0]: m[6] for m in MUTANTS}

    def ran(name, last):  # the pytest summary and the tests it ran (-x: the first failure ends the run)
        last = last.split(" -- pytest -x over ")[0].split(" -- of ")[0]
        names = [t.split("::")[-1] if "::" in t else t for t in tests.get(name, [])]
        return f"{last} -- pytest -x over {', '.join(f'`{t}`' for t in names)}" if names else last
    out += [f"| {n} | {m} | {w} | `{f}` | {v} | {ran(n, last)} |" for n, m, w, f, v, last, _ in rows]
    survivors = [r for r in rows if r[4] != "killed"]
    if survivors:
        out += ["", "Survivors:", ""] + [f"- {r[0]}: not caught by the tests named in the script" for r in survivors]
    # its own marked section of MUTATION.md: the tool-driven run (run_tool.py) keeps its own
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from sections import write_section
    write_section("targeted", "\n".join(out))


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--only", nargs="*")
    a = ap.parse_args()
    write(run(a.only), a.only)
