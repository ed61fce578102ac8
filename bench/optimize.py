"""Benchmark of ``flexlink optimize``: solve time against the number of intervals and the modes per
link (1 and 2), with ipopt's oracle functions interpreted by CasADi's virtual machine (the plain SX
formulation) and compiled to C (CasADi JIT with the system compiler), in the same run; plus the
replay evidence of the two planning scenarios; and (``--cases dynamics``) ``dynamics = "forward"``
against ``"inverse"`` on Radau problems.  Writes ``bench/OPTIMIZE.md``.

    PYTHONPATH=. python bench/optimize.py [--cases timing,evidence,dynamics] [--out bench/OPTIMIZE.md]

Times: wall clock and the process's CPU time of the ipopt solve (ipopt and the oracle run in this
process, single-threaded; on a shared machine the CPU time is the comparable number).  The build
time is the problem construction plus, for the C oracle, the compiler's run (in a child process).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
import tomllib
from pathlib import Path


ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from flexlink.runtime.scenario.optimize import parse_optimize, run_optimize  # noqa: E402
from flexlink.runtime.plan import plan_motion  # noqa: E402
from flexlink.runtime.plan.problem import JIT_FLAGS  # noqa: E402
from flexlink.runtime.scenario.parse import parse_scenario  # noqa: E402

ARM = """
[arm]
gravity = 0.0
hub_inertia = 1.2e-4
[[arm.link]]
length = 0.5
mass_per_length = 0.78
EI = {EI}
modes = {n}
tip_mass = 0.01
tip_inertia = 1.2e-4
[[arm.link]]
length = 0.5
mass_per_length = 0.78
EI = {EI}
modes = {n}
tip_mass = {payload}
tip_inertia = {payload_inertia}
[optimize]
objective = "effort"
final = [0.785, -0.785]
duration = {T}
intervals = {N}
torque_limit = {limits}
rk4_h_omega = {hw}
compile = "{compile}"
hessian = "{hessian}"
transcription = "{transcription}"
max_iter = {max_iter}
"""


def timing(rows, modes=(1, 2), intervals=(10, 20), compiles=("none", "c"), hw=0.5, say=print,
           transcriptions=("rk4",), hessians=("auto",), max_iter=500, path=None, rk4_modes=(1, 2)):
    """A light two-link arm (EI = 5, 0.2 kg payload), a 0.4 s move: the same problem at each size,
    both oracles (kept small so the whole grid runs in minutes on a shared machine).  ``path``:
    a JSON file the rows are appended to as they come (a partial grid survives an interrupt)."""
    for n in modes:
        for N in intervals:
            for tr in transcriptions:
                if tr == "rk4" and n not in rk4_modes:
                    continue
                for comp in compiles:
                    for hess in hessians:
                        text = ARM.format(EI=5.0, n=n, T=0.4, N=N, hw=hw, compile=comp, hessian=hess,
                                          payload=0.2, payload_inertia=1e-3, limits="[50.0, 20.0]",
                                          transcription=tr, max_iter=max_iter)
                        sc = parse_scenario(tomllib.loads(text), f"timing_n{n}_N{N}_{comp}")
                        spec = parse_optimize(sc.raw["optimize"], sc.arm)
                        say(f"timing: {n} mode(s)/link, {N} intervals, {tr}, oracle {comp}, Hessian {hess}")
                        p = plan_motion(sc.arm, spec, show_progress=False)
                        rows.append({"modes": n, "intervals": N, "transcription": p.stats["transcription"],
                                     "oracle": f"C (CasADi JIT {' '.join(JIT_FLAGS)})" if p.compile == "c" else "SX interpreted",
                                     "substeps": p.substeps if p.stats["transcription"] == "rk4" else None,
                                     "elements": p.stats["elements"] or None,
                                     "n_variables": p.stats["n_variables"], "hessian": p.hessian,
                                     "build_s": p.build_time_s, "solve_s": p.solve_time_s,
                                     "solve_cpu_s": p.stats["solve_cpu_s"], "iterations": p.iterations,
                                     "status": p.status, "objective": p.objective,
                                     "oracle_cpu_s": sum(p.stats["timers_cpu_s"].get(k, 0.0) for k in (
                                         "nlp_f", "nlp_g", "nlp_grad_f", "nlp_jac_g", "nlp_hess_l"))})
                        say("   " + json.dumps(rows[-1]))
                        if path is not None:
                            with open(path, "a") as fh:
                                fh.write(json.dumps(rows[-1]) + "\n")


def evidence(rows, out_root, say=print, names=("optimize_ch2_ex3", "optimize_ch2_ex3_1mode", "optimize_flexible"),
             reuse=False):
    """``flexlink optimize`` on the planning scenarios; ``reuse``: read ``out_root/<name>/summary.json``
    of an earlier ``flexlink optimize scenarios/<name>.toml --out out_root/<name>`` instead."""
    for name in names:
        raw = tomllib.loads((ROOT / "scenarios" / f"{name}.toml").read_text())
        sc = parse_scenario(raw, name)
        say(f"evidence: {name}")
        done = out_root / name / "summary.json"
        if reuse and done.is_file():
            s = json.loads(done.read_text())
            s["from"] = str(done)
            s.setdefault("transcription", "rk4")  # summaries from before the option were all RK4 shooting
        else:
            s = run_optimize(sc, out_root / name, say=lambda m: say("   " + m), show_progress=False)
        rows.append({"scenario": name, **{k: s.get(k) for k in (
            "duration", "objective", "solve_time_s", "solve_cpu_s", "build_time_s", "iterations", "status",
            "substeps", "hessian", "compile", "final_abs_error", "residual_vibration", "vibration_ratio",
            "max_abs_torque", "max_tip_deflection", "quintic_min_duration", "transcription",
            "elements_per_interval")},
                     "quintic_residual_vibration": s.get("rigid_quintic", {}).get("residual_vibration"),
                     "rk4_final_abs_error": s.get("replay", {}).get("rk4", {}).get("final_abs_error"),
                     "adaptive_final_abs_error": s.get("replay", {}).get("adaptive", {}).get("final_abs_error")})
        say("   " + json.dumps(rows[-1]))


ARM4 = """
[arm]
gravity = 0.0
hub_inertia = 1.2e-4
""" + "".join("""
[[arm.link]]
length = 0.25
mass_per_length = 0.78
EI = 5.0
modes = 1
tip_mass = {m}
tip_inertia = 1e-4
""".format(m=m) for m in (0.01, 0.01, 0.01, 0.1)) + """
[optimize]
objective = "effort"
final = [0.4, -0.3, 0.3, -0.2]
duration = 0.5
intervals = {N}
torque_limit = [20.0, 10.0, 5.0, 2.0]
compile = "none"
transcription = "radau"
"""


def _dynamics_cases(names, four_links=False):
    """``(label, scenario text or path, rounds)`` of the forward-against-inverse section: the timing
    grid's light arm (1 mode per link, 20 intervals, Radau, interpreted; two rounds), the shipped
    scenarios that use Radau and (``four_links``) a 4-link arm with one mode per link (one round
    each: minutes per solve on a shared machine)."""
    light = ARM.format(EI=5.0, n=1, T=0.4, N=20, hw=0.5, compile="none", hessian="auto", payload=0.2,
                       payload_inertia=1e-3, limits="[50.0, 20.0]", transcription="radau", max_iter=500)
    cases = [("light arm, 1 mode/link, 20 intervals", light, 2)]
    cases += [(name, ROOT / "scenarios" / f"{name}.toml", 1) for name in names]
    return cases + ([("4 links, 1 mode/link, 10 intervals", ARM4.format(N=10), 1)] if four_links else [])


def _dynamics_dir(out_root, label, dyn):
    return Path(out_root) / "dynamics" / label.split(",")[0].replace(" ", "_") / dyn


def _ratio_row(label, got, out_root, lim):
    """The ``inverse / forward`` row of one case from its runs' rows (``got[dyn]``, in round order)
    and the last round's ``torques.csv`` of each."""
    import numpy as np

    f, i = got["forward"][-1], got["inverse"][-1]
    tf, ti = (np.loadtxt(_dynamics_dir(out_root, label, d) / "torques.csv", delimiter=",", skiprows=1)[:, 1:]
              for d in ("forward", "inverse"))
    q = f["quintic_residual_vibration"] or float("nan")

    def best(key, per_iter=False):
        b = {d: min(r[key] / (max(1, r["iterations"]) if per_iter else 1) for r in got[d]) for d in got}
        return b["inverse"] / b["forward"]

    return {"case": label, "dynamics": "inverse / forward", "build_s": best("build_s"),
            "iterations": i["iterations"] / max(1, f["iterations"]), "solve_cpu_s": best("solve_cpu_s"),
            "cpu_per_iter_ms": best("cpu_per_iter_ms"), "oracle_cpu_s": best("oracle_cpu_s", per_iter=True),
            "max_dtau_over_limit": float(np.max(np.abs(tf - ti) / lim)),
            "objective_rel_diff": abs(f["objective"] - i["objective"]) / abs(f["objective"]),
            "vibration_diff_over_quintic": abs(f["residual_vibration"] - i["residual_vibration"]) / q}


