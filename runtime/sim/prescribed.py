"""Prescribed joint motion: one joint follows a given angle exactly, the rest of the arm moves freely.

``[input] type = "prescribed_motion"``, ``joint = i`` and a profile:

- ``profile = "spin_up"`` with ``omega`` (rad/s) and ``ramp_time`` T (s), the spin-up manoeuvre of
  Kane, Ryan and Banerjee (1987):
  ``theta(t) = (omega/T) [t^2/2 + (T/2pi)^2 (cos(2 pi t/T) - 1)]`` for ``t <= T``, then
  ``omega (t - T/2)`` (velocity and acceleration continuous at ``T``).
- ``profile = "table"`` with ``t = [...]`` and ``angle = [...]``: a C2 cubic spline through the
  samples with zero rate at both ends, held at the last angle after the last sample.

The other joints are free, or driven by an optional ``[input.others]`` table: any open-loop input
(``bang_bang``, ``table``, ``zero``) for all ``r`` joints, whose driven-joint entry is ignored.

The driven relative angle ``q_i`` is removed from the state: with ``M q'' + F + K q = [tau; 0]``
split into the driven row/column ``d`` and the rest ``f``, the remaining coordinates obey

    M_ff q_f'' = [tau_o; 0]_f - F_f - (K q)_f - M_fd theta_i''(t)     (tau_o: the other joints' inputs)

and the driven joint's torque is the removed row, ``tau_i = M_d. q'' + F_d + (K q)_d``.

A run stops, and says so, when the model leaves its range: a state that is not finite, or a link
tip deflection larger than the link (the assumed-mode model's small-deflection premise is gone).
Nothing non-finite is written: the result ends at the last good output sample.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from ..model.stability import range_violation, tip_deflections
from .simulate import SimulationResult, TorqueFunction, integrate, output_times

if TYPE_CHECKING:
    from ..backends.compiled import CompiledModel
    from ..model.arm import Arm
    from ..model.numeric import NumericModel

__all__ = ["Diverged", "PrescribedResult", "SpinUp", "TableProfile", "profile_of", "run_prescribed", "tip_deflections"]


class Diverged(FloatingPointError):
    """The model left its range at ``t`` (see the module docstring)."""

    def __init__(self, t: float, why: str):
        super().__init__(f"the run diverged at t = {t:.6g} s: {why}")
        self.t = t
        self.why = why


@dataclass
class SpinUp:
    omega: float
    ramp_time: float

    def __call__(self, t: ArrayLike, derivative: int = 0) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        W, T = self.omega, self.ramp_time
        k = 2.0 * math.pi / T
        ramp = t <= T
        if derivative == 0:
            a = (W / T) * (t**2 / 2 + (1.0 / k) ** 2 * (np.cos(k * t) - 1.0))
            b = W * (t - T / 2)
        elif derivative == 1:
            a = (W / T) * (t - np.sin(k * t) / k)
            b = np.full_like(t, W)
        elif derivative == 2:
            a = (W / T) * (1.0 - np.cos(k * t))
            b = np.zeros_like(t)
        else:
            raise ValueError("derivative must be 0, 1 or 2")
        return np.where(ramp, a, b)

    @property
    def breakpoints(self) -> list[float]:
        return [self.ramp_time]


class TableProfile:
    """C2 cubic spline through ``(t, angle)``, zero rate at the ends, held after the last sample."""

    def __init__(self, t: ArrayLike, angle: ArrayLike):
        from scipy.interpolate import CubicSpline

        self.t = np.asarray(t, float)
        self.angle = np.asarray(angle, float)
        self.spline = CubicSpline(self.t, self.angle, bc_type="clamped")

    def __call__(self, t: ArrayLike, derivative: int = 0) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        tc = np.clip(t, self.t[0], self.t[-1])
        v = self.spline(tc, derivative)
        if derivative:
            v = np.where((t < self.t[0]) | (t > self.t[-1]), 0.0, v)
        return v

    @property
    def breakpoints(self) -> list[float]:
        return [float(self.t[-1])]


def profile_of(spec: dict[str, Any]) -> SpinUp | TableProfile:
    if spec["profile"] == "spin_up":
        return SpinUp(spec["omega"], spec["ramp_time"])
    return TableProfile(spec["t"], spec["angle"])


@dataclass
class PrescribedResult:
    result: SimulationResult  # full q, qd (driven joint included); tau: the driven joint's torque column
    joint: int
    diverged: bool = False
    t_diverged: float | None = None
    message: str = ""


def _reduced_rhs(model, joint: int, profile, Kq, others=None):
    nq, r = model.nq, model.r
    d = joint - 1
    free = np.array([k for k in range(nq) if k != d])
    nf = free.size

    def full(t, y):
        q = np.empty(nq)
        qd = np.empty(nq)
        q[free], qd[free] = y[:nf], y[nf:]
        q[d], qd[d] = float(profile(t)), float(profile(t, 1))
        return q, qd

    def accel(t, y):
        q, qd = full(t, y)
        M, F = model.terms(q, qd)
        M, F = M[0], F[0]
        a_d = float(profile(t, 2))
        rhs = -F[free] - Kq[free] @ q - M[free, d] * a_d
        if others is not None:  # B = [I; 0]: the other joints' torques on their own rows
            u = np.zeros(nq)
            u[:r] = others(t)[0]
            rhs = rhs + u[free]
        a_f = np.linalg.solve(M[np.ix_(free, free)], rhs)
        qdd = np.empty(nq)
        qdd[free], qdd[d] = a_f, a_d
        tau_d = M[d] @ qdd + F[d] + Kq[d] @ q
        return q, qd, qdd, tau_d

    return free, full, accel


def _tip_check(model, arm, q, t):
    bad = range_violation(arm, q)  # the one rule of runtime.model.stability
    if bad is not None:
        raise Diverged(t, bad[1])


def run_prescribed(
    model: NumericModel | CompiledModel,
    arm: Arm,
    spec: dict[str, Any],
    t_final: float,
    q0: ArrayLike | None = None,
    qd0: ArrayLike | None = None,
    method: str = "rk4",
    dt: float = 1e-3,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    output_dt: float | None = None,
    on_progress: Callable[[float], None] | None = None,
) -> PrescribedResult:
    """Simulate with joint ``spec['joint']`` following its profile exactly (module docstring).

    ``model``: a ``NumericModel`` or a ``CompiledModel`` (then ``M`` and ``F`` are evaluated in the
    generated C, the loop is this Python one).  ``q0, qd0`` are full states; the driven entries are
    replaced by the profile at ``t = 0``.
    """
    joint = int(spec["joint"])
    profile = profile_of(spec)
    Kq = np.asarray(model.Kq)
    others: TorqueFunction | None = None
    other_breaks: list[float] = []
    if spec.get("others") is not None and spec["others"]["type"] != "zero":
        from .simulate import open_loop_input

        others, other_breaks = open_loop_input(spec["others"], arm)
    free, _full, accel = _reduced_rhs(model, joint, profile, Kq, others)
    nq = model.nq
    q0 = np.zeros(nq) if q0 is None else np.asarray(q0, float)
    qd0 = np.zeros(nq) if qd0 is None else np.asarray(qd0, float)
    y0 = np.concatenate([q0[free], qd0[free]])

    def rhs(t, y):
        q, qd, qdd, _ = accel(t, y)
        _tip_check(model, arm, q, t)
        return np.concatenate([qd[free], qdd[free]])

    t_out = output_times(t_final, dt, output_dt)
    breaks = sorted({b for b in [*profile.breakpoints, *other_breaks] if 0 < b < t_final})
    start = time.perf_counter()
    diverged, t_div, msg = False, None, ""
    try:
        Y, steps = integrate(rhs, y0, t_final, t_out, method, dt, rtol, atol, breaks, on_progress)
    except FloatingPointError as exc:
        # stop cleanly: rerun up to the last output sample before the failure (nothing non-finite kept).
        # An adaptive step's trial stages can leave the range a little before the accepted solution does,
        # so a rerun that fails again backs off to before its own failure time.
        diverged, msg = True, str(exc)
        t_div = exc.t if isinstance(exc, Diverged) else _failure_time(msg, t_final)
        t_lim, all_out = t_div, t_out
        Y, steps, t_out = y0[None, :], 0, all_out[:1]
        for _ in range(10):
            keep = all_out[all_out < t_lim - 2 * dt]
            if keep.size < 2:
                break
            try:
                Y, steps = integrate(
                    rhs,
                    y0,
                    float(keep[-1]),
                    keep,
                    method,
                    dt,
                    rtol,
                    atol,
                    [b for b in breaks if b < keep[-1]],
                    on_progress,
                )
                t_out = keep
                break
            except FloatingPointError as again:
                t_again = again.t if isinstance(again, Diverged) else _failure_time(str(again), t_lim)
                t_lim = min(t_again, float(keep[-1]))
    Q = np.empty((t_out.size, nq))
    QD = np.empty((t_out.size, nq))
    tau = np.empty((t_out.size, 1))
    for k, t in enumerate(t_out):
        q, qd, _, tau_d = accel(float(t), Y[k])
        Q[k], QD[k], tau[k, 0] = q, qd, tau_d
    ee, ee_v = model.end_effector(Q, QD)
    res = SimulationResult(
        t_out, Q, QD, tau, ee, ee_v, model.shadow(Q), model.energy(Q, QD), steps, time.perf_counter() - start
    )
    return PrescribedResult(res, joint, diverged, t_div, msg)


def _failure_time(msg: str, t_final: float) -> float:
    import re

    m = re.search(r"t = ([-+0-9.eE]+) s", msg)
    return float(m.group(1)) if m else t_final


def prescribed_summary(pr: PrescribedResult, arm: Arm) -> dict[str, Any]:
    res = pr.result
    defl = tip_deflections(arm, res.q)
    s = res.summary()
    s.update(
        {
            "status": "diverged" if pr.diverged else "ok",
            "driven_joint": pr.joint,
            "max_abs_tip_deflection": np.abs(defl).max(axis=0).tolist(),
            "max_abs_torque": [float(np.abs(res.tau).max())],
            "geometric_stiffening": list(arm.stiffening),
        }
    )
    if pr.diverged:
        s.update(
            {
                "t_diverged": pr.t_diverged,
                "message": pr.message,
                "note": "the run stopped where the model left its range; the files end at the last good sample",
            }
        )
    return s


# ------------------------------------------------------------------------------ held-joint frequencies


def held_joint_frequencies(
    model: NumericModel | CompiledModel, angles: ArrayLike, tol: float = 1e-12, max_iter: int = 50
) -> tuple[np.ndarray, np.ndarray]:
    """Frequencies (rad/s) of the arm with every joint held at ``angles`` (relative, rad), linearized
    about the static equilibrium of the modal coordinates (the deflection under gravity).

    Newton on ``F(q, 0) + K q = 0`` in the modal block, Jacobian by central differences (step 1e-6
    of the coordinates, second-order accurate: ~1e-12 relative against exact for these smooth terms);
    then ``eig(K_eff, M_LL)`` at that state.  With geometric stiffening ``K_eff`` carries the gravity
    pre-stress; without it, only the (here vanishing) change of the gravity load with the deflection.
    Returns ``(frequencies, lambda_equilibrium)``.
    """
    from scipy.linalg import eigh

    r, nq = model.r, model.nq
    Kq = np.asarray(model.Kq)
    lam_idx = np.arange(r, nq)
    q = np.zeros(nq)
    q[:r] = angles
    zero = np.zeros(nq)

    def resid(lam):
        qq = q.copy()
        qq[lam_idx] = lam
        F = model.terms(qq, zero)[1][0]
        return (F + Kq @ qq)[lam_idx]

    def jac(lam, h=1e-6):
        J = np.empty((lam.size, lam.size))
        for k in range(lam.size):
            e = np.zeros(lam.size)
            e[k] = h
            J[:, k] = (resid(lam + e) - resid(lam - e)) / (2 * h)
        return J

    lam = np.zeros(lam_idx.size)
    for _ in range(max_iter):
        res = resid(lam)
        step = np.linalg.solve(jac(lam), -res)
        lam = lam + step
        if np.abs(step).max() < tol * max(1.0, np.abs(lam).max()):
            break
    qq = q.copy()
    qq[lam_idx] = lam
    M = model.mass_matrix(qq)[0][np.ix_(lam_idx, lam_idx)]
    Keff = jac(lam)
    Keff = 0.5 * (Keff + Keff.T)
    w2 = eigh(Keff, M, eigvals_only=True)
    return np.sqrt(np.abs(w2)) * np.sign(w2), lam
