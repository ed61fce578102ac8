"""bench/identify.py: `flexlink identify` speed and interval coverage; writes bench/IDENTIFY.md.

1. Speed: a 3 s, 1 kHz record of a two-link arm (scenarios/ch2_ex3.toml's arm, two modes per link,
   multi-sine torques on both joints, theta_1, theta_2, tip_w_1, tip_w_2 measured with noise), five
   parameters from a first guess 30% off.  flexlink's fit (exact RK4 sensitivities in generated C)
   against a naive scipy ``least_squares`` with its own finite differences over ``flexlink.simulate``
   (C backend), both from the same guess, in the same run.  The compile of the sensitivity code is
   done (and timed) before the fit, as the build cache would hold it.
2. Coverage: 40 seeded records of the one-link arm of tests/test_identify.py, three parameters from a
   guess 30% off, noise estimated: how often each true value is inside its 95% interval.

    PYTHONPATH=. python bench/identify.py [--trials 40] [--skip-naive] [--skip-coverage]
    PYTHONPATH=. python bench/identify.py --coverage-only [--trials N] [--seed0 S]   # only that section
"""
from __future__ import annotations

import argparse
import copy
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import flexlink  # noqa: E402
from flexlink.runtime.identify.api import identify as _identify  # noqa: E402
from flexlink.runtime.scenario.parse import load_scenario, parse_arm, parse_scenario  # noqa: E402
from flexlink.runtime.scenario.sweep import apply_override  # noqa: E402


def identify(raw, *args, **kw):
    """``flexlink.identify`` on a raw scenario dict."""
    return _identify(parse_scenario(raw), *args, **kw)

# arm.hub_inertia (1.2e-4 kg m^2, 0.02% of the shoulder's inertia) was the fifth parameter of the first
# run: the data cannot see it and it ran to 0; link 2's tip inertia (0.01 kg m^2) is seen by the elbow
PATHS = ["arm.link.1.EI", "arm.link.2.EI", "arm.link.2.tip_mass", "arm.link.2.damping_ratio", "arm.link.2.tip_inertia"]
FACTORS = [1.3, 0.7, 1.3, 1.3, 0.7]
NOISE2 = {"theta_1": 1e-3, "theta_2": 1e-3, "tip_w_1": 1e-4, "tip_w_2": 2e-4}


def two_link_record(seed=1):
    sc = load_scenario(ROOT / "scenarios" / "ch2_ex3.toml")
    raw = copy.deepcopy(sc.raw)
    raw["arm"]["link"][1]["damping_ratio"] = 0.01
    raw["simulation"]["dt"] = 5e-4  # two RK4 steps per 1 ms sample
    arm = parse_arm(raw["arm"])
    t = np.arange(3001) / 1000.0
    rng = np.random.default_rng(seed)
    tau = np.zeros((t.size, 2))
    for j, amp in enumerate([1.5, 0.5]):
        for f in rng.uniform(0.5, 25.0, 8):
            tau[:, j] += amp / 4 * np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi))
    res = flexlink.simulate(arm, {"type": "table", "t": t, "tau": tau}, t[-1], dt=5e-4, output_dt=1e-3, backend="c")
    W = arm.tip_matrix()
    clean = {"theta_1": res.q[:, 0], "theta_2": res.q[:, 1], "tip_w_1": (res.q @ W.T)[:, 0],
             "tip_w_2": (res.q @ W.T)[:, 1]}
    data = {"t": t, "tau_1": tau[:, 0], "tau_2": tau[:, 1]}
    for c, sd in NOISE2.items():
        data[c] = clean[c] + sd * rng.standard_normal(t.size)
    truth = {p: float(_get(raw, p)) for p in PATHS}
    guess = copy.deepcopy(raw)
    for p, f in zip(PATHS, FACTORS):
        guess = apply_override(guess, p, truth[p] * f)
    return raw, guess, data, truth


