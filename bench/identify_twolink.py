"""bench/identify_twolink.py: interval coverage of `flexlink identify` on a two-link arm at 1 kHz.

40 seeded records of the project's own model (scenarios/ch2_ex3.toml: two modes per link, link 2's
damping ratio 0.01, joint damping 0.5 and 0.2 N m s/rad), the same multi-sine torques in every trial
(bench/identify.py's, seed 1) and new noise per trial (seeds 1000..); five parameters (EI of both links,
link 2's tip mass, the joint damping of both joints) fitted from a first guess 30% off, the noise
given.  Writes the section "### Two-link coverage" of bench/IDENTIFY.md (and the per-trial JSON).

    PYTHONPATH=. nice -n 10 python bench/identify_twolink.py [--trials 40] [--record 1.0] [--part I/N]
    PYTHONPATH=. python bench/identify_twolink.py --combine N      # after N parts: the table
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

import flexlink  # noqa: E402
from flexlink.runtime.scenario.parse import load_scenario, parse_scenario  # noqa: E402
from _sections import write_section  # noqa: E402
from flexlink.runtime.identify.api import identify  # noqa: E402

PATHS = ["arm.link.1.EI", "arm.link.2.EI", "arm.link.2.tip_mass", "arm.link.1.joint_damping", "arm.link.2.joint_damping"]
FACTORS = [1.3, 0.7, 1.3, 1.3, 0.7]
NOISE = {"theta_1": 1e-3, "theta_2": 1e-3, "tip_w_1": 1e-4, "tip_w_2": 2e-4}
FS, DT = 1000.0, 5e-4


def truth_raw() -> dict:
    raw = copy.deepcopy(load_scenario(ROOT / "scenarios" / "ch2_ex3.toml").raw)
    raw["arm"]["link"][1]["damping_ratio"] = 0.01
    raw["arm"]["link"][0]["joint_damping"] = 0.5
    raw["arm"]["link"][1]["joint_damping"] = 0.2
    raw["simulation"]["dt"] = DT  # two RK4 steps per 1 ms sample
    return raw


def value(raw: dict, path: str) -> float:
    s = path.split(".")
    return float(raw["arm"]["link"][int(s[2]) - 1][s[3]])


def clean_record(raw: dict, T: float) -> dict:
    arm = parse_scenario(raw).arm
    t = np.arange(int(round(T * FS)) + 1) / FS
    rng = np.random.default_rng(1)
    tau = np.zeros((t.size, 2))
    for j, amp in enumerate([1.5, 0.5]):
        for f in rng.uniform(0.5, 25.0, 8):
            tau[:, j] += amp / 4 * np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi))
    res = flexlink.simulate(arm, {"type": "table", "t": t, "tau": tau}, t[-1], dt=DT, output_dt=1 / FS, backend="c")
    W = arm.tip_matrix()
    return {"t": t, "tau_1": tau[:, 0], "tau_2": tau[:, 1], "theta_1": res.q[:, 0], "theta_2": res.q[:, 1],
            "tip_w_1": (res.q @ W.T)[:, 0], "tip_w_2": (res.q @ W.T)[:, 1]}


def trial(clean: dict, guess: dict, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    data = dict(clean)
    for c, sd in NOISE.items():
        data[c] = clean[c] + sd * rng.standard_normal(clean[c].size)
    t0 = time.perf_counter()
    res = identify(parse_scenario(guess), data, PATHS, noise=NOISE, engine="c")
    return {"seed": seed, "status": res.status, "evaluations": res.iterations, "time_s": time.perf_counter() - t0,
            "estimates": res.estimates, "std_errors": res.std_errors, "ci95": res.ci95, "warnings": res.warnings}


def table(rows: list[dict], truth: dict, T: float) -> str:
    from scipy.stats import binom

    n = len(rows)
    conv = sum(r["status"] == "converged" for r in rows)
    lines = [
        "### Two-link coverage (bench/identify_twolink.py)",
        "",
        f"{n} seeded records of the model itself: scenarios/ch2_ex3.toml (two modes per link), link 2's damping "
        f"ratio 0.01, joint damping {truth['arm.link.1.joint_damping']:g} and {truth['arm.link.2.joint_damping']:g} "
        f"N m s/rad; {T:g} s at 1 kHz (RK4 at 0.5 ms), bench/identify.py's multi-sine torques in every trial, "
        "new noise per trial (seeds 1000..; theta 1 mrad, tip_w_1 0.1 mm, tip_w_2 0.2 mm, given to the fit); first "
        "guess " + ", ".join(f"{p} x {f}" for p, f in zip(PATHS, FACTORS)) + ".",
        "",
        f"Converged: {conv} of {n}; median fit time {np.median([r['time_s'] for r in rows]):.1f} s (machine shared).",
        "",
        "| parameter | truth | inside the 95% interval | fraction | P(count <= this) at 95% | sd of z | mean z |",
        "|---|---|---|---|---|---|---|",
    ]
    for p in PATHS:
        v = truth[p]
        k = sum(r["ci95"][p][0] < v < r["ci95"][p][1] for r in rows)
        z = np.array([math.log(r["estimates"][p] / v) / (r["std_errors"][p] / r["estimates"][p]) for r in rows])
        lines.append(f"| {p} | {v:g} | {k} of {n} | {k / n:.3f} | {binom.cdf(k, n, 0.95):.3f} | "
                     f"{z.std(ddof=1):.2f} | {z.mean():+.2f} |")
    ok = all(sum(r["ci95"][p][0] < truth[p] < r["ci95"][p][1] for r in rows) >= math.ceil(0.9 * n) for p in PATHS)
    lines += ["", f"At least 90% inside for every parameter: {'met' if ok else 'NOT met'}. z = (log estimate - log "
              "truth) / reported relative standard error.", ""]
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--trials", type=int, default=40)
    ap.add_argument("--record", type=float, default=1.0, help="record length (s)")
    ap.add_argument("--part", default="1/1")
    ap.add_argument("--combine", type=int, default=0)
    a = ap.parse_args()
    raw = truth_raw()
    truth = {p: value(raw, p) for p in PATHS}
    out = ROOT / "bench" / "identify_twolink"
    if a.combine:
        rows = sum((json.loads((out.parent / f"{out.name}_{i}.json").read_text())["rows"] for i in range(1, a.combine + 1)), [])
        T = json.loads((out.parent / f"{out.name}_1.json").read_text())["record"]
        rows.sort(key=lambda r: r["seed"])
        (out.parent / f"{out.name}.json").write_text(json.dumps({"record": T, "truth": truth, "rows": rows}, indent=1))
        for i in range(1, a.combine + 1):
            (out.parent / f"{out.name}_{i}.json").unlink()
        write_section("### Two-link coverage", table(rows, truth, T), ROOT / "bench" / "IDENTIFY.md")
        return
    i, n = (int(x) for x in a.part.split("/"))
    guess = copy.deepcopy(raw)
    for p, f in zip(PATHS, FACTORS):
        s = p.split(".")
        guess["arm"]["link"][int(s[2]) - 1][s[3]] = truth[p] * f
    clean = clean_record(raw, a.record)
    rows = []
    for seed in range(1000 + i - 1, 1000 + a.trials, n):
        rows.append(trial(clean, guess, seed))
        print(json.dumps({k: rows[-1][k] for k in ("seed", "status", "evaluations", "time_s")}), file=sys.stderr, flush=True)
    (out.parent / f"{out.name}_{i}.json").write_text(json.dumps({"record": a.record, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
