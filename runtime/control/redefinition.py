"""The output-redefinition controller of thesis Chapter 3 as a scenario run:
feedforward ``tau_d`` from the causal inversion of the LINEAR single link plus a joint PD on the
redefined joint trajectory until ``t_f``, the joint PD alone afterwards (3-47), applied to the
scenario's plant (linear or nonlinear numeric model)."""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass

import numpy as np

from ..model.analysis import canonical_order, linear_second_order, linear_state_space
from ..model.numeric import NumericModel
from ..sim.simulate import SimulationResult, integrate, output_times
from .inversion import IllConditionedWarning, closed_loop_matrix, internal_dynamics, redefine

__all__ = ["RedefinitionRun", "run_output_redefinition"]


@dataclass
class RedefinitionRun:
    result: SimulationResult
    y: np.ndarray
    y_desired: np.ndarray
    y_redefined: np.ndarray
    tau_ff: np.ndarray
    summary: dict


def _plant(arm, compiled=None):
    """``forward_dynamics(q, qd, u) -> q''`` of the plant, and which path evaluates it: the linear
    state space for ``model = "linear"``, else ``compiled`` (a ``CompiledModel``) or the numeric path."""
    nq = arm.nq
    if arm.model == "linear":
        A, B, _ = linear_state_space(arm)
        Aq, Bq = A[nq:], B[nq:, 0]
        return (lambda q, qd, u: Aq @ np.concatenate([q, qd]) + Bq * u), "numeric (linear state space)"
    if compiled is not None:
        lib, fd = compiled.lib, compiled.lib.fn("forward_dynamics")
        p, out, uu = compiled.p, np.empty(nq), np.empty(1)

        def f(q, qd, u):
            qc, qdc = np.ascontiguousarray(q), np.ascontiguousarray(qd)
            uu[0] = u
            if fd(lib.ptr(qc), lib.ptr(qdc), lib.ptr(uu), lib.ptr(p), lib.ptr(out)):
                raise FloatingPointError("the mass matrix is not positive definite")
            return out.copy()

        return f, "c"
    nm = NumericModel(arm)
    return (lambda q, qd, u: nm.forward_dynamics(q, qd, [u])[0]), "numeric"


