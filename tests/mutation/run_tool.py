"""A tool-driven mutation run (cosmic-ray) over the core modules; writes the "tool" section of
tests/MUTATION.md (tests/mutation/run_mutants.py owns the "targeted" one).

    nice -n 10 .venv/bin/python tests/mutation/run_tool.py            # the whole run (~1 h on 2 cores)
    .venv/bin/python tests/mutation/run_tool.py --only imc manifold    # some modules
    .venv/bin/python tests/mutation/run_tool.py --recheck              # rerun the survivors only
    .venv/bin/python tests/mutation/run_tool.py --write                # rewrite MUTATION.md from results

Why cosmic-ray (not mutmut): cosmic-ray mutates one source file on disk, runs an arbitrary shell
command with a per-mutant timeout and restores the file, so the project runs exactly as it always
does (cffi builds, the generated C, the derivation cache, the templates found next to the code).
mutmut 3 instead rewrites every function into a trampoline in a copied ``mutants/`` tree (which
would have to carry generated/, templates/ and the C runtime the code finds beside itself) and first
runs the whole suite to map tests to functions (5+ minutes alone here, far more under load), which
does not fit the time budget; per-module test commands are not its model either.

How the run is made reproducible and honest:
- everything runs in a scratch copy of the checkout, with its own compile cache copied afresh from
  a seed before EVERY mutant (a mutated derivation or a corrupted build must not leak into the next
  mutant, nor into the shared cache);
- per module a fast test command (seconds) and a per-mutant timeout (a timeout is reported as its
  own column, not folded into the kills as cosmic-ray does);
- operators that only make a numeric program raise a TypeError (bitwise and shift operators, ``is``
  comparisons on numbers) and cosmic-ray's random VariableReplacer / VariableInserter are excluded
  from the population; of the rest a seeded random sample is run when the population is larger than
  the module's budget (population, sample size and seed are in the results and the report).
Results go to tests/mutation/tool_results/<module>.json (committed); verdicts for survivors are in VERDICTS
below, keyed by the mutant's id (module, line, column, operator).
"""
from __future__ import annotations

import argparse
import json
import os
import random
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from sections import write_section  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "tool_results"  # one JSON per module (runs can go in parallel)
SEED = 20261215
NOT_SLOW = ["-m", "not slow"]