def _get(raw, path):
    from flexlink.runtime.scenario.sweep import get_path
    return get_path(raw, path)


def naive_fit(guess, data):
    """scipy least_squares, 2-point finite differences, over flexlink.simulate (C backend)."""
    from scipy.optimize import least_squares
    t, tau = data["t"], np.stack([data["tau_1"], data["tau_2"]], axis=1)
    cols = list(NOISE2)
    x0 = np.log([float(_get(guess, p)) for p in PATHS])

    def resid(x):
        raw = guess
        for p, v in zip(PATHS, np.exp(x)):
            raw = apply_override(raw, p, float(v))
        arm = parse_arm(raw["arm"])
        try:
            res = flexlink.simulate(arm, {"type": "table", "t": t, "tau": tau}, t[-1], dt=5e-4, output_dt=1e-3,
                                    backend="c")
        except Exception:  # noqa: BLE001 -- a blow-up at a trial point: a large residual
            return np.full(len(cols) * t.size, 1e6)
        W = arm.tip_matrix()
        sim = {"theta_1": res.q[:, 0], "theta_2": res.q[:, 1], "tip_w_1": (res.q @ W.T)[:, 0],
               "tip_w_2": (res.q @ W.T)[:, 1]}
        return np.concatenate([(sim[c] - data[c]) / NOISE2[c] for c in cols])

    t0 = time.perf_counter()
    sol = least_squares(resid, x0, method="trf", x_scale=1.0, max_nfev=200)
    return time.perf_counter() - t0, dict(zip(PATHS, np.exp(sol.x))), int(sol.nfev), sol.status


def coverage(trials, seed0=1000):
    sys.path.insert(0, str(ROOT / "tests"))
    import test_identify as T
    clean = T._clean()
    truth = {"arm.link.1.EI": 12.0, "arm.link.1.tip_mass": 0.3, "arm.link.1.damping_ratio": 0.02}
    guess = T._guess({"EI": 1.3, "tip_mass": 0.7, "damping_ratio": 1.3})
    covered = {p: 0 for p in truth}
    converged = 0
    for seed in range(seed0, seed0 + trials):
        res = identify(guess, T._noisy(clean, seed), list(truth), engine="c")
        converged += res.status == "converged"
        for p, v in truth.items():
            covered[p] += res.ci95[p][0] < v < res.ci95[p][1]
    return covered, converged


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--trials", type=int, default=40)
    ap.add_argument("--seed0", type=int, default=1000)
    ap.add_argument("--skip-naive", action="store_true")
    ap.add_argument("--skip-coverage", action="store_true")
    ap.add_argument("--coverage-only", action="store_true", help="only the one-link coverage section")
    args = ap.parse_args()
    if args.coverage_only:
        coverage_section(args.trials, args.seed0)
        return
    from scipy.stats import binom
    lines = ["# flexlink identify: speed and interval coverage", "",
             "Written by `bench/identify.py` (one run; times on the machine that ran it, the two fits in the "
             "same run).", ""]
    raw, guess, data, truth = two_link_record()
    # the sensitivity code for this topology and five directions, built into the cache first
    from flexlink.runtime.identify.sensitivity import _compiled_driver, model_name
    t0 = time.perf_counter()
    _compiled_driver(model_name(parse_arm(raw["arm"])), len(PATHS))
    build = time.perf_counter() - t0
    t0 = time.perf_counter()
    res = identify(guess, data, PATHS, noise=NOISE2, engine="c", say=lambda m: print(m, file=sys.stderr, flush=True))
    ours = time.perf_counter() - t0
    lines += ["## Speed: two links, 3 s at 1 kHz, five parameters from 30% off", "",
              "Arm: scenarios/ch2_ex3.toml (two modes per link), link 2 damping ratio 0.01, RK4 at 0.5 ms; "
              "multi-sine torques (8 tones, 0.5-25 Hz, per joint); measured theta_1, theta_2 (noise 1 mrad), "
              "tip_w_1 (0.1 mm), tip_w_2 (0.2 mm); first guess: " +
              ", ".join(f"{p} x {f}" for p, f in zip(PATHS, FACTORS)) + ".", "",
              "| method | fit time (s) | residual evaluations | status | max relative error of the estimates |",
              "|---|---|---|---|---|"]
    err_ours = max(abs(res.estimates[p] / truth[p] - 1) for p in PATHS)
    lines.append(f"| flexlink identify (exact sensitivities, C) | {ours:.2f} | {res.iterations} | {res.status} | "
                 f"{err_ours:.2e} |")
    if not args.skip_naive:
        tn, est, nfev, st = naive_fit(guess, data)
        err_n = max(abs(est[p] / truth[p] - 1) for p in PATHS)
        lines.append(f"| naive least_squares, finite differences over flexlink.simulate | {tn:.2f} | {nfev} | "
                     f"{st} | {err_n:.2e} |")
        lines += ["", f"Ratio naive / flexlink: **{tn / ours:.2f}x** (same run)."]
    lines += ["", f"Building the sensitivity code (once per topology and parameter count, then cached): "
              f"{build:.1f} s.", "",
              "| parameter | truth | estimate | 95% interval | inside |", "|---|---|---|---|---|"]
    for p in PATHS:
        lo, hi = res.ci95[p]
        lines.append(f"| {p} | {truth[p]:.6g} | {res.estimates[p]:.6g} | {lo:.6g} .. {hi:.6g} | "
                     f"{'yes' if lo < truth[p] < hi else 'NO'} |")
    if res.warnings:
        lines += ["", "Warnings: " + "; ".join(res.warnings)]
    md = ROOT / "bench" / "IDENTIFY.md"
    text = md.read_text() if md.exists() else ""
    # the speed section is replaced; every section after it (coverage, diagnosis) is kept
    at = text.find("\n## ", text.find("## Speed") + 1) if "## Speed" in text else -1
    rest = text[at + 1:] if at >= 0 else text
    md.write_text("\n".join(lines) + "\n\n" + rest)
    print("\n".join(lines))
    if not args.skip_coverage:
        coverage_section(args.trials, 1000)


