"""Integral-manifold end-effector tracking (IMC) and the rigid-link controller (RLC), closed loop
(thesis Chapters 4-6), for any arm with flexible links: the run time.

The design (``mu``/``eps``, the scheduled fast and observer gains) is ``flexlink.runtime.control.imc_design``
(re-exported here).  Run time: the plant, the slow law (``flexlink.codegen.manifold``),
the observer and the fast feedback form one CasADi SX right-hand side; RK4 steps are folded into one
function, generated to C by CasADi and compiled through the cffi build cache, so the loop runs in C
(Python only asks for the next output sample). Measurements are ``theta, theta', Lambda``.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..model.parameters import parameter_vector
from ..model.trajectories import PolynomialPath
from .errors import DesignError
from .imc_design import (
    PLANT_FACTOR_KEYS,
    ControllerSpec,
    Design,
    design,
    modal_observer_gain,
    plant_arm,
)

__all__ = [
    "PLANT_FACTOR_KEYS",
    "ControllerSpec",
    "Design",
    "build_closed_loop",
    "design",
    "design_vector",
    "modal_observer_gain",
    "plant_arm",
    "run_controller",
]


# ------------------------------------------------------------------------------------- closed loop


def _poly_path_sx(ca, t, path: PolynomialPath):
    """``r x 5`` SX matrix of r_d and its derivatives 1..4 at time ``t`` (held after the duration)."""
    c = path.c
    cols = []
    # u, t > T and the normalised polynomial (the same for every joint) once per distinct duration; the
    # scale (x1 - x0) / T^k folded into one constant (a product per entry, not a division)
    us: dict[Any, Any] = {}  # T -> (u, after) and (T, k) -> the k-th derivative's SX
    for k in range(5):
        ck = np.polynomial.polynomial.polyder(c, k) if k else c
        col = []
        for i in range(path.x1.size):
            T = float(path.T[i])
            if T not in us:
                us[T] = (ca.fmin(ca.fmax(t / T, 0.0), 1.0), t > T)
            u, after = us[T]
            if (T, k) not in us:
                s = 0
                for coef in ck[::-1]:
                    s = s * u + float(coef)
                us[T, k] = s
            s = us[T, k]
            val = s * (float(path.x1[i] - path.x0[i]) / T**k)
            if k == 0:
                val = val + float(path.x0[i])
            else:
                val = ca.if_else(after, 0.0, val)
            col.append(val)
        cols.append(ca.vertcat(*col))
    return ca.horzcat(*cols)


def _interp(ca, x, grid, table):
    """Piecewise-linear interpolation of ``table[k]`` (numbers, or SX inputs) at ``x``, held at the ends."""
    const = lambda T: T if isinstance(T, ca.SX) else ca.DM(T)
    if len(grid) == 1:
        return const(table[0])
    h = float(grid[1] - grid[0])
    xc = ca.fmin(ca.fmax(x, float(grid[0])), float(grid[-1]))
    out = 0
    for g, T in zip(grid, table):
        w = ca.fmax(0.0, 1.0 - ca.fabs(xc - float(g)) / h)
        out = out + w * const(T)
    return out


def design_vector(des: Design) -> np.ndarray:
    """``mu`` and the gain tables as one vector (each matrix column-major), the trailing part of the
    closed loop's ``p`` when it is built with ``design_input=True``."""
    return np.concatenate([[des.mu]] + [K.ravel(order="F") for K in des.Kc] + [K.ravel(order="F") for K in des.Ko])


def _design_symbols(ca, d, points, r, nL):
    """``mu``, the ``Kc`` and ``Ko`` tables as SX slices of ``d`` (the layout of ``design_vector``)."""
    k, Kc, Ko = 1, [], []
    for _ in range(points):
        Kc.append(ca.reshape(d[k : k + r * 2 * nL], r, 2 * nL))
        k += r * 2 * nL
    for _ in range(points):
        Ko.append(ca.reshape(d[k : k + 2 * nL * nL], 2 * nL, nL))
        k += 2 * nL * nL
    return d[0], Kc, Ko


