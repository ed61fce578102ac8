"""Output-error least squares on the generated model, with Gauss-Newton uncertainty.

The unknowns ``phi`` are the fitted physical quantities (``log`` of the positive ones, so a relative
error is one number and the estimate stays positive).  The residuals are the measured columns minus
the simulated ones, each divided by its noise standard deviation.  The Jacobian is the chain

    d y / d phi = (d y / d p) (d p / d phi)

``d y / d p`` exact (forward sensitivities of the RK4 samples, ``sensitivity.SensitivityModel``) along
the ``k`` columns of ``P = d p / d phi``; ``P`` by central differences of the map ``phi -> arm ->
parameter vector`` (mode shapes and modal integrals: smooth, and computed to ~1e-15 relative by
bounded root finding and Gauss quadrature).  With step ``d = eps^(1/3) ~ 6e-6`` (relative for the
log-scaled quantities) the truncation error is ``O(d^2) ~ 4e-11`` and the rounding error
``O(eps / d) ~ 4e-11`` relative to ``p`` (the root finder's 1e-15 adds ``1e-15 / d ~ 2e-10``), far below
anything the Gauss-Newton step or the covariance can resolve.

The minimiser is scipy's trust-region reflective least squares with this Jacobian (bounds when
given), run over a continuation in the data's length: the first stage fits the first eighth of every
record, each next stage doubles it from the last estimate, so a first guess whose frequencies are far
off (a phase error that grows with time makes the full record's cost multi-modal) starts where the
cost is still convex.  Noise standard deviations not given are estimated from the residuals of the
converged fit, and the fit repeated with those weights until they settle.

Uncertainty: ``cov(phi) = s^2 (J' J)^-1`` of the weighted Jacobian at the optimum, ``s^2`` the weighted
residual sum of squares over ``N - k`` (the noise level the data show, 1 when the given noise is
right); 95% intervals ``phi +- t_{0.975, N-k} se`` (exponentiated for the log-scaled quantities).
Identifiability: the eigenvalues of the information matrix normalised to a unit diagonal; below
``IDENTIFIABILITY_THRESHOLD`` the eigenvector names the combination the data cannot separate.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from ..model.arm import Arm, mode_checks_skipped
from ..model.parameters import parameter_vector
from .sensitivity import SensitivityModel, fine_grid

__all__ = ["FD_STEP", "IDENTIFIABILITY_THRESHOLD", "INTERVAL_METHODS", "Experiment", "FitResult", "Parameter", "fit"]

FD_STEP = np.finfo(float).eps ** (1 / 3)  # central differences of phi -> p (see the module's note)
# a normalised information eigenvalue below this: some combination of the parameters is determined
# >= 30x worse (1 / sqrt(1e-3)) than the parameters one at a time, e.g. a pair correlated beyond 0.999
IDENTIFIABILITY_THRESHOLD = 1e-3
POORLY_DETERMINED = 1.0  # relative standard error (log scale) beyond which a quantity is undetermined
# profile intervals: an end is accepted when its signed root deviation is within 0.01 of the quantile
# (the end then sits within ~1% of a standard error of the exact likelihood-ratio end); a secant on an
# almost linear function needs 2-4 steps, 12 is the give-up point
PROFILE_Z_TOL = 0.01
PROFILE_MAX_STEPS = 12
INTERVAL_METHODS = ("wald", "profile")


@dataclass
class Experiment:
    """One record: sample times ``t`` (N,), applied torques ``tau`` (N, r), the measured ``columns``
    (name -> (N,) values), the initial state ``x0`` (2 nq,) at ``t[0]``, a ``name`` for messages."""

    t: np.ndarray
    tau: np.ndarray
    columns: dict[str, np.ndarray]
    x0: np.ndarray
    name: str = "data"


@dataclass
class Parameter:
    """A fitted quantity: ``path`` (its name), first ``guess``, ``log`` scale, optional bounds.

    ``state = (e, i)``: not a physical quantity but component ``i`` of experiment ``e``'s initial state
    (fitted in linear scale; ``build_arm`` never sees it)."""

    path: str
    guess: float
    log: bool = True
    lower: float | None = None
    upper: float | None = None
    state: tuple[int, int] | None = None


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
        )
        return {k: getattr(self, k) for k in keys}


class _Problem:
    """Residuals and Jacobian of the weighted output error over a set of experiments."""

    def __init__(
        self,
        build_arm: Callable[[Sequence[float] | np.ndarray], Arm],
        params: Sequence[Parameter],
        experiments: Sequence[Experiment],
        max_step: float,
        engine: str,
    ):
        self.build_arm, self.params, self.exps = build_arm, list(params), list(experiments)
        self.k = len(self.params)
        self.log = np.array([p.log for p in self.params])
        # the physical quantities (build_arm's arguments, in order) and the initial-state unknowns
        self.phys = [j for j, p in enumerate(self.params) if p.state is None]
        self.init = [(j, p.state) for j, p in enumerate(self.params) if p.state is not None]
        arm0 = build_arm(self.values(self.phi0())[self.phys])
        self.topology = (arm0.modes, bool(arm0.gravity), arm0.stiffening)
        self.sm = SensitivityModel(arm0, self.k, engine)
        self.grids = [fine_grid(e.t - e.t[0], e.tau, max_step) for e in self.exps]
        self.n_use = [e.t.size for e in self.exps]
        self.sd: dict[str, float] = {}
        self._cache: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._size: int | None = None
        self.failures: list[str] = []

    def phi0(self) -> np.ndarray:
        return np.array([math.log(p.guess) if p.log else p.guess for p in self.params])

    def values(self, phi) -> np.ndarray:
        phi = np.asarray(phi, float)
        return np.where(self.log, np.exp(np.where(self.log, phi, 0.0)), phi)

    def pvec(self, phi) -> np.ndarray:
        with mode_checks_skipped():  # checked once, at the first guess (the __init__ above)
            arm = self.build_arm(self.values(phi)[self.phys])
        if (arm.modes, bool(arm.gravity), arm.stiffening) != self.topology:
            raise ValueError("the fitted parameters changed the model's topology")
        return parameter_vector(arm)

    def dp_dphi(self, phi) -> np.ndarray:
        cols = []
        p0 = None
        for j in range(self.k):
            if j not in self.phys:  # an initial state: the model's parameters do not depend on it
                p0 = self.pvec(phi) if p0 is None else p0
                cols.append(np.zeros_like(p0))
                continue
            d = FD_STEP * (1.0 if self.log[j] else max(abs(phi[j]), 1.0))
            e = np.zeros(self.k)
            e[j] = d
            cols.append((self.pvec(phi + e) - self.pvec(phi - e)) / (2 * d))
        return np.stack(cols, axis=1)

    def evaluate(self, phi, full: bool = False):
        """``(r, J)`` (weighted) and, with ``full``, the model's columns per experiment."""
        phi = np.asarray(phi, float)
        if not full and self._cache is not None and np.array_equal(self._cache[0], phi):
            return self._cache[1], self._cache[2]
        try:
            return self._evaluate(phi, full)
        except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
            # a trial step outside what the model can be built or simulated at (a value out of range,
            # mode shapes that cannot be computed, a blow-up): a residual far above any reached so far,
            # so the trust region rejects the step and shrinks; at the start there is no way around it
            if full or self._size is None:
                raise
            self.failures.append(str(exc))
            return np.full(self._size, 1e10), np.zeros((self._size, self.k))

    def _evaluate(self, phi, full: bool):
        with np.errstate(over="raise", invalid="raise"):
            vals = self.values(phi)
        if not np.all(np.isfinite(vals)):
            raise FloatingPointError("a parameter overflowed")
        p, P = self.pvec(phi), self.dp_dphi(phi)
        rs, Js, preds = [], [], []
        for ei, (e, (h, u, idx), n) in enumerate(zip(self.exps, self.grids, self.n_use)):
            m_end = idx[n - 1]
            S0 = np.zeros((self.sm.nx, self.k))
            x0 = np.array(e.x0, float)
            for j, (ej, i) in self.init:
                if ej == ei:
                    x0[i], S0[i, j] = phi[j], 1.0
            X, S = self.sm.simulate(x0, S0, h[:m_end], u[: m_end + 1], p, P)
            if not np.all(np.isfinite(X)):
                raise FloatingPointError(
                    f"{e.name}: the simulation became non-finite at the parameters "
                    f"{dict(zip([q.path for q in self.params], self.values(phi)))}"
                )
            cols = list(e.columns)
            Y, dY = self.sm.outputs(X[idx[:n]], S[idx[:n]], p, P, cols)
            preds.append({c: Y[:, i] for i, c in enumerate(cols)})
            for i, c in enumerate(cols):
                w = 1.0 / self.sd[c]
                rs.append(w * (Y[:, i] - e.columns[c][:n]))
                Js.append(w * dY[:, i, :])
        r, J = np.concatenate(rs), np.concatenate(Js)
        self._size = r.size
        self._cache = (phi.copy(), r, J)
        return (r, J, preds) if full else (r, J)

    def column_residuals(self, phi) -> dict[str, np.ndarray]:
        _, _, preds = self.evaluate(phi, full=True)
        out: dict[str, list[np.ndarray]] = {}
        for e, pr, n in zip(self.exps, preds, self.n_use):
            for c in e.columns:
                out.setdefault(c, []).append(pr[c] - e.columns[c][:n])
        return {c: np.concatenate(v) for c, v in out.items()}