def dynamics(rows, out_root, say=print, names=("optimize_ch2_ex3",), path=None, reuse=False, cpu_cap=10.0,
             four_links=False):
    """``dynamics = "forward"`` against ``"inverse"`` on the same problems, rounds interleaved (F, I,
    F, I): build time, iterations, solve CPU per iteration and in all, and how far the two optima and
    their replays (``run_optimize``: RK4 and adaptive through the C plant) are apart.  ``reuse``: the
    rows already in ``path`` (an interrupted run's) are kept and only the missing runs are made.
    ``cpu_cap``: an inverse run stops (ipopt's ``max_cpu_time``) at that many times the CPU time of
    the forward solve of its round (at least 60 s), so a slow one is recorded as such."""
    import numpy as np

    import flexlink.runtime.scenario.optimize as command

    plans = []

    def keep(*a, **kw):  # run_optimize's plan_motion, the Plan kept for its CPU timers
        plans.append(plan_motion(*a, **kw))
        return plans[-1]

    command.plan_motion = keep
    done = []
    if reuse and path is not None and Path(path).is_file():
        done = [json.loads(line) for line in Path(path).read_text().splitlines() if line.strip()]
    for label, src, rounds in _dynamics_cases(names, four_links):
        text = src.read_text() if isinstance(src, Path) else src
        raw = tomllib.loads(text)
        lim = np.array(raw["optimize"]["torque_limit"], float)
        got: dict = {}
        for k in range(rounds):
            for dyn in ("forward", "inverse"):
                old = [r for r in done if r["case"] == label and r["dynamics"] == dyn and r["round"] == k + 1]
                if old:
                    got.setdefault(dyn, []).append(old[0])
                    rows.append(old[0])
                    continue
                raw["optimize"]["dynamics"] = dyn
                run_raw = json.loads(json.dumps(raw))
                if dyn == "inverse" and cpu_cap:
                    cap = max(60.0, cpu_cap * got["forward"][-1]["solve_cpu_s"])
                    run_raw["optimize"].setdefault("ipopt", {})["max_cpu_time"] = cap
                sc = parse_scenario(run_raw, f"dyn_{dyn}")
                say(f"dynamics: {label}, {dyn}, round {k + 1}/{rounds}")
                out = _dynamics_dir(out_root, label, dyn)
                s = run_optimize(sc, out, say=lambda m: say("   " + m), show_progress=False)
                row = {"case": label, "dynamics": dyn, "round": k + 1, "n_variables": s["n_variables"],
                       "compile": s["compile"], "hessian": s["hessian"], "build_s": s["build_time_s"],
                       "iterations": s["iterations"], "solve_s": s["solve_time_s"], "solve_cpu_s": s["solve_cpu_s"],
                       "cpu_per_iter_ms": 1e3 * s["solve_cpu_s"] / max(1, s["iterations"]), "status": s["status"],
                       "objective": s["objective"], "residual_vibration": s["residual_vibration"],
                       "quintic_residual_vibration": s.get("rigid_quintic", {}).get("residual_vibration"),
                       "final_abs_error": s["final_abs_error"], "tolerance": raw["optimize"].get("tolerance", 1e-8),
                       "max_cpu_time": run_raw["optimize"].get("ipopt", {}).get("max_cpu_time"),
                       "oracle_cpu_s": sum(plans[-1].stats["timers_cpu_s"].get(k, 0.0) for k in (
                           "nlp_f", "nlp_g", "nlp_grad_f", "nlp_jac_g", "nlp_hess_l"))}
                got.setdefault(dyn, []).append(row)
                rows.append(row)
                say("   " + json.dumps(row))
                if path is not None:
                    with open(path, "a") as fh:
                        fh.write(json.dumps(row) + "\n")
        rows.append(_ratio_row(label, got, out_root, lim))
        say("   " + json.dumps(rows[-1]))


