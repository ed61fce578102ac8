"""The warm start: where ipopt begins.

The torques of the rigid inverse-dynamics quintic (``plan.baseline``) of the guessed duration, or for
minimum time on Radau the solution of the same problem by RK4 shooting when that is cheap; the knot
(and collocation) states are the flexible arm's own response to those torques, so the guess has no
continuity defects, only the end conditions are violated.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from typing import Any, cast

import numpy as np

from .problem import RK4_MAX_SUBSTEPS, Discretisation, Plan, PlanSpec

__all__ = ["initial_guess", "start_duration"]


def start_duration(
    arm: Any,
    spec: PlanSpec,
    disc: Discretisation,
    minimum_time: bool,
    solve: Callable[[PlanSpec], Plan],
    say: Callable[[str], None],
) -> tuple[float, Plan | None]:
    """``(T0, warm)``: the duration the guess is built for, and the RK4 plan it starts from (or None).

    For minimum time, the shorter of the guess and the shortest quintic within the torque limits (the
    minimum-time valley is flat: started from a long guess, ipopt can stop in a local minimum slower
    than that quintic).  ``solve(spec)`` plans ``spec`` (used for the RK4 start)."""
    from .baseline import quintic_min_duration

    T0 = spec.duration
    if minimum_time:
        try:
            tq = quintic_min_duration(arm, spec.initial, spec.final, spec.torque_limit)
            T0 = float(np.clip(min(T0, tq), spec.min_duration, spec.max_duration))
        except (ValueError, FloatingPointError):
            pass
    # Minimum time on Radau: started from the quintic, L-BFGS's path to the optimum depends on
    # rounding (the same problem converged on one CPU and ran out of iterations on another). When RK4
    # shooting of the same problem is cheap, its solution (a feasible point of a transcription of the
    # same dynamics) is the start instead, and Radau only refines it.
    warm = None
    if disc.method == "radau" and minimum_time and spec.substeps is None and disc.N * disc.m <= RK4_MAX_SUBSTEPS:
        say("minimum time on Radau: first RK4 shooting of the same problem, as the start")
        # the RK4 start integrates the forward dynamics whatever the Radau problem collocates
        warm = solve(replace(cast(Any, spec), transcription="rk4", hessian="auto", dynamics="forward"))
        if warm.success:
            T0 = float(warm.duration)
        else:
            say(f"the RK4 start did not converge ({warm.status}): Radau starts from the quintic")
            warm = None
    return T0, warm


def initial_guess(
    arm: Any,
    spec: PlanSpec,
    disc: Discretisation,
    T0: float,
    warm: Plan | None,
    interval: Any,
    x0: np.ndarray,
    lim: np.ndarray,
    Sx: np.ndarray | None,
    minimum_time: bool,
) -> list:
    """The start point's blocks in the order of the decision variables ``X, U[, T][, Z]``.

    ``interval`` is the RK4 transcription's interval function (integrates the knots' guess by the same
    sub-steps); with Radau the C loop integrates the plant at a stable RK4 step instead, sampled at the
    knots and the collocation points (``Sx`` scales the collocation states)."""
    from ..backends.compiled import CompiledModel
    from ..model.paths import RestToRest

    nq, r, nx = arm.nq, arm.r, 2 * arm.nq
    N, K, d, omega = disc.N, disc.K, disc.d, disc.omega
    tk = np.linspace(0, T0, N + 1)
    path = RestToRest(spec.initial, spec.final, T0, 5)
    cm = CompiledModel(arm)
    tau_guess = warm.tau if warm is not None else cm.rigid_inverse_dynamics(path(tk), path(tk, 1), path(tk, 2))
    Ug = np.clip(tau_guess.T, -lim, lim)
    Xg = np.zeros((nx, N + 1))
    Xg[:, 0] = x0
    Zg = None
    if disc.method == "rk4":
        for k in range(N):
            Xg[:, k + 1] = np.array(interval(Xg[:, k], Ug[:, k], Ug[:, k + 1], T0 / N))[:, -1]
    else:
        from .radau import collocation_times

        tc = collocation_times(N, K, d, T0)
        m_fine = max(1, math.ceil(omega * T0 / N / 0.25)) if omega > 0 else 1
        table = {"type": "table", "t": tk.tolist(), "tau": Ug.T.tolist()}
        tall = np.unique(np.concatenate([tk, tc]))
        try:
            Xall, _, _ = cm.simulate(table, T0, tall, x0, "rk4", T0 / (N * m_fine))
        except FloatingPointError:
            Xall = np.full((tall.size, nx), np.nan)
        Xg = np.array([Xall[np.searchsorted(tall, t)] for t in tk]).T
        Zg = np.array([Xall[np.searchsorted(tall, t)] for t in tc]).T
        if not np.all(np.isfinite(Zg)):
            Zg = np.zeros((nx, tc.size))
            Zg[:r] = path(tc).T
            Zg[nq : nq + r] = path(tc, 1).T
    if not np.all(np.isfinite(Xg)):  # the guess diverged: fall back to the rigid path, modes at rest
        Xg[:] = 0.0
        Xg[:r] = path(tk).T
        Xg[nq : nq + r] = path(tk, 1).T
    w0 = [Xg.ravel(order="F"), Ug.ravel(order="F")]
    if minimum_time:
        w0.append([T0])
    if Zg is not None:
        assert Sx is not None  # collocation states come with their scale
        w0.append((Zg * Sx[:, None]).ravel(order="F"))
    return w0
