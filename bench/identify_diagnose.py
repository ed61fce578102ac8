"""bench/identify_diagnose.py: why intervals miss.  Prints JSON; the
numbers in bench/IDENTIFY.md's "Diagnosis" section come from these runs.

    coverage SEED0 TRIALS T_FINAL [given] [profile]
        one-link trials of bench/identify.py's coverage set started at the truth (the interval is a
        property of the optimum): per parameter the z-scores (log estimate - log truth) / se, their mean
        and spread, the empirical spread of the log estimates over the mean reported se, and how often
        the interval covers; ``given``: the noise given, not estimated; ``profile``: profile intervals;
        T_FINAL: record length (s).
    scatter SEED0 TRIALS T_FINAL
        the hypotheses for the estimates' spread, per trial (noise known, started at the truth): the
        model's error on clean data, one more Gauss-Newton step, the Jacobian against central
        differences, the standard errors at the optimum / at the truth / from the full Hessian, and the
        linearised estimator on the same draws (bench/identify_scatter.json holds the runs).
    linear SEED0 TRIALS
        the linearised estimator alone (no fits: fast), e.g. over 20000 seeds.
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
from flexlink.runtime.identify.api import arm_builder, parse_fit  # noqa: E402
from flexlink.runtime.identify.api import identify as _identify  # noqa: E402
from flexlink.runtime.scenario.parse import parse_arm, parse_scenario  # noqa: E402
from flexlink.runtime.identify.experiment import experiment  # noqa: E402
from flexlink.runtime.identify.intervals import _profile_point  # noqa: E402
from flexlink.runtime.identify.problem import OutputErrorProblem, phi_bounds  # noqa: E402


def identify(raw, *args, **kw):
    """``flexlink.identify`` on a raw scenario dict."""
    return _identify(parse_scenario(raw), *args, **kw)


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


def scatter(s0, n, T):
    """Why the one-link estimates scatter more than their standard errors: per trial (the noise known,
    the fit started at the truth, the same trust-region solver as ``fit``), the quantities that test
    each hypothesis, summarised over the trials."""
    import test_identify as TI
    from scipy.stats import t as student

    from flexlink.runtime.identify.fit import _solve

    clean = TI._clean(TI.RAW, T)
    truth = {"arm.link.1.EI": 12.0, "arm.link.1.tip_mass": 0.3, "arm.link.1.damping_ratio": 0.02}
    paths = list(truth)
    step = TI.RAW["simulation"]["dt"]
    phi_t = np.log([truth[p] for p in paths])
    prob_c, params = _problem(TI.RAW, clean, paths, TI.NOISE, step)
    r_clean = prob_c.evaluate(phi_t)[0]
    rows = []
    for seed in range(s0, s0 + n):
        prob, _ = _problem(TI.RAW, TI._noisy(clean, seed), paths, TI.NOISE, step)
        r_t, J_t = prob.evaluate(phi_t)
        N, k = r_t.size, len(paths)
        sol = _solve(prob, phi_t, phi_bounds(params), 200)
        phi_h = sol.x
        prob._cache = None
        r_h, J_h = prob.evaluate(phi_h)
        gn = np.linalg.lstsq(J_h, -r_h, rcond=None)[0]  # one more Gauss-Newton step from the optimum
        cov1 = np.linalg.inv(J_h.T @ J_h)  # the noise known: s2 = 1
        s2 = float(r_h @ r_h) / (N - k)
        se_h = np.sqrt(s2 * np.diag(cov1))
        se_known = np.sqrt(np.diag(cov1))
        se_t = np.sqrt(np.diag(np.linalg.inv(J_t.T @ J_t)))
        phi_lin = phi_t + np.linalg.lstsq(J_t, -r_t, rcond=None)[0]
        fd = np.empty_like(J_h)
        for j in range(k):  # central differences of the residuals, step 1e-5 in log scale
            e = np.zeros(k)
            e[j] = 1e-5
            prob._cache = None
            rp = prob.evaluate(phi_h + e)[0]
            prob._cache = None
            rm = prob.evaluate(phi_h - e)[0]
            fd[:, j] = (rp - rm) / 2e-5
        # the full Hessian of 1/2 |r|^2 at the optimum (observed information, second-order terms included)
        H = np.empty((k, k))
        for j in range(k):
            e = np.zeros(k)
            e[j] = 1e-4
            prob._cache = None
            rp, Jp = prob.evaluate(phi_h + e)
            prob._cache = None
            rm, Jm = prob.evaluate(phi_h - e)
            H[:, j] = (Jp.T @ rp - Jm.T @ rm) / 2e-4
        H = 0.5 * (H + H.T)
        se_obs = np.sqrt(np.diag(np.linalg.inv(H)))
        rows.append({"seed": seed, "phi_h": phi_h, "se_h": se_h, "se_known": se_known, "se_t": se_t, "se_obs": se_obs,
                     "phi_lin": phi_lin, "gn_over_se": np.abs(gn) / se_h, "status": int(sol.status), "nfev": int(sol.nfev),
                     "jac_err": np.max(np.abs(fd - J_h), axis=0) / np.max(np.abs(J_h), axis=0), "s2": s2})
    q = float(student.ppf(0.975, N - k))
    out = {"seeds": [s0, s0 + n - 1], "T": T, "samples": N,
           "model_error_on_clean_data_over_noise_sd": float(np.max(np.abs(r_clean))),
           "s2_mean": float(np.mean([r["s2"] for r in rows])), "parameters": {}}
    for j, p in enumerate(paths):
        d = np.array([r["phi_h"][j] for r in rows]) - phi_t[j]
        dl = np.array([r["phi_lin"][j] for r in rows]) - phi_t[j]
        se = {nm: np.array([r[nm][j] for r in rows]) for nm in ("se_h", "se_known", "se_t", "se_obs")}
        out["parameters"][p] = {
            "sd_log_estimate": float(d.std(ddof=1)),
            "mean_se": {nm: float(v.mean()) for nm, v in se.items()},
            "sd_over_mean_se": float(d.std(ddof=1) / se["se_h"].mean()),
            "z_sd": {nm: float((d / v).std(ddof=1)) for nm, v in se.items()},
            "z_mean": float((d / se["se_h"]).mean()),
            "covered": {nm: int(np.sum(np.abs(d / v) < q)) for nm, v in se.items()},
            "linearised_estimator_z_sd": float((dl / se["se_t"]).std(ddof=1)),
            "linearised_covered": int(np.sum(np.abs(dl / se["se_t"]) < q)),
            "estimate_minus_linearised_over_se_t": {"mean": float(((d - dl) / se["se_t"]).mean()),
                                                   "sd": float(((d - dl) / se["se_t"]).std(ddof=1))},
            "corr(log se_h, estimate error)": float(np.corrcoef(np.log(se["se_h"]), d)[0, 1]),
            "max_gauss_newton_step_over_se": float(max(r["gn_over_se"][j] for r in rows)),
            "max_jacobian_error_relative": float(max(r["jac_err"][j] for r in rows)),
        }
    return out


def linear(s0, n, T=1.0):
    """The linearised estimator at the truth, ``-(J'J)^-1 J' r`` with the exact Jacobian and the true
    noise, on the same noise draws as ``scatter``: its z is exactly N(0, 1) for Gaussian noise, so its
    spread over a seed set is the part of the estimates' spread that the draws alone make."""
    import test_identify as TI
    from scipy.stats import chi2

    clean = TI._clean(TI.RAW, T)
    truth = {"arm.link.1.EI": 12.0, "arm.link.1.tip_mass": 0.3, "arm.link.1.damping_ratio": 0.02}
    prob, _ = _problem(TI.RAW, clean, list(truth), TI.NOISE, TI.RAW["simulation"]["dt"])
    _, J = prob.evaluate(np.log(list(truth.values())))
    C = np.linalg.solve(J.T @ J, J.T)
    se = np.sqrt(np.diag(np.linalg.inv(J.T @ J)))
    cols = list(prob.exps[0].columns)
    Z = []
    for seed in range(s0, s0 + n):
        d = TI._noisy(clean, seed)
        r = np.concatenate([(clean[c] - d[c]) / TI.NOISE[c] for c in cols])  # model (= clean) minus data
        Z.append(-(C @ r) / se)
    Z = np.array(Z)
    sd = Z.std(axis=0, ddof=1)
    return {"seeds": [s0, s0 + n - 1], "z_sd": dict(zip(truth, sd.tolist())),
            "covered_1.966": dict(zip(truth, (np.abs(Z) < 1.966).sum(axis=0).tolist())),
            "P(chi2 >= observed spread)": dict(zip(truth, [float(chi2.sf((n - 1) * v * v, n - 1)) for v in sd]))}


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
    arm = parse_arm(raw["arm"])
    params = parse_fit(paths, arm)
    prob = OutputErrorProblem(arm_builder(arm, params), params, [experiment(data, arm, np.zeros(2 * arm.nq), "d")], step, "c")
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
    elif a[0] == "linear":
        print(json.dumps(linear(int(a[1]), int(a[2])), indent=1))
    elif a[0] == "scatter":
        print(json.dumps(scatter(int(a[1]), int(a[2]), float(a[3])), indent=1))
    elif a[0] == "twolink":
        print(json.dumps(twolink(a[1], int(a[2]), int(a[3]) if len(a) > 3 else 1), indent=1))
    else:  # profile2 ESTIMATES.json (a twolink run's output)
        print(json.dumps(profile2(json.loads(Path(a[1]).read_text())["estimates"]), indent=1))
