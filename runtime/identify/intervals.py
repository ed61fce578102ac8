"""The 95% intervals of a fit: Wald (the Gauss-Newton covariance) and profile likelihood, and the
identifiability diagnostics read off the same information matrix.

Wald: ``cov(phi) = s^2 (J' J)^-1`` of the weighted Jacobian at the optimum, ``s^2`` the weighted
residual sum of squares over ``N - k`` (the noise level the data show, 1 when the given noise is
right); 95% intervals ``phi +- t_{0.975, N-k} se`` (exponentiated for the log-scaled quantities).
Identifiability: the eigenvalues of the information matrix normalised to a unit diagonal; below
``IDENTIFIABILITY_THRESHOLD`` the eigenvector names the combination the data cannot separate.

Profile: for each quantity the set of values whose likelihood-ratio statistic, the other quantities
minimised, stays below the same Student quantile (``profile_intervals``); it follows the cost where
the model is not linear in ``phi`` and equals the Wald interval where it is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .problem import OutputErrorProblem, phi_bounds

__all__ = [
    "IDENTIFIABILITY_THRESHOLD",
    "INTERVAL_METHODS",
    "POORLY_DETERMINED",
    "PROFILE_MAX_STEPS",
    "PROFILE_Z_TOL",
    "Wald",
    "profile_intervals",
    "wald",
]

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
class Wald:
    """The Gauss-Newton statistics at an optimum, keyed by parameter path: ``estimates``,
    ``std_errors``, ``ci95``, ``correlation``; ``s2`` the weighted residual variance, ``samples`` the
    residual count, ``warnings`` and ``identifiability`` the diagnostics."""

    estimates: dict[str, float]
    std_errors: dict[str, float]
    ci95: dict[str, list[float]]
    correlation: dict[str, dict[str, float | None]]
    s2: float
    samples: int
    warnings: list[str]
    identifiability: dict


def wald(prob: OutputErrorProblem, phi: np.ndarray, r: np.ndarray, J: np.ndarray) -> Wald:
    """The Wald statistics and the identifiability diagnostics at the optimum ``phi`` from its weighted
    residuals ``r`` and Jacobian ``J``.

    One piece (~95 lines) because every part reads the same SVD and information matrix in order: the
    covariance, the directions the data do not see, the normalised information and its weakest
    combination, the poorly determined quantities, then the intervals and correlations that the
    earlier verdicts decide (an unseen direction's interval is 0 .. inf)."""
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
    lo, hi = phi_bounds(prob.params)
    at_bound = [names[j] for j in range(k) if np.isclose(phi[j], lo[j]) or np.isclose(phi[j], hi[j])]
    if at_bound:
        warnings.append(f"estimates at their bounds: {', '.join(at_bound)} (the intervals assume an interior optimum)")
    return Wald(est, se, ci, correlation, s2, int(N), warnings, ident)


def _profile_point(
    prob: OutputErrorProblem,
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
    prob: OutputErrorProblem,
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


def profile_intervals(
    prob: OutputErrorProblem,
    phi: np.ndarray,
    r: np.ndarray,
    w: Wald,
    bounds: tuple[np.ndarray, np.ndarray],
    max_iter: int,
) -> tuple[dict[str, list[float]], int]:
    """The profile-likelihood 95% intervals (``ci95`` keyed by path, in the quantities' own units) at
    the optimum ``phi`` with residuals ``r`` and Wald statistics ``w``, and the residual evaluations
    spent."""
    from scipy.stats import t as student

    q = float(student.ppf(0.975, max(r.size - prob.k, 1)))
    se_phi = np.array(
        [w.std_errors[p.path] / w.estimates[p.path] if p.log else w.std_errors[p.path] for p in prob.params]
    )
    ends, spent = _profile_ci(prob, phi, float(r @ r), w.s2, q, se_phi, bounds, max_iter)
    ci95 = {}
    for p, (a, b) in zip(prob.params, ends):
        with np.errstate(over="ignore"):
            ci95[p.path] = [float(np.exp(a)), float(np.exp(b))] if p.log else [float(a), float(b)]
    return ci95, spent