def _replace_section(header: str, body: str) -> None:
    """The ``## `` section of bench/IDENTIFY.md starting with ``header`` replaced (appended if absent)."""
    md = ROOT / "bench" / "IDENTIFY.md"
    text = md.read_text()
    if header in text:
        a = text.index(header)
        b = text.find("\n## ", a + 1)
        text = text[:a] + body + (text[b + 1:] if b >= 0 else "")
    else:
        text = text.rstrip("\n") + "\n\n" + body
    md.write_text(text)


def coverage_section(n: int, seed0: int) -> None:
    from scipy.stats import binom

    covered, conv = coverage(n, seed0)
    header = f"## Coverage: {n} seeded records (seeds {seed0}..{seed0 + n - 1}), one link"
    lines = [header + ", three parameters from 30% off", "",
             "The arm, torque and noise of tests/test_identify.py (1 s at 200 Hz, theta_1 and tip_w_1 with "
             "about 1% noise, the noise estimated from the residuals); first guess EI x 1.3, "
             "tip_mass x 0.7, damping_ratio x 1.3.", "",
             f"Converged: {conv} of {n}.", "",
             "| parameter | true value inside the 95% interval | fraction | P(count <= this) if the coverage were 95% |",
             "|---|---|---|---|"]
    for p, k in covered.items():
        lines.append(f"| {p} | {k} of {n} | {k / n:.3f} | {binom.cdf(k, n, 0.95):.3f} |")
    lines += ["", "The target coverage (at least 90% of the trials inside the 95% interval): " + ("met" if all(k >= math.ceil(0.9 * n) for k in covered.values())
                                              else "NOT met") + " for every parameter.", "", ""]
    _replace_section(header, "\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
