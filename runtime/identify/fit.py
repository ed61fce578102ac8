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
        return {k: getattr(self, k) for k in keys}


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
    """The first noise levels: the given one, else the column's own spread (refined by ``fit``)."""
    sd = {}
    for c in columns:
        if c in noise:
            sd[c] = float(noise[c])
        else:
            v = np.concatenate([e.columns[c] for e in experiments if c in e.columns])
            sd[c] = float(np.std(v)) or float(np.max(np.abs(v))) or 1.0
    return sd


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
        while min(n_full) * fractions[0] / 2 >= min_window and len(fractions) < 4:
            fractions.insert(0, fractions[0] / 2)
    stages: list[dict] = []
    iterations, res = 0, None
    for frac in fractions:
        prob.n_use = [max(min(n, min_window), math.ceil(frac * n)) for n in n_full]
        prob._cache, prob._size = None, None
        res, stage = _stage(prob, phi, bounds, max_iter, frac)
        phi = res.x
        iterations += int(res.nfev)
        stages.append(stage)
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
    status = "converged" if res.status > 0 else ("max_iterations" if res.status == 0 else "failed")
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
        str(res.message),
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
