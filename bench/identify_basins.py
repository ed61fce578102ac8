"""bench/identify_basins.py: the two-link speed record of bench/identify.py fitted from the truth and
from 30% off, over several noise draws, and from 30% off with 4 starts (``identify(..., starts=4)``: the
first guess and three seeded draws around it, the best kept); writes a section of bench/IDENTIFY.md.

Per noise draw (the same torques; draw "bench" is bench/identify.py's own): the estimates from both
starts, how far apart they are in standard errors, each fit's cost against the truth's (both in
units of the given noise: 2 x (cost(truth) - cost(fit)) is chi-square with 5 degrees of freedom when
the fit is at the global minimum and the model is regular; negative: the fit stopped in a minimum
worse than the truth), and whether the truth is inside each fit's 95% intervals.

    PYTHONPATH=. python bench/identify_basins.py [--seeds 100,101,...] [--estimated] [--skip-starts]

``--skip-starts``: without the 4-start column (about 6x the time of the rest), printed only: the
section of bench/IDENTIFY.md is written only by a full run.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

import flexlink  # noqa: E402
from _sections import write_section  # noqa: E402
from flexlink.runtime.scenario.parse import parse_arm  # noqa: E402

import identify as B  # noqa: E402

SHORT = {p: p.split(".", 2)[2] for p in B.PATHS}


def clean_record(raw, data):
    arm = parse_arm(raw["arm"])
    t, tau = data["t"], np.stack([data["tau_1"], data["tau_2"]], axis=1)
    res = flexlink.simulate(arm, {"type": "table", "t": t, "tau": tau}, t[-1], dt=5e-4, output_dt=1e-3, backend="c")
    tip = res.q @ arm.tip_matrix().T
    return {"theta_1": res.q[:, 0], "theta_2": res.q[:, 1], "tip_w_1": tip[:, 0], "tip_w_2": tip[:, 1]}


def cost_of(res, n):
    """The fit's cost in units of the given noise (its residual RMS per column)."""
    return 0.5 * sum(n * (res.residual_rms[c] / sd) ** 2 for c, sd in B.NOISE2.items())


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", default="bench,100,101,102,103,104,105,106,107,108,109,110,111,112,113")
    ap.add_argument("--estimated", action="store_true", help="noise estimated by the fit (default: given)")
    ap.add_argument("--skip-starts", action="store_true", help="no 4-start column; print, do not write IDENTIFY.md")
    args = ap.parse_args()
    raw, guess, data, truth = B.two_link_record()
    clean = clean_record(raw, data)
    n = data["t"].size
    noise = None if args.estimated else B.NOISE2
    rows, agree, worse, inside = [], 0, 0, {p: 0 for p in B.PATHS}
    agree4, wall = 0, {"30% off": 0.0, "30% off, 4 starts": 0.0}
    n_starts = 4
    seeds = args.seeds.split(",")
    t_all = time.perf_counter()
    for s in seeds:
        d = dict(data)
        if s != "bench":
            rng = np.random.default_rng(int(s))
            for c, sd in B.NOISE2.items():
                d[c] = clean[c] + sd * rng.standard_normal(n)
        c_truth = 0.5 * sum(float(np.sum(((d[c] - clean[c]) / sd) ** 2)) for c, sd in B.NOISE2.items())
        fits = {}
        runs = (("truth", raw, 1), ("30% off", guess, 1), ("30% off, 4 starts", guess, n_starts))
        for name, start, k in runs[:2] if args.skip_starts else runs:
            t0 = time.perf_counter()
            r = B.identify(start, d, B.PATHS, noise=noise, engine="c", starts=k)
            if name in wall:
                wall[name] += time.perf_counter() - t0
            fits[name] = r
            if k > 1:
                gap4 = max(abs(fits["truth"].estimates[p] - r.estimates[p]) / fits["truth"].std_errors[p]
                           for p in B.PATHS)
                agree4 += gap4 < 0.1
                won = min(r.starts, key=lambda x: x["lr_to_best"])
                others = ", ".join(f"{x['lr_to_best']:.2f}" for x in r.starts if x is not won)
                rows.append(f"| {s} | {name} | {r.status} | {r.estimates['arm.link.1.EI']:.2f} | "
                            f"{r.estimates['arm.link.2.EI']:.2f} | {r.estimates['arm.link.2.damping_ratio']:.4f} | "
                            f"{2 * (c_truth - cost_of(r, n)):+.2f} | best: start {won['start']}; the others "
                            f"{others} above it | {sum(x['iterations'] for x in r.starts)} "
                            f"(apart from the truth's: {gap4:.3g} SE) |")
                print(rows[-1], flush=True)
                continue
            lr = 2 * (c_truth - cost_of(r, n))
            worse += lr < -1e-6
            out = [SHORT[p] for p in B.PATHS if not r.ci95[p][0] < truth[p] < r.ci95[p][1]]
            for p in B.PATHS:
                inside[p] += r.ci95[p][0] < truth[p] < r.ci95[p][1]
            rows.append(f"| {s} | {name} | {r.status} | {r.estimates['arm.link.1.EI']:.2f} | "
                        f"{r.estimates['arm.link.2.EI']:.2f} | {r.estimates['arm.link.2.damping_ratio']:.4f} | "
                        f"{lr:+.2f} | {', '.join(out) or '-'} | {r.iterations} |")
            print(rows[-1], flush=True)
        a, b = fits["truth"], fits["30% off"]
        gap = max(abs(a.estimates[p] - b.estimates[p]) / a.std_errors[p] for p in B.PATHS)
        agree += gap < 0.1
        rows[-1 if args.skip_starts else -2] = rows[-1 if args.skip_starts else -2][:-1] + f" (apart: {gap:.3g} SE) |"
    elapsed = time.perf_counter() - t_all
    if args.skip_starts:
        print(f"both starts at the same point: {agree} of {len(seeds)}; fits above the truth's cost: {worse} "
              f"of {2 * len(seeds)}; wall from 30% off {wall['30% off']:.0f} s; all {elapsed:.0f} s")
        return
    header = "### Two-link record: fits from the truth and from 30% off (bench/identify_basins.py)"
    k = len(seeds)
    lines = [
        header, "",
        f"bench/identify.py's speed record (the same torques) with {k} noise draws (`bench`: its own), five "
        f"parameters, the noise {'estimated' if args.estimated else 'given'}; each draw fitted from the truth and "
        "from 30% off. `2 dcost` = 2 (cost(truth) - cost(fit)) in units of the given noise: chi-square with "
        "5 degrees of freedom (mean 5) at the global minimum, negative when the fit stopped in a minimum worse "
        f"than the truth; the {n_starts}-start rows' evaluations are all starts' together. Written in one run ({elapsed:.0f} s, machine shared).", "",
        "| noise draw | start | status | EI_1 | EI_2 | zeta_2 | 2 dcost | truth outside the 95% interval of | "
        "evaluations |",
        "|---|---|---|---|---|---|---|---|---|",
        *rows, "",
        f"Both starts at the same point (within 0.1 standard errors): {agree} of {k} draws. Fits ending above "
        f"the truth's cost: {worse} of {2 * k}. From 30% off with {n_starts} starts (`--starts {n_starts}`, seed 0; "
        "the columns after `2 dcost`: the start that won and the other starts' likelihood-ratio distance to it), "
        f"at the fit from the truth (within 0.1 standard errors): {agree4} of {k} draws, against {agree} with one "
        f"start; wall time from 30% off, all draws: {wall['30% off']:.0f} s with one start, "
        f"{wall['30% off, 4 starts']:.0f} s with {n_starts} "
        f"({wall['30% off, 4 starts'] / wall['30% off']:.2f}x, same run). Truth inside the 95% (Wald) interval, of {2 * k} fits: "
        + ", ".join(f"{SHORT[p]} {inside[p]}" for p in B.PATHS) + ".", "", "",
    ]
    write_section(header, "\n".join(lines), ROOT / "bench" / "IDENTIFY.md")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