# module -> file, the fast tests that should catch its mutants, per-mutant timeout (s), sample size
MODULES = {
    "chain": ("codegen/chain.py",
              ["tests/test_chain.py::test_symbolic_equality_r2_n11",
               "tests/test_chain.py::test_complement_annihilated_by_constraint_jacobian",
               "tests/test_chain.py::test_input_matrix_is_identity_in_relative_coordinates",
               "tests/test_numeric_vs_symbolic.py::test_numeric_detects_a_wrong_parameter"], 90, 10),
    "sflmb": ("codegen/sflmb.py",
              ["tests/test_sflmb_appendix.py", "tests/test_chain.py::test_symbolic_equality_r2_n11"], 60, 20),
    "modes": ("runtime/model/modes.py",
              ["tests/test_modes.py", "tests/test_slewing.py::test_slewing_boundary_conditions_and_beam_equation",
               "tests/test_slewing.py::test_slewing_with_a_very_heavy_hub_is_clamped_mass",
               "tests/test_slewing.py::test_slewing_many_modes_bounded_search_and_modal_integrals",
               "tests/test_stiffening.py::test_stiffening_integrals_by_double_quadrature"], 60, 20),
    "numeric": ("runtime/model/numeric.py",
                ["tests/test_numeric_vs_symbolic.py", "tests/test_physics.py::test_outputs_consistent",
                 "tests/test_physics.py::test_tip_velocities_are_the_time_derivative_of_the_tips"], 90, 10),
    "imc": ("runtime/control/imc.py",
            ["tests/test_imc.py::test_gain_schedule_interpolates_the_design_at_each_angle",
             "tests/test_imc.py::test_measurement_noise_and_saturation_options",
             "tests/test_imc.py::test_step_too_large_for_the_fast_poles_is_refused",
             "tests/test_imc.py::test_compiled_loop_equals_casadi_interpreter",
             "tests/test_slewing.py::test_modal_observer_places_each_pole_pair_on_its_mode"], 150, 8),
    "manifold": ("runtime/control/manifold.py",
                 ["tests/test_imc.py::test_generated_terms_equal_the_numeric_formulas",
                  "tests/test_imc.py::test_reduces_to_chapter_4_for_the_linear_single_link",
                  "tests/test_imc.py::test_mass_matrix_identities_6_4"], 90, 15),
    "inversion": ("runtime/control/inversion.py",
                  ["tests/test_inversion.py::test_internal_dynamics_eigenvalues_are_the_transmission_zeros",
                   "tests/test_inversion.py::test_purely_imaginary_zeros_count_as_unstable",
                   "tests/test_inversion.py::test_redefinition_meets_its_conditions",
                   "tests/test_inversion.py::test_remark_3_3_matches_velocity_and_displacement_at_segment_ends",
                   "tests/test_inversion.py::test_remark_3_4_brings_the_internal_dynamics_to_rest",
                   "tests/test_inversion.py::test_ill_conditioned_system_warns_with_condition_number",
                   "tests/test_inversion.py::test_piecewise_acceleration_is_exact_and_rest_to_rest"], 90, 20),
    "simulate": ("runtime/sim/simulate.py",
                 ["tests/test_compiled.py::test_c_loop_rk4_matches_numeric_path",
                  "tests/test_compiled.py::test_c_loop_reports_divergence"], 120, 20),
    "build": ("runtime/backends/build.py",
              ["tests/test_compiled.py::test_concurrent_builds_share_one_library",
               "tests/test_compiled.py::test_missing_compiler_is_a_clear_error",
               "tests/test_safety.py::test_broken_cache_entries_are_rebuilt",
               "tests/test_safety.py::test_unusable_cache_one_line_or_numeric_fallback",
               "tests/test_safety.py::test_read_only_cache", "tests/test_safety.py::test_no_compiler"], 120, 8),
    # the guards that protect users: each tested at its boundary in tests/test_guards.py
    "guards": ("runtime/scenario/guards.py",
               ["tests/test_guards.py", "tests/test_safety.py::test_rk4_step_against_the_fastest_mode_up_front",
                "tests/test_safety.py::test_limits_refused_up_front_with_the_number"], 120, 10),
    "stability": ("runtime/model/stability.py",
                  ["tests/test_guards.py", "tests/test_safety.py::test_blowup_message_names_time_coordinates_and_step"],
                  120, 10),
    "limits": ("runtime/model/limits.py",
               ["tests/test_guards.py", "tests/test_safety.py::test_limits_refused_up_front_with_the_number",
                "tests/test_safety.py::test_allow_large_lifts_a_size_limit",
                "tests/test_safety.py::test_docs_limits_table_is_the_code_s"], 120, 10),
    "safe_expr": ("runtime/model/safe_expr.py",
                  ["tests/test_guards.py::test_formula_whitelist_boundaries",
                   "tests/test_guards.py::test_formula_size_limits_at_their_value",
                   "tests/test_guards.py::test_shape_checks_refuse_unclamped_singular_and_zero_shapes",
                   "tests/test_safety.py::test_user_shape_injection_never_runs",
                   "tests/test_safety.py::test_bad_shapes_name_the_field",
                   "tests/test_safety.py::test_whitelisted_shapes_match_the_usual_ones"], 90, 15),
    "outdir": ("runtime/app/outdir.py",
               ["tests/test_guards.py::test_check_out_accepts_its_own_and_refuses_everything_else",
                "tests/test_guards.py::test_atomic_output_commits_only_a_complete_block",
                "tests/test_guards.py::test_every_out_that_cannot_be_made_exits_2_naming_out",
                "tests/test_safety.py::test_out_checked_before_any_work",
                "tests/test_safety.py::test_rerun_replaces_the_previous_output_whole",
                "tests/test_safety.py::test_sigint_while_writing_leaves_no_output",
                "tests/test_safety.py::test_sigint_while_writing_keeps_the_previous_output"], 120, 10),
}

# excluded from the population (see the module docstring)
EXCLUDE = re.compile(r"core/ReplaceBinaryOperator_\w+_(BitOr|BitAnd|BitXor|LShift|RShift)$"
                     r"|core/ReplaceBinaryOperator_(BitOr|BitAnd|BitXor|LShift|RShift)_\w+$"
                     r"|core/ReplaceComparisonOperator_\w+_(Is|IsNot)$"
                     r"|core/ReplaceUnaryOperator_\w+_Invert$"
                     r"|core/Variable(Replacer|Inserter)$")

# survivor id -> (verdict, tests): "killed by ..." / "equivalent: why" / "not killed: why, left".
# A "killed by" verdict names the tests that kill it, and --recheck checks it: the mutant is applied
# again in a scratch copy and those tests must fail (they pass on the real code: they are in the suite).
K = "tests/test_mutation_kills.py::"
STIFF1 = "tests/test_stiffening.py::test_symbolic_equals_numeric_twin[modes0-stiff0]"
GS = (f"killed by the existing `{STIFF1}` (the stiffened one-link model against its numeric twin; "
      "not in the fast set: ~5 s of sympy)", [STIFF1])