def _sampled(control, plant_fd, spec: dict, sim, q0, qd0, t_out):
    """Sampled data: the law (feedforward + joint PD) evaluated at ``t_k = k Ts`` on the state there,
    its torque held (one sample late with ``delay_samples = 1``, zero before the first), the plant by
    RK4 at ``sim.dt`` (``Ts`` a whole multiple of it); ``(q, qd, tau, tau_ff, steps)`` at ``t_out``."""
    from .sampled import check_sample_time

    Ts = float(spec["sample_time"])
    ks = check_sample_time(Ts, sim.dt)
    dt, nq = sim.dt, q0.size
    idx = np.rint(t_out / dt).astype(np.int64)  # plant step of each output row
    total = int(idx[-1])
    n_samples = total // ks + 1
    x = np.concatenate([q0, qd0]).astype(float)
    X = np.empty((total + 1, 2 * nq))
    X[0] = x
    held, applied = (0.0, 0.0), np.empty((n_samples, 2))

    def f(y, u):
        return np.concatenate([y[nq:], plant_fd(y[:nq], y[nq:], u)])

    for k in range(n_samples):
        now = control(k * Ts, x[:nq], x[nq:])
        if spec.get("delay_samples", 0) == 0:
            held = now
        applied[k] = held
        u = held[0]
        for j in range(k * ks, min((k + 1) * ks, total)):
            k1 = f(x, u)
            k2 = f(x + dt / 2 * k1, u)
            k3 = f(x + dt / 2 * k2, u)
            k4 = f(x + dt * k3, u)
            x = x + dt / 6 * (((k1 + 2 * k2) + 2 * k3) + k4)
            X[j + 1] = x
        if not np.all(np.isfinite(x)):
            raise FloatingPointError(f"the sampled-data loop diverged at t = {(k + 1) * Ts:.4g} s")
        held = now
    tau, tau_ff = applied[idx // ks, 0], applied[idx // ks, 1]
    return X[idx, :nq], X[idx, nq:], tau, tau_ff, total


def run_output_redefinition(arm, spec: dict, sim, on_progress=None, compiled=None, say=None) -> RedefinitionRun:
    """Invert on the linear model of ``arm`` (``inversion_modes`` modes), close the loop on ``arm``'s
    own model: the linear state space for ``model = "linear"``, else the nonlinear plant."""
    inv_arm = type(arm)(arm.with_links(modes=spec["inversion_modes"]).links, 0.0, arm.hub_inertia, "linear")
    A, B, C = linear_state_space(inv_arm)
    dyn = internal_dynamics(A, B, C)
    path = spec["path"]
    t_f = path.duration
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        red = redefine(
            dyn,
            path,
            t_f,
            spec["segments"],
            spec["h"],
            spec["c_fast"],
            spec["c_slow"],
            spec["match_velocity"],
            spec["rest_at_end"],
        )
    notes = [str(w.message) for w in caught]
    for w in caught:
        if issubclass(w.category, IllConditionedWarning) and say is not None:
            say(f"warning: {w.message}")
    plant_fd, plant_path = _plant(arm, compiled)
    nq = arm.nq
    nqi = inv_arm.nq
    L = arm.links[0].length
    C_plant = np.concatenate([[L], arm.integrals(0).phiL])
    kp, kd = spec["kp"], spec["kd"]
    theta_f = float(np.ravel(path(t_f))[0]) / L
    # the feedforward at every RK4 stage time, in one vectorized evaluation (exact; looked up by time)
    half = sim.dt / 2
    grid = np.arange(0.0, t_f + half / 2, half)
    pre = red.evaluate(grid)
    pre_tau, pre_th, pre_dth = pre["tau"], pre["x"][:, 0], pre["x"][:, nqi]

    def feedforward(t):
        k = round(t / half)
        if sim.integrator == "rk4" and k < grid.size and abs(grid[k] - t) <= 1e-9 * half:
            return pre_tau[k], pre_th[k], pre_dth[k]
        ev = red.evaluate([t])
        return ev["tau"][0], ev["x"][0, 0], ev["x"][0, nqi]

    def control(t, q, qd):
        if t <= t_f:
            tau_d, th_d, dth_d = feedforward(t)
            return tau_d + kp * (th_d - q[0]) + kd * (dth_d - qd[0]), tau_d
        return kp * (theta_f - q[0]) - kd * qd[0], 0.0

    def rhs(t, y):
        q, qd = y[:nq], y[nq:]
        u, _ = control(t, q, qd)
        return np.concatenate([qd, plant_fd(q, qd, u)])

    t_out = output_times(sim.t_final, sim.dt, sim.output_dt)
    breaks = sorted({s.t0 for s in red.segments[1:]} | {t_f})
    q0 = np.zeros(nq) if sim.initial_q is None else sim.initial_q
    qd0 = np.zeros(nq) if sim.initial_qd is None else sim.initial_qd
    start = time.perf_counter()
    fr = spec.get("friction")
    pulses = []
    if fr is not None and (fr.dry_friction > 0 or fr.pwc_torque):
        from .friction import StickSlipPlant, run_two_stage

        Mq, Dq, Kq, _ = linear_second_order(arm)
        plant_sf = StickSlipPlant(Mq, Dq, Kq, fr.dry_friction)
        inertia = float(Mq[0, 0])  # the arm's inertia about the hub, undeformed (I_h + link + tip bodies)
        q, qd, tau_s, pulses = run_two_stage(
            plant_sf,
            lambda t, q_, qd_: control(t, q_, qd_)[0],
            t_f,
            sim.t_final,
            sim.dt,
            theta_f,
            fr,
            inertia,
            q0,
            qd0,
            t_out,
        )
        steps = int(np.ceil(sim.t_final / sim.dt - 1e-9))
        tau_ff = np.array([control(t, q[k], qd[k])[1] for k, t in enumerate(t_out)])
        tau = tau_s
    elif spec.get("sample_time") is not None:
        q, qd, tau, tau_ff, steps = _sampled(control, plant_fd, spec, sim, q0, qd0, t_out)
    else:
        Y, steps = integrate(
            rhs,
            np.concatenate([q0, qd0]),
            sim.t_final,
            t_out,
            sim.integrator,
            sim.dt,
            sim.rtol,
            sim.atol,
            breaks,
            on_progress,
        )
        q, qd = Y[:, :nq], Y[:, nq:]
        u_tau = np.array([control(t, q[k], qd[k]) for k, t in enumerate(t_out)])
        tau, tau_ff = u_tau[:, 0], u_tau[:, 1]
    wall = time.perf_counter() - start
    plant = NumericModel(arm)
    ee, ee_v = plant.end_effector(q, qd)
    res = SimulationResult(t_out, q, qd, tau[:, None], ee, ee_v, plant.shadow(q), plant.energy(q, qd), steps, wall)
    y = q @ C_plant
    y_des = path(t_out)[:, 0]
    y_red = red.evaluate(np.minimum(t_out, t_f))["y"]
    y_red[t_out > t_f] = float(np.ravel(path(t_f))[0])
    err = y - y_des
    grid = np.linspace(0.0, t_f, 4001)
    yd_grid = path(grid)[:, 0]
    ev_grid = red.evaluate(grid)
    desired_pt = L * np.column_stack([np.cos(y_des / L), np.sin(y_des / L)])

    def eigs(A_, B_):
        w = np.linalg.eigvals(closed_loop_matrix(A_, B_, kp, kd))
        w = w[canonical_order(w, descending=False)]
        return [[float(z.real), float(z.imag)] for z in w]

    closed = eigs(A, B)  # Appendix 3.III, on the model the inversion used
    summary = res.summary()
    ff_end = red.evaluate([t_f])["tau"][0]
    summary.update(
        {
            "controller": "output_redefinition",
            "plant": plant_path,
            "inversion_modes": int(spec["inversion_modes"]),
            "zeros": [[float(z.real), float(z.imag)] for z in dyn.eig],
            "unstable_zeros": int(dyn.nu),
            "exponentials_per_segment": int(red.segments[0].m.size),
            "closed_loop_eigenvalues": closed,
            "closed_loop_eigenvalues_plant": eigs(*linear_state_space(arm)[:2]),
            "final_abs_error": float(abs(err[-1])),
            "final_hub_error": float(theta_f - q[-1, 0]),
            "torque_jump_max": float(red.torque_jumps().max()) if len(red.segments) > 1 else 0.0,
            "torque_peak_feedforward": float(np.abs(ev_grid["tau"]).max()),
            "torque_jump_at_t_f": float(abs(ff_end)),
            "redefinition_error_index": float(np.abs(ev_grid["y"] - yd_grid).max() / np.abs(yd_grid).max()),
            "redefinition_condition_max": float(red.options["condition_max"]),
            "max_abs_error": [float(np.abs(err).max())],
            "nmse": float(np.sqrt(np.trapezoid(err**2, t_out) / (t_out[-1] - t_out[0]))),
            "max_dadp": float(np.linalg.norm(ee - desired_pt, axis=1).max()),
            "max_abs_torque": [float(np.abs(tau).max())],
            "trajectory_end": float(t_f),
            "warnings": notes,
            "pwc_pulses": pulses,
        }
    )
    return RedefinitionRun(res, y, y_des, y_red, tau_ff, summary)
