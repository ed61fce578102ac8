"""Sampled-data closed loop: the plant continuous, the controller the exported C step.

``[input] sample_time = Ts`` (a whole multiple of ``simulation.dt``): the plant runs by RK4 at
``simulation.dt`` with the torque held (zero-order hold); at every ``t_k = k Ts`` the measurements
``y_k = [theta, theta', Lambda](t_k)`` (plus the noise drawn for that sample, then the quantisation
of ``[input.noise] theta_resolution`` / ``lambda_resolution``) go to ``flx_ctrl_step`` of the
exported sources (``export.CompiledStep``: the same files ``flexlink export-controller`` writes,
compiled in), whose torque is applied from ``t_k`` (``delay_samples = 0``) or from ``t_{k+1}``
(``delay_samples = 1``, one sample of computation delay; zero torque before the first result).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..model.parameters import parameter_vector
from .errors import DesignError

if TYPE_CHECKING:
    from .imc import ControllerRun

__all__ = ["SampledLog", "check_sample_time", "run_sampled"]


@dataclass
class SampledLog:
    """What the controller saw and did at each sample: ``t`` (k Ts), ``y`` the measurements it was
    given (noise and quantisation included), ``u`` its torques, ``status`` its return codes;
    ``sources`` the exported files that were compiled and called (``{relative path: text}``),
    ``plan`` their ``export.ExportPlan``."""

    t: np.ndarray
    y: np.ndarray
    u: np.ndarray
    status: np.ndarray
    sources: dict
    plan: object = None


def check_sample_time(Ts: float, dt: float) -> int:
    """Steps of ``dt`` per sample; ``DesignError`` (one line) unless ``Ts`` is a whole multiple of ``dt``."""
    ks = round(Ts / dt)
    if ks < 1 or abs(ks * dt - Ts) > 1e-9 * Ts:
        raise DesignError(f"input.sample_time: must be a whole multiple of simulation.dt ({dt:g} s), got {Ts:g}")
    return ks


def _plant_sample(arm, model_name: str, p_plant, dt: float, ks: int):
    """``f(x, tau) -> X (2 nq, ks)``: ``ks`` RK4 steps of ``dt`` of the plant with ``tau`` held, every
    step's state (CasADi, the same model functions and solve as the continuous loop's plant)."""
    import casadi as ca

    from ..backends.casadi_backend import casadi_functions
    from .loopgraph import spd_solve
    from .manifold import linearized_model

    fns = casadi_functions(model_name)
    nq, r = arm.nq, arm.r
    Mf, Ff = linearized_model(fns, nq) if arm.model == "linear" else (fns["mass_matrix"], fns["bias"])
    x, tau = ca.SX.sym("x", 2 * nq), ca.SX.sym("tau", r)
    p = ca.DM(p_plant)
    K = fns["stiffness"](ca.SX.zeros(nq), ca.SX.zeros(nq), p)
    Bq = fns["input_matrix"](ca.SX.zeros(nq), ca.SX.zeros(nq), p)
    q, qd = x[:nq], x[nq:]
    qm = ca.vertcat(0, *[q[i] for i in range(1, nq)]) if not arm.gravity else q
    qdd = spd_solve(ca, Mf(qm, qd, p), Bq @ tau - Ff(qm, qd, p) - K @ q)
    f = ca.Function("plant", [x, tau], [ca.vertcat(qd, qdd)])
    k1 = f(x, tau)
    k2 = f(x + dt / 2 * k1, tau)
    k3 = f(x + dt / 2 * k2, tau)
    k4 = f(x + dt * k3, tau)
    step = ca.Function("plant_step", [x, tau], [x + dt / 6 * (((k1 + 2 * k2) + 2 * k3) + k4)])
    xm, tm = ca.MX.sym("x", 2 * nq), ca.MX.sym("tau", r)
    return ca.Function("plant_sample", [xm, tm], [step.mapaccum(ks)(xm, ca.repmat(tm, 1, ks))])


def _outputs(arm, spec, des, model_name: str, p_plant):
    """``g(q, qd, t) -> (r chord, r_d, r_manifold)`` for the output rows (no noise)."""
    import casadi as ca

    from ..backends.casadi_backend import casadi_functions
    from .imc import _poly_path_sx
    from .manifold import controller_terms

    fns = casadi_functions(model_name)
    nq, r = arm.nq, arm.r
    q, qd, t = ca.SX.sym("q", nq), ca.SX.sym("qd", nq), ca.SX.sym("t")
    rd = _poly_path_sx(ca, t, spec.path)
    terms = controller_terms(fns, r, nq, linear=arm.model == "linear", invariant_first_angle=not arm.gravity)
    T = terms(
        theta=q[:r],
        dtheta=qd[:r],
        Lambda=q[r:],
        rd=rd,
        p=ca.DM(parameter_vector(arm)),
        KP=spec.KP,
        KD=spec.KD,
        mu=float(des.mu),
    )
    return ca.Function("outs", [q, qd, t], [fns["chord"](q, qd, ca.DM(p_plant)), rd[:, 0], T["r_manifold"]])


def run_sampled(arm, spec, sim, model_name: str, backend: str = "c", on_progress=None, say=None) -> ControllerRun:
    """The sampled-data run: a ``ControllerRun`` whose ``samples`` is the ``SampledLog``.
    ``backend``: ``"c"`` the plant's sample function generated to C by CasADi and compiled (cached),
    else CasADi's interpreter; the controller is always the exported C."""
    from .export import CompiledStep, plan
    from .imc import ControllerRun, design, plant_arm

    des = design(arm, spec)
    Ts = float(spec.sample_time)
    ks = check_sample_time(Ts, sim.dt)
    out_dt = sim.output_dt or sim.dt
    ko = max(1, round(out_dt / sim.dt))
    if abs(ko * sim.dt - out_dt) > 1e-9 * out_dt:
        raise DesignError(f"simulation.output_dt: must be a whole multiple of dt ({sim.dt:g}), got {out_dt:g}")
    n_out = round(sim.t_final / (ko * sim.dt))
    total = n_out * ko  # plant steps
    n_samples = total // ks + 1  # the last sample's torque is the one held at t_final
    if say:
        say(
            f"sampled-data loop ({spec.kind}, Ts = {Ts:g} s, delay {spec.delay_samples} sample(s)) -> "
            "exported C controller -> compile (cached)"
        )
    ctrl = CompiledStep(plan(arm, spec, des, model_name, Ts))
    p_plant = parameter_vector(plant_arm(arm, spec))
    plant = _plant_sample(arm, model_name, p_plant, sim.dt, ks)
    if backend == "c":
        from ..backends.casadi_backend import CasadiCompiled

        compiled = CasadiCompiled(plant)
        plant = lambda x, u: compiled(x, u)[0]
    nq, r = arm.nq, arm.r
    ny = 2 * r + (nq - r)
    x = np.zeros(2 * nq)
    if sim.initial_q is not None:
        x[:nq] = sim.initial_q
    if sim.initial_qd is not None:
        x[nq:] = sim.initial_qd
    rng = np.random.default_rng(spec.noise_seed)
    res = np.zeros(ny)
    if spec.resolution is not None:
        res = spec.resolution
    states = np.empty((n_samples * ks + 1, 2 * nq))
    states[0] = x
    zh = np.empty((n_samples, 2 * (nq - r)))
    Y, U, S = np.empty((n_samples, ny)), np.empty((n_samples, r)), np.empty(n_samples, dtype=np.int64)
    applied = np.empty((n_samples, r))
    ctrl.init()
    held = np.zeros(r)
    start, cpu = time.perf_counter(), time.thread_time()
    report = max(1, n_samples // 20)
    for k in range(n_samples):
        y = np.concatenate([x[:r], x[nq : nq + r], x[r:nq]])
        if spec.noise is not None:
            y = y + spec.noise * rng.standard_normal(ny)
        q = res > 0
        if q.any():
            y[q] = res[q] * np.round(y[q] / res[q])
        zh[k] = ctrl.zh()
        status, u = ctrl.step(y)
        Y[k], U[k], S[k] = y, u, status
        if spec.delay_samples == 0:
            held = u
        applied[k] = held
        X = np.array(plant(x, held))  # (2 nq, ks)
        states[k * ks + 1 : (k + 1) * ks + 1] = X.T
        x = X[:, -1]
        if not np.all(np.isfinite(x)):
            raise FloatingPointError(
                f"the sampled-data loop diverged at t = {(k + 1) * Ts:.4g} s (Ts = {Ts:g} s, dt = {sim.dt:g} s)"
            )
        if spec.delay_samples == 1:
            held = u
        if on_progress and (k + 1) % report == 0:
            on_progress((k + 1) / n_samples)
    wall, cpu = time.perf_counter() - start, time.thread_time() - cpu
    j = np.arange(n_out + 1) * ko  # plant step index of each output row
    t = j * sim.dt
    X = states[j]
    tau = applied[j // ks]
    zhat = zh[j // ks]
    outs = _outputs(arm, spec, des, model_name, p_plant).map(t.size)(X[:, :nq].T, X[:, nq:].T, t[None, :])
    rr, rdd, rman = (np.array(o).T for o in outs)
    log = SampledLog(np.arange(n_samples) * Ts, Y, U, S, ctrl.sources, ctrl.plan)
    return ControllerRun(t, X[:, :nq], X[:, nq:], zhat, tau, rr, rdd, rman, wall, total, des, cpu, log)