VERDICTS: dict = {
    # codegen/sflmb.py: the geometric-stiffening energies, which only the stiffening tests derive
    "sflmb:174:22:ReplaceBinaryOperator_Mul_Div:21": GS,
    "sflmb:182:25:ReplaceBinaryOperator_Pow_Mul:7": GS,
    "sflmb:182:29:ReplaceBinaryOperator_Div_FloorDiv:10": GS,
    "sflmb:182:17:ReplaceBinaryOperator_Mul_Sub:27": GS,
    "sflmb:184:42:ReplaceBinaryOperator_Div_Sub:11": (
        f"killed by new test `{K}test_stiffened_link_stiffness_is_its_modal_stiffness` (K doubled in the "
        "stiffened model; the stiffening tests compared M and F only, so the existing one let it pass)",
        [K + "test_stiffened_link_stiffness_is_its_modal_stiffness"]),
    "sflmb:46:30:NumberReplacer:6": GS,
    "sflmb:190:31:NumberReplacer:108": (
        "equivalent: a constant gravity potential (1 instead of 0, without gravity); only its gradient G "
        "enters the model (chain.py uses M, C, G, K of the link, never the energies)", []),
    "sflmb:213:22:ReplaceBinaryOperator_Mul_Add:33": (
        f"killed by new test `{K}test_lagrange_bias_of_a_variable_length_pendulum` (lagrange_bias had no "
        "caller and no test)", [K + "test_lagrange_bias_of_a_variable_length_pendulum"]),
    # runtime/model/modes.py
    "modes:407:14:ReplaceBinaryOperator_Add_FloorDiv:36": (
        "equivalent: the scan's top becomes n pi + 1 instead of (n + 1) pi + 1, still above every root of the "
        "family: the largest, those of the pinned-free link (no hub inertia, no tip body; tan = tanh), are "
        "(4n + 1) pi / 4 < n pi + 1, and hub inertia and tip bodies only lower them", []),
    "modes:326:85:NumberReplacer:233": (
        "equivalent: the entry [1, 2] of the element mass matrix is above the diagonal, and scipy's eigh "
        "reads only the lower triangle (its mirror [2, 1] still holds 13 h)", []),
    "modes:426:97:NumberReplacer:379": (
        f"killed by new test `{K}test_slewing_defaults_are_the_bare_pinned_link` (every caller passed the "
        "tip body; the pinned-free roots tan = tanh are the oracle)", [K + "test_slewing_defaults_are_the_bare_pinned_link"]),
    "modes:203:57:NumberReplacer:106": (
        f"killed by new test `{K}test_finite_element_cross_check_failure_names_both_first_frequencies` (the FE "
        "model replaced by a wrong one)", [K + "test_finite_element_cross_check_failure_names_both_first_frequencies"]),
    "modes:203:57:NumberReplacer:107": (
        f"killed by new test `{K}test_finite_element_cross_check_failure_names_both_first_frequencies`",
        [K + "test_finite_element_cross_check_failure_names_both_first_frequencies"]),
    "modes:278:19:NumberReplacer:146": (
        f"killed by new test `{K}test_rigid_link_integrals_are_the_moments_of_the_mass` (m, S, I were never "
        "checked, and the symbolic and numeric paths share them)", [K + "test_rigid_link_integrals_are_the_moments_of_the_mass"]),
    "modes:139:104:ReplaceBinaryOperator_Div_Add:4": (
        f"killed by new test `{K}test_root_finder_failure_names_the_last_scan_top`",
        [K + "test_root_finder_failure_names_the_last_scan_top"]),
    "modes:416:51:NumberReplacer:355": (
        "equivalent: 199 instead of 200 log-spaced scan points below bL = 0.5, where the slewing determinant "
        "has no root (the first elastic root is above 1.8); the roots found are refined by Brent's method "
        "to the same values", []),
    # runtime/sim/simulate.py
    "simulate:100:31:ReplaceComparisonOperator_Lt_NotEq:3": (
        "equivalent: `step` runs over range(n_steps), so `step < n_steps - 1` and `step != n_steps - 1` agree", []),
    "simulate:114:39:ReplaceBinaryOperator_Mod_Div:0": (
        f"killed by new test `{K}test_numeric_rk4_reports_progress_and_is_fourth_order` (no test watched the "
        "numeric path's progress)", [K + "test_numeric_rk4_reports_progress_and_is_fourth_order"]),
    "simulate:238:14:NumberReplacer:180": (
        f"killed by new test `{K}test_each_panel_of_the_run_figure_holds_what_its_title_says` (the rigid shadow "
        "drawn in the torque panel)", [K + "test_each_panel_of_the_run_figure_holds_what_its_title_says"]),
    "simulate:114:39:ReplaceBinaryOperator_Mod_Mul:0": (
        f"killed by new test `{K}test_numeric_rk4_reports_progress_and_is_fourth_order`",
        [K + "test_numeric_rk4_reports_progress_and_is_fourth_order"]),
    "simulate:141:67:ReplaceComparisonOperator_Lt_LtE:9": (
        "equivalent: an output time exactly at an interior breakpoint b is written by both segments, and the "
        "second one's value wins; that value is the first segment's end state itself (the second segment "
        "starts from it, and solve_ivp returns y0 at t0)", []),
    "simulate:270:29:ReplaceBinaryOperator_Div_Pow:10": (
        f"killed by new test `{K}test_output_times_are_the_sampling_grid_and_the_final_time` (both paths of "
        "every comparison take the same grid, so none could see it)",
        [K + "test_output_times_are_the_sampling_grid_and_the_final_time"]),
    "simulate:230:27:NumberReplacer:145": (
        f"killed by new test `{K}test_each_panel_of_the_run_figure_holds_what_its_title_says` (no fast test "
        "draws the figure)", [K + "test_each_panel_of_the_run_figure_holds_what_its_title_says"]),
    "modes:325:50:NumberReplacer:208": (
        "equivalent: the entry [2, 3] of the element stiffness matrix is above the diagonal, and scipy's eigh "
        "reads only the lower triangle (its mirror [3, 2] still holds -6 h)", []),
    "simulate:73:39:NumberReplacer:47": (
        f"killed by new test `{K}test_numeric_adaptive_with_its_default_tolerances` (every caller passed its own atol)", [K + "test_numeric_adaptive_with_its_default_tolerances"]),
    "simulate:120:7:AddNot:13": (
        f"killed by new test `{K}test_numeric_adaptive_with_its_default_tolerances` (the fast set ran the numeric path at RK4 only)", [K + "test_numeric_adaptive_with_its_default_tolerances"]),
    "simulate:129:27:NumberReplacer:96": (
        "not killed: the step-count limit of the adaptive numeric path off by one right-hand-side evaluation "
        "(of 12 x 5,000,000); hitting that exact count from a test needs a run of known evaluation count; left", []),
    "simulate:211:30:NumberReplacer:134": (
        f"killed by new test `{K}test_run_columns_follow_the_documented_coordinate_order` (no test read the column names)", [K + "test_run_columns_follow_the_documented_coordinate_order"]),
    "simulate:212:34:ReplaceBinaryOperator_Add_FloorDiv:27": (f"killed by new test `{K}test_run_columns_follow_the_documented_coordinate_order`", [K + "test_run_columns_follow_the_documented_coordinate_order"]),
    "simulate:212:82:NumberReplacer:140": (f"killed by new test `{K}test_run_columns_follow_the_documented_coordinate_order`", [K + "test_run_columns_follow_the_documented_coordinate_order"]),
    # runtime/control/manifold.py
    "manifold:49:12:NumberReplacer:3": (
        f"killed by new test `{K}test_integral_manifold_refuses_a_rigid_arm`",
        [K + "test_integral_manifold_refuses_a_rigid_arm"]),
    "chain:110:29:ReplaceBinaryOperator_Mul_Div:5": (
        "killed by the existing `tests/test_physics.py::test_mdot_minus_2c_is_skew` (_time_derivative serves "
        "C_D only; not in the fast set)", ["tests/test_physics.py::test_mdot_minus_2c_is_skew[modes0]"]),
    "chain:121:40:ReplaceBinaryOperator_Mul_Div:8": (
        "killed by the existing `tests/test_stiffening.py::test_symbolic_equals_numeric_twin[modes1-stiff1]` "
        "(the foreshortened tip of a stiffened link 1 carrying link 2; not in the fast set)",
        ["tests/test_stiffening.py::test_symbolic_equals_numeric_twin[modes1-stiff1]"]),
    # runtime/model/numeric.py
    "numeric:289:19:ReplaceBinaryOperator_Add_FloorDiv:34": (
        "killed by the existing `tests/test_numeric_vs_symbolic.py::test_numeric_path_equals_symbolic`, strengthened: the numeric path turned NaN and the test's "
        "`worst = max(worst, err)` skips a NaN (nan > x is False), so it passed; it now asserts M, F finite "
        "(and so does the stiffening twin test)", ["tests/test_numeric_vs_symbolic.py::test_numeric_path_equals_symbolic"]),
    "numeric:200:25:ReplaceBinaryOperator_Mul_Add:40": (
        "killed by the existing `tests/test_stiffening.py::test_symbolic_equals_numeric_twin[modes1-stiff1]` "
        "(a stiffening term coupling a link's base motion: it acts only on a link with a moving base, so the "
        "one-link case passes it; not in the fast set)",
        ["tests/test_stiffening.py::test_symbolic_equals_numeric_twin[modes1-stiff1]"]),
    # codegen/chain.py
    "chain:97:20:ReplaceBinaryOperator_Mul_Pow:1": (
        "killed by the existing `tests/test_physics.py::test_mdot_minus_2c_is_skew` (the only user of C_D; "
        "not in the fast set)", ["tests/test_physics.py::test_mdot_minus_2c_is_skew[modes0]"]),
    # runtime/control/imc.py
    "imc:188:17:ZeroIterationForLoop:4": (
        f"killed by new test `{K}test_repeated_poles_are_nudged_apart_for_place_poles`",
        [K + "test_repeated_poles_are_nudged_apart_for_place_poles"]),
    "imc:323:41:ReplaceBinaryOperator_Sub_Pow:16": (
        f"killed by new test `{K}test_first_order_plant_diagnostic_runs_the_loop` (the diagnostic had no test)",
        [K + "test_first_order_plant_diagnostic_runs_the_loop"]),
    "imc:323:41:ReplaceBinaryOperator_Sub_Mod:16": (
        f"killed by new test `{K}test_first_order_plant_diagnostic_runs_the_loop`",
        [K + "test_first_order_plant_diagnostic_runs_the_loop"]),
    # runtime/backends/build.py
    "build:96:51:NumberReplacer:9": (
        f"killed by new test `{K}test_compiler_identity_in_the_cache_key_names_the_version` (the last line "
        "of `gcc --version` is the licence notice: every gcc version would share one cache key)",
        [K + "test_compiler_identity_in_the_cache_key_names_the_version"]),
    "build:51:47:NumberReplacer:2": (
        "equivalent: the file is hashed in 2 MiB blocks instead of 1 MiB; the SHA-256 of the whole file is "
        "the same", []),
    "build:168:15:ExceptionReplacer:5": (
        f"killed by new test `{K}test_c_that_does_not_compile_is_a_build_error_naming_the_module` (no test "
        "compiled broken C)", [K + "test_c_that_does_not_compile_is_a_build_error_naming_the_module"]),
    # runtime/control/inversion.py
    "inversion:186:53:ReplaceBinaryOperator_Div_FloorDiv:10": (
        f"killed by new test `{K}test_feedforward_torque_satisfies_the_plant_equation` (the fast set had no "
        "check of tau; the slow feedforward test has)", [K + "test_feedforward_torque_satisfies_the_plant_equation"]),
    "inversion:120:48:ReplaceBinaryOperator_Pow_Mod:0": (
        f"killed by new test `{K}test_redefinition_integrals_by_quadrature`",
        [K + "test_redefinition_integrals_by_quadrature"]),
    "inversion:117:28:ReplaceComparisonOperator_Lt_Eq:1": (
        f"killed by new test `{K}test_redefinition_integrals_by_quadrature` (m = 0 and m tau = 7e-8 need the "
        "series branch)", [K + "test_redefinition_integrals_by_quadrature"]),
    "inversion:278:13:ReplaceComparisonOperator_Gt_NotEq:6": (
        f"killed by new test `{K}test_a_well_conditioned_redefinition_does_not_warn` (only the warning case "
        "was tested)", [K + "test_a_well_conditioned_redefinition_does_not_warn"]),
    "inversion:276:23:NumberReplacer:255": (
        "equivalent: `end` is evaluated at the one time [t1], so index 0 and -1 are the same row", []),
    "inversion:219:62:ReplaceComparisonOperator_LtE_Lt:1": (
        "not killed: `<=` and `<` differ only for an unstable internal-dynamics eigenvalue exactly 0 + 0j "
        "(a transmission zero at s = 0, which no arm output here has: it would make the redefinition "
        "singular anyway); left", []),
    "inversion:52:29:NumberReplacer:0": (
        "equivalent: AI is the square internal-dynamics matrix, shape[0] == shape[1]", []),
}


