"""bench/identify_fe.py: EI of both links of a two-link arm fitted to records of the nonlinear FE model
(flexlink.runtime.verify.fe, Exudyn, 3-node quadratic elements), against the number of modes per link.

The arm is scenarios/ch2_ex3.toml with a damping ratio of 0.01 on both links (the FE model's Rayleigh
bending damping is the same stiffness-proportional factor) and joint damping 0.5 and 0.2 N m s/rad (known,
not fitted); the torques are bench/identify.py's multi-sine (seed 1) at a third of its amplitude; the FE
run's joint angles and tip deflections (each tip from its link's base tangent, the model's tip_w) are
sampled at 1 kHz, no noise added (the residual is the model's own error, and the noise level is
estimated from it).  The fit starts 30% off (EI_1 x 1.3, EI_2 x 0.7).  Writes the section
"### Two-link EI from the FE model" of bench/IDENTIFY.md and bench/identify_fe.json.

    PYTHONPATH=. nice -n 10 python bench/identify_fe.py [--record 1.0] [--elements 8] [--modes 2,3,4] [--reuse]

``--reuse``: fit the record of the last run (bench/identify_fe_record.csv, with its settings from
bench/identify_fe.json) instead of running the FE model again.
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from flexlink.runtime.scenario.parse import load_scenario, parse_scenario  # noqa: E402
from _sections import write_section  # noqa: E402
from flexlink.runtime.identify.api import identify  # noqa: E402
from flexlink.runtime.verify.fe import simulate_fe  # noqa: E402

PATHS = ["arm.link.1.EI", "arm.link.2.EI"]
FACTORS = [1.3, 0.7]
FS, DT = 1000.0, 5e-4


def raw_arm(modes: int) -> dict:
    raw = copy.deepcopy(load_scenario(ROOT / "scenarios" / "ch2_ex3.toml").raw)
    raw.pop("input", None)
    for lk, c in zip(raw["arm"]["link"], (0.5, 0.2)):
        lk["modes"] = modes
        lk["damping_ratio"] = 0.01
        lk["joint_damping"] = c
    raw["simulation"] = {"t_final": 1.0, "integrator": "rk4", "dt": DT}
    return raw


def torques(t: np.ndarray) -> np.ndarray:
    rng = np.random.default_rng(1)
    tau = np.zeros((t.size, 2))
    for j, amp in enumerate([0.5, 1 / 6]):
        for f in rng.uniform(0.5, 25.0, 8):
            tau[:, j] += amp / 4 * np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi))
    return tau


def fe_record(T: float, elements: int) -> tuple[dict, float]:
    arm = parse_scenario(raw_arm(2)).arm
    t = np.arange(int(round(T * FS)) + 1) / FS
    tau = torques(t)

    def torque(tt: float) -> np.ndarray:  # the table input's linear interpolation between the samples
        return np.array([np.interp(tt, t, tau[:, j]) for j in range(2)])

    run = simulate_fe(arm, torque, t[-1], DT / 2, elements, t, element="quadratic")
    data = {"t": t, "tau_1": tau[:, 0], "tau_2": tau[:, 1], "theta_1": run["theta"][:, 0],
            "theta_2": run["theta"][:, 1], "tip_w_1": run["deflection"][:, 0], "tip_w_2": run["deflection"][:, 1]}
    return data, float(run["wall_time_s"])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--record", type=float, default=1.0)
    ap.add_argument("--elements", type=int, default=8)
    ap.add_argument("--modes", default="2,3,4")
    ap.add_argument("--reuse", action="store_true")
    a = ap.parse_args()
    if a.reuse:
        from flexlink.runtime.identify.api import read_data

        last = json.loads((ROOT / "bench" / "identify_fe.json").read_text())
        a.record, a.elements, fe_wall = last["record"], last["elements"], last["fe_wall_s"]
        data = read_data(ROOT / "bench" / "identify_fe_record.csv", parse_scenario(raw_arm(2)).arm)
    else:
        data, fe_wall = fe_record(a.record, a.elements)
    truth = {p: float(raw_arm(2)["arm"]["link"][int(p.split(".")[2]) - 1]["EI"]) for p in PATHS}
    rows = []
    modes = [int(x) for x in a.modes.split(",")]
    if not a.reuse:
        with open(ROOT / "bench" / "identify_fe_record.csv", "w") as fh:  # the record, for the command line
            cols = list(data)
            fh.write(",".join(cols) + "\n")
            for row in zip(*(data[c] for c in cols)):
                fh.write(",".join(f"{v:.17g}" for v in row) + "\n")
    for m in modes:
        guess = raw_arm(m)
        for p, f in zip(PATHS, FACTORS):
            guess["arm"]["link"][int(p.split(".")[2]) - 1]["EI"] = truth[p] * f
        t0 = time.perf_counter()
        # the fit with the fewest modes also runs the truncation check (one more mode per link)
        res = identify(parse_scenario(guess), data, PATHS, engine="c", check_modes=m == min(modes))
        rows.append({"modes": m, "status": res.status, "time_s": time.perf_counter() - t0, "mode_check": res.mode_check,
                     "estimates": res.estimates, "ci95": res.ci95, "residual_rms": res.residual_rms,
                     "errors_percent": {p: 100 * (res.estimates[p] / truth[p] - 1) for p in PATHS},
                     "warnings": res.warnings})
        print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    (ROOT / "bench" / "identify_fe.json").write_text(json.dumps({"record": a.record, "elements": a.elements,
                                                                 "fe_wall_s": fe_wall, "truth": truth, "rows": rows}, indent=1))
    lines = ["### Two-link EI from the FE model (bench/identify_fe.py)", "",
             f"FE: {a.elements} quadratic 3-node elements per link, generalized-alpha at {DT / 2:g} s "
             f"({fe_wall:.0f} s wall); {a.record:g} s sampled at 1 kHz (theta_1, theta_2, tip_w_1, tip_w_2, no noise "
             "added); scenarios/ch2_ex3.toml with damping ratio 0.01 on both links and joint damping 0.5, 0.2 "
             "N m s/rad; EI of both links fitted from 30% off (x 1.3, x 0.7), the noise estimated from the residuals.",
             "", "| modes per link | status | EI_1 (error) | EI_2 (error) | 95% interval EI_2 | residual rms tip_w_2 (m) |",
             "|---|---|---|---|---|---|"]
    for r in rows:
        e = r["estimates"]
        lines.append(f"| {r['modes']} | {r['status']} | {e[PATHS[0]]:.5g} ({r['errors_percent'][PATHS[0]]:+.2f}%) | "
                     f"{e[PATHS[1]]:.5g} ({r['errors_percent'][PATHS[1]]:+.2f}%) | "
                     f"{r['ci95'][PATHS[1]][0]:.5g} .. {r['ci95'][PATHS[1]][1]:.5g} | {r['residual_rms']['tip_w_2']:.3g} |")
    lines += ["", f"The FE model's EI: {truth[PATHS[0]]:g} N m^2 for both links. The intervals are those of a "
              "noise-free record (the noise level estimated from the residual, which is the model's own error), so "
              "they are narrow, and the truncation check of the fit with the fewest modes (identify's "
              "`check_modes`, `--check-modes` on the command line) says:", ""]
    for r in rows:
        if r["mode_check"]:
            lines.append(f"- {r['modes']} modes per link, refit with {r['mode_check']['modes']}: shift over the interval "
                         + ", ".join(f"{p} {v:.3g}" for p, v in r["mode_check"]["shift"].items()))
            lines += [f"  - warning: {w}" for w in r["warnings"] if w.startswith("mode truncation")]
    lines.append("")
    write_section("### Two-link EI from the FE model", "\n".join(lines) + "\n", ROOT / "bench" / "IDENTIFY.md")


if __name__ == "__main__":
    main()
