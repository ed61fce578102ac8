"""The equations of motion as a plain function, for your own integrators and controllers.

``f = rhs(arm)`` gives ``f(t, x, u) -> x'`` with ``x = [q; qd]`` (2 nq) and ``u`` the joint torques
(``r`` values, N m) or a state-feedback policy ``u(t, x)``: ready for ``scipy.integrate.solve_ivp``
(``solve_ivp(f, (0, T), x0, args=(policy,))``).  ``simulate_policy(arm, policy, ...)`` runs such a
closed loop with the project's own integrators and returns a ``SimulationResult``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from ..backends.select import select
from ..model.deprecated import renamed_keyword
from ..model.numeric import NumericModel
from .simulate import SimulationResult, _initial_state, _result, integrate, output_times

if TYPE_CHECKING:
    from ..model.arm import Arm

__all__ = ["Rhs", "rhs", "simulate_policy"]


# a joint torque: None (none), r values, or a state-feedback policy u(t, x) returning them
Torque = Callable[[float, np.ndarray], ArrayLike] | ArrayLike | None


class Rhs:
    """``f(t, x, u=None) -> x'`` of one arm on one backend (what ``rhs`` returns); ``nq``, ``r``,
    ``backend`` and ``policy_torque(t, x, u)`` (the torque ``u`` stands for at ``(t, x)``)."""

    def __init__(self, forward_dynamics: Callable[..., Any], nq: int, r: int, backend: str):
        self._fd = forward_dynamics
        self.nq, self.r, self.backend = nq, r, backend

    def policy_torque(self, t: float, x: np.ndarray, u: Torque) -> np.ndarray:
        if u is None:
            return np.zeros(self.r)
        v = u(t, x) if callable(u) else u
        v = np.asarray(v, dtype=float).ravel()
        if v.size != self.r:
            raise ValueError(f"u: expected {self.r} joint torques, got {v.size}")
        return v

    def __call__(self, t: float, x: ArrayLike, u: Torque = None) -> np.ndarray:
        nq = self.nq
        x = np.asarray(x, dtype=float)
        if x.shape != (2 * nq,):
            raise ValueError(f"x: expected the state [q; qd] of {2 * nq} values, got shape {x.shape}")
        qdd = self._fd(x[:nq], x[nq:], self.policy_torque(t, x, u))[0]
        return np.concatenate([x[nq:], qdd])


def rhs(arm: Arm, backend: str = "auto") -> Rhs:
    """``f(t, x, u=None) -> x'`` (2 nq,) of ``arm`` on ``backend`` (``"auto"``, ``"c"``, ``"numeric"``).

    ``u``: ``None`` (no torque), an array of ``r`` torques (N m), or a callable ``u(t, x)`` returning
    one.  The function carries ``f.nq``, ``f.r``, ``f.backend`` and ``f.policy_torque(t, x, u)``.
    """
    sel = select(arm, backend)
    fd = sel.compiled.forward_dynamics if sel.compiled is not None else NumericModel(arm).forward_dynamics
    return Rhs(fd, arm.nq, arm.r, sel.name)


def simulate_policy(
    arm: Arm,
    policy: Callable[[float, np.ndarray], ArrayLike],
    t_final: float,
    q0: ArrayLike | None = None,
    qd0: ArrayLike | None = None,
    method: str = "rk4",
    dt: float = 1e-3,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    output_dt: float | None = None,
    backend: str = "auto",
    on_progress: Callable[[float], None] | None = None,
    *,
    progress: Callable[[float], None] | None = None,
) -> SimulationResult:
    """Simulate ``arm`` under the state feedback ``tau = policy(t, x)`` (``x = [q; qd]``).

    The policy is evaluated at every integrator stage; ``tau`` in the result is the policy at the
    sampled states.  ``method``: ``"rk4"`` (step ``dt``) or ``"adaptive"`` (DOP853, ``rtol``/``atol``).
    ``on_progress(fraction)`` is called as the run advances; ``progress=`` is its old name
    (deprecated: a DeprecationWarning, removed in the next release).
    """
    on_progress = renamed_keyword("simulate_policy", "progress", "on_progress", progress, on_progress)
    f = rhs(arm, backend)
    t_out = output_times(t_final, dt, output_dt)
    start = time.perf_counter()
    X, steps = integrate(
        lambda t, y: f(t, y, policy),
        _initial_state(arm.nq, q0, qd0),
        t_final,
        t_out,
        method,
        dt,
        rtol,
        atol,
        (),
        on_progress,
    )
    tau = np.array([f.policy_torque(t, x, policy) for t, x in zip(t_out, X)])
    return _result(NumericModel(arm), t_out, X, tau, steps, time.perf_counter() - start)