# how the committed run was made (the numbers in the tables are the run's own)
NOTE = ("The committed run (2026-12-15) shared 2 cores with three other agents (load average 8 to 14, "
        "read off uptime during the run), so the "
        "samples are small ({smallest} to {largest} mutants a module, {minutes:.0f} min of mutant runs plus the "
        "unmutated baselines) and a kill rate is good to "
        "about +-10-20 points; the fast sets were trimmed where the unmutated run took minutes under that "
        "load (noted per module below). The sample is drawn from the eligible mutants sorted by position, "
        "so the same seed gives the same mutants as long as the module's code is unchanged.")


TRIMMED = {
    "simulate": "the adaptive-integrator and energy tests left out (unmutated run 150 s under the load)",
    "imc": "the scheduled two-link numpy-twin test left out (unmutated run 363 s under the load)",
    "numeric": "test_physics.py cut to two tests (unmutated run 335 s under the load)",
    "build": "the eight-concurrent-builders test left out (unmutated run 110 s under the load; the targeted "
             "run covers the lock)",
    "chain": "the random-state numeric equality left out (sympy minutes under the load)",
}


def mutant_id(module, m):
    return f"{module}:{m['line']}:{m['col']}:{m['operator'].split('/')[-1]}:{m['occurrence']}"


def _scratch():
    tmp = Path(tempfile.mkdtemp(prefix="flexlink-cr-"))
    work = tmp / "flexlink"
    shutil.copytree(ROOT, work, ignore=shutil.ignore_patterns(".git", ".venv", "out", "site", "__pycache__",
                                                              "mutants", "*.egg-info", "build"))
    seed = tmp / "cache-seed"
    src = Path(os.environ.get("FLEXLINK_CACHE") or Path.home() / ".cache" / "flexlink")
    if src.is_dir():  # only the finished entries: never a lock or a half-written temp
        shutil.copytree(src, seed, ignore=shutil.ignore_patterns("*.lock", "*.tmp*", "tmp*"))
    else:
        seed.mkdir()
    return tmp, work, seed