def _fmt(v):
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.3g}"
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def write(path, timing_rows, evidence_rows, meta, notes=(), dynamics_rows=()):
    lines = ["# `flexlink optimize` benchmark", "",
             f"Generated by `bench/optimize.py` ({meta}).", ""]
    if notes:
        lines += ["Notes:", ""] + [f"- {n}" for n in notes] + [""]
    if timing_rows:
        lines += ["## Solve time against intervals, modes per link and oracle", "",
                  "Two-link arm of ch2 Example 3's link geometry, EI = 5 N m^2, 0.2 kg payload, "
                  "effort-optimal 0.4 s rest-to-rest move to [0.785, -0.785] rad; RK4 sub-steps at `rk4_h_omega = 0.5` (the timing "
                  "grid; the planning default is 0.25); Radau rows at the defaults (degree 5, elements from the numerical-damping budget). The C oracle is the state derivative at one point and the derivatives ipopt needs of it, JIT-compiled by CasADi, called from the MX graph of the sub-steps or elements; `build_s` includes that compile. `solve_cpu_s` is the ipopt solve's CPU time in this "
                  "process (ipopt's linear algebra included), `oracle_cpu_s` the part spent in the NLP's functions and derivatives, `build_s` the problem construction plus (C) the compiler's run.", "",
                  "| run | modes/link | intervals | transcription | sub-steps/interval (RK4) | elements/interval (Radau) | variables | oracle | Hessian | build_s | solve_s | solve_cpu_s | oracle_cpu_s | iterations | status |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in timing_rows:
            r = {"transcription": "rk4", "run": "", **r}
            lines.append("| " + " | ".join(_fmt(r.get(k, "")) for k in (
                "run", "modes", "intervals", "transcription", "substeps", "elements", "n_variables", "oracle", "hessian",
                "build_s", "solve_s", "solve_cpu_s", "oracle_cpu_s", "iterations", "status")) + " |")
        lines.append("")
    if evidence_rows:
        lines += ["## Replay of the planning scenarios", "",
                  "`final_abs_error`: max over joints and over the coasting window of |theta - final| (rad), the "
                  "worse of the RK4 replay (half the planner's sub-step) and the adaptive Dormand-Prince replay "
                  "(rtol 1e-9), both in C; `residual_vibration`: max tip deflection (m) over the coasting window; "
                  "`vibration_ratio`: the rigid quintic's of the same duration over the plan's.", ""]
        keys = ("scenario", "transcription", "duration", "solve_time_s", "solve_cpu_s", "iterations", "status", "substeps",
                "elements_per_interval", "hessian",
                "rk4_final_abs_error", "adaptive_final_abs_error", "residual_vibration", "quintic_residual_vibration",
                "vibration_ratio", "max_abs_torque", "max_tip_deflection")
        lines += ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
        for r in evidence_rows:
            lines.append("| " + " | ".join(_fmt(r.get(k)) for k in keys) + " |")
        lines.append("")
    if dynamics_rows:
        lines += ["## `dynamics`: forward against inverse (Radau)", "",
                  '`dynamics = "forward"` collocates the state derivative (`M^-1` through the model\'s forward dynamics: a '
                  'Cholesky solve on the symbolic path, the articulated-body recursion on the recursive one); `"inverse"` '
                  "collocates `q' = qd` and the recursive Newton-Euler `M q'' + F + K q = B tau` (no solve). Same start "
                  "(the rigid quintic's torques and the plant's response), same variables and constraints. Rounds "
                  "interleaved (forward, inverse, forward, inverse) in one run; the `inverse / forward` rows are ratios "
                  "of the best round of each (build_s, solve_cpu_s, cpu_per_iter_ms; oracle_cpu_s: the NLP functions' "
                  "CPU per iteration) and of the last round's iterations. `max_dtau_over_limit`: max over knots and joints of |tau_F - tau_I| / torque_limit; "
                  "`objective_rel_diff`: |J_F - J_I| / J_F; `vibration_diff_over_quintic`: the replays' residual "
                  "vibration difference over the rigid quintic's (ipopt's `tol` is 1e-8 in every case). An inverse run is "
                  "stopped (ipopt's `max_cpu_time`, the column) at a multiple of its round's forward solve CPU (at "
                  "least 60 s): a status other than `Solve_Succeeded` there means it had not converged by then.", "",
                  "| case | dynamics | round | variables | oracle | Hessian | build_s | iterations | solve_s | "
                  "solve_cpu_s | oracle_cpu_s | cpu_per_iter_ms | max_cpu_time | status | objective | "
                  "residual_vibration | max_dtau_over_limit | objective_rel_diff | vibration_diff_over_quintic |",
                  "|" + "---|" * 19]
        for r in dynamics_rows:
            lines.append("| " + " | ".join(_fmt(r.get(k)) for k in (
                "case", "dynamics", "round", "n_variables", "compile", "hessian", "build_s", "iterations", "solve_s",
                "solve_cpu_s", "oracle_cpu_s", "cpu_per_iter_ms", "max_cpu_time", "status", "objective", "residual_vibration",
                "max_dtau_over_limit",
                "objective_rel_diff", "vibration_diff_over_quintic")) + " |")
        lines.append("")
    Path(path).write_text("\n".join(lines))


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", default="timing,evidence")
    ap.add_argument("--out", default=str(ROOT / "bench" / "OPTIMIZE.md"))
    ap.add_argument("--runs", default="/tmp/flexlink_bench_optimize")
    ap.add_argument("--modes", default="1,2")
    ap.add_argument("--intervals", default="10,20")
    ap.add_argument("--scenarios", default="optimize_ch2_ex3,optimize_ch2_ex3_1mode,optimize_flexible")
    ap.add_argument("--dynamics-scenarios", default="optimize_ch2_ex3",
                    help="shipped Radau scenarios of the dynamics section (comma-separated; empty: none)")
    ap.add_argument("--dynamics-4-links", action="store_true", help="the dynamics section's 4-link case too")
    ap.add_argument("--dynamics-cpu-cap", type=float, default=10.0,
                    help="an inverse run stops at this many times its round's forward solve CPU (0: no cap)")
    ap.add_argument("--compiles", default="none,c")
    ap.add_argument("--transcriptions", default="rk4", help="rk4,radau")
    ap.add_argument("--hessians", default="auto", help="auto,exact,limited-memory")
    ap.add_argument("--max-iter", type=int, default=500)
    ap.add_argument("--rk4-modes", default="1,2", help="modes per link for which RK4 rows are run")
    ap.add_argument("--reuse", action="store_true", help="evidence from summaries already in --runs, timing rows "
                                                          "from --runs/timing_rows.jsonl (appended row by row), "
                                                          "dynamics runs from --runs/dynamics_rows.jsonl")
    args = ap.parse_args(argv)
    cases = set(args.cases.split(","))
    t0 = time.time()
    say = lambda m: print(m, file=sys.stderr, flush=True)  # noqa: E731
    trows, erows, drows, notes = [], [], [], []
    json_path = Path(args.out).with_suffix(".json")
    old_meta = None
    if json_path.is_file():  # keep the section not run this time
        old = json.loads(json_path.read_text())
        trows = [] if "timing" in cases else old.get("timing", [])
        erows = [] if "evidence" in cases else old.get("evidence", [])
        drows = [] if "dynamics" in cases else old.get("dynamics", [])
        notes = old.get("notes", [])
        old_meta = old.get("meta")
        if old_meta is None and Path(args.out).is_file():  # the page's own line, from before "meta" was kept
            first = Path(args.out).read_text().split("Generated by `bench/optimize.py` (", 1)
            old_meta = first[1].split(").\n", 1)[0] if len(first) == 2 else None
    try:
        if "timing" in cases:
            jl = Path(args.runs) / "timing_rows.jsonl"
            if args.reuse and jl.is_file():  # rows of earlier (possibly interrupted) runs
                trows.extend(json.loads(line) for line in jl.read_text().splitlines() if line.strip())
            else:
                jl.parent.mkdir(parents=True, exist_ok=True)
                timing(trows, tuple(int(x) for x in args.modes.split(",")),
                       tuple(int(x) for x in args.intervals.split(",")), say=say,
                       compiles=tuple(args.compiles.split(",")), transcriptions=tuple(args.transcriptions.split(",")),
                       hessians=tuple(args.hessians.split(",")), max_iter=args.max_iter, path=jl,
                       rk4_modes=tuple(int(x) for x in args.rk4_modes.split(",")))
        if "evidence" in cases:
            evidence(erows, Path(args.runs), say=say, names=tuple(args.scenarios.split(",")), reuse=args.reuse)
        if "dynamics" in cases:
            jd = Path(args.runs) / "dynamics_rows.jsonl"
            jd.parent.mkdir(parents=True, exist_ok=True)
            dynamics(drows, Path(args.runs), say=say, names=tuple(x for x in args.dynamics_scenarios.split(",") if x),
                     path=jd, reuse=args.reuse, cpu_cap=args.dynamics_cpu_cap, four_links=args.dynamics_4_links)
    finally:
        run = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()) + f", {time.time() - t0:.0f} s wall"
        if old_meta and not {"timing", "evidence"} & cases:  # only the dynamics section was run
            kept = " (--reuse: the runs of earlier invocations kept)" if args.reuse else ""
            meta = f"{old_meta.split('; the dynamics section')[0]}; the dynamics section {run}{kept}"
        else:
            meta = run
        write(args.out, trows, erows, meta, notes, drows)
        json_path.write_text(json.dumps({"timing": trows, "evidence": erows, "dynamics": drows, "notes": notes,
                                         "meta": meta}, indent=1) + "\n")
    print(Path(args.out).read_text())


if __name__ == "__main__":
    main()
