"""What the planner needs to know of the arm before it transcribes: its static equilibria, the state
matrix there and the fastest rate of the linearised dynamics (which sizes the RK4 sub-steps and the
Radau elements).

All three are taken from the generated CasADi model (``state_derivative``, ``forward_dynamics``) with
the arm's parameters folded in, gravity and the holding torque included: the planner's own dynamics.
``model.stability.fastest_linear_rate`` is a different quantity (the numeric ``M s^2 + D s + K`` at one
configuration, for the simulator's step check); the two are not interchangeable.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..model.parameters import parameter_vector

__all__ = ["fastest_rate_at_equilibria", "model_name", "state_matrix", "static_equilibrium"]


def model_name(arm: Any) -> str:
    """The generated model's name for ``arm`` (its topology: modes per link, gravity, stiffening)."""
    return arm.topology().name


def static_equilibrium(arm: Any, angles: Any) -> tuple:
    """``(q, tau)``: the flexible arm at rest at relative joint ``angles`` (modal sag and holding torque).

    Newton on ``qdd(q, 0, tau) = 0`` in the unknowns ``lam, tau``; with gravity off it is ``(0, 0)``."""
    import casadi as ca

    nq, r = arm.nq, arm.r
    q = np.concatenate([np.asarray(angles, float), np.zeros(nq - r)])
    tau = np.zeros(r)
    if not arm.gravity:
        return q, tau
    from ..backends.casadi_backend import casadi_functions

    fd = casadi_functions(model_name(arm))["forward_dynamics"]
    z = ca.SX.sym("z", nq)
    qq = ca.vertcat(ca.DM(q[:r]), z[: nq - r])
    res = fd(qq, ca.DM.zeros(nq), z[nq - r :], parameter_vector(arm))
    newton = ca.Function("eq", [z], [res, ca.jacobian(res, z)])
    zk = np.zeros(nq)
    for _ in range(50):
        g, J = (np.array(a) for a in newton(zk))
        step = np.linalg.solve(J, g.ravel())
        zk = zk - step
        if np.max(np.abs(step)) < 1e-13 * (1 + np.max(np.abs(zk))):
            break
    q[r:] = zk[: nq - r]
    return q, zk[nq - r :]


def state_matrix(arm: Any, q: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """The state derivative's Jacobian at rest at ``(q, tau)``."""
    import casadi as ca

    from ..backends.casadi_backend import casadi_functions

    f = casadi_functions(model_name(arm))["state_derivative"]
    x, u = ca.SX.sym("x", 2 * arm.nq), ca.SX.sym("u", arm.r)
    A = ca.Function("A", [x, u], [ca.jacobian(f(x, u, parameter_vector(arm)), x)])
    return np.array(A(np.concatenate([q, np.zeros(arm.nq)]), tau))


def fastest_rate_at_equilibria(arm: Any, equilibria: Any) -> float:
    """``max |eig|`` (rad/s) of the full state derivative linearised at rest at each ``(q, tau)`` of
    ``equilibria`` (static equilibria: modal sag and holding torque), the largest over all of them."""
    import casadi as ca

    from ..backends.casadi_backend import casadi_functions

    f = casadi_functions(model_name(arm))["state_derivative"]
    nx = 2 * arm.nq
    x, u = ca.SX.sym("x", nx), ca.SX.sym("u", arm.r)
    A = ca.Function("A", [x, u], [ca.jacobian(f(x, u, parameter_vector(arm)), x)])
    out = 0.0
    for q, tau in equilibria:
        ev = np.linalg.eigvals(np.array(A(np.concatenate([q, np.zeros(arm.nq)]), tau)))
        out = max(out, float(np.max(np.abs(ev))))
    return out
