"""Output-error least squares on the generated model, with Gauss-Newton uncertainty.

The problem (the unknowns ``phi``, the weighted residuals of the measured columns and their exact
Jacobian) is ``problem.OutputErrorProblem``; the intervals and the identifiability diagnostics are
``intervals``.  This module runs the minimisation and puts the result together.

The minimiser is scipy's trust-region reflective least squares with the exact Jacobian (bounds when
given), run over a continuation in the data's length: the first stage fits the first eighth of every
record, each next stage doubles it from the last estimate, so a first guess whose frequencies are far
off (a phase error that grows with time makes the full record's cost multi-modal) starts where the
cost is still convex.  Noise standard deviations not given are estimated from the residuals of the
converged fit, and the fit repeated with those weights until they settle.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from ..model.arm import Arm
from .intervals import IDENTIFIABILITY_THRESHOLD, INTERVAL_METHODS, profile_intervals, wald
from .problem import FD_STEP, Experiment, OutputErrorProblem, Parameter, phi_bounds

# the problem's types and the interval constants are re-exported: ``fit``'s arguments and options
__all__ = [
    "FD_STEP",
    "IDENTIFIABILITY_THRESHOLD",
    "INTERVAL_METHODS",
    "Experiment",
    "FitResult",
    "Parameter",
    "fit",
    "predict",
]


@dataclass
class FitResult:
    """What ``fit`` found.  Dicts are keyed by parameter path (estimates) or column name (residuals)."""

    estimates: dict[str, float]
    std_errors: dict[str, float]
    ci95: dict[str, list[float]]
    correlation: dict[str, dict[str, float | None]]
    residual_rms: dict[str, float]
    noise_sd: dict[str, float]
    noise_estimated: dict[str, bool]
    iterations: int
    status: str
    message: str
    s2: float
    samples: int
    warnings: list[str] = field(default_factory=list)
    identifiability: dict = field(default_factory=dict)
    stages: list[dict] = field(default_factory=list)
    predictions: list[dict[str, np.ndarray]] = field(default_factory=list, repr=False)
    fit_time_s: float = 0.0
    residual_rms_validation: dict[str, float] | None = None
    identified: dict | None = field(default=None, repr=False)  # the raw scenario with the estimates
    experiments: list[Experiment] = field(default_factory=list, repr=False)
    validation_experiments: list[Experiment] = field(default_factory=list, repr=False)
    validation_predictions: list[dict[str, np.ndarray]] = field(default_factory=list, repr=False)
    scenario_name: str | None = None
    engine: str | None = None
    max_step: float | None = None
    interval_method: str = "wald"
    ci95_wald: dict[str, list[float]] | None = None
    modal: dict | None = None  # ERA of free-vibration records beside the fitted model's modes
    mode_check: dict | None = None  # the fit with one more mode per link (``api.refit_with_more_modes``)
    starts: list[dict] | None = None  # every start's fit when there were several (``identify(starts=N)``)

    def summary(self) -> dict:
        """The JSON-ready part (no arrays)."""
        keys = (
            "estimates",
            "std_errors",
            "ci95",
            "correlation",
            "residual_rms",
            "noise_sd",
            "noise_estimated",
            "iterations",
            "status",
            "message",
            "s2",
            "samples",
            "warnings",
            "identifiability",
            "stages",
            "fit_time_s",
            "interval_method",
            "ci95_wald",
            "modal",
            "mode_check",
        )
        out = {k: getattr(self, k) for k in keys}
        if self.starts is not None:  # only with several starts: one start's summary.json is unchanged
            out["starts"] = self.starts
        return out


# continuation: each stage fits STAGE_GROWTH times the previous one's prefix, the first SHORTEST_STAGE
# of the records (1/8, 1/4, 1/2, all)
STAGE_GROWTH = 2.0
# a fit has converged when one more Gauss-Newton step predicts less than this decrease of the cost in
# noise units (0.5 chi-square): 1e-3 of the cost change that moves an estimate by ~0.04 standard errors
PREDICTED_DECREASE_TOL = 1e-3
SHORTEST_STAGE = 1 / 8


def _solve(prob: OutputErrorProblem, phi, bounds, max_iter: int):
    """Trust-region reflective least squares in ``z = phi - phi_start``: starting at ``z = 0`` makes
    scipy's first trust radius 1 (one log unit, a factor e, for the log-scaled quantities) instead of
    ``|phi_start|``, and ``x_scale = 1`` keeps the region measured in those units."""
    from scipy.optimize import least_squares

    lo, hi = bounds
    phi = np.minimum(np.maximum(np.asarray(phi, float), lo), hi)  # a first guess outside its bounds starts on them

    def fun(z: np.ndarray) -> np.ndarray:
        return prob.evaluate(phi + z)[0]

    def jac(z: np.ndarray) -> np.ndarray:
        return prob.evaluate(phi + z)[1]

    res = least_squares(
        fun,
        np.zeros_like(phi),
        jac=jac,
        bounds=(lo - phi, hi - phi),
        method="trf",
        x_scale=1.0,
        max_nfev=max_iter,
        xtol=1e-10,
        ftol=1e-12,
        gtol=1e-10,
    )
    res.x = phi + res.x
    return res


def _estimate_sd(resid: dict[str, np.ndarray], k: int) -> dict[str, float]:
    n_total = sum(v.size for v in resid.values())
    out = {}
    for c, v in resid.items():
        dof = v.size * max(1.0 - k / n_total, 1e-3)  # the k fitted parameters' share of the degrees of freedom
        out[c] = max(float(np.sqrt(np.sum(v**2) / dof)), 1e-300)
    return out


def _first_weights(experiments: Sequence[Experiment], noise: dict[str, float], columns: list[str]) -> dict[str, float]:
    """The first noise levels: the given one, else the spread of the column's second differences
    (refined by ``fit``'s reweighting).

    For white noise of standard deviation ``s`` the second difference ``y[n+1] - 2 y[n] + y[n-1]``
    has variance ``6 s^2``; a signal sampled fast against its content adds only ``(omega dt)^4`` of its
    own variance (``omega dt = 0.13`` for 20 Hz at 1 kHz: 3e-4 of it), so the first weights are within
    a few per cent of the noise's and the continuation runs on the weights the fit ends with.  (The
    column's own spread, used before, weighted a column by its signal instead: on bench/identify.py's
    two-link record the angles 140-280 times too lightly against the tip deflections, and the fits
    from the truth and from 30% off ended in different minima.)  Capped at the column's spread (a
    signal with content near the Nyquist frequency)."""
    sd = {}
    for c in columns:
        if c in noise:
            sd[c] = float(noise[c])
            continue
        v = [e.columns[c] for e in experiments if c in e.columns]
        spread = float(np.std(np.concatenate(v))) or float(np.max(np.abs(np.concatenate(v)))) or 1.0
        d2 = np.concatenate([np.diff(x, 2) for x in v if x.size > 2] or [np.zeros(0)])
        rough = float(np.sqrt(np.mean(d2**2) / 6.0)) if d2.size else 0.0
        sd[c] = min(rough, spread) if rough > 0 else spread
    return sd


def _best_start(
    prob: OutputErrorProblem, candidates: list[tuple[str, np.ndarray]]
) -> tuple[tuple[str, np.ndarray], int]:
    """The start of a continuation stage: of the first guess and every earlier stage's end, the one
    with the lowest cost on the stage's prefix (the last stage's end unless another is strictly
    lower), and the residual evaluations spent choosing that the stage's own count does not hold
    (its first evaluation, at the start, is served from the cache the choice leaves).  A stage on a short prefix can fit the noise
    into directions that prefix hardly determines and carry the estimate out of the basin the longer
    prefix's minimum is in; starting from a point the longer prefix fits better never loses that basin
    when one of the candidates is in it (from the truth: the first guess is)."""
    if len(candidates) == 1:
        return candidates[0], 0
    best, best_cost = candidates[-1], math.inf
    spent = -1  # the evaluation at the chosen start is counted by the stage
    for cand in [*candidates[:-1], candidates[-1]]:  # the last one last: the stage's first call is then cached
        try:
            r = prob.evaluate(cand[1])[0]
        except (ValueError, ArithmeticError, np.linalg.LinAlgError):
            r = None
        spent += 1
        cost = 0.5 * float(r @ r) if r is not None else math.inf
        if cost < best_cost or (cand is candidates[-1] and cost <= best_cost):
            best, best_cost = cand, cost
    if best is not candidates[-1]:
        prob.evaluate(best[1])  # cached for the stage's first call
        spent += 1
    return best, spent


def _stage(prob: OutputErrorProblem, phi, bounds, max_iter: int, fraction: float, **extra):
    """One least-squares run from ``phi`` on the records' current prefixes, and its line in ``stages``."""
    res = _solve(prob, phi, bounds, max_iter)
    stage = {
        "fraction": fraction,
        "samples": int(sum(prob.n_use)),
        "evaluations": int(res.nfev),
        "status": int(res.status),
        "cost": float(res.cost),
        **extra,
    }
    return res, stage


