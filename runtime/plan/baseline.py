"""The rigid baseline: the rest-to-rest quintic of the joint angles with its rigid inverse-dynamics
torques, what a planner that ignores the links' flexibility would command."""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["quintic_min_duration"]


def quintic_min_duration(arm: Any, initial: Any, final: Any, torque_limit: Any, samples: int = 2001) -> float:
    """The shortest duration whose rigid inverse-dynamics quintic keeps ``|tau_j| <= torque_limit_j``.

    With gravity off the rigid torques of ``x(t / T)`` scale exactly: ``tau = M(q) x'' / T^2 + C(q, q')
    / T^2``, so ``max |tau_j|`` at ``T`` is that at ``T = 1`` over ``T^2`` and the answer is closed-form;
    with gravity it is found by bisection (the peak torque then is monotone in ``T`` only piecewise,
    so the bisection runs on a fine scan's first feasible bracket)."""
    from ..backends.compiled import CompiledModel
    from ..model.paths import RestToRest

    cm = CompiledModel(arm)
    s = np.linspace(0.0, 1.0, samples)

    def peak(T):
        path = RestToRest(initial, final, T, 5)
        tt = s * T
        return np.max(np.abs(cm.rigid_inverse_dynamics(path(tt), path(tt, 1), path(tt, 2))) / torque_limit)

    if not arm.gravity:
        return float(np.sqrt(peak(1.0)))
    Ts = np.geomspace(1e-2, 1e2, 400)
    ok = np.array([peak(T) <= 1.0 for T in Ts])
    if not ok.any():
        return float("inf")
    k = int(np.argmax(ok))
    if k == 0:
        return float(Ts[0])
    lo, hi = Ts[k - 1], Ts[k]
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if peak(mid) <= 1.0 else (mid, hi)
    return float(hi)
