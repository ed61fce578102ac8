"""The output-redefinition controller of thesis Chapter 3 as a scenario run (INTERFACE.md):
feedforward ``tau_d`` from the causal inversion of the LINEAR single link plus a joint PD on the
redefined joint trajectory until ``t_f``, the joint PD alone afterwards (3-47), applied to the
scenario's plant (linear or nonlinear numeric model)."""
from __future__ import annotations

import time
import warnings
from dataclasses import dataclass
from typing import Dict

import numpy as np

from ..model.analysis import linear_second_order, linear_state_space
from .inversion import IllConditionedWarning, closed_loop_matrix, internal_dynamics, redefine
from ..model.numeric import NumericModel
from ..app.scenario import ScenarioError, _check_keys, _num
from ..sim.simulate import SimulationResult, integrate, output_times
from ..model.trajectories import PiecewiseAcceleration, PolynomialPath

__all__ = ["parse_redefinition_input", "run_output_redefinition", "RedefinitionRun"]

TRAJ_KEYS = {"kind", "final", "initial", "duration", "breaks", "coefficients"}
RED_KEYS = {"segments", "h", "c_fast", "c_slow", "match_velocity", "rest_at_end", "inversion_modes"}
GAIN_KEYS = {"kp", "kd"}


def _scalar_or_single(where, v, **kw):
    if isinstance(v, list):
        if len(v) != 1:
            raise ScenarioError(f"{where}: the single link has one output, got {len(v)} values")
        v = v[0]
    return _num(where, v, **kw)


def parse_trajectory(raw: Dict):
    """``[input.trajectory]``: ``kind = "poly5" | "poly7" | "poly9" | "polyN"`` (N odd) with ``final``,
    ``duration`` (and ``initial``), or ``kind = "piecewise_acceleration"`` with ``breaks`` and one
    polynomial (coefficients in local time, lowest first) per interval, optionally scaled so the
    displacement at the last break is ``final``."""
    _check_keys("input.trajectory", raw, TRAJ_KEYS)
    kind = raw.get("kind", "poly9")
    if not isinstance(kind, str):
        raise ScenarioError("input.trajectory.kind: must be a string")
    if kind.startswith("poly"):
        try:
            order = int(kind[4:])
        except ValueError:
            raise ScenarioError(f"input.trajectory.kind: 'polyN' needs an odd N >= 3, got {kind!r}") from None
        if order < 3 or order % 2 == 0:
            raise ScenarioError(f"input.trajectory.kind: 'polyN' needs an odd N >= 3, got {kind!r}")
        if "final" not in raw or "duration" not in raw:
            raise ScenarioError("input.trajectory.final: a polynomial path needs final and duration")
        return PolynomialPath(_scalar_or_single("input.trajectory.final", raw["final"]),
                              _scalar_or_single("input.trajectory.duration", raw["duration"], positive=True),
                              order, _scalar_or_single("input.trajectory.initial", raw.get("initial", 0.0)))
    if kind == "piecewise_acceleration":
        if "breaks" not in raw or "coefficients" not in raw:
            raise ScenarioError("input.trajectory.breaks: a piecewise acceleration needs breaks and coefficients")
        breaks = [_num(f"input.trajectory.breaks[{i + 1}]", b) for i, b in enumerate(raw["breaks"])]
        coeffs = raw["coefficients"]
        if not isinstance(coeffs, list) or not all(isinstance(c, list) and c for c in coeffs):
            raise ScenarioError("input.trajectory.coefficients: must be a list of non-empty coefficient lists")
        coeffs = [[_num(f"input.trajectory.coefficients[{i + 1}][{j + 1}]", x) for j, x in enumerate(c)]
                  for i, c in enumerate(coeffs)]
        try:
            path = PiecewiseAcceleration(breaks, coeffs)
        except ValueError as exc:
            raise ScenarioError(f"input.trajectory.{exc}") from None
        if "final" in raw:
            y_end = float(np.ravel(path(path.duration))[0])
            if y_end == 0.0:
                raise ScenarioError("input.trajectory.final: the given acceleration has zero displacement; cannot scale")
            k = _scalar_or_single("input.trajectory.final", raw["final"]) / y_end
            path = PiecewiseAcceleration(breaks, [[k * x for x in c] for c in coeffs])
        if abs(path.final_velocity) > 1e-9 * max(1.0, abs(float(np.ravel(path(path.duration))[0]))):
            raise ScenarioError(f"input.trajectory.coefficients: not rest-to-rest (final velocity {path.final_velocity:g})")
        return path
    raise ScenarioError(f"input.trajectory.kind: must be 'polyN' (N odd) or 'piecewise_acceleration', got {kind!r}")


