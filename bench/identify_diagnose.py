"""bench/identify_diagnose.py: why intervals miss.  Prints JSON; the
numbers in bench/IDENTIFY.md's "Diagnosis" section come from these runs.

    coverage SEED0 TRIALS T_FINAL [given] [profile]
        one-link trials of bench/identify.py's coverage set started at the truth (the interval is a
        property of the optimum): per parameter the z-scores (log estimate - log truth) / se, their mean
        and spread, the empirical spread of the log estimates over the mean reported se, and how often
        the interval covers; ``given``: the noise given, not estimated; ``profile``: profile intervals;
        T_FINAL: record length (s).
    twolink CASE FS [SEED]
        bench/identify.py's two-link record (FS = 1000) or the same truth, torques and noise sampled at
        FS Hz (SEED: another draw of torques and noise, default 1); CASE ``truth`` (start at the truth, with continuation), ``truthnc`` (at the truth, the
        whole record at once), ``guess`` (30% off); the fit's and the truth's cost.
    profile2
        the two-link record's profile deviation (RSS_j(truth_j) - RSS_hat) / s^2 for EI_2, the damping
        ratio and EI_1 held at their true values, the others refitted from the truth.

    PYTHONPATH=. nice -n 10 python bench/identify_diagnose.py coverage 1000 40 1.0
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))
sys.path.insert(0, str(ROOT / "tests"))

import flexlink  # noqa: E402
from flexlink.runtime.app.identify import _builder, identify, parse_fit  # noqa: E402
from flexlink.runtime.scenario.parse import parse_arm  # noqa: E402
from flexlink.runtime.identify.experiment import experiment  # noqa: E402
from flexlink.runtime.identify.intervals import _profile_point  # noqa: E402
from flexlink.runtime.identify.problem import OutputErrorProblem, phi_bounds  # noqa: E402


def coverage(s0, n, T, given, profile):
    import test_identify as TI

    clean = TI._clean(TI.RAW, T)
    truth = {"arm.link.1.EI": 12.0, "arm.link.1.tip_mass": 0.3, "arm.link.1.damping_ratio": 0.02}
    rows = []
    for seed in range(s0, s0 + n):
        res = identify(TI.RAW, TI._noisy(clean, seed), list(truth), engine="c", noise=TI.NOISE if given else None,
                       intervals="profile" if profile else "wald")
        rows.append({"seed": seed, "est": res.estimates, "se": res.std_errors, "ci": res.ci95,
                     "status": res.status})
    out = {}
    for p, v in truth.items():
        lg = np.array([math.log(r["est"][p] / v) for r in rows])
        se = np.array([r["se"][p] / r["est"][p] for r in rows])
        z = lg / se
        out[p] = {"covered": int(sum(r["ci"][p][0] < v < r["ci"][p][1] for r in rows)), "trials": n,
                  "mean_z": float(z.mean()), "sd_z": float(z.std(ddof=1)),
                  "sd_log_estimate_over_mean_se": float(lg.std(ddof=1) / se.mean())}
    return {"seeds": [s0, s0 + n - 1], "T": T, "noise_given": given, "profile": profile, "parameters": out}


def record(fs, seed=1):
    import identify as B

    raw, guess, data, truth = B.two_link_record(seed)
    if fs == 1000:
        return raw, guess, data, truth
    arm = parse_arm(raw["arm"])
    t = np.arange(int(3 * fs) + 1) / fs
    rng = np.random.default_rng(seed)
    tau = np.zeros((t.size, 2))
    for j, amp in enumerate([1.5, 0.5]):  # bench/identify.py's torques (the same draws)
        for f in rng.uniform(0.5, 25.0, 8):
            tau[:, j] += amp / 4 * np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi))
    res = flexlink.simulate(arm, {"type": "table", "t": t, "tau": tau}, t[-1], dt=min(5e-4, 1 / fs),
                            output_dt=1 / fs, backend="c")
    W = arm.tip_matrix()
    clean = {"theta_1": res.q[:, 0], "theta_2": res.q[:, 1], "tip_w_1": (res.q @ W.T)[:, 0],
             "tip_w_2": (res.q @ W.T)[:, 1]}
    data = {"t": t, "tau_1": tau[:, 0], "tau_2": tau[:, 1]}
    for c, sd in B.NOISE2.items():
        data[c] = clean[c] + sd * rng.standard_normal(t.size)
    return raw, guess, data, truth


def _problem(raw, data, paths, noise, step):
    params = parse_fit(paths, raw)
    arm = parse_arm(raw["arm"])
    prob = OutputErrorProblem(_builder(raw, params), params, [experiment(data, arm, np.zeros(2 * arm.nq), "d")], step, "c")
    prob.sd = dict(noise)
    return prob, params


def twolink(case, fs, seed=1):
    import identify as B

    raw, guess, data, truth = record(fs, seed)
    start = raw if case.startswith("truth") else guess
    res = identify(start, data, B.PATHS, noise=B.NOISE2, engine="c", continuation=case != "truthnc")
    prob, _ = _problem(raw, data, B.PATHS, B.NOISE2, min(5e-4, 1 / fs))
    r_true = prob.evaluate(np.log([truth[p] for p in B.PATHS]))[0]
    r_hat = prob.evaluate(np.log([res.estimates[p] for p in B.PATHS]))[0]
    return {"case": case, "fs": fs, "seed": seed, "status": res.status, "evaluations": res.iterations,
            "cost_hat": 0.5 * float(r_hat @ r_hat), "cost_truth": 0.5 * float(r_true @ r_true),
            "estimates": res.estimates, "ci95": res.ci95, "truth": truth,
            "inside": {p: res.ci95[p][0] < truth[p] < res.ci95[p][1] for p in truth}}


def profile2(hat):
    import identify as B

    raw, _, data, truth = record(1000)
    prob, params = _problem(raw, data, B.PATHS, B.NOISE2, 5e-4)
    phi_hat = np.log([hat[p] for p in B.PATHS])
    r = prob.evaluate(phi_hat)[0]
    rss_hat = float(r @ r)
    s2 = rss_hat / (r.size - len(B.PATHS))
    out = {"rss_hat": rss_hat, "s2": s2}
    for j in (1, 3, 0):
        rest0 = np.log([truth[B.PATHS[i]] for i in range(len(B.PATHS)) if i != j])
        rss, rest, n = _profile_point(prob, phi_hat, j, math.log(truth[B.PATHS[j]]), rest0, phi_bounds(params), 100)
        out[B.PATHS[j]] = {"deviation": (rss - rss_hat) / s2, "others": np.exp(rest).tolist(), "evaluations": n}
    return out


if __name__ == "__main__":
    a = sys.argv[1:]
    if a[0] == "coverage":
        print(json.dumps(coverage(int(a[1]), int(a[2]), float(a[3]), "given" in a, "profile" in a), indent=1))
    elif a[0] == "twolink":
        print(json.dumps(twolink(a[1], int(a[2]), int(a[3]) if len(a) > 3 else 1), indent=1))
    else:  # profile2 ESTIMATES.json (a twolink run's output)
        print(json.dumps(profile2(json.loads(Path(a[1]).read_text())["estimates"]), indent=1))
