"""Linearization of an arm's equations of motion about a state: ``(A, B, C, D)`` for control design.

``x = [q; qd]``, ``x' = f(x, u)`` with ``f = [qd; M(q)^-1 (B u - F(q, qd) - K q)]``; the Jacobians
are taken by central differences on the numeric path (numpy, batched: one evaluation for all
perturbations), so any arm works — any number of links and modes, gravity, damping, the linear
single-link model.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Self

import numpy as np
from numpy.typing import ArrayLike

from .arm import Arm
from .numeric import NumericModel

__all__ = ["LinearModel", "input_names", "linearize", "state_names"]

OUTPUTS = ("state", "chord", "ee")


def state_names(modes: Sequence[int]) -> list[str]:
    """``[theta_1.., lam_1_1.., dtheta_1.., dlam_1_1..]``: the state ``[q; qd]`` as in ``timeseries.csv``."""
    r = len(modes)
    lam = [f"lam_{i + 1}_{j + 1}" for i, n in enumerate(modes) for j in range(n)]
    return [f"theta_{i + 1}" for i in range(r)] + lam + [f"dtheta_{i + 1}" for i in range(r)] + ["d" + x for x in lam]


def input_names(r: int) -> list[str]:
    return [f"tau_{i + 1}" for i in range(r)]


class LinearModel(tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]):
    """``(A, B, C, D)`` — unpacks as a 4-tuple — with the names of states, inputs and outputs.

    ``x' = A x + B u``, ``y = C x + D u`` for deviations from the linearization point (``x0``,
    ``u0``); ``xdot0 = f(x0, u0)`` is zero at an equilibrium.  ``to_control()`` gives the
    python-control ``StateSpace`` with the names attached.
    """

    states: list[str]
    inputs: list[str]
    outputs: list[str]
    x0: np.ndarray
    u0: np.ndarray
    xdot0: np.ndarray

    def __new__(
        cls,
        A: np.ndarray,
        B: np.ndarray,
        C: np.ndarray,
        D: np.ndarray,
        states: Sequence[str],
        inputs: Sequence[str],
        outputs: Sequence[str],
        x0: np.ndarray,
        u0: np.ndarray,
        xdot0: np.ndarray,
    ) -> Self:
        self = super().__new__(cls, (A, B, C, D))
        self.states, self.inputs, self.outputs = list(states), list(inputs), list(outputs)
        self.x0, self.u0, self.xdot0 = x0, u0, xdot0
        return self

    @property
    def A(self) -> np.ndarray:
        """(2 nq, 2 nq) state matrix"""
        return self[0]

    @property
    def B(self) -> np.ndarray:
        """(2 nq, r) input matrix (per N m of joint torque)"""
        return self[1]

    @property
    def C(self) -> np.ndarray:
        """(outputs, 2 nq) output matrix"""
        return self[2]

    @property
    def D(self) -> np.ndarray:
        """(outputs, r) feedthrough (zero)"""
        return self[3]

    def to_control(self) -> Any:
        """``control.ss(A, B, C, D)`` with state, input and output names (needs python-control)."""
        try:
            import control
        except ImportError:
            raise ImportError(
                "to_control() needs python-control: pip install control (or the 'control' extra)"
            ) from None
        return control.ss(*self, states=self.states, inputs=self.inputs, outputs=self.outputs)


def _vector(v: ArrayLike, n: int, what: str) -> np.ndarray:
    a = np.asarray(v, dtype=float).ravel()
    if a.size == 1:
        a = np.full(n, float(a[0]))
    if a.size != n:
        raise ValueError(f"{what}: expected {n} values (or one for all), got {a.size}")
    return a


def linearize(
    arm: Arm, q0: ArrayLike = 0.0, qd0: ArrayLike = 0.0, u0: ArrayLike = 0.0, output: str = "state"
) -> LinearModel:
    """The linearization of ``arm`` about ``q0, qd0`` (``nq`` values each, or one number for all) and
    the joint torques ``u0`` (``r`` values, N m).

    ``output``: ``"state"`` (``C = I``, ``y = x``), ``"chord"`` (the chord angles ``r_i``, rad) or
    ``"ee"`` (end-effector position ``x, y``, m).  Returns a ``LinearModel``: ``A, B, C, D =
    linearize(arm, q0)``; ``D`` is zero.

    The derivatives are fourth-order central differences, ``(8 (f(x+h) - f(x-h)) - (f(x+2h) -
    f(x-2h))) / 12 h`` with ``h_j = 3e-5 max(1, |x_j|)`` for the state (the torques enter affinely:
    ``h = max(1, |u_j|)`` N m, exact).  The higher modes of a link with a heavy
    tip body (normalized to ``phi(L) = 1``) bend far more inside the link than at its tip, which
    makes the dynamics strongly nonlinear in their modal coordinates; this stencil keeps the error
    near 1e-9 of the largest entry there (second-order differences: 1e-6), checked against CasADi's
    automatic differentiation of the generated model.
    """
    if output not in OUTPUTS:
        raise ValueError(f"output: must be one of {', '.join(OUTPUTS)}, got {output!r}")
    model = NumericModel(arm)
    nq, r = arm.nq, arm.r
    nx = 2 * nq
    x0 = np.concatenate([_vector(q0, nq, "q0"), _vector(qd0, nq, "qd0")])
    u0 = _vector(u0, r, "u0")
    z0 = np.concatenate([x0, u0])
    h = 3e-5 * np.maximum(1.0, np.abs(z0))
    # x' is affine in u (M^-1 B u): any step is exact there, and a large one keeps the solve's
    # rounding (eps cond(M) |x'|, with cond(M) up to 1e5 or more) small against the difference
    h[nx:] = np.maximum(1.0, np.abs(u0))
    E = np.diag(h)
    # one batched evaluation: the point, then +h, -h, +2h, -2h along every coordinate
    Z = np.vstack([z0, z0 + E, z0 - E, z0 + 2 * E, z0 - 2 * E])
    X, U = Z[:, :nx], Z[:, nx:]
    qdd = model.forward_dynamics(X[:, :nq], X[:, nq:], U)
    F = np.hstack([X[:, nq:], qdd])
    n = nx + r
    P1, M1, P2, M2 = (F[1 + k * n : 1 + (k + 1) * n] for k in range(4))
    J = ((8 * (P1 - M1) - (P2 - M2)) / (12 * h[:, None])).T  # (nx, nx + r)
    A, B = J[:, :nx], J[:, nx:]
    if output == "state":
        C, outs = np.eye(nx), state_names(arm.modes)
    elif output == "chord":
        Cq = np.zeros((r, nq))
        Cq[:, :r] = np.eye(r)
        Cq += model.W()  # r = theta + W Lambda is linear in q
        C, outs = np.hstack([Cq, np.zeros((r, nq))]), [f"r_{i + 1}" for i in range(r)]
    else:
        hq = h[:nq]
        Dq = np.diag(hq)
        Q = x0[:nq] + np.vstack([Dq, -Dq, 2 * Dq, -2 * Dq])
        ee, _ = model.end_effector(Q, np.zeros_like(Q))
        P1, M1, P2, M2 = (ee[k * nq : (k + 1) * nq] for k in range(4))
        Jq = ((8 * (P1 - M1) - (P2 - M2)) / (12 * hq[:, None])).T
        C, outs = np.hstack([Jq, np.zeros((2, nq))]), ["ee_x", "ee_y"]
    D = np.zeros((C.shape[0], r))
    return LinearModel(A, B, C, D, state_names(arm.modes), input_names(r), outs, x0, u0, F[0])