def _script(work, tests, extra=()):
    """What runs per mutant: a fresh compile cache from the seed, then the fast tests."""
    pytest = " ".join([sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider",
                       "-m", shlex.quote("not slow"), *tests, *extra])
    return (f"rm -rf {work.parent}/cache && cp -a {work.parent}/cache-seed {work.parent}/cache && "
            f"cd {work} && exec {pytest}")


def _test_command(work, tests, extra=()):
    return "bash -c " + shlex.quote(_script(work, tests, extra))


def _env(work):
    return {**os.environ, "PYTHONPATH": str(work), "FLEXLINK_CACHE": str(work.parent / "cache"),
            "PYTHONDONTWRITEBYTECODE": "1"}


def _items(db_path):
    from cosmic_ray.work_db import WorkDB, use_db
    with use_db(str(db_path), WorkDB.Mode.open) as db:
        return [(it.job_id, it.mutations[0]) for it in db.work_items], dict(
            (jid, r) for jid, r in db.results)


def run_module(module, tmp, work, log):
    import toml
    from cosmic_ray.work_db import WorkDB, use_db
    from cosmic_ray.work_item import WorkResult, WorkerOutcome
    rel, tests, timeout, budget = MODULES[module]
    cr = str(Path(sys.executable).with_name("cosmic-ray"))
    cfg = tmp / f"{module}.toml"
    db_path = tmp / f"{module}.sqlite"
    env = _env(work)
    # the unmutated code must pass the fast tests, or every mutant would look killed
    t0 = time.perf_counter()
    base = subprocess.run(["bash", "-c", _script(work, tests)], env=env, capture_output=True, text=True)
    t_base = time.perf_counter() - t0
    if base.returncode != 0:
        raise SystemExit(f"{module}: the fast tests fail on the unmutated code:\n{base.stdout[-3000:]}")
    # a loaded machine slows every run alike: never time a mutant out below 3x the unmutated run
    timeout = max(timeout, round(3 * t_base))
    cfg.write_text(toml.dumps({"cosmic-ray": {
        "module-path": str(work / rel), "timeout": float(timeout), "excluded-modules": [],
        "test-command": _test_command(work, tests), "distributor": {"name": "local"}}}))
    print(f"{module}: baseline passes in {t_base:.1f} s (timeout {timeout} s)", file=log, flush=True)
    subprocess.run([cr, "init", str(cfg), str(db_path)], env=env, check=True, capture_output=True)
    with use_db(str(db_path), WorkDB.Mode.open) as db:
        items = list(db.work_items)
        def key(it):
            m = it.mutations[0]
            return (m.start_pos[0], m.start_pos[1], m.operator_name, m.occurrence)
        items.sort(key=key)
        eligible = [it for it in items if not EXCLUDE.match(it.mutations[0].operator_name)]
        chosen = eligible if len(eligible) <= budget else random.Random(f"{SEED}:{module}").sample(eligible, budget)
        chosen_ids = {it.job_id for it in chosen}
        for it in items:
            if it.job_id not in chosen_ids:
                db.set_result(it.job_id, WorkResult(output="not in the sample", worker_outcome=WorkerOutcome.SKIPPED))
    t0 = time.perf_counter()
    subprocess.run([cr, "exec", str(cfg), str(db_path)], env=env, check=True, capture_output=True)
    wall = time.perf_counter() - t0
    rows = []
    with use_db(str(db_path), WorkDB.Mode.open) as db:
        results = dict(db.results)
        for it in sorted(db.work_items, key=key):
            if it.job_id not in chosen_ids:
                continue
            m = it.mutations[0]
            r = results.get(it.job_id)
            if r is None or r.worker_outcome != WorkerOutcome.NORMAL:
                outcome = "error" if r is None else str(r.worker_outcome.value)
            elif r.output == "timeout":
                outcome = "timeout"
            else:
                outcome = str(r.test_outcome.value)  # killed / survived / incompetent
            d = dict(operator=m.operator_name, occurrence=m.occurrence, line=m.start_pos[0], col=m.start_pos[1],
                     end=list(m.end_pos), definition=m.definition_name, outcome=outcome,
                     diff=_short_diff(r.diff if r else ""), tail=_tail(r.output if r else ""))
            d["id"] = mutant_id(module, d)
            rows.append(d)
    n = {k: sum(r["outcome"] == k for r in rows) for k in ("killed", "survived", "timeout")}
    print(f"{module}: {len(rows)} run in {wall:.0f} s: {n}", file=log, flush=True)
    return dict(file=rel, tests=tests, timeout=timeout, population=len(items), eligible=len(eligible),
                sample=len(chosen), seed=f"{SEED}:{module}", wall_s=round(wall), baseline_s=round(t_base, 1),
                mutants=rows)


