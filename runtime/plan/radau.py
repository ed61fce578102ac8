"""Radau IIA orthogonal collocation: the planner's transcription for stiff arms (``flexlink optimize``).

Why: with two modes per link the fastest joints-free mode of the ch2 Example 3 arm is near 466 Hz.
Explicit RK4 must keep ``h |lambda|`` small for that mode whether or not the move excites it (its
STABILITY limit is ``h omega = 2.83``, and the plan needs phase accuracy, so 0.25: about 5900
sub-steps for a 0.5 s move), and multiple shooting then differentiates long chains of sub-steps.
Radau IIA with ``d`` points per element is implicit, of order ``2 d - 1`` and L-stable: on a mode
with ``h omega`` of a few radians it is still accurate (the stability function is the
``(d - 1, d)`` Pade approximant of ``exp``, error ``~ (d-1)! d! / ((2d-1)! (2d)!) (h omega)^(2d)``
per element: 2e-9 (h omega)^10 for d = 5), and a mode it cannot resolve is DAMPED, never
amplified, so an unresolved fast mode cannot blow the discretisation up.  The flip side is that the
planner's model damps what it does not resolve: the only honest check is the replay through the
true plant (C RK4 at a fine step and adaptive Dormand-Prince), which ``run_optimize`` always does.

The transcription: each control interval (torque linear across it) is split into ``K`` equal
elements; in each, the state is the degree-``d`` polynomial through the element's start and its
``d`` Radau points (the last is the element's end), and the generated ``state_derivative`` is
enforced at the ``d`` points.  Every collocation state is a decision variable, so the constraint
Jacobian and the Lagrangian's Hessian are block-sparse (one ``nx d`` block per element) instead of
the dense interval blocks of multiple shooting.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = [
    "DAMPING_BUDGET",
    "MAX_H_OMEGA",
    "build_radau",
    "butcher_matrix",
    "collocation_times",
    "element_h_omega",
    "numerical_damping",
    "radau_matrices",
    "stability_modulus",
    "state_scale",
]

# The default element size (no ``collocation_h_omega`` in the scenario): the largest ``h omega`` (at most
# MAX_H_OMEGA, for phase accuracy) at which Radau's numerical damping of the fastest mode, summed
# over the whole move, stays under DAMPING_BUDGET.  Evidence for the budget (bench/OPTIMIZE.md): the
# planner exploits damping its model has and the arm has not; on the 1-mode ch2 Ex3 arm RK4 plans
# with 0.35 % total damping replayed with a vibration ratio 39 (11 %: ratio 3.3), and on the 2-mode
# arm Radau plans with 0.15 % replayed with ratio 2585 (100 %: 0.18).
DAMPING_BUDGET = 0.003
MAX_H_OMEGA = 3.0


def radau_matrices(d: int) -> tuple[np.ndarray, np.ndarray]:
    """``(tau, C)``: the Radau IIA points on (0, 1] (``tau[-1] = 1``) and ``C`` (``(d + 1) x d``),
    ``C[k, j]`` the derivative at ``tau_j`` of the Lagrange basis polynomial of node ``k`` of
    ``(0, tau_1 .. tau_d)``, so ``x'(tau_j) = sum_k C[k, j] x_k`` on the unit element."""
    import casadi as ca

    tau = np.array(ca.collocation_points(d, "radau"), float)
    nodes = np.concatenate([[0.0], tau])
    C = np.zeros((d + 1, d))
    for k in range(d + 1):
        others = np.delete(nodes, k)
        poly = np.poly1d(others, r=True) / np.prod(nodes[k] - others)
        dp = poly.deriv()
        C[k] = dp(tau)
    return tau, C


def butcher_matrix(d: int) -> np.ndarray:
    """``A`` (``d x d``): Radau IIA's Butcher matrix, ``A[j, k] = integral_0^tau_j l_k``, ``l_k`` the
    Lagrange basis polynomials of the points ``tau``; its last row is the weights ``b``."""
    tau, _ = radau_matrices(d)
    A = np.zeros((d, d))
    for k in range(d):
        others = np.delete(tau, k)
        lk = (np.poly1d(others, r=True) / np.prod(tau[k] - others)).integ()
        A[:, k] = lk(tau) - lk(0.0)
    return A


