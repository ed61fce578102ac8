"""`flexlink verify-fe scenarios/ch2_ex3.toml` (the converged mesh study against Exudyn) against one
standalone FE run of the same arm, measured in one run; prints a markdown section (bench/run.py puts it
into bench/RESULTS.md).

- the whole command, as a user runs it (a fresh process: imports, the assumed-mode run, every FE run of
  the refinement, the cantilever frequencies, the plot), and its convergence table;
- one standalone FE run: the same arm, 10 elements per link, the scenario's step, 0.5 s;
- the FE run of the study's first level (2 elements, dt = 0.8 ms) with the torque called per joint
  load and Newton iteration (as before the torque was cached) and remembered per time (now).
"""
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from flexlink.runtime.scenario.run import fe_model_runner  # noqa: E402
from flexlink.runtime.scenario.parse import load_scenario  # noqa: E402
from flexlink.runtime.verify.fe import simulate_fe  # noqa: E402
from flexlink.runtime.verify.verify_fe import memo_torque  # noqa: E402


def main():
    scenario = ROOT / "scenarios" / "ch2_ex3.toml"
    sc = load_scenario(scenario)
    s = sc.simulation
    t_out = np.arange(int(np.floor(s.t_final / s.output_dt + 1e-9)) + 1) * s.output_dt
    _, tau = fe_model_runner(sc, say=lambda m: None)(t_out)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "flexlink", "verify-fe", str(scenario), "--out", f"{tmp}/fe"],
                       cwd=ROOT, check=True, capture_output=True, text=True)
        total = time.perf_counter() - t0
        summary = json.loads(Path(f"{tmp}/fe/summary.json").read_text())
    t0 = time.perf_counter()
    one = simulate_fe(sc.arm, memo_torque(tau, s.dt, s.t_final), s.t_final, s.dt, 10, t_out, s.initial_q)
    standalone = time.perf_counter() - t0
    first = {}
    for label, torque in (("per load and Newton iteration (before)", lambda t: tau(t)[0]),
                          ("remembered per time (now)", memo_torque(tau, 8e-4, s.t_final))):
        t0 = time.perf_counter()
        simulate_fe(sc.arm, torque, s.t_final, 8e-4, 2, t_out, s.initial_q)
        first[label] = time.perf_counter() - t0
    lines = ["### verify-fe: ch2 Ex3's converged mesh study against one standalone FE run\n",
             "Measured in one run by `bench/verify_fe.py`.\n",
             "| run | wall time (s) | / standalone run |", "|---|---|---|",
             f"| `flexlink verify-fe scenarios/ch2_ex3.toml` (fresh process, whole study: {len(summary['convergence'])} "
             f"FE runs, converged = {summary['converged']}) | {total:.1f} | {total / standalone:.1f} |",
             f"| one standalone FE run: 10 elements per link, dt = {s.dt:g} s, {one['steps']} steps | "
             f"{standalone:.2f} | 1 |", "",
             "The study's refinement (elements per link double and the step halves until the joint angles AND "
             "the end effector change by less than the tolerance):\n",
             "| elements | dt (s) | max change theta (rad) | max change ee (m) | FE wall time (s) |",
             "|---|---|---|---|---|"]
    for c in summary["convergence"]:
        ch = "" if c["max_change_theta"] is None else f"{c['max_change_theta']:.2e}"
        ce = "" if c["max_change_ee"] is None else f"{c['max_change_ee']:.2e}"
        lines.append(f"| {c['elements']} | {c['dt']:g} | {ch} | {ce} | {c['wall_time_s']:.2f} |")
    lines += ["", "Where the time went: the scenario's torque (the rigid inverse dynamics on the numpy path, "
              "about 0.3-0.6 ms a call) was evaluated by every joint load (three for two joints) at every Newton "
              "iteration; it is now evaluated once per time the solver asks for, in batches along its t += dt. "
              "The FE run of the study's first level (2 elements, dt = 0.8 ms):\n",
              "| torque | wall time (s) |", "|---|---|"]
    lines += [f"| {k} | {v:.2f} |" for k, v in first.items()]
    print("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
