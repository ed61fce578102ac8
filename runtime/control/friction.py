"""Joint dry friction on the linear single link, and the two-stage controller of thesis section 3.8:
constant friction compensation added to the inversion + joint PD until ``t_f``, then pulse-width
control (PWC) of the hub.

The plant ``M q'' + D q' + K q = [tau + tau_f; 0]`` with Coulomb friction of magnitude ``T_a`` at the
hub: while the hub slides, ``tau_f = -T_a sign(theta')``; when ``theta'`` crosses zero the hub sticks
(``theta' = 0``) and stays stuck while the friction needed to hold it, computed from the clamped-hub
equations, is within ``T_a``; the link keeps vibrating on the clamped hub meanwhile. RK4 on each phase,
the crossing located to one step.

PWC (thesis 3.8, after [35]): in each iteration the hub error ``e = theta_d - theta`` sets a pulse of
torque ``tau_m sign(e)`` lasting ``k sqrt(|e|)``, ``k = sqrt(2 T_a I / (tau_m (tau_m - T_a)))`` with
``I`` the arm's total inertia about the hub; then the controller waits until the hub has come to rest,
and repeats while the error exceeds the tolerance.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = ["FrictionSpec", "StickSlipPlant", "pwc_gain"]


@dataclass
class FrictionSpec:
    dry_friction: float = 0.0  # T_a, N m
    compensation: float = 0.0  # constant torque added before t_f (the thesis adds T_a)
    pwc_torque: float | None = None  # tau_m > T_a enables the pulse-width stage after t_f
    pwc_tolerance: float = 1e-4  # rad, hub error at which PWC stops
    pwc_max_pulses: int = 20
    rest_time: float = 0.05  # s the hub must stay stuck to count as at rest


def pwc_gain(T_a: float, tau_m: float, inertia: float) -> float:
    if tau_m <= T_a:
        raise ValueError(f"pwc_torque ({tau_m}) must exceed the dry friction ({T_a})")
    return float(np.sqrt(2 * T_a * inertia / (tau_m * (tau_m - T_a))))


class StickSlipPlant:
    """The linear single link with hub dry friction; ``step`` advances ``(q, qd)`` by ``dt`` under ``tau``."""

    def __init__(self, M, D, K, T_a: float):
        self.M, self.D, self.K, self.Ta = np.asarray(M), np.asarray(D), np.asarray(K), float(T_a)
        self.n = self.M.shape[0]
        self.Minv = np.linalg.inv(self.M)
        self.MLLinv = np.linalg.inv(self.M[1:, 1:])
        self.stuck = False

    def _acc(self, q, qd, tau, tf):
        rhs = -self.D @ qd - self.K @ q
        rhs[0] += tau + tf
        return self.Minv @ rhs

    def _acc_stuck(self, q, qd):
        """Clamped hub: lam'' from the lam equations; the friction that holds the hub."""
        lam_dd = self.MLLinv @ (-self.D[1:, 1:] @ qd[1:] - self.K[1:, 1:] @ q[1:])
        acc = np.concatenate([[0.0], lam_dd])
        return acc

    def holding_friction(self, q, qd, tau):
        acc = self._acc_stuck(q, qd)
        return float(self.M[0] @ acc + self.D[0] @ qd + self.K[0] @ q - tau)

    def _rk4(self, f, q, qd, dt):
        def F(x):
            return np.concatenate([x[self.n :], f(x[: self.n], x[self.n :])])

        x = np.concatenate([q, qd])
        k1 = F(x)
        k2 = F(x + dt / 2 * k1)
        k3 = F(x + dt / 2 * k2)
        k4 = F(x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return x[: self.n], x[self.n :]

    def step(self, q, qd, tau: float, dt: float):
        if self.stuck:
            tf = self.holding_friction(q, qd, tau)
            if abs(tf) <= self.Ta:
                q1, qd1 = self._rk4(self._acc_stuck, q, qd, dt)
                qd1[0] = 0.0
                return q1, qd1, tf
            self.stuck = False
            s = -np.sign(tf)  # the hub breaks away against the friction it could not supply
            q1, qd1 = self._rk4(lambda a, b: self._acc(a, b, tau, -self.Ta * s), q, qd, dt)
            return q1, qd1, -self.Ta * s
        s = np.sign(qd[0])
        if s == 0.0:
            self.stuck = True
            return self.step(q, qd, tau, dt)
        q1, qd1 = self._rk4(lambda a, b: self._acc(a, b, tau, -self.Ta * s), q, qd, dt)
        if np.sign(qd1[0]) != s:  # the hub's rate crossed zero within the step: it sticks
            qd1 = qd1.copy()
            qd1[0] = 0.0
            self.stuck = True
        return q1, qd1, -self.Ta * s


def run_two_stage(
    plant: StickSlipPlant,
    control: Callable,
    t_f: float,
    t_final: float,
    dt: float,
    theta_d: float,
    spec: FrictionSpec,
    inertia: float,
    q0,
    qd0,
    t_out,
):
    """Stage 1 (``t <= t_f``): ``control(t, q, qd)`` + the constant compensation. Stage 2: PWC when
    ``spec.pwc_torque`` is set (settle -> pulse -> settle ... -> done), else ``control`` continues.
    Returns ``q, qd, tau`` sampled at ``t_out`` and the pulse log."""
    q, qd = np.array(q0, float), np.array(qd0, float)
    k = pwc_gain(spec.dry_friction, spec.pwc_torque, inertia) if spec.pwc_torque else None
    state, pulse_end, pulse_sign, rest_since = "settle", 0.0, 0.0, None
    pulses: list[dict] = []
    Q, QD, TAU = [], [], []
    k_out, tau = 0, 0.0
    n_steps = int(np.ceil(t_final / dt - 1e-9))
    for i in range(n_steps + 1):
        t = i * dt
        if t <= t_f:
            tau = control(t, q, qd) + spec.compensation
        elif k is None:
            tau = control(t, q, qd)
        else:
            if state == "pulse" and t >= pulse_end:
                state, rest_since = "settle", None
            if state == "settle":
                rest_since = (t if rest_since is None else rest_since) if plant.stuck else None
                if rest_since is not None and t - rest_since >= spec.rest_time:
                    e = theta_d - q[0]
                    if abs(e) > spec.pwc_tolerance and len(pulses) < spec.pwc_max_pulses:
                        width = k * np.sqrt(abs(e))
                        state, pulse_end, pulse_sign = "pulse", t + width, float(np.sign(e))
                        pulses.append({"t": float(t), "error": float(e), "width": float(width)})
                    else:
                        state = "done"
                        pulses.append({"t": float(t), "error": float(e), "width": 0.0})
            # the pulse state is reached only with pwc_torque set (k above)
            tau = (spec.pwc_torque or 0.0) * pulse_sign if state == "pulse" else 0.0
        while k_out < len(t_out) and t_out[k_out] <= t + 1e-12:
            Q.append(q.copy())
            QD.append(qd.copy())
            TAU.append(tau)
            k_out += 1
        if i == n_steps:
            break
        q, qd, _ = plant.step(q, qd, float(tau), dt)
    return np.array(Q), np.array(QD), np.array(TAU), pulses
