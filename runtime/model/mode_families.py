"""Assumed-mode shape families: the eigenfunctions and the root finding behind them.

A flexible link of length ``L``, mass per length ``rho`` and rigidity ``EI`` is clamped at its base
(``w(0) = w'(0) = 0``).  A family is a way to produce ``phi, phi', phi''`` on ``[0, L]``
(``ModeShapes``); the modal integrals the symbolic model needs are computed from them in
``flexlink.runtime.model.modes``, which also re-exports everything public here.

Families
--------
``clamped-mass``  eigenfunctions of the cantilever carrying a tip mass and a tip rotary inertia
                  (default; with a zero tip load this is the clamped-free family);
``clamped-free``  the classic cantilever eigenfunctions, ``1 + cos(bL) cosh(bL) = 0``;
``slewing``      eigenfunctions of the link pinned at a hub of rotary inertia ``I_h`` with the tip
                  load, written relative to the hub tangent, ``phi = y - x y'(0)`` (the thesis's);
``user``          shape expressions in ``x`` and ``L`` (e.g. ``"(x/L)**2"``), differentiated by sympy.

The analytic families' eigenvalues are cross-checked against a finite-element beam
(``beam_fe_frequencies``).  Every shape is normalized to ``phi(L) = 1`` (when ``phi(L) != 0``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from .beam_fe import _clamped_fe_frequencies, beam_fe_frequencies
from .brent import brent_root

__all__ = [
    "ModeShapes",
    "beam_fe_frequencies",
    "characteristic_determinant",
    "clamped_free_modes",
    "clamped_mass_modes",
    "slewing_determinant",
    "slewing_modes",
    "slewing_root_bracket",
    "user_modes",
]


@dataclass
class ModeShapes:
    """``n`` shape functions on ``[0, L]``; ``shapes(x, k)`` returns the k-th derivative, shape (n, len(x))."""

    L: float
    n: int
    evaluate: Callable[[np.ndarray, int], np.ndarray]
    family: str
    betas: np.ndarray = field(default_factory=lambda: np.zeros(0))  # eigenvalue parameters b_j (1/m)

    def __call__(self, x: ArrayLike, derivative: int = 0) -> np.ndarray:
        x = np.atleast_1d(np.asarray(x, dtype=float))
        if self.n == 0:
            return np.zeros((0, x.size))
        return self.evaluate(x, derivative)


# ----------------------------------------------------------------------------------------------
# clamped-mass eigenfunctions
# ----------------------------------------------------------------------------------------------


def _scaled_hyperbolic(Y):
    """cosh(Y) e^-Y, sinh(Y) e^-Y computed without overflow for Y >= 0."""
    e2 = np.exp(-2.0 * Y)
    return 0.5 * (1.0 + e2), 0.5 * (1.0 - e2)


def characteristic_determinant(bL: ArrayLike, rho: float, L: float, tip_mass: float, tip_inertia: float) -> np.ndarray:
    """Determinant of the clamped-mass boundary conditions, scaled by ``exp(-2 bL)``.

    With ``phi = A (cosh bx - cos bx) + B (sinh bx - sin bx)`` the tip conditions
    ``phi'' = (Jt b^4 / rho) phi'`` and ``phi''' = -(mt b^4 / rho) phi`` give a 2x2 system in ``(A, B)``.
    The scaling by a positive factor keeps the sign, so the roots are those of the determinant.
    With ``mt = Jt = 0`` it is ``2 (1 + cosh bL cos bL) e^-bL``.
    """
    Y = np.asarray(bL, dtype=float)
    beta = Y / L
    c = tip_inertia * beta**3 / rho
    d = tip_mass * beta / rho
    ch, sh = _scaled_hyperbolic(Y)  # cosh, sinh times e^-Y
    ex = np.exp(-Y)
    cs, sn = np.cos(Y), np.sin(Y)
    # det = 2 + 2 ch cs + 2d (cs sh - ch sn) - 2c (ch sn + cs sh) + 2cd (1 - ch cs), times e^-Y:
    # every term stays O(1), so no cancellation hides the roots of high modes.
    det = (ex + ch * cs) + d * (cs * sh - ch * sn) - c * (ch * sn + cs * sh) + c * d * (ex - ch * cs)
    return 2.0 * det / ((1.0 + c) * (1.0 + d))


MAX_ROOT_DOUBLINGS = 4  # the root scan range grows to at most 16 times its start (see runtime/model/limits.py)


def _find_roots(fun, n: int, start_top: float) -> np.ndarray:
    """The first ``n`` sign changes of ``fun`` on (0, inf), refined by Brent's method.

    The scan is log-spaced near zero (a heavy tip load pushes the first root towards 0) and then
    uniform with a step far below the asymptotic root spacing (pi in bL), so no root is skipped; the
    caller cross-checks the count against a finite-element model.
    """
    top = start_top
    for _ in range(MAX_ROOT_DOUBLINGS + 1):  # bounded: the scan grid grows with top
        grid = np.concatenate([np.geomspace(1e-5, 0.5, 600), np.arange(0.5, top, 2e-3)])
        with np.errstate(all="ignore"):
            vals = fun(grid)
        if not np.all(np.isfinite(vals)):
            raise ValueError(
                "modes: the clamped-mass frequency equation overflows for this link "
                "(its tip load, length, mass_per_length or EI are too extreme for the family; "
                'try mode_family = "user" or values of ordinary magnitude)'
            )
        idx = np.nonzero(np.signbit(vals[:-1]) != np.signbit(vals[1:]))[0]
        if idx.size >= n:
            break
        top *= 2.0
    else:
        raise ValueError(
            f"modes: only {idx.size} of {n} clamped-mass eigenvalues found below bL = {top / 2:.4g} "
            "(the tip load, length, mass_per_length or EI are too extreme for the family)"
        )
    roots = [brent_root(fun, grid[i], grid[i + 1], xtol=1e-15, rtol=1e-15, maxiter=200) for i in idx[:n]]
    return np.asarray(roots)


def _clamped_mass_evaluator(betas, L, rho, tip_mass, tip_inertia):
    """Closed-form, overflow-free evaluation of normalized clamped-mass eigenfunctions."""
    betas = np.asarray(betas, dtype=float)
    Y = betas * L
    d = tip_mass * betas / rho
    chL, shL = _scaled_hyperbolic(Y)
    exL = np.exp(-Y)
    csL, snL = np.cos(Y), np.sin(Y)
    # sigma = -B/A from the shear condition (row 2; its pivot r22 > 0 for bL > 0).
    r22 = (chL + csL * exL) + d * (shL - snL * exL)  # scaled by e^-Y
    # 1 - sigma = (r22 - r21)/r22, numerator computed without cancellation (scaled by e^-Y)
    num = exL * (exL * (1.0 - d) + csL + snL + d * (csL - snL))
    one_minus_sigma = num / r22
    sigma = 1.0 - one_minus_sigma

    def raw(x, k):
        y = np.outer(betas, x)  # (n, N)
        ep, em = np.exp(y - Y[:, None]), np.exp(-y)  # e^{y} scaled by e^{-Y}; e^{-y}
        oms = one_minus_sigma[:, None] / exL[:, None]  # (1 - sigma) e^{Y}: O(1)
        sg = sigma[:, None]
        hyp_even = 0.5 * (oms * ep + (1.0 + sg) * em)  # cosh - sigma sinh
        hyp_odd = 0.5 * (oms * ep - (1.0 + sg) * em)  # sinh - sigma cosh
        c, s = np.cos(y), np.sin(y)
        k4 = k % 4
        if k4 == 0:
            val = hyp_even - c + sg * s
        elif k4 == 1:
            val = hyp_odd + s + sg * c
        elif k4 == 2:
            val = hyp_even + c - sg * s
        else:
            val = hyp_odd - s - sg * c
        return val * betas[:, None] ** k

    norm = raw(np.array([L]), 0)[:, 0]

    def evaluate(x, k):
        return raw(x, k) / norm[:, None]

    return evaluate


# The roots and the FE check of the clamped-mass family, per (L, rho, tip load, n): neither depends on
# EI (the characteristic equation holds no EI; the FE stiffness is EI times that of EI = 1, so its
# frequencies scale as sqrt(EI), like the analytic ones), so a study that varies EI, an initial state or
# an input (a sweep's cases, identify's iterations) finds them once.  The roots are the same numbers
# as without the cache; the check's frequencies differ from a direct evaluation at the given EI by
# rounding only (about 1e-15 relative against the check's rtol of 1e-3).
_ROOTS_CACHE: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}
_ROOTS_CACHE_SIZE = 512


def _clamped_mass_roots(
    L: float, rho: float, tip_mass: float, tip_inertia: float, n: int, check: bool
) -> tuple[np.ndarray, np.ndarray]:
    """``(bL, FE frequencies at EI = 1)`` of the first ``n`` clamped-mass modes (copies; the FE ones
    empty unless ``check``)."""
    key = (L, rho, tip_mass, tip_inertia, n, check)
    hit = _ROOTS_CACHE.get(key)
    if hit is None:

        def f(Y):
            return characteristic_determinant(Y, rho, L, tip_mass, tip_inertia)

        bL = _find_roots(f, n, start_top=(n + 2) * np.pi)
        fe = np.zeros(0)
        if check:
            fe, _ = _clamped_fe_frequencies(L, rho, 1.0, tip_mass, tip_inertia, n_elements=max(40, 12 * n), count=n)
        if len(_ROOTS_CACHE) >= _ROOTS_CACHE_SIZE:
            _ROOTS_CACHE.pop(next(iter(_ROOTS_CACHE)))  # the oldest entry
        hit = _ROOTS_CACHE[key] = (bL, fe)
    return hit[0].copy(), hit[1].copy()


def clamped_mass_modes(
    L: float, rho: float, EI: float, n: int, tip_mass: float = 0.0, tip_inertia: float = 0.0, check: bool = True
) -> ModeShapes:
    """The first ``n`` clamped-mass eigenfunctions, ``phi(L) = 1``."""
    if n == 0:
        return ModeShapes(L, 0, lambda x, k: np.zeros((0, np.size(x))), "clamped-mass", np.zeros(0))

    bL, fe_unit = _clamped_mass_roots(float(L), float(rho), float(tip_mass), float(tip_inertia), int(n), bool(check))
    if check:
        # Independent count check: cubic Hermite beam elements (upper bounds, converge as h^4).
        fe = fe_unit * np.sqrt(EI)
        analytic = (bL / L) ** 2 * np.sqrt(EI / rho)
        if not np.allclose(analytic, fe, rtol=1e-3):
            raise ValueError(
                f"modes: the clamped-mass eigenvalues disagree with a finite-element check "
                f"({analytic[0]:.6g} vs {fe[0]:.6g} rad/s first); the tip load, length, "
                "mass_per_length or EI are too extreme for the family"
            )
    betas = bL / L
    return ModeShapes(L, n, _clamped_mass_evaluator(betas, L, rho, tip_mass, tip_inertia), "clamped-mass", betas)


def clamped_free_modes(L: float, rho: float, EI: float, n: int) -> ModeShapes:
    """Cantilever eigenfunctions (no tip load): ``bL = 1.87510, 4.69409, 7.85476, ...``."""
    shapes = clamped_mass_modes(L, rho, EI, n, 0.0, 0.0)
    shapes.family = "clamped-free"
    return shapes


def user_modes(L: float, expressions: Sequence[str], normalize: bool = True) -> ModeShapes:
    """User-supplied shapes: formulas in ``x`` and ``L``; must satisfy ``phi(0) = phi'(0) = 0``.

    The formulas go through the whitelist of ``flexlink.runtime.safe_expr`` (never ``sympify``/``eval``).
    """
    import sympy as sp

    from .safe_expr import ExpressionError, shape_expression

    funcs = []
    for i, text in enumerate(expressions):
        try:  # whitelisted parse: nothing of the text is ever evaluated as code
            ders, x = shape_expression(text, L)
        except ExpressionError as exc:
            raise ValueError(f"shapes[{i + 1}]: {exc}") from None
        e = ders[0]
        scale = float(e.subs(x, L)) if normalize else 1.0
        if normalize and abs(scale) < 1e-14:
            scale = 1.0
        funcs.append([sp.lambdify(x, dd / scale, "numpy") for dd in ders])
    n = len(funcs)

    def evaluate(xv, k):
        out = np.empty((n, xv.size))
        for j in range(n):
            out[j] = np.broadcast_to(funcs[j][k](xv), xv.shape) if k < 4 else 0.0
        return out

    return ModeShapes(L, n, evaluate, "user")


# ----------------------------------------------------------------------------------------------
# the finite-element check of the analytic roots
# ----------------------------------------------------------------------------------------------
# slewing-link eigenfunctions (pinned hub with rotary inertia, tip body), in the clamped frame
# ----------------------------------------------------------------------------------------------


def _slewing_basis(beta: float, L: float, x: np.ndarray, k: int) -> np.ndarray:
    """k-th derivative / beta^k of the overflow-free basis e^{b(x-L)}, e^{-bx}, cos bx, sin bx: (4, N)."""
    y = beta * np.asarray(x, dtype=float)
    ep, em = np.exp(y - beta * L), np.exp(-y)
    c, s = np.cos(y), np.sin(y)
    trig = [(c, s), (-s, c), (-c, -s), (s, -c)][k % 4]
    return np.vstack([ep, (-1.0) ** k * em, trig[0], trig[1]])


def _slewing_matrix(
    beta: float, L: float, rho: float, hub_inertia: float, tip_mass: float, tip_inertia: float
) -> np.ndarray:
    """Boundary conditions of the pinned slewing link on the basis of ``_slewing_basis`` (4x4).

    Rows (each divided by a positive factor so every entry stays O(1)):
    ``y(0) = 0``; hub ``EI y''(0) + I_h w^2 y'(0) = 0``; tip moment ``EI y''(L) - J_t w^2 y'(L) = 0``;
    tip shear ``EI y'''(L) + m_t w^2 y(L) = 0``, with ``w^2 = EI b^4 / rho``.  Dividing by ``EI b^k``
    leaves the dimensionless loads ``h = I_h b^3/rho``, ``c = J_t b^3/rho``, ``d = m_t b/rho``.
    """
    h = hub_inertia * beta**3 / rho
    c = tip_inertia * beta**3 / rho
    d = tip_mass * beta / rho
    x0, xL = np.array([0.0]), np.array([L])
    B = {(k, 0): _slewing_basis(beta, L, x0, k)[:, 0] for k in range(3)}
    B.update({(k, 1): _slewing_basis(beta, L, xL, k)[:, 0] for k in range(4)})
    return np.vstack(
        [
            B[0, 0],
            (B[2, 0] + h * B[1, 0]) / (1.0 + h),
            (B[2, 1] - c * B[1, 1]) / (1.0 + c),
            (B[3, 1] + d * B[0, 1]) / (1.0 + d),
        ]
    )


def slewing_determinant(
    bL: ArrayLike, rho: float, L: float, hub_inertia: float, tip_mass: float = 0.0, tip_inertia: float = 0.0
) -> np.ndarray:
    """Characteristic function of the slewing link (its roots in ``bL`` are the elastic modes).

    The determinant of the 4x4 boundary-condition matrix on the bounded exponential/trigonometric
    basis: it differs from the determinant on ``cosh, sinh, cos, sin`` by a positive factor, so its
    sign changes are the eigenvalues, and no term overflows for high modes.
    """
    Y = np.atleast_1d(np.asarray(bL, dtype=float))
    return np.array([np.linalg.det(_slewing_matrix(y / L, L, rho, hub_inertia, tip_mass, tip_inertia)) for y in Y])


def slewing_root_bracket(n: int) -> float:
    """Upper end (in ``bL``) of the scan for the first ``n`` elastic roots of the slewing link.

    Interlacing: freeing the hub's rotation removes one constraint, so elastic root ``k`` of the
    pinned link lies between the clamped-mass roots ``k`` and ``k + 1`` with the same tip body, and a
    tip body only lowers the clamped roots below the clamped-free ``(2k - 1) pi / 2`` (asymptotically;
    ``bL_1 = 1.875 < pi/2 + 0.31``).  So ``bL_n < (2n + 1) pi / 2 + 0.31``; the scan goes to
    ``(n + 1) pi + 1`` with a fixed number of points.
    """
    return (n + 1) * np.pi + 1.0


def _bounded_roots(fun, n: int, top: float, points_per_unit: int = 64) -> np.ndarray:
    """The first ``n`` sign changes of ``fun`` on ``(0, top]``: one fixed grid (log-spaced below 0.5,
    uniform above, ``points_per_unit`` per unit of ``bL``, far below the root spacing of ~pi), refined by
    Brent's method.  Never loops: too few sign changes is an error, not a reason to widen the grid."""
    grid = np.concatenate(
        [
            np.geomspace(1e-4, 0.5, 200, endpoint=False),
            np.linspace(0.5, top, int(np.ceil((top - 0.5) * points_per_unit)) + 1),
        ]
    )
    vals = fun(grid)
    idx = np.nonzero(np.signbit(vals[:-1]) != np.signbit(vals[1:]))[0]
    if idx.size < n:
        raise RuntimeError(f"slewing modes: found {idx.size} roots below bL = {top:.3g}, {n} needed")
    return np.array(
        [
            brent_root(
                lambda y: float(fun(np.array([y]))[0]),
                grid[i],
                grid[i + 1],
                xtol=1e-14,
                rtol=4 * np.finfo(float).eps,
                maxiter=200,
            )
            for i in idx[:n]
        ]
    )


def slewing_modes(
    L: float,
    rho: float,
    EI: float,
    n: int,
    hub_inertia: float,
    tip_mass: float = 0.0,
    tip_inertia: float = 0.0,
    check: bool = True,
) -> ModeShapes:
    """The first ``n`` elastic eigenfunctions of a SLEWING link, written in the clamped frame.

    The link is pinned at a hub of rotary inertia ``hub_inertia`` (``y(0) = 0``, rotation free) and
    carries ``tip_mass``/``tip_inertia``; ``y(x)`` is the deflection from the pinned axis.  The shapes
    the clamped-frame model uses are ``phi(x) = y(x) - x y'(0)`` (so ``phi(0) = phi'(0) = 0``,
    ``phi'' = y''``), normalised ``phi(L) = 1``; ``hub_inertia -> inf`` gives the clamped family.
    ``betas`` are the eigenvalue parameters; ``omega_j = betas_j^2 sqrt(EI / rho)`` are the frequencies
    of the pinned link, checked against a pinned-hub finite-element beam.
    """
    if n == 0:
        return ModeShapes(L, 0, lambda x, k: np.zeros((0, np.size(x))), "slewing", np.zeros(0))

    def f(Y):
        return slewing_determinant(Y, rho, L, hub_inertia, tip_mass, tip_inertia)

    bL = _bounded_roots(f, n, slewing_root_bracket(n))
    betas = bL / L
    if check:
        fe = beam_fe_frequencies(
            L, rho, EI, tip_mass, tip_inertia, n_elements=max(40, 12 * n), count=n, hub_inertia=hub_inertia
        )
        analytic = betas**2 * np.sqrt(EI / rho)
        if not np.allclose(analytic, fe, rtol=1e-3):
            raise RuntimeError(f"slewing root finding disagrees with FE: {analytic} vs {fe}")
    rows = []
    for b in betas:
        _, _, vt = np.linalg.svd(_slewing_matrix(b, L, rho, hub_inertia, tip_mass, tip_inertia))
        rows.append(vt[-1])
    coef = np.array(rows)  # (n, 4)

    def raw_y(x, k):
        return np.array([(coef[j] @ _slewing_basis(betas[j], L, x, k)) * betas[j] ** k for j in range(n)])

    dy0 = raw_y(np.array([0.0]), 1)[:, 0]

    def raw_phi(x, k):
        val = raw_y(x, k)
        if k == 0:
            val = val - np.outer(dy0, x)
        elif k == 1:
            val = val - dy0[:, None]
        return val

    norm = raw_phi(np.array([L]), 0)[:, 0]
    if np.any(np.abs(norm) < 1e-12 * np.abs(raw_y(np.array([L]), 0)[:, 0]).clip(1e-300)):
        raise RuntimeError("slewing modes: a shape has phi(L) = 0 and cannot be normalised")

    def evaluate(x, k):
        return raw_phi(x, k) / norm[:, None]

    return ModeShapes(L, n, evaluate, "slewing", betas)
