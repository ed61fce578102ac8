"""Benchmark of ``flexlink optimize``: solve time against the number of intervals and the modes per
link (1 and 2), with ipopt's oracle functions interpreted by CasADi's virtual machine (the plain SX
formulation) and compiled to C (CasADi JIT with the system compiler), in the same run; plus the
replay evidence of the two planning scenarios.  Writes ``bench/OPTIMIZE.md``.

    PYTHONPATH=. python bench/optimize.py [--cases timing,evidence] [--out bench/OPTIMIZE.md]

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


def _fmt(v):
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.3g}"
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def write(path, timing_rows, evidence_rows, meta, notes=()):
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
    Path(path).write_text("\n".join(lines))


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", default="timing,evidence")
    ap.add_argument("--out", default=str(ROOT / "bench" / "OPTIMIZE.md"))
    ap.add_argument("--runs", default="/tmp/flexlink_bench_optimize")
    ap.add_argument("--modes", default="1,2")
    ap.add_argument("--intervals", default="10,20")
    ap.add_argument("--scenarios", default="optimize_ch2_ex3,optimize_ch2_ex3_1mode,optimize_flexible")
    ap.add_argument("--compiles", default="none,c")
    ap.add_argument("--transcriptions", default="rk4", help="rk4,radau")
    ap.add_argument("--hessians", default="auto", help="auto,exact,limited-memory")
    ap.add_argument("--max-iter", type=int, default=500)
    ap.add_argument("--rk4-modes", default="1,2", help="modes per link for which RK4 rows are run")
    ap.add_argument("--reuse", action="store_true", help="evidence from summaries already in --runs, timing rows "
                                                          "from --runs/timing_rows.jsonl (appended row by row)")
    args = ap.parse_args(argv)
    cases = set(args.cases.split(","))
    t0 = time.time()
    say = lambda m: print(m, file=sys.stderr, flush=True)  # noqa: E731
    trows, erows, notes = [], [], []
    json_path = Path(args.out).with_suffix(".json")
    if json_path.is_file():  # keep the section not run this time
        old = json.loads(json_path.read_text())
        trows = [] if "timing" in cases else old.get("timing", [])
        erows = [] if "evidence" in cases else old.get("evidence", [])
        notes = old.get("notes", [])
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
    finally:
        meta = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()) + f", {time.time() - t0:.0f} s wall"
        write(args.out, trows, erows, meta, notes)
        json_path.write_text(json.dumps({"timing": trows, "evidence": erows, "notes": notes}, indent=1) + "\n")
    print(Path(args.out).read_text())


if __name__ == "__main__":
    main()