INTERVAL_DISAGREEMENT = 0.2  # a profile end this fraction of the Wald interval's width from the Wald end


def _interval_disagreement(wald_ci: dict[str, list[float]], profile_ci: dict[str, list[float]]) -> list[str]:
    """A warning naming the quantities whose profile-likelihood interval ends lie more than
    ``INTERVAL_DISAGREEMENT`` of the Wald interval's width from the Wald ends: the cost is not
    quadratic over the interval there, and the Wald standard error and correlations understate or
    overstate the uncertainty."""
    off = []
    for path, (lo, hi) in wald_ci.items():
        plo, phi_ = profile_ci[path]
        width = hi - lo
        shift = max(abs(plo - lo), abs(phi_ - hi))
        if not math.isfinite(shift) or shift > INTERVAL_DISAGREEMENT * width:
            off.append(f"{path} (Wald {lo:.6g} .. {hi:.6g}, profile {plo:.6g} .. {phi_:.6g})")
    if not off:
        return []
    return [
        "the Wald and profile-likelihood intervals disagree by more than "
        f"{100 * INTERVAL_DISAGREEMENT:g}% of the Wald width for " + "; ".join(off) + ": the reported "
        "ci95 is the profile one; the standard errors and correlations are the Wald approximation"
    ]


def _status(
    res, stages: list[dict], r: np.ndarray, J: np.ndarray, s2: float, max_iter: int
) -> tuple[str, str, list[str]]:
    """``(status, message, warnings)`` of the whole fit, not only of its last least-squares run.

    ``converged`` needs the last run to have met a stopping test AND the Gauss-Newton step at the end
    to predict a cost decrease below ``PREDICTED_DECREASE_TOL`` noise units (``0.5 r' J (J'J)^+ J' r /
    s2``: what one more step would gain, in the chi-square units the intervals are drawn in);
    otherwise ``max_iterations`` (the last run stopped at its limit) or ``not_converged``.  A stage
    that stopped at its evaluation limit before a later one converged is named in the warnings and the
    message (the later stage started from where it stopped)."""
    stopped = [i for i, st in enumerate(stages) if st["status"] == 0]
    step = np.linalg.lstsq(J, -r, rcond=None)[0] if J.size else np.zeros(0)
    predicted = 0.5 * float(np.sum((J @ step) ** 2)) / max(s2, 1e-300) if J.size else 0.0
    if res.status < 0:
        status = "failed"
    elif res.status == 0:
        status = "max_iterations"
    elif predicted > PREDICTED_DECREASE_TOL:
        status = "not_converged"
    else:
        status = "converged"
    message = f"{res.message} (the last of {len(stages)} stages); Gauss-Newton predicted decrease {predicted:.2e}"
    notes = []
    if stopped:
        names = ", ".join(
            f"{i + 1} ({100 * stages[i]['fraction']:.1f}% of the data{', reweighted' if stages[i].get('reweighted') else ''})"
            for i in stopped
        )
        notes.append(
            f"stage {names} stopped at its limit of {max_iter} evaluations; the next stage started from there "
            "(raise max_iter / --max-iter if the estimates differ from another start's)"
        )
        message += f"; stages at their evaluation limit: {', '.join(str(i + 1) for i in stopped)}"
    if status == "not_converged":
        notes.append(
            f"the fit stopped where one more Gauss-Newton step predicts a cost decrease of {predicted:.3g} "
            f"noise units (> {PREDICTED_DECREASE_TOL:g}): not at a minimum"
        )
    return status, message, notes


