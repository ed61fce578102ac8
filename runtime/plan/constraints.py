"""The NLP's constraints, objective and variable bounds, for either transcription.

The dynamics' own equations (RK4 continuity, Radau continuity and collocation equations) are built by
``plan.solve`` from ``plan.shooting`` / ``plan.radau``; this module adds what the scenario asks of the
motion: the torque-rate limit between knots, the tip-deflection and end-effector bounds at every
sub-step or collocation state, the effort or minimum-time objective, and the bounds that fix the start
and the rest at the end.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..model.limits import InputError
from .problem import PlanSpec

__all__ = ["Bounds", "Constraints", "add_path_constraints", "objective", "variable_bounds"]


@dataclass
class Constraints:
    """``g(w)`` with its bounds ``lbg <= g <= ubg``, collected row block by row block."""

    g: list = field(default_factory=list)
    lbg: list = field(default_factory=list)
    ubg: list = field(default_factory=list)

    def add(self, ca: Any, expr: Any, lo: Any, hi: Any) -> None:
        """Append ``lo <= vec(expr) <= hi`` (scalar bounds broadcast to every row)."""
        expr = ca.vec(expr)
        self.g.append(expr)
        n = expr.shape[0]
        self.lbg.append(np.broadcast_to(lo, (n,)) if np.ndim(lo) == 0 else np.asarray(lo, float))
        self.ubg.append(np.broadcast_to(hi, (n,)) if np.ndim(hi) == 0 else np.asarray(hi, float))


def add_path_constraints(
    ca: Any, con: Constraints, spec: PlanSpec, arm: Any, fns: dict, p: Any, XS: Any, U: Any, Hk: Any
) -> None:
    """The scenario's bounds on the motion: ``|tau_j(k+1) - tau_j(k)| / H <= torque_rate_limit_j``,
    ``|w_i| <= deflection_limit_i`` and the end effector within ``end_effector_path_tolerance`` of its
    rigid shadow, the last two at every state of ``XS`` (``nx x npath``)."""
    nq, N = arm.nq, spec.intervals
    npath = XS.shape[1]
    if spec.torque_rate_limit is not None:
        rl = np.repeat(spec.torque_rate_limit[:, None], N, axis=1).ravel(order="F")
        con.add(ca, (U[:, 1:] - U[:, :-1]) / Hk, -rl, rl)
    W = arm.tip_matrix()
    if spec.deflection_limit is not None:
        dl = np.tile(spec.deflection_limit, npath)
        con.add(ca, ca.mtimes(ca.DM(W), XS[:nq, :]), -dl, dl)
    if spec.end_effector_path_tolerance is not None:
        ee = fns["end_effector"].map(npath)(XS[:nq, :], XS[nq:, :], ca.repmat(p, 1, npath))[:2, :]
        sh = fns["shadow"].map(npath)(XS[:nq, :], XS[nq:, :], ca.repmat(p, 1, npath))
        con.add(ca, ca.sum1((ee - sh) ** 2), -np.inf, spec.end_effector_path_tolerance**2)


def objective(ca: Any, spec: PlanSpec, U: Any, Hk: Any, Tvar: Any) -> Any:
    """``int |tau|^2 dt`` (exact for the linear pieces), or with ``Tvar`` the duration plus the
    regularising normalised effort."""
    Ua, Ub = U[:, :-1], U[:, 1:]
    effort = ca.sum2(ca.sum1(Ua**2 + Ua * Ub + Ub**2)) * Hk / 3  # exact for linear pieces
    if Tvar is None:
        return effort
    # minimum time, regularised by the normalised effort int sum (tau_j / limit_j)^2 dt <= r T:
    # time-optimal controls are bang-bang with singular arcs, which leaves ipopt a flat valley;
    # the weight moves the optimum's duration by at most time_effort_weight * r (relative)
    Ua_n, Ub_n = Ua / spec.torque_limit, Ub / spec.torque_limit
    return Tvar + spec.time_effort_weight * ca.sum2(ca.sum1(Ua_n**2 + Ua_n * Ub_n + Ub_n**2)) * Hk / 3


@dataclass
class Bounds:
    """The decision variables' bounds in the order ``X, U[, T][, Z]`` (each block flattened column
    by column), the fixed start state ``x0`` and the torque limits per knot ``lim`` (``r x N + 1``)."""

    lbw: list
    ubw: list
    x0: np.ndarray
    lim: np.ndarray


def variable_bounds(
    spec: PlanSpec, nq: int, r: int, q0: np.ndarray, q1: np.ndarray, tau1: np.ndarray, minimum_time: bool
) -> Bounds:
    """x0 fixed, joints and rates at the end fixed, torques within the limits, the duration within
    ``[min_duration, max_duration]``; a holding torque at ``final`` beyond the limit is an
    ``InputError``."""
    N, nx = spec.intervals, 2 * nq
    lbX = -np.inf * np.ones((nx, N + 1))
    ubX = np.inf * np.ones((nx, N + 1))
    x0 = np.concatenate([q0, np.zeros(nq)])
    lbX[:, 0] = ubX[:, 0] = x0
    # at rest at the end: the static equilibrium at ``final`` (modal sag, zero rates, holding torque),
    # as bounds; equivalent to qd = 0, qdd = 0 there and better conditioned than qdd(x, u) = 0
    lbX[:nq, N] = ubX[:nq, N] = q1
    lbX[nq:, N] = ubX[nq:, N] = 0.0
    lim = np.repeat(spec.torque_limit[:, None], N + 1, axis=1)
    if np.any(np.abs(tau1) > spec.torque_limit):
        raise InputError(f"optimize.torque_limit: below the holding torque {np.round(tau1, 6).tolist()} at final")
    lbU, ubU = -lim.copy(), lim.copy()
    lbU[:, N] = ubU[:, N] = tau1
    lbw = [lbX.ravel(order="F"), lbU.ravel(order="F")]
    ubw = [ubX.ravel(order="F"), ubU.ravel(order="F")]
    if minimum_time:
        lbw.append(np.array([spec.min_duration], float))
        ubw.append(np.array([spec.max_duration], float))
    return Bounds(lbw, ubw, x0, lim)