def _short_diff(diff):
    lines = [ln for ln in (diff or "").splitlines() if ln[:1] in "+-" and not ln.startswith(("+++", "---"))]
    return "\n".join(lines)


def _tail(output):
    lines = [ln for ln in (output or "").strip().splitlines() if ln.strip()]
    return lines[-1][:200] if lines else ""


def recheck(data, log, only=None):
    """Apply each survivor again and run the module's tests plus the new kill tests: a verdict
    "killed by new test" stands only when this run fails."""
    from cosmic_ray.mutating import mutate_and_test
    from cosmic_ray.work_item import MutationSpec
    tmp, work, _ = _scratch()
    baselines = {}
    try:
        for module, res in data.items():
            if only and module not in only:
                continue
            for m in res["mutants"]:
                verdict, kill_tests = VERDICTS.get(m["id"], ("", []))
                if m["outcome"] != "survived" or not kill_tests:
                    continue
                spec = MutationSpec(module_path=str(work / res["file"]), operator_name=m["operator"],
                                    occurrence=m["occurrence"], start_pos=(m["line"], m["col"]),
                                    end_pos=tuple(m["end"]), operator_args={})
                os.environ.update(_env(work))  # run_tests passes os.environ to the test command
                key = tuple(kill_tests)
                if key not in baselines:  # the kill tests must pass on the real code, in this copy
                    b = subprocess.run(["bash", "-c", _script(work, kill_tests)], capture_output=True, text=True)
                    baselines[key] = b.returncode == 0
                    if not baselines[key]:
                        raise SystemExit(f"{kill_tests} fail on the unmutated code:\n{b.stdout[-2000:]}")
                r = mutate_and_test([spec], _test_command(work, kill_tests), 4 * res["timeout"])
                tail = _tail(r.output)
                # a kill counts only as a test failure (not a collection error or a missing test id)
                killed = r.test_outcome is not None and str(r.test_outcome.value) == "killed" and (
                    re.search(r"\d+ failed", tail) or r.output == "timeout")
                m["recheck"] = "killed" if killed else ("survived" if r.test_outcome is not None and
                                                        str(r.test_outcome.value) == "survived" else f"error: {tail}")
                m["recheck_tail"] = tail
                print(f"recheck {m['id']}: {m['recheck']} ({m['recheck_tail']})", file=log, flush=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return data


def write(data):
    out = ["## Tool-driven run (cosmic-ray)", "",
           "Written by `tests/mutation/run_tool.py` (cosmic-ray "
           f"{_cr_version()}): every mutation operator of cosmic-ray over each core module, less the "
           "operators that on numeric code can only raise a TypeError (bitwise and shift operators, `is` "
           "comparisons, `~`) and the random variable replacer/inserter. Each mutant runs the module's fast "
           "tests (below) in a scratch copy with a fresh compile cache, under a per-mutant timeout. Where "
           "the population exceeds the module's budget a seeded random sample is run (seed in the table).", "",
           NOTE.format(smallest=min(len(r["mutants"]) for r in data.values()),
                       largest=max(len(r["mutants"]) for r in data.values()),
                       minutes=sum(r["wall_s"] for r in data.values()) / 60), "",
           "| module | file | population | eligible | sampled (seed) | killed | survived | timeout | other | kill rate "
           "| with the survivors' kills (equivalents out) | run time |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    tot = dict(run=0, killed=0, survived=0, timeout=0)
    for module, r in data.items():
        ms = r["mutants"]
        k = sum(m["outcome"] == "killed" for m in ms)
        s = sum(m["outcome"] == "survived" for m in ms)
        t = sum(m["outcome"] == "timeout" for m in ms)
        o = len(ms) - k - s - t
        tot["run"] += len(ms); tot["killed"] += k; tot["survived"] += s; tot["timeout"] += t
        rate = f"{100 * (k + t) / max(1, k + s + t):.0f}%"
        # afterwards: survivors whose kill is confirmed count as killed, equivalent ones leave the count
        sv = [m for m in ms if m["outcome"] == "survived"]
        later = sum(VERDICTS.get(m["id"], ("",))[0].startswith("killed by") and m.get("recheck") == "killed" for m in sv)
        equiv = sum(VERDICTS.get(m["id"], ("",))[0].startswith("equivalent") for m in sv)
        after = f"{100 * (k + t + later) / max(1, k + s + t - equiv):.0f}% ({equiv} equivalent out)"
        samp = f"{r['sample']} (`{r['seed']}`)" if r["sample"] < r["eligible"] else f"all {r['sample']}"
        out.append(f"| {module} | `{r['file']}` | {r['population']} | {r['eligible']} | {samp} | {k} | {s} | {t} | {o} "
                   f"| {rate} | {after} | {r['wall_s']} s |")
    out += ["", f"**{tot['killed'] + tot['timeout']} of {tot['run']} sampled mutants killed "
                f"({tot['timeout']} of them by timeout), {tot['survived']} survived.** The kill rate counts a "
                "timeout as a kill (the mutant made the tests hang); `other` is a mutant cosmic-ray could not "
                "run (incompetent).", ""]
    surv = [(module, m) for module, r in data.items() for m in r["mutants"] if m["outcome"] == "survived"]
    counts = {"new": 0, "existing": 0, "equivalent": 0, "left": 0, "open": 0, "unconfirmed": 0}
    rows = []
    for module, m in surv:
        v, _ = VERDICTS.get(m["id"], ("", []))
        check = m.get("recheck")
        if v.startswith("killed by"):
            counts["new" if v.startswith("killed by new") else "existing"] += 1
            counts["unconfirmed"] += check != "killed"
            v += f" (recheck with the mutant applied: {check})" if check else " (recheck: not run)"
        elif v.startswith("equivalent"):
            counts["equivalent"] += 1
        elif v:
            counts["left"] += 1
        else:
            counts["open"] += 1
            v = "no verdict yet"
        diff = m["diff"].replace("|", "\\|").replace("\n", "<br>")
        rows.append(f"| `{m['id']}` | {m['definition']} | <code>{diff}</code> | {v} |")
    out += [f"Survivors: {len(surv)}; {counts['new']} killed by new tests, {counts['existing']} killed by existing "
            f"tests outside the module's fast set, {counts['equivalent']} equivalent, {counts['left']} left (reason "
            f"given), {counts['open']} without a verdict. Every kill is checked by `--recheck` (the mutant applied "
            f"again, the named tests must FAIL; they pass on the real code): {counts['unconfirmed']} not confirmed.",
            "",
            "| mutant (module:line:col:operator:occurrence) | in | the change | verdict |", "|---|---|---|---|", *rows,
            "", "Fast tests per module (each mutant also runs `-m \"not slow\"`, `-x`):", ""]
    out += [f"- {module} (timeout {r['timeout']} s, unmutated {r['baseline_s']} s): "
            + ", ".join(f"`{t}`" for t in r["tests"]) + (f"; {TRIMMED[module]}" if module in TRIMMED else "")
            for module, r in data.items()]
    write_section("tool", "\n".join(out))


def _cr_version():
    try:
        from importlib.metadata import version
        return version("cosmic-ray")
    except Exception:  # noqa: BLE001
        return "?"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--only", nargs="*")
    ap.add_argument("--recheck", action="store_true")
    ap.add_argument("--write", action="store_true")
    ap.add_argument("--budget", type=int, help="override every module's sample size (a smoke run)")
    a = ap.parse_args()
    data = {p.stem: json.loads(p.read_text()) for p in sorted(RESULTS.glob("*.json"))}
    if a.recheck:
        data = recheck(data, sys.stderr, a.only)
    elif not a.write:
        tmp, work, _ = _scratch()
        try:
            for module in (a.only or MODULES):
                if a.budget is not None:
                    MODULES[module] = (*MODULES[module][:3], a.budget)
                data[module] = run_module(module, tmp, work, sys.stderr)
                _save(module, data[module])
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    data = {m: data[m] for m in MODULES if m in data}
    if a.recheck:
        for module in data:
            if not a.only or module in a.only:
                _save(module, data[module])
    write(data)


def _save(module, res):
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / f"{module}.json").write_text(json.dumps(res, indent=1) + "\n")


if __name__ == "__main__":
    main()