def parse_redefinition_input(raw: Dict, arm) -> Dict:
    if arm.r != 1:
        raise ScenarioError(f"input.controller: output_redefinition is for a single link; this arm has {arm.r} links")
    if arm.links[0].modes < 1:
        raise ScenarioError("arm.link[1].modes: the output redefinition needs at least one flexible mode")
    _check_keys("input", raw, {"type", "controller", "trajectory", "gains", "redefinition", "friction"})
    if "trajectory" not in raw:
        raise ScenarioError("input.trajectory: missing [input.trajectory]")
    path = parse_trajectory(raw["trajectory"])
    gains = raw.get("gains", {})
    _check_keys("input.gains", gains, GAIN_KEYS)
    kp = _scalar_or_single("input.gains.kp", gains.get("kp", 15.0), nonneg=True)
    kd = _scalar_or_single("input.gains.kd", gains.get("kd", 30.0), nonneg=True)
    red = raw.get("redefinition", {})
    _check_keys("input.redefinition", red, RED_KEYS)
    segments = red.get("segments", 8)
    h = red.get("h", 2)
    for name, v in (("segments", segments), ("h", h)):
        if isinstance(v, bool) or not isinstance(v, int) or v < (1 if name == "segments" else 0):
            raise ScenarioError(f"input.redefinition.{name}: must be a whole number >= {1 if name == 'segments' else 0}, got {v!r}")
    c_fast = _num("input.redefinition.c_fast", red.get("c_fast", 1e-4), positive=True)
    c_slow = _num("input.redefinition.c_slow", red.get("c_slow", 1.0), positive=True)
    if not c_fast < c_slow <= 1.0:
        raise ScenarioError(f"input.redefinition.c_fast: decays need 0 < c_fast < c_slow <= 1, got {c_fast:g}, {c_slow:g}")
    flags = {}
    for key in ("match_velocity", "rest_at_end"):
        v = red.get(key, False)
        if not isinstance(v, bool):
            raise ScenarioError(f"input.redefinition.{key}: must be true or false")
        flags[key] = v
    inv_modes = red.get("inversion_modes", arm.links[0].modes)
    if isinstance(inv_modes, bool) or not isinstance(inv_modes, int) or inv_modes < 1:
        raise ScenarioError(f"input.redefinition.inversion_modes: must be a whole number >= 1, got {inv_modes!r}")
    friction = None
    if "friction" in raw:
        from .friction import FrictionSpec
        fr = raw["friction"]
        _check_keys("input.friction", fr, {"dry_friction", "compensation", "pwc_torque", "pwc_tolerance", "rest_time"})
        if arm.model != "linear":
            raise ScenarioError("input.friction: the dry-friction plant is the linear single link (arm.model = 'linear')")
        friction = FrictionSpec(
            dry_friction=_num("input.friction.dry_friction", fr.get("dry_friction", 0.0), nonneg=True),
            compensation=_num("input.friction.compensation", fr.get("compensation", 0.0)),
            pwc_torque=(_num("input.friction.pwc_torque", fr["pwc_torque"], positive=True)
                        if "pwc_torque" in fr else None),
            pwc_tolerance=_num("input.friction.pwc_tolerance", fr.get("pwc_tolerance", 1e-4), positive=True),
            rest_time=_num("input.friction.rest_time", fr.get("rest_time", 0.05), positive=True))
        if friction.pwc_torque is not None and friction.pwc_torque <= friction.dry_friction:
            raise ScenarioError(f"input.friction.pwc_torque: must exceed dry_friction ({friction.dry_friction:g}), "
                       f"got {friction.pwc_torque:g}")
    return dict(path=path, kp=kp, kd=kd, segments=segments, h=h, c_fast=c_fast, c_slow=c_slow,
                inversion_modes=inv_modes, friction=friction, **flags)



