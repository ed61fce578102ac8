"""Stability facts of an arm that runs are checked against: the fastest mode, RK4's bound, and the
one line a failed integration prints (where, which coordinates, the step against the fastest mode)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .arm import Arm
from .linearize import state_names
from .numeric import numeric_model

__all__ = [
    "RANGE_RULE",
    "RK4_MARGIN",
    "blowup_message",
    "fastest_linear_rate",
    "range_violation",
    "state_names",
    "tip_deflections",
]

# The one rule for "the model left its range", for every integrator, backend and command: a state
# that is not finite, or a link whose tip deflection exceeds its length. The assumed-mode model is a
# small-deflection model (its accuracy already fades past ~10% of the link length, which runs note);
# a deflection as large as the link itself is outside anything it describes.
RANGE_RULE = "a non-finite state, or a tip deflection larger than its link"

# RK4's stability region reaches |h s| = 2.785 on the negative real axis and 2.828 on the imaginary
# axis; 2.5 leaves a margin for the nonlinear terms (the same bound the closed loop uses).
RK4_MARGIN = 2.5


def fastest_linear_rate(arm: Arm, q0: ArrayLike | None = None) -> float:
    """The largest |s| (rad/s) of the arm linearized at ``q0`` at rest: ``M s^2 + D s + K``.

    ``D`` is the derivative of the bias at rest (joint damping and the Rayleigh modal damping; the
    centrifugal terms are quadratic and drop out of the central difference).  ``K`` is the numeric
    model's structural stiffness ``Kq``.  This is the rate the step checks bound ``dt`` by; the
    planner's ``plan.analysis.fastest_rate_at_equilibria`` is another quantity (the eigenvalues of
    the generated state derivative linearised at static equilibria, holding torque included).
    """
    model = numeric_model(arm)
    n = model.nq
    q = np.zeros(n) if q0 is None else np.asarray(q0, float).copy()
    M = model.mass_matrix(q)[0]
    K = model.Kq
    eps = 1e-6
    # the 2 n bias evaluations of the central differences in one batched call (rows +eps e_k, then -eps e_k)
    E = eps * np.eye(n)
    F = model.terms(np.tile(q, (2 * n, 1)), np.vstack([E, -E]))[1]
    D = ((F[:n] - F[n:]) / (2 * eps)).T
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-np.linalg.solve(M, K), -np.linalg.solve(M, D)]])
    with np.errstate(all="ignore"):
        s = np.linalg.eigvals(A)  # LAPACK's geev, as scipy.linalg.eigvals (no scipy import on a run's path)
    s = s[np.isfinite(s)]
    return float(np.abs(s).max()) if s.size else 0.0


def tip_deflections(arm: Arm, q: ArrayLike) -> np.ndarray:
    """``w_i(L_i) = sum_j phi_ij(L_i) lam_ij`` per link (N, r): the tip deflection in the link frame."""
    return np.atleast_2d(q) @ arm.tip_matrix().T


def range_violation(arm: Arm, q: ArrayLike, t: ArrayLike | None = None) -> tuple[int, str] | None:
    """The first sample of ``q`` (N, nq) outside the model's range (``RANGE_RULE``), as
    ``(index, why)``, or ``None``. ``t`` (N,) puts the time into ``why``."""
    q = np.atleast_2d(np.asarray(q, float))
    L = np.array([lk.length for lk in arm.links])
    with np.errstate(invalid="ignore"):
        defl = np.abs(tip_deflections(arm, np.where(np.isfinite(q), q, 0.0)))
        bad = ~np.all(np.isfinite(q), axis=1) | np.any(defl > L, axis=1)
    if not bad.any():
        return None
    k = int(np.argmax(bad))
    at = f" at t = {float(np.ravel(t)[k]):.6g} s" if t is not None else ""
    if not np.all(np.isfinite(q[k])):
        return k, f"the state became non-finite{at}"
    i = int(np.argmax(defl[k] / L))
    return k, (
        f"link {i + 1}'s tip deflection {defl[k, i]:.3g} m exceeds its length {L[i]:g} m{at} (outside "
        "the small-deflection model)"
    )


def blowup_message(
    arm: Arm,
    what: str,
    t_fail: float,
    dt: float,
    method: str,
    t_out: ArrayLike | None = None,
    X: np.ndarray | None = None,
) -> str:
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
                coords = "; largest before the failure: " + ", ".join(f"{names[i]} = {last[i]:.3g}" for i in order)
    msg = f"the integration blew up at t = {t_fail:.6g} s ({what}{coords})"
    if method == "rk4":
        try:
            rate = fastest_linear_rate(arm)
        # the message must not fail: the rate is a hint only (a singular mass matrix or a non-finite
        # linearization: LinAlgError is a ValueError; FloatingPointError, ZeroDivisionError, OverflowError)
        except (ValueError, ArithmeticError):
            rate = None
        if rate is not None and rate * dt < 1.0:
            msg += (
                f"; dt = {dt:g} s is well within RK4's stability for the fastest mode at rest "
                f"(|s| = {rate:.4g} rad/s, |s| dt = {rate * dt:.3g}, the bound is 2.8), so most likely the "
                "motion itself leaves the range of the model (large deflections or speeds: check the input "
                'torques and the initial state); integrator = "adaptive" shows whether the step matters'
            )
        else:
            if rate is not None:
                msg += (
                    f"; dt = {dt:g} s against the fastest mode's |s| = {rate:.4g} rad/s "
                    f"(|s| dt = {rate * dt:.3g}; RK4 needs well below 2.8)"
                )
            msg += '; try a smaller simulation.dt or integrator = "adaptive"'
    else:
        msg += "; the motion leaves the model's range (check the input torques and initial state)"
    return msg