def _bounds(params: Sequence[Parameter]):
    lo, hi = [], []
    for p in params:
        a = -np.inf if p.lower is None else (math.log(p.lower) if p.log else p.lower)
        b = np.inf if p.upper is None else (math.log(p.upper) if p.log else p.upper)
        lo.append(a)
        hi.append(b)
    return np.array(lo), np.array(hi)


def _solve(prob: _Problem, phi, bounds, max_iter: int):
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
    ``intervals``: ``"wald"`` (``phi +- t se``) or ``"profile"`` (likelihood ratio, ``_profile_ci``).
    """
    if intervals not in INTERVAL_METHODS:
        raise ValueError(f"intervals: must be one of {', '.join(INTERVAL_METHODS)}, got {intervals!r}")
    t_start = time.perf_counter()
    noise = dict(noise or {})
    prob = _Problem(build_arm, params, experiments, max_step, engine)
    k = prob.k
    columns = sorted({c for e in experiments for c in e.columns})
    for c in columns:  # first weights: the given noise, else the column's own spread (refined below)
        if c in noise:
            prob.sd[c] = float(noise[c])
        else:
            v = np.concatenate([e.columns[c] for e in experiments if c in e.columns])
            prob.sd[c] = float(np.std(v)) or float(np.max(np.abs(v))) or 1.0
    bounds = _bounds(params)
    phi = prob.phi0()
    n_full = [e.t.size for e in experiments]
    fractions = [1.0]
    if continuation:
        while min(n_full) * fractions[0] / 2 >= min_window and len(fractions) < 4:
            fractions.insert(0, fractions[0] / 2)
    stages, iterations, res = [], 0, None
    for frac in fractions:
        prob.n_use = [max(min(n, min_window), math.ceil(frac * n)) for n in n_full]
        prob._cache, prob._size = None, None
        res = _solve(prob, phi, bounds, max_iter)
        phi = res.x
        iterations += int(res.nfev)
        stages.append(
            {
                "fraction": frac,
                "samples": int(sum(prob.n_use)),
                "evaluations": int(res.nfev),
                "status": int(res.status),
                "cost": float(res.cost),
            }
        )
        say(
            f"identify: stage {len(stages)}/{len(fractions)} ({100 * frac:.1f}% of the data): "
            f"{res.nfev} evaluations, cost {res.cost:.6g}"
        )
    estimated = [c for c in columns if c not in noise]
    for _ in range(5 if estimated else 0):  # reweight by the residuals' own noise level until it settles
        new = _estimate_sd(prob.column_residuals(phi), k)
        change = max(abs(new[c] / prob.sd[c] - 1) for c in estimated)
        for c in estimated:
            prob.sd[c] = new[c]
        if change < 1e-3:
            break
        prob._cache = None
        res = _solve(prob, phi, bounds, max_iter)
        phi = res.x
        iterations += int(res.nfev)
        stages.append(
            {
                "fraction": 1.0,
                "samples": int(sum(prob.n_use)),
                "evaluations": int(res.nfev),
                "status": int(res.status),
                "cost": float(res.cost),
                "reweighted": True,
            }
        )
    prob._cache = None
    r, J, preds = prob.evaluate(phi, full=True)
    out = _statistics(prob, phi, r, J, res)
    if intervals == "profile":
        from scipy.stats import t as student

        q = float(student.ppf(0.975, max(r.size - k, 1)))
        se_phi = np.array(
            [out.std_errors[p.path] / out.estimates[p.path] if p.log else out.std_errors[p.path] for p in prob.params]
        )
        say("identify: profile-likelihood intervals")
        ends, spent = _profile_ci(prob, phi, float(r @ r), out.s2, q, se_phi, bounds, max_iter)
        iterations += spent
        out.ci95_wald = out.ci95
        out.ci95 = {}
        for p, (a, b) in zip(prob.params, ends):
            with np.errstate(over="ignore"):
                out.ci95[p.path] = [float(np.exp(a)), float(np.exp(b))] if p.log else [float(a), float(b)]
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


def _profile_point(
    prob: _Problem,
    phi_hat: np.ndarray,
    j: int,
    c: float,
    rest0: np.ndarray,
    bounds: tuple[np.ndarray, np.ndarray],
    max_iter: int,
) -> tuple[float, np.ndarray, int]:
    """``(RSS, the other quantities, evaluations)`` of the fit with ``phi_j = c`` held, the others
    minimised from ``rest0``."""
    from scipy.optimize import least_squares

    others = [i for i in range(prob.k) if i != j]
    ph = phi_hat.copy()
    ph[j] = c
    if not others:
        r = prob.evaluate(ph)[0]
        return float(r @ r), rest0, 1

    def full(zz: np.ndarray) -> np.ndarray:
        out = ph.copy()
        out[others] = zz
        return out

    def fun(zz: np.ndarray) -> np.ndarray:
        return prob.evaluate(full(zz))[0]

    def jac(zz: np.ndarray) -> np.ndarray:
        return prob.evaluate(full(zz))[1][:, others]

    sol = least_squares(
        fun,
        rest0,
        jac=jac,
        bounds=(bounds[0][others], bounds[1][others]),
        method="trf",
        x_scale=1.0,
        max_nfev=max_iter,
        xtol=1e-10,
        ftol=1e-12,
        gtol=1e-10,
    )
    return float(sol.fun @ sol.fun), sol.x, int(sol.nfev)


def _profile_ci(
    prob: _Problem,
    phi_hat: np.ndarray,
    rss_hat: float,
    s2: float,
    q: float,
    se_phi: np.ndarray,
    bounds: tuple[np.ndarray, np.ndarray],
    max_iter: int,
) -> tuple[list[list[float]], int]:
    """Likelihood-ratio (profile) 95% intervals in ``phi``, and the residual evaluations spent.

    For quantity ``j`` the interval is ``{c : (RSS_j(c) - RSS_hat) / s2 <= q^2}``, ``RSS_j(c)`` the
    weighted residual sum of squares minimised over the other quantities with ``phi_j = c`` held, ``q``
    the same Student quantile as the Wald interval (so the two agree when the model is linear in
    ``phi``).  Each end is the root of the root deviation ``z(c) = sqrt((RSS_j(c) - RSS_hat) / s2) = q``
    on its side, which is linear in ``c`` for a linear model: secant steps from the Wald end (each
    capped between a quarter and four times the distance so far), stopped when ``|z - q| <
    PROFILE_Z_TOL``.  An end at a bound inside the region is that bound; an end that cannot be found
    (an evaluation failure, no convergence in ``PROFILE_MAX_STEPS``) is reported as +-inf.
    """
    k = prob.k
    lo_b, hi_b = bounds
    spent = 0
    out: list[list[float]] = []
    for j in range(k):
        others = [i for i in range(k) if i != j]
        ends = []
        for side in (-1.0, 1.0):
            rest = phi_hat[others].copy()
            c_prev, z_prev = float(phi_hat[j]), 0.0
            step = q * float(se_phi[j]) if np.isfinite(se_phi[j]) and se_phi[j] > 0 else 1.0
            c = float(phi_hat[j]) + side * step
            end = side * math.inf
            for _ in range(PROFILE_MAX_STEPS):
                c = float(min(max(c, lo_b[j]), hi_b[j]))
                try:
                    rss, rest, n = _profile_point(prob, phi_hat, j, c, rest, bounds, max_iter)
                except (ValueError, ArithmeticError, np.linalg.LinAlgError):
                    break
                spent += n
                zc = math.sqrt(max(rss - rss_hat, 0.0) / s2)
                if abs(zc - q) < PROFILE_Z_TOL or (zc < q and c in (lo_b[j], hi_b[j])):
                    end = c
                    break
                if zc == z_prev:
                    break
                c_new = c + (q - zc) * (c - c_prev) / (zc - z_prev)
                dist = abs(c - phi_hat[j])
                c_new = phi_hat[j] + side * min(max(side * (c_new - phi_hat[j]), 0.25 * dist), 4.0 * dist)
                c_prev, z_prev, c = c, zc, float(c_new)
            ends.append(end)
        out.append(ends)
    prob._cache = None
    return out, spent


def _statistics(prob: _Problem, phi, r, J, res) -> FitResult:
    from scipy.stats import t as student

    names = [p.path for p in prob.params]
    k, N = prob.k, r.size
    dof = max(N - k, 1)
    s2 = float(r @ r / dof)
    warnings: list[str] = []
    # SVD of the weighted Jacobian: cov = s2 V diag(1/sigma^2) V'; a singular value below
    # sigma_max * N * eps is numerically zero (the information matrix is singular to rounding)
    _, sig, Vt = np.linalg.svd(J, full_matrices=False)
    tiny = sig <= sig[0] * max(J.shape) * np.finfo(float).eps if sig.size else np.zeros(0, bool)
    inv = np.where(tiny, 0.0, 1.0 / np.where(tiny, 1.0, sig) ** 2)
    cov = s2 * (Vt.T * inv) @ Vt
    se_phi = np.sqrt(np.maximum(np.diag(cov), 0.0))
    if np.any(tiny):  # a direction the data do not see at all: the parameters in it are undetermined
        null = np.abs(Vt[tiny]).max(axis=0) > 1e-6
        se_phi = np.where(null, np.inf, se_phi)
    # identifiability: information normalised to a unit diagonal
    info = J.T @ J
    d = np.sqrt(np.diag(info))
    ident: dict = {}
    if np.all(d > 0):
        Nrm = info / np.outer(d, d)
        ev, V = np.linalg.eigh(Nrm)
        ident = {"normalized_information_eigenvalues": ev.tolist(), "threshold": IDENTIFIABILITY_THRESHOLD}
        if ev[0] < IDENTIFIABILITY_THRESHOLD:
            direc = V[:, 0] / d  # the direction in phi (log scale: relative changes) the data see least
            direc = direc / np.max(np.abs(direc))
            parts = []
            for j in np.argsort(-np.abs(direc)):
                if abs(direc[j]) < 0.05:
                    continue
                amount = f"{100 * direc[j]:+.3g}%" if prob.log[j] else f"{direc[j]:+.3g}"
                parts.append(f"{names[j]} by {amount}")
            combo = ", ".join(parts)
            ident["unidentifiable_direction"] = {names[j]: float(direc[j]) for j in range(k)}
            warnings.append(
                f"the data cannot separate {', '.join(names[j] for j in range(k) if abs(direc[j]) >= 0.05)}: "
                f"changing {combo} a common small amount changes the fit by almost nothing "
                f"(normalised information eigenvalue {ev[0]:.2e} < {IDENTIFIABILITY_THRESHOLD:g}); "
                "fix one of them or add data that excites them differently"
            )
    else:
        zero = [names[j] for j in range(k) if d[j] == 0]
        warnings.append(f"the data do not depend on {', '.join(zero)} at all (zero sensitivity)")
    # a log-scaled quantity with a relative standard error beyond POORLY_DETERMINED is not determined by
    # the data at all (its interval spans more than a factor e^(2 x 1.96) ~ 50): say so; it may also
    # drift far from the truth (towards 0 or infinity) and bias the others
    poor = [j for j in range(k) if prob.log[j] and not se_phi[j] <= POORLY_DETERMINED]
    if poor:
        ident["poorly_determined"] = [names[j] for j in poor]
        warnings.append(
            "the data hardly determine "
            + ", ".join(f"{names[j]} (relative standard error {se_phi[j]:.3g})" for j in poor)
            + ": fix it at a known value, or add data that excite it; the other estimates may be biased by it"
        )
    q = float(student.ppf(0.975, dof))
    vals = prob.values(phi)
    est, se, ci = {}, {}, {}
    for j, nm in enumerate(names):
        if prob.log[j] and not np.isfinite(se_phi[j]):
            est[nm], se[nm], ci[nm] = float(vals[j]), float("inf"), [0.0, float("inf")]
        elif prob.log[j]:
            est[nm] = float(vals[j])
            se[nm] = float(vals[j] * se_phi[j])
            with np.errstate(over="ignore"):  # a huge interval of a poorly determined quantity: inf is its end
                ci[nm] = [float(np.exp(phi[j] - q * se_phi[j])), float(np.exp(phi[j] + q * se_phi[j]))]
        else:
            est[nm] = float(vals[j])
            se[nm] = float(se_phi[j])
            ci[nm] = [float(phi[j] - q * se_phi[j]), float(phi[j] + q * se_phi[j])]
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(np.sqrt(np.diag(cov)), np.sqrt(np.diag(cov)))
    correlation = {
        a: {b: float(corr[i, j]) if np.isfinite(corr[i, j]) else None for j, b in enumerate(names)}
        for i, a in enumerate(names)
    }
    lo, hi = _bounds(prob.params)
    at_bound = [names[j] for j in range(k) if np.isclose(phi[j], lo[j]) or np.isclose(phi[j], hi[j])]
    if at_bound:
        warnings.append(f"estimates at their bounds: {', '.join(at_bound)} (the intervals assume an interior optimum)")
    status = "converged" if res.status > 0 else ("max_iterations" if res.status == 0 else "failed")
    return FitResult(est, se, ci, correlation, {}, {}, {}, 0, status, str(res.message), s2, int(N), warnings, ident)