@dataclass
class RedefinitionRun:
    result: SimulationResult
    y: np.ndarray
    y_desired: np.ndarray
    y_redefined: np.ndarray
    tau_ff: np.ndarray
    summary: Dict


def _plant(arm, backend: str):
    """``forward_dynamics(q, qd, u) -> q''`` of the plant, and which path evaluates it."""
    nq = arm.nq
    if arm.model == "linear":
        A, B, _ = linear_state_space(arm)
        Aq, Bq = A[nq:], B[nq:, 0]
        return (lambda q, qd, u: Aq @ np.concatenate([q, qd]) + Bq * u), "numeric (linear state space)"
    if backend != "numeric":
        try:
            from ..backends.compiled import CompiledModel
            cm = CompiledModel(arm)
            lib, fd = cm.lib, cm.lib.fn("forward_dynamics")
            p, out, uu = cm.p, np.empty(nq), np.empty(1)

            def f(q, qd, u):
                qc, qdc = np.ascontiguousarray(q), np.ascontiguousarray(qd)
                uu[0] = u
                if fd(lib.ptr(qc), lib.ptr(qdc), lib.ptr(uu), lib.ptr(p), lib.ptr(out)):
                    raise FloatingPointError("the mass matrix is not positive definite")
                return out.copy()
            return f, "c"
        except Exception as exc:  # no compiler: the numeric path is the same model
            if backend == "c":
                raise
            import sys
            print(f"flexlink: {exc}; the plant runs on the numeric path", file=sys.stderr)
    nm = NumericModel(arm)
    return (lambda q, qd, u: nm.forward_dynamics(q, qd, [u])[0]), "numeric"


def run_output_redefinition(arm, spec: Dict, sim, progress=None, backend: str = "auto") -> RedefinitionRun:
    """Invert on the linear model of ``arm`` (``inversion_modes`` modes), close the loop on ``arm``'s
    own model: the linear state space for ``model = "linear"``, else the nonlinear plant."""
    inv_arm = type(arm)(arm.with_links(modes=spec["inversion_modes"]).links, 0.0, arm.hub_inertia, "linear")
    A, B, C = linear_state_space(inv_arm)
    dyn = internal_dynamics(A, B, C)
    path = spec["path"]
    t_f = path.duration
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        red = redefine(dyn, path, t_f, spec["segments"], spec["h"], spec["c_fast"], spec["c_slow"],
                       spec["match_velocity"], spec["rest_at_end"])
    notes = [str(w.message) for w in caught]
    for w in caught:
        if issubclass(w.category, IllConditionedWarning):
            import sys
            print(f"flexlink: warning: {w.message}", file=sys.stderr)
    plant_fd, plant_path = _plant(arm, backend)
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
        k = int(round(t / half))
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
        q, qd, tau_s, pulses = run_two_stage(plant_sf, lambda t, q_, qd_: control(t, q_, qd_)[0], t_f,
                                             sim.t_final, sim.dt, theta_f, fr, inertia, q0, qd0, t_out)
        steps = int(np.ceil(sim.t_final / sim.dt - 1e-9))
        tau_ff = np.array([control(t, q[k], qd[k])[1] for k, t in enumerate(t_out)])
        tau = tau_s
    else:
        Y, steps = integrate(rhs, np.concatenate([q0, qd0]), sim.t_final, t_out, sim.integrator, sim.dt,
                             sim.rtol, sim.atol, breaks, progress)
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
        w = w[np.lexsort((np.imag(w), np.real(w)))]
        return [[float(z.real), float(z.imag)] for z in w]
    closed = eigs(A, B)  # Appendix 3.III, on the model the inversion used
    summary = res.summary()
    ff_end = red.evaluate([t_f])["tau"][0]
    summary.update({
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
    })
    return RedefinitionRun(res, y, y_des, y_red, tau_ff, summary)