def build_closed_loop(
    arm,
    spec: ControllerSpec,
    des: Design,
    model_name: str,
    plant_first_order: bool = False,
    design_input: bool = False,
    with_law: bool = False,
):
    """SX functions ``rhs(X, t, p, noise) -> X'`` and ``outputs(X, t, p) -> [tau, r, r_d, r_manifold, tau0, tau2]``
    of the closed loop: plant (nonlinear, or linear for ``arm.model == 'linear'``) + law + observer.
    ``design_input``: ``p`` is the controller's arm parameter vector, ``design_vector(des)`` (``mu`` and the
    gain tables are inputs, not constants, so one compiled loop serves every arm of a topology), then
    the simulated plant's parameter vector (``plant_arm``; the same as the first without model error).
    ``plant_first_order``: a diagnosis, the plant's ``M, F`` kept to first order in ``(Lambda, Lambda')``.
    The graph as first written, its reference, is tests/loop_reference.py."""
    import casadi as ca

    from ..backends.casadi_backend import casadi_functions
    from ..backends.spd import spd_solve
    from .manifold import controller_terms, linearized_model

    fns = casadi_functions(model_name)
    r, nq = arm.r, arm.nq
    nL = nq - r
    linear = arm.model == "linear"
    # without gravity M and F do not depend on the first joint angle: evaluated at 0 (exact, fewer operations)
    invariant = not arm.gravity
    terms = controller_terms(fns, r, nq, linear=linear, invariant_first_angle=invariant)
    Mf, Ff = linearized_model(fns, nq) if linear else (fns["mass_matrix"], fns["bias"])
    nx = 2 * nq + 2 * nL
    X, t = ca.SX.sym("X", nx), ca.SX.sym("t")
    n_par = fns["mass_matrix"].size1_in(2)
    if design_input:
        n_d = design_vector(des).size
        p = ca.SX.sym("p", 2 * n_par + n_d)
        mu, Kc_tab, Ko_tab = _design_symbols(ca, p[n_par : n_par + n_d], len(des.grid), r, nL)
        sqrt_mu = ca.sqrt(mu)
        p_arm, p_plant = p[:n_par], p[n_par + n_d :]
    else:
        p = ca.SX.sym("p", n_par)
        mu, Kc_tab, Ko_tab, sqrt_mu, p_arm, p_plant = des.mu, des.Kc, des.Ko, np.sqrt(des.mu), p, p
    noise = ca.SX.sym("noise", 2 * r + nL)  # measurement noise, added to theta, theta', Lambda
    q, qd, zh = X[:nq], X[nq : 2 * nq], X[2 * nq :]
    th, dth, lam = q[:r] + noise[:r], qd[:r] + noise[r : 2 * r], q[r:] + noise[2 * r :]
    rd_at = _poly_path_sx(ca, t, spec.path)
    rdv = ca.SX.sym("rd", r * 5)  # r_d and its derivatives at t: substituted below, or a law input
    rd = ca.reshape(rdv, r, 5)
    T = terms(theta=th, dtheta=dth, Lambda=lam, rd=rd, p=p_arm, KP=spec.KP, KD=spec.KD, mu=mu)
    eps2 = 1.0 / mu
    if spec.kind == "imc":
        tau_s = T["tau0"] + eps2 * T["tau2"]
        h1 = T["h10"] + eps2 * T["h12"]
    else:
        tau_s = T["tau0"]
        h1 = T["h10"]
    y = lam / eps2 - h1
    sched = th[spec.schedule_joint]
    Kc, Ko = ca.SX.sym("Kc", r, 2 * nL), ca.SX.sym("Ko", 2 * nL, nL)  # the scheduled gains (below)
    gains = ca.vertcat(ca.vec(Kc), ca.vec(Ko))
    gains_at = ca.vertcat(
        ca.vec(ca.SX(_interp(ca, sched, des.grid, Kc_tab))), ca.vec(ca.SX(_interp(ca, sched, des.grid, Ko_tab)))
    )
    Az, Bz = T["Az"], T["Bz"]
    Bz_used = ca.horzcat(*[Bz[:, j] if j in spec.actuators else ca.SX.zeros(2 * nL, 1) for j in range(r)])
    Cz = ca.horzcat(ca.SX.eye(nL), ca.SX.zeros(nL, nL))
    tau_f = -Kc @ zh
    tau = tau_s + tau_f
    if spec.saturation is not None:
        tau = ca.fmin(ca.fmax(tau, -spec.saturation), spec.saturation)
    # the observer, its matrix products applied to vectors (Kc zh is tau_f's)
    zh_dot = (Az @ zh - Bz_used @ (Kc @ zh) + Ko @ (y - Cz @ zh)) * sqrt_mu
    K = fns["stiffness"](ca.SX.zeros(nq), ca.SX.zeros(nq), p_plant)
    Bq = fns["input_matrix"](ca.SX.zeros(nq), ca.SX.zeros(nq), p_plant)
    if plant_first_order:
        # diagnosis: a plant kept to first order in (Lambda, Lambda') (as many flexible-arm models are):
        # M, F replaced by their values at Lambda = Lambda' = 0 plus the linear terms
        lam_s, dlam_s = ca.SX.sym("lam_s", nL), ca.SX.sym("dlam_s", nL)
        qs, qds = ca.vertcat(q[:r], lam_s), ca.vertcat(qd[:r], dlam_s)
        z0 = ca.SX.zeros(nL)

        def first_order(ex):
            lin = ca.jtimes(ex, lam_s, q[r:]) + ca.jtimes(ex, dlam_s, qd[r:])
            return ca.substitute(ca.substitute(ex + lin, lam_s, z0), dlam_s, z0)

        Mp = ca.reshape(first_order(ca.vec(Mf(qs, qds, p_plant))), nq, nq)
        Fp = first_order(Ff(qs, qds, p_plant))
        qdd = ca.solve(Mp, Bq @ tau - Fp - K @ q)
    else:
        qm = ca.vertcat(0, *[q[i] for i in range(1, nq)]) if invariant else q
        qdd = spd_solve(ca, Mf(qm, qd, p_plant), Bq @ tau - Ff(qm, qd, p_plant) - K @ q)
    xdot = ca.vertcat(qd, qdd, zh_dot)
    at = lambda v: ca.substitute([v], [gains, rdv], [gains_at, ca.vec(rd_at)])[0]
    rhs = ca.Function("rhs", [X, t, p, noise], [at(xdot)])
    chord = fns["chord"](q, qd, p_plant)  # the measured output of the simulated arm
    outputs = ca.Function(
        "outputs",
        [X, t, p],
        [
            ca.substitute(at(v), noise, ca.SX.zeros(2 * r + nL))
            for v in (tau, chord, rd[:, 0], T["r_manifold"], T["tau0"], T["tau2"])
        ],
        ["X", "t", "p"],
        ["tau", "r", "r_d", "r_manifold", "tau0", "tau2"],
    )
    if with_law:
        # the right-hand side with the scheduled gains [vec(Kc); vec(Ko)] and r_d(t) (column-major r x 5)
        # as inputs, and the path alone: the gains are looked up by interval and r_d is evaluated once
        # per stage time outside the law (see loopgraph.scheduled_rk4_chunk)
        return (
            rhs,
            outputs,
            nx,
            ca.Function("law", [X, t, p, noise, gains, rdv], [xdot]),
            ca.Function("path", [t], [ca.vec(rd_at)]),
        )
    return rhs, outputs, nx