def stability_modulus(y: float, d: int) -> float:
    """``|R(i y)|``, Radau IIA's stability function on the imaginary axis (an undamped mode of
    frequency ``omega`` stepped with ``h omega = y``): ``R(z) = 1 + z b^T (I - z A)^-1 1``."""
    A = butcher_matrix(d)
    z = 1j * float(y)
    R = 1.0 + z * A[-1] @ np.linalg.solve(np.eye(d) - z * A, np.ones(d))
    return float(abs(R))


def numerical_damping(omega_T: float, y: float, d: int) -> float:
    """The fraction of an undamped mode's amplitude that Radau (``h omega = y``) removes over a move
    of ``omega T`` radians: ``(omega T / y) (1 - |R(i y)|)`` (first order; small values matter)."""
    return omega_T / y * (1.0 - stability_modulus(y, d))


def element_h_omega(omega_T: float, d: int, budget: float = DAMPING_BUDGET, cap: float = MAX_H_OMEGA) -> float:
    """The largest ``h omega <= cap`` whose total numerical damping over ``omega T`` radians is at
    most ``budget`` (bisection: the damping per radian grows like ``y^(2d - 1)``)."""
    if omega_T <= 0 or numerical_damping(omega_T, cap, d) <= budget:
        return cap
    lo, hi = 0.0, cap
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if mid > 0 and numerical_damping(omega_T, mid, d) <= budget:
            lo = mid
        else:
            hi = mid
    return lo


def collocation_times(N: int, K: int, d: int, duration: float) -> np.ndarray:
    """The collocation times (``N K d``,): element by element, interval by interval."""
    tau, _ = radau_matrices(d)
    H = duration / N
    he = H / K
    starts = np.arange(N * K) * he
    return (starts[:, None] + tau[None, :] * he).ravel()


def state_scale(A: np.ndarray, nq: int, r: int) -> np.ndarray:
    """``S`` (``2 nq``,): 1 for the joint angles and every rate, ``omega_j = sqrt(|A[nq + j, j]|)`` for
    modal coordinate ``j`` (``A`` the state matrix linearised at rest).  The collocation states are
    ``S x``: a mode's amplitude times its frequency is of the size of its rate, so the collocation
    equations' Jacobian has entries of order ``h omega`` instead of ``h omega^2`` next to 1 (which
    left MUMPS with a wrong inertia and ipopt with a Hessian regularisation of 1e12)."""
    S = np.ones(2 * nq)
    for j in range(r, nq):
        S[j] = max(1.0, float(np.sqrt(abs(A[nq + j, j]))))
    return S


