"""Stability facts of an arm that runs are checked against: the fastest mode, RK4's bound, and the
one line a failed integration prints (where, which coordinates, the step against the fastest mode)."""
from __future__ import annotations

import numpy as np

from .linearize import state_names
from .numeric import NumericModel

__all__ = ["RK4_MARGIN", "fastest_rate", "blowup_message", "state_names"]

# RK4's stability region reaches |h s| = 2.785 on the negative real axis and 2.828 on the imaginary
# axis; 2.5 leaves a margin for the nonlinear terms (the same bound the closed loop uses).
RK4_MARGIN = 2.5


def fastest_rate(arm, q0=None) -> float:
    """The largest |s| (rad/s) of the arm linearized at ``q0`` at rest: ``M s^2 + D s + K``.

    ``D`` is the derivative of the bias at rest (joint damping and the Rayleigh modal damping; the
    centrifugal terms are quadratic and drop out of the central difference).
    """
    from scipy.linalg import eigvals

    model = NumericModel(arm)
    n = model.nq
    q = np.zeros(n) if q0 is None else np.asarray(q0, float).copy()
    M = model.mass_matrix(q)[0]
    K = model.Kq
    eps = 1e-6
    D = np.stack([(model.terms(q, eps * e)[1][0] - model.terms(q, -eps * e)[1][0]) / (2 * eps)
                  for e in np.eye(n)], axis=1)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-np.linalg.solve(M, K), -np.linalg.solve(M, D)]])
    with np.errstate(all="ignore"):
        s = eigvals(A)
    s = s[np.isfinite(s)]
    return float(np.abs(s).max()) if s.size else 0.0


def blowup_message(arm, what: str, t_fail: float, dt: float, method: str, t_out=None, X=None) -> str:
    """The one line for an integration that blew up."""
    names = state_names(arm.modes)
    coords = ""
    if X is not None and t_out is not None:
        good = np.nonzero(np.asarray(t_out) < t_fail)[0]
        if good.size:
            last = X[good[-1]]
            bad = ~np.isfinite(last)
            if bad.any():
                coords = f"; non-finite: {', '.join(n for n, b in zip(names, bad) if b)}"
            else:
                order = np.argsort(-np.abs(last))[:3]
                coords = "; largest before the failure: " + ", ".join(
                    f"{names[i]} = {last[i]:.3g}" for i in order)
    msg = f"the integration blew up at t = {t_fail:.6g} s ({what}{coords})"
    if method == "rk4":
        try:
            rate = fastest_rate(arm)
        except Exception:  # the message must not fail: the rate is a hint only
            rate = None
        if rate is not None and rate * dt < 1.0:
            msg += (f"; dt = {dt:g} s is well within RK4's stability for the fastest mode at rest "
                    f"(|s| = {rate:.4g} rad/s, |s| dt = {rate * dt:.3g}, the bound is 2.8), so most likely the "
                    "motion itself leaves the range of the model (large deflections or speeds: check the input "
                    'torques and the initial state); integrator = "adaptive" shows whether the step matters')
        else:
            if rate is not None:
                msg += (f"; dt = {dt:g} s against the fastest mode's |s| = {rate:.4g} rad/s "
                        f"(|s| dt = {rate * dt:.3g}; RK4 needs well below 2.8)")
            msg += '; try a smaller simulation.dt or integrator = "adaptive"'
    else:
        msg += "; the motion leaves the model's range (check the input torques and initial state)"
    return msg