SAMPLES_PER_CALL = 100  # output samples advanced per call into the compiled loop


@dataclass
class ControllerRun:
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    zhat: np.ndarray
    tau: np.ndarray
    r: np.ndarray
    r_d: np.ndarray
    r_manifold: np.ndarray
    wall_time_s: float
    steps: int
    design: Design
    cpu_time_s: float = 0.0  # the loop's CPU time (this thread), beside its wall time
    samples: Any = None  # sampled-data runs: the controller's inputs and outputs (sampled.SampledLog)


def run_controller(
    arm, spec: ControllerSpec, sim, model_name: str, backend: str = "c", on_progress=None, say=None, **diagnostics
) -> ControllerRun:
    """Closed loop over ``[0, t_final]`` (RK4, ``sim.dt``), sampled every ``output_dt``.
    ``diagnostics`` (``plant_first_order``) go to ``build_closed_loop``."""
    say = say or (lambda m: print(f"flexlink: {m}", file=sys.stderr, flush=True))
    if sim.integrator != "rk4":
        raise DesignError("simulation.integrator: the closed-loop controllers integrate with 'rk4' (fixed step)")
    des = design(arm, spec)
    fastest = max(
        max(np.abs(c).max() for c in des.controller_poles), max(np.abs(o).max() for o in des.observer_poles)
    ) * np.sqrt(des.mu)
    # the open loop's bound (RK4's real-axis boundary is 2.785)
    from ..model.stability import RK4_MARGIN

    if fastest * sim.dt > RK4_MARGIN:
        raise DesignError(
            f"simulation.dt: the fast closed-loop poles reach |s| = {fastest:.4g} rad/s, so RK4 "
            f"needs dt < {RK4_MARGIN / fastest:.3g} s (got {sim.dt:g})"
        )
    # mu and the gains enter as inputs: arms that differ only in their numbers share one compiled loop
    _rhs, outputs, nx, law, path = build_closed_loop(
        arm, spec, des, model_name, design_input=True, with_law=True, **diagnostics
    )
    out_dt = sim.output_dt or sim.dt
    k = max(1, round(out_dt / sim.dt))
    if abs(k * sim.dt - out_dt) > 1e-9 * out_dt:
        raise DesignError(f"simulation.output_dt: must be a whole multiple of dt ({sim.dt:g}), got {out_dt:g}")
    n_out = round(sim.t_final / (k * sim.dt))
    from .loopgraph import scheduled_rk4_chunk

    n_par, pts, nL = parameter_vector(arm).size, len(des.grid), arm.nq - arm.r
    kc0 = n_par + 1
    ko0 = kc0 + pts * arm.r * 2 * nL
    # one call advances S output samples (the last call's extra samples, past t_final, are dropped)
    S = min(SAMPLES_PER_CALL, n_out)
    p = np.concatenate([parameter_vector(arm), design_vector(des), parameter_vector(plant_arm(arm, spec))])
    n_noise = 2 * arm.r + (arm.nq - arm.r)
    zeros = np.zeros((n_noise, k * S))
    rng = np.random.default_rng(spec.noise_seed)

    def noise():  # the same draws, in the same order, as one (n_noise, k) block per output sample
        if spec.noise is None:
            return zeros
        return spec.noise[:, None] * rng.standard_normal((S, n_noise, k)).transpose(1, 0, 2).reshape(n_noise, S * k)

    if backend == "c":
        from .loopgraph import CompiledScheduledLoop

        say(f"closed loop ({spec.kind}) -> CasADi C code -> compile (cached)")
        loop = CompiledScheduledLoop(
            law,
            path,
            nx,
            k,
            sim.dt,
            "imc_loop",
            des.grid,
            slice(kc0, ko0),
            slice(ko0, ko0 + pts * 2 * nL * nL),
            spec.schedule_joint,
        )
        advance = lambda xt: loop.advance(xt, p, noise(), S)
    else:  # the same loop through CasADi's interpreter
        chunk = scheduled_rk4_chunk(
            law,
            path,
            nx,
            k,
            sim.dt,
            "imc_chunk",
            des.grid,
            slice(kc0, ko0),
            slice(ko0, ko0 + pts * 2 * nL * nL),
            spec.schedule_joint,
            samples=S,
        )
        advance = lambda xt: np.array(chunk(xt, p, noise())).T
    xt = np.zeros(nx + 1)
    if sim.initial_q is not None:
        xt[: arm.nq] = sim.initial_q
    if sim.initial_qd is not None:
        xt[arm.nq : 2 * arm.nq] = sim.initial_qd
    traj = np.empty((n_out + 1, nx + 1))
    traj[0] = xt
    start, cpu = time.perf_counter(), time.thread_time()
    report = max(1, n_out // 20)
    i = 1
    while i <= n_out:
        block = advance(xt)[: n_out + 1 - i]
        traj[i : i + len(block)] = block
        bad = ~np.all(np.isfinite(block), axis=1)
        if bad.any():
            t_bad = (i + int(np.argmax(bad))) * k * sim.dt
            raise FloatingPointError(
                f"the closed loop diverged at t = {t_bad:.4g} s (dt = {sim.dt:g} s; "
                f"fast poles at |s| up to {max(np.abs(c).max() for c in des.controller_poles) * np.sqrt(des.mu):.3g} rad/s)"
            )
        if on_progress and (i + len(block) - 1) // report > (i - 1) // report:
            on_progress((i + len(block) - 1) / n_out)
        i += len(block)
        xt = block[-1]
    wall, cpu = time.perf_counter() - start, time.thread_time() - cpu
    t = traj[:, -1]
    X = traj[:, :nx]
    outs = outputs.map(t.size)(X.T, t[None, :], p)
    tau, rr, rdd, rman = (np.array(o).T for o in outs[:4])
    nq = arm.nq
    return ControllerRun(t, X[:, :nq], X[:, nq : 2 * nq], X[:, 2 * nq :], tau, rr, rdd, rman, wall, n_out * k, des, cpu)


def controller_metrics(run: ControllerRun, arm, ee: np.ndarray) -> dict:
    """Tracking metrics: max |e_i|, NMSE, max DADP, torque peaks (e = r - r_d, chord angles); ``ee`` the
    actual end-effector positions."""
    e = run.r - run.r_d
    from ..model.numeric import rigid_end_effector

    t = run.t
    # the desired end-effector path is the rigid forward kinematics of r_d
    dadp = np.linalg.norm(ee - rigid_end_effector([lk.length for lk in arm.links], run.r_d), axis=1)
    return {
        "max_abs_error": np.abs(e).max(axis=0).tolist(),
        "nmse": float(np.sqrt(np.trapezoid((e**2).sum(axis=1), t) / (t[-1] - t[0]))),
        "max_dadp": float(dadp.max()),
        "max_abs_torque": np.abs(run.tau).max(axis=0).tolist(),
        "epsilon": float(run.design.eps),
        "mu": float(run.design.mu),
    }