def fit(
    build_arm: Callable[[Sequence[float] | np.ndarray], Arm],
    params: Sequence[Parameter],
    experiments: Sequence[Experiment],
    noise: dict[str, float] | None = None,
    max_step: float = 1e-3,
    engine: str = "casadi",
    max_iter: int = 100,
    continuation: bool = True,
    min_window: int = 40,
    intervals: str = "wald",
    say: Callable[[str], None] = lambda m: None,
) -> FitResult:
    """Fit ``params`` (the values ``build_arm`` turns into an ``Arm``) to ``experiments``.

    ``noise``: column -> standard deviation (columns not given are estimated from the residuals);
    ``max_step``: the longest RK4 step (a longer sample interval is split); ``engine``: ``"casadi"`` or
    ``"c"``; ``max_iter``: residual evaluations per stage; ``continuation``: fit growing prefixes of
    the records (1/8, 1/4, 1/2, all) while the shortest stage keeps ``min_window`` samples;
    ``intervals``: ``"wald"`` (``phi +- t se``) or ``"profile"`` (likelihood ratio, ``intervals.profile_intervals``).

    One piece (~100 lines): the continuation stages, the reweighting and the intervals run in order on
    one problem whose weights and record prefixes each step leaves for the next.
    """
    if intervals not in INTERVAL_METHODS:
        raise ValueError(f"intervals: must be one of {', '.join(INTERVAL_METHODS)}, got {intervals!r}")
    t_start = time.perf_counter()
    noise = dict(noise or {})
    prob = OutputErrorProblem(build_arm, params, experiments, max_step, engine)
    k = prob.k
    columns = sorted({c for e in experiments for c in e.columns})
    prob.sd = _first_weights(experiments, noise, columns)
    bounds = phi_bounds(params)
    phi = prob.phi0()
    n_full = [e.t.size for e in experiments]
    fractions = [1.0]
    if continuation:
        while min(n_full) * fractions[0] / STAGE_GROWTH >= min_window and fractions[
            0
        ] / STAGE_GROWTH >= SHORTEST_STAGE * (1 - 1e-9):
            fractions.insert(0, fractions[0] / STAGE_GROWTH)
    stages: list[dict] = []
    iterations, res = 0, None
    candidates = [("the first guess", phi)]
    for frac in fractions:
        prob.n_use = [max(min(n, min_window), math.ceil(frac * n)) for n in n_full]
        prob._cache, prob._size = None, None
        start, spent = _best_start(prob, candidates)
        iterations += spent
        res, stage = _stage(prob, start[1], bounds, max_iter, frac)
        if start is not candidates[-1]:
            stage["started_from"] = start[0]
        phi = res.x
        iterations += int(res.nfev)
        stages.append(stage)
        candidates.append((f"stage {len(stages)}", phi))
        say(
            f"identify: stage {len(stages)}/{len(fractions)} ({100 * frac:.1f}% of the data): "
            f"{res.nfev} evaluations, cost {res.cost:.6g}"
        )
    assert res is not None  # fractions holds at least the whole record (1.0)
    estimated = [c for c in columns if c not in noise]
    for _ in range(5 if estimated else 0):  # reweight by the residuals' own noise level until it settles
        new = _estimate_sd(prob.column_residuals(phi), k)
        change = max(abs(new[c] / prob.sd[c] - 1) for c in estimated)
        for c in estimated:
            prob.sd[c] = new[c]
        if change < 1e-3:
            break
        prob._cache = None
        res, stage = _stage(prob, phi, bounds, max_iter, 1.0, reweighted=True)
        phi = res.x
        iterations += int(res.nfev)
        stages.append(stage)
    prob._cache = None
    r, J, preds = prob.evaluate(phi, full=True)
    w = wald(prob, phi, r, J)
    status, message, notes = _status(res, stages, r, J, w.s2, max_iter)
    w.warnings.extend(notes)
    out = FitResult(
        w.estimates,
        w.std_errors,
        w.ci95,
        w.correlation,
        {},
        {},
        {},
        0,
        status,
        message,
        w.s2,
        w.samples,
        w.warnings,
        w.identifiability,
    )
    if intervals == "profile":
        say("identify: profile-likelihood intervals")
        ci95, spent = profile_intervals(prob, phi, r, w, bounds, max_iter)
        iterations += spent
        out.ci95_wald, out.ci95 = out.ci95, ci95
        out.warnings.extend(_interval_disagreement(out.ci95_wald, ci95))
        out.interval_method = "profile"
        prob._cache = None
        r, J, preds = prob.evaluate(phi, full=True)
    out.predictions = preds
    out.iterations = iterations
    out.stages = stages
    out.noise_sd = {c: float(prob.sd[c]) for c in columns}
    out.noise_estimated = {c: c not in noise for c in columns}
    resid = prob.column_residuals(phi)
    out.residual_rms = {c: float(np.sqrt(np.mean(v**2))) for c, v in resid.items()}
    out.fit_time_s = time.perf_counter() - t_start
    return out


def predict(
    build_arm: Callable[[Sequence[float] | np.ndarray], Arm],
    params: Sequence[Parameter],
    estimates: dict[str, float],
    experiments: Sequence[Experiment],
    max_step: float = 1e-3,
    engine: str = "casadi",
) -> tuple[dict[str, float], list[dict[str, np.ndarray]]]:
    """Records only predicted, not fitted (validation): ``(RMS of the residuals per column, the
    model's columns per record)`` at the ``estimates`` of ``params`` (physical quantities only)."""
    phi = np.array([math.log(estimates[p.path]) if p.log else estimates[p.path] for p in params])
    prob = OutputErrorProblem(build_arm, params, experiments, max_step, engine)
    prob.sd = {c: 1.0 for e in experiments for c in e.columns}
    resid = prob.column_residuals(phi)
    rms = {c: float(np.sqrt(np.mean(v**2))) for c, v in resid.items()}
    _, _, preds = prob.evaluate(phi, full=True)
    return rms, preds
