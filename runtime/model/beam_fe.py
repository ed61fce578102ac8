"""The finite-element check of the analytic mode-shape roots: a cantilever (or a link pinned at a
hub) of Euler-Bernoulli beam elements with the tip body, its stiffness and mass pencil and its
eigenvalues, each with a bound on its rounding error (``flexlink.runtime.model.mode_families`` checks
every analytic family against it)."""

from __future__ import annotations

import numpy as np

# ----------------------------------------------------------------------------------------------


def beam_fe_frequencies(
    L: float,
    rho: float,
    EI: float,
    tip_mass: float = 0.0,
    tip_inertia: float = 0.0,
    n_elements: int = 40,
    count: int = 5,
    hub_inertia: float | None = None,
) -> np.ndarray:
    """Natural frequencies (rad/s) of a uniform beam by cubic Hermite finite elements.

    Clamped at ``x = 0`` by default; with ``hub_inertia`` given, the root is pinned (``w(0) = 0``) and
    its rotation carries that rotary inertia (the free-hub link of thesis Appendix 2.VI).  Independent of
    the analytic eigenfunctions: used to check root finding and frequency tables.
    """
    from scipy.linalg import eigh

    K, M = _beam_fe_pencil(L, rho, EI, tip_mass, tip_inertia, n_elements, hub_inertia)
    w2 = eigh(K, M, eigvals_only=True)
    w2 = np.sort(w2)
    if hub_inertia is not None:
        w2 = w2[1:]  # drop the rigid-body mode (omega = 0)
    return np.sqrt(np.abs(w2[:count]))


# the direct reduction is computed only when a bound of the inverse one exceeds this: two orders of
# magnitude inside the check's rtol = 1e-3, so the check's verdict cannot hang on the rounding
FE_CHECK_SECOND_WAY = 1e-5


def _clamped_fe_frequencies(
    L: float, rho: float, EI: float, tip_mass: float, tip_inertia: float, n_elements: int, count: int
) -> tuple[np.ndarray, np.ndarray]:
    """``beam_fe_frequencies`` of the clamped beam by numpy alone, for the clamped-mass family's check,
    with a bound on each frequency's relative rounding error: ``(frequencies, bounds)``.

    After a diagonal scaling (``D = diag(M)^-1/2`` on both sides: it moves no eigenvalue, and leaves
    ``M`` with condition ``kappa`` of order 10) the pencil is reduced with Cholesky factors: the inverse
    ``M - K / w^2`` with ``K = R R^T`` to ``R^-1 M R^-T`` and, only when the low modes' bound below is
    not small enough for all ``count`` modes, also the direct ``K - w^2 M`` with ``M = C C^T`` to
    ``C^-1 K C^-T``.  A backward-stable reduction and symmetric eigensolver leave an absolute error of
    about ``3 ndof eps cond(factor)`` times the reduced matrix's largest eigenvalue (Golub & Van Loan,
    sec. 8.7): relatively ``3 ndof eps sqrt(kappa) w_max^2 / w_i^2`` on ``w_i^2`` the direct way (good
    for the high modes) and ``3 ndof eps sqrt(kappa w_max^2 / w_1^2) w_i^2 / w_1^2`` the inverse way
    (good for the low ones; ``cond(R)^2 = cond(DKD) <= kappa w_max^2 / w_1^2``).  ``kappa`` and
    ``w_max^2`` enter through upper bounds that cost no eigenproblem (``kappa <= |DMD|_1 |(DMD)^-1|_1``,
    ``w_max^2 <= |DKD|_1 |(DMD)^-1|_1``, the 1-norm bounding the 2-norm of a symmetric matrix).  Each
    frequency comes from the way with the smaller bound (halved for the square root).  On the shipped
    links that bound is at most 1e-5 (1.2e-4 on an 8-mode link), far inside the check's
    ``rtol = 1e-3``, and a run on a compiled model does not import scipy.linalg for that yes/no
    comparison (tests/test_startup.py holds the frequencies to their bounds against 40-digit arithmetic).
    """
    K, M = _beam_fe_pencil(L, rho, EI, tip_mass, tip_inertia, n_elements, None)
    d = 1.0 / np.sqrt(np.diag(M))
    K, M = d[:, None] * K * d, d[:, None] * M * d
    inv_m = np.abs(np.linalg.inv(M)).sum(axis=0).max()  # |(DMD)^-1|_1
    kappa = np.abs(M).sum(axis=0).max() * inv_m
    lam_max = np.abs(K).sum(axis=0).max() * inv_m
    unit = 3.0 * K.shape[0] * np.finfo(float).eps
    R = np.linalg.cholesky(K)  # the clamped beam's stiffness is positive definite
    T = np.linalg.solve(R, np.linalg.solve(R, M).T)  # R^-1 (R^-1 M)^T = R^-1 M R^-T, M being symmetric
    w2 = 1.0 / np.linalg.eigvalsh(0.5 * (T + T.T))[::-1][:count]  # from mu = 1 / w^2, descending
    bound = unit * np.sqrt(kappa * lam_max / w2[0]) * w2 / w2[0]
    if np.any(bound > FE_CHECK_SECOND_WAY):
        C = np.linalg.cholesky(M)
        S = np.linalg.solve(C, np.linalg.solve(C, K).T)  # C^-1 K C^-T
        lam = np.linalg.eigvalsh(0.5 * (S + S.T))[:count]  # w^2, ascending
        direct = unit * np.sqrt(kappa) * lam_max / lam
        w2 = np.where(direct < bound, lam, w2)
        bound = np.minimum(direct, bound)
    return np.sqrt(w2), 0.5 * bound


def _beam_fe_pencil(
    L: float,
    rho: float,
    EI: float,
    tip_mass: float,
    tip_inertia: float,
    n_elements: int,
    hub_inertia: float | None,
) -> tuple[np.ndarray, np.ndarray]:
    """Stiffness and mass matrices ``(K, M)`` of ``beam_fe_frequencies``'s beam, constrained dofs removed."""
    ne = n_elements
    h = L / ne
    ke = (
        EI
        / h**3
        * np.array(
            [
                [12, 6 * h, -12, 6 * h],
                [6 * h, 4 * h * h, -6 * h, 2 * h * h],
                [-12, -6 * h, 12, -6 * h],
                [6 * h, 2 * h * h, -6 * h, 4 * h * h],
            ]
        )
    )
    me = (
        rho
        * h
        / 420.0
        * np.array(
            [
                [156, 22 * h, 54, -13 * h],
                [22 * h, 4 * h * h, 13 * h, -3 * h * h],
                [54, 13 * h, 156, -22 * h],
                [-13 * h, -3 * h * h, -22 * h, 4 * h * h],
            ]
        )
    )
    ndof = 2 * (ne + 1)
    K = np.zeros((ndof, ndof))
    M = np.zeros((ndof, ndof))
    for e in range(ne):
        s = slice(2 * e, 2 * e + 4)
        K[s, s] += ke
        M[s, s] += me
    M[-2, -2] += tip_mass
    M[-1, -1] += tip_inertia
    if hub_inertia is None:
        keep = np.arange(2, ndof)
    else:
        M[1, 1] += hub_inertia
        keep = np.arange(1, ndof)
    return K[np.ix_(keep, keep)], M[np.ix_(keep, keep)]