def build_radau(
    fx: Any,
    X: Any,
    U: Any,
    Hk: Any,
    N: int,
    K: int,
    d: int,
    nx: int,
    r: int,
    point: Any = None,
    S: Any = None,
    inverse: bool = False,
) -> tuple:
    """The collocation part of the NLP.

    ``fx(x, u)``: the state derivative (SX), or ``point`` (a compiled CasADi Function of ``(x, u)``,
    ``plan.solve.point_function``) to call from an MX element instead; ``X`` (``nx x (N + 1)``), ``U`` (``r x (N + 1)``) the
    knot states and torques (MX); ``Hk`` the interval length (MX or float); ``S`` the state scale
    (``state_scale``).  Returns ``(Z, XS, continuity, defects)``: ``Z`` the scaled collocation
    states ``S x`` (MX symbol, ``nx x (N K d)``, the extra decision variables), ``XS`` the physical
    states at every collocation point (for the path constraints), ``continuity`` the intervals'
    end states minus ``X[:, 1:]`` (scaled) and ``defects`` the scaled collocation equations
    (``nx d x N K``); both zero at a solution.

    ``inverse``: ``fx(x, qdd, u)`` (and ``point``) is instead the implicit residual
    ``M q'' + F + K q - B u`` (``plan.solve.inverse_point_function``), and at each point the
    equations are ``q'(tau_j) = qd`` and ``h_e`` times that residual at ``qdd = qd'(tau_j)`` (the
    rate rows in units of a generalised impulse, ``M`` times the forward rows): linear in the
    collocation states' derivative, no ``M`` solve.  (``M(q_j)`` then multiplies the derivative of
    the element's polynomial, which couples the element's points in the Hessian.  Making the
    accelerations decision variables instead, ``V = h_e q''`` per point with linear rows
    ``qd'(tau_j) = V``, keeps the nonlinear rows point-local, but on scenarios/optimize_ch2_ex3.toml
    ipopt then spent 79 s CPU per iteration against the forward transcription's 1.6 s, in its own
    linear algebra on the larger KKT system (8 iterations in 632 s): not used.)"""
    import casadi as ca

    tau, C = radau_matrices(d)
    S = np.ones(nx) if S is None else np.asarray(S, float)
    Sd = ca.DM(S)
    # SX symbols for an inline element, MX ones (below) for calls to a compiled point function
    x0: Any = ca.SX.sym("x0", nx)
    Zs: Any = ca.SX.sym("Z", nx, d)
    u0: Any = ca.SX.sym("u0", r)
    u1: Any = ca.SX.sym("u1", r)
    s0: Any = ca.SX.sym("s0")
    H: Any = ca.SX.sym("H")
    if point is not None:
        # compiled oracle: only the state derivative at ONE point (and the derivatives CasADi takes
        # of it) goes to C; the element is an MX graph of calls to it.  Compiling the whole element
        # (d state derivatives) and its Hessian instead took 170-740 s of compiling per problem.
        fx = point
        x0, Zs = ca.MX.sym("x0", nx), ca.MX.sym("Z", nx, d)
        u0, u1 = ca.MX.sym("u0", r), ca.MX.sym("u1", r)
        s0, H = ca.MX.sym("s0"), ca.MX.sym("H")
    he = H / K
    res = []
    for j in range(d):
        xp = C[0, j] * Sd * x0  # x0 physical (a knot or an element end / S)
        for k in range(d):
            xp = xp + C[k + 1, j] * Zs[:, k]
        uj = u0 + (s0 + tau[j] / K) * (u1 - u0)
        if inverse:
            nq = nx // 2
            xj = Zs[:, j] / Sd
            kin = xp[:nq] - he * Sd[:nq] * xj[nq:]  # the forward rows' first half: q' = qd, scaled
            res.append(ca.vertcat(kin, he * fx(xj, xp[nq:] / (he * Sd[nq:]), uj)))
        else:
            res.append(xp - he * Sd * fx(Zs[:, j] / Sd, uj))  # scaled state units
    element = ca.Function("radau_element", [x0, Zs, u0, u1, s0, H], [ca.vertcat(*res)])
    E = N * K
    Z = ca.MX.sym("Z", nx, E * d)
    elem_end = Z[:, d - 1 :: d]  # nx x E, scaled
    Sm = ca.DM(S)
    starts = []
    for k in range(N):
        starts.append(X[:, k])
        if K > 1:
            starts.append(elem_end[:, k * K : (k + 1) * K - 1] / ca.repmat(Sm, 1, K - 1))
    starts = ca.horzcat(*starts)  # nx x E
    U0 = ca.horzcat(*[ca.repmat(U[:, k], 1, K) for k in range(N)])
    U1 = ca.horzcat(*[ca.repmat(U[:, k + 1], 1, K) for k in range(N)])
    S0 = ca.DM(np.tile(np.arange(K) / K, N)).T
    defects = element.map(E)(starts, Z, U0, U1, S0, ca.repmat(Hk, 1, E))
    continuity = elem_end[:, K - 1 :: K] - X[:, 1:] * ca.repmat(Sm, 1, N)
    XS = Z / ca.repmat(Sm, 1, E * d)
    return Z, XS, continuity, defects
