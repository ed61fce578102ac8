"""``flexlink optimize``: the ``[optimize]`` table parsed, the plan solved, its outputs written.

The ``[optimize]`` section of a scenario asks for the joint torques that take the arm from rest at
``initial`` to rest at ``final`` (relative joint angles), at least effort over a fixed ``duration`` or
in the least time.  This module parses and validates that table (``parse_optimize``), hands it to the
planning layer (``flexlink.runtime.plan``: the problem, the RK4 and Radau IIA transcriptions, the warm
start, the rigid baseline and the replay; the reasoning behind the transcriptions is in
``plan.problem``), and writes what a run produces (docs/outputs.md): ``torques.csv``, the replay
scenario ``replay.toml`` (the plan's torque table, replayed as written), ``summary.json``,
``plot.png`` and ``geometry.json`` (the figure and the geometry drawn by ``flexlink.runtime.view``).
The command (``flexlink optimize``: ``--out`` written atomically) is ``flexlink.runtime.app.commands``'s.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..plan import Plan, plan_motion, quintic_min_duration, residual_metrics
from ..plan.replay import REPLAY_RTOL, replay, replay_rigid_quintic, replay_timing, torque_table
from ..schema import check_table, validate
from ..schema import tables as T
from .parse import ScenarioError, arm_sizes

__all__ = [
    "OptimizeSpec",
    "parse_optimize",
    "replay_scenario",
    "run_optimize",
]


@dataclass
class OptimizeSpec:
    objective: str
    final: np.ndarray
    initial: np.ndarray
    duration: float
    intervals: int
    torque_limit: np.ndarray
    torque_rate_limit: np.ndarray | None = None
    deflection_limit: np.ndarray | None = None
    end_effector_path_tolerance: float | None = None
    substeps: int | None = None
    rk4_h_omega: float = 0.25
    hessian: str = "auto"
    compile: str = "auto"
    coast_time: float | None = None
    max_iter: int = 500
    tolerance: float = 1e-8
    min_duration: float | None = None
    max_duration: float | None = None
    time_effort_weight: float = 1e-3
    transcription: str = "auto"
    dynamics: str = "forward"
    collocation_degree: int = 5
    collocation_h_omega: float | None = None  # None: from the damping budget (element_h_omega)
    elements: int | None = None
    ipopt: dict[str, object] = field(default_factory=dict)


def parse_optimize(raw, arm) -> OptimizeSpec:
    """The ``[optimize]`` table, validated against ``schema.tables.OPTIMIZE``; errors name the field
    (``ScenarioError``)."""
    if raw is None:
        raise ScenarioError("optimize: missing [optimize] table")
    check_table(T.OPTIMIZE, raw, "optimize")
    if arm.model != "nonlinear":
        raise ScenarioError(f"arm.model: optimize plans on the nonlinear model, got {arm.model!r}")
    v = validate(T.OPTIMIZE, raw, "optimize", arm_sizes(arm))
    if v["objective"] != "time":
        for key in ("min_duration", "max_duration", "time_effort_weight"):
            if key in raw:
                raise ScenarioError(f"optimize.{key}: only with objective = 'time'")
    s = OptimizeSpec(**v)
    _check_dynamics(s)
    _check_counts(s)
    if s.objective == "time":
        s.min_duration = s.min_duration or 0.1 * s.duration
        s.max_duration = s.max_duration or 1.5 * s.duration
        if not s.min_duration <= s.duration <= s.max_duration:
            raise ScenarioError(
                f"optimize.duration: the initial guess {s.duration:g} s must lie in "
                f"[min_duration, max_duration] = [{s.min_duration:g}, {s.max_duration:g}]"
            )
    return s


def _check_dynamics(s) -> None:
    """``dynamics = "inverse"`` is a collocation of the implicit equations: RK4 shooting (asked for,
    or implied under ``"auto"`` by ``substeps``) integrates the forward dynamics and cannot use it."""
    if s.dynamics != "inverse":
        return
    if s.transcription == "rk4":
        raise ScenarioError(
            "optimize.dynamics: 'inverse' needs transcription = 'radau' or 'auto' "
            "(RK4 shooting integrates the forward dynamics)"
        )
    if s.transcription == "auto" and s.substeps is not None:
        raise ScenarioError(
            "optimize.substeps: implies RK4 shooting under transcription = 'auto', which dynamics = 'inverse' "
            "cannot use (leave substeps out or set transcription = 'radau')"
        )


def _check_counts(s) -> None:
    """The counts given in ``[optimize]`` against the documented limits, before any work."""
    from ..model.limits import check_size

    check_size("optimize.intervals", "optimize_steps", s.intervals, "the shooting intervals")
    if s.substeps is not None:
        check_size(
            "optimize.substeps", "optimize_steps", s.intervals * s.substeps, "the RK4 sub-steps (intervals x substeps)"
        )
    if s.elements is not None:
        check_size(
            "optimize.elements",
            "optimize_steps",
            s.intervals * s.elements * s.collocation_degree,
            "the collocation points (intervals x elements x collocation_degree)",
        )


# ------------------------------------------------------------------------------------ the outputs


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def _toml_table(name, table) -> list[str]:
    lines = [f"[{name}]"]
    subs = []
    for k, v in table.items():
        if isinstance(v, dict):
            subs.append((f"{name}.{k}", v))
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            subs.extend((f"[{name}.{k}]", x) for x in v)
        else:
            lines.append(f"{k} = {_toml_value(v)}")
    out = lines + [""]
    for sub, t in subs:
        if sub.startswith("["):
            body = _toml_table(sub[1:-1], t)
            body[0] = f"[{body[0]}]"
            out += body
        else:
            out += _toml_table(sub, t)
    return out


def replay_scenario(raw_arm: dict, plan: Plan, t_final: float, dt: float, name: str) -> str:
    """The replay scenario: the arm, the optimised torques as a ``table`` input, and the coast."""
    lines = [
        f"name = {json.dumps(name)}",
        f"description = {json.dumps('Replay of the torques planned by flexlink optimize (table input, linear between knots).')}",
        "",
    ]
    lines += _toml_table("arm", raw_arm)
    table = torque_table(plan)
    lines += [
        "[input]",
        'type = "table"',
        f"t = {_toml_value(table['t'])}",
        "tau = [" + ", ".join(_toml_value(row) for row in table["tau"]) + "]",
        "",
    ]
    sim = {"t_final": t_final, "integrator": "rk4", "dt": dt, "output_dt": dt}
    if np.any(plan.q_initial != 0):
        sim["initial_q"] = plan.q_initial
    lines += _toml_table("simulation", sim)
    return "\n".join(lines)


def _failed_replay_summary(plan: Plan, spec: OptimizeSpec, exc: Exception) -> dict:
    """The summary of a plan whose replay blew up (a failed plan's best iterate may not replay)."""
    return {
        "objective": plan.objective,
        "objective_kind": spec.objective,
        "duration": plan.duration,
        "solve_time_s": plan.solve_time_s,
        "iterations": plan.iterations,
        "status": plan.status,
        "success": False,
        "replay_error": str(exc),
        "transcription": plan.stats["transcription"],
        "dynamics": plan.stats["dynamics"],
    }


DEFINITIONS = {
    "residual_vibration": "max over links and over the coasting window t >= duration of |w_i(t) - w_i*| (m), "
    "w_i the tip deflection of link i in its base frame, w_i* its static value at rest "
    "at final; the larger of the RK4 and adaptive replays",
    "final_abs_error": "max over joints and over the coasting window of |theta_j(t) - final_j| (rad); the larger "
    "of the two replays",
    "objective": "int |tau|^2 dt (N^2 m^2 s) for effort, the duration (s) for time",
}


def _summary(arm, plan: Plan, spec: OptimizeSpec, run_rk4, run_ad, dt: float, coast: float) -> dict:
    """``summary.json`` of a replayed plan (docs/outputs.md), without the rigid baseline's keys."""
    W = arm.tip_matrix()
    m_rk4 = residual_metrics(arm, run_rk4.t, run_rk4.q, plan.duration, spec.final, plan.q_final)
    m_ad = residual_metrics(arm, run_ad.t, run_ad.q, plan.duration, spec.final, plan.q_final)
    return {
        "objective": plan.objective,
        "objective_kind": spec.objective,
        "duration": plan.duration,
        "effort": plan.stats["effort"],
        "solve_time_s": plan.solve_time_s,
        "solve_cpu_s": plan.stats["solve_cpu_s"],
        "build_time_s": plan.build_time_s,
        "iterations": plan.iterations,
        "status": plan.status,
        "success": plan.success,
        "final_abs_error": max(m_rk4["final_abs_error"], m_ad["final_abs_error"]),
        "residual_vibration": max(m_rk4["residual_vibration"], m_ad["residual_vibration"]),
        "max_abs_torque": np.abs(run_rk4.tau).max(axis=0).tolist(),
        "max_tip_deflection": np.abs(run_rk4.q @ W.T).max(axis=0).tolist(),
        "max_tip_deflection_adaptive": np.abs(run_ad.q @ W.T).max(axis=0).tolist(),
        "max_abs_torque_rate": (
            np.abs(np.diff(plan.tau, axis=0)).max(axis=0) / (plan.duration / spec.intervals)
        ).tolist(),
        "max_ee_deviation": float(run_rk4.deviation.max()),
        "replay": {
            "rk4": {**m_rk4, "dt": dt, "steps": run_rk4.steps},
            "adaptive": {**m_ad, "rtol": REPLAY_RTOL, "steps": run_ad.steps},
        },
        "coast_time": coast,
        "intervals": spec.intervals,
        "substeps": plan.substeps,
        "hessian": plan.hessian,
        "compile": plan.compile,
        "omega_max": plan.omega_max,
        "h_omega": plan.stats["h_omega"],
        "transcription": plan.stats["transcription"],
        "dynamics": plan.stats["dynamics"],
        "warm_start": plan.stats["warm_start"],
        "warm_start_duration": plan.stats["warm_start_duration"],
        "elements_per_interval": plan.stats["elements"],
        "collocation_degree": plan.stats["collocation_degree"],
        "n_variables": plan.stats["n_variables"],
        "n_constraints": plan.stats["n_constraints"],
        "holding_torque": plan.tau_final.tolist(),
        "definitions": dict(DEFINITIONS),
    }


def _add_baseline(summary: dict, arm, plan: Plan, spec: OptimizeSpec, base) -> None:
    """The rigid quintic of the same duration (its replay ``base``) and the shortest one within the
    torque limits, into ``summary``."""
    mb = residual_metrics(arm, base.t, base.q, plan.duration, spec.final, plan.q_final)
    summary["rigid_quintic"] = {
        **mb,
        "max_abs_torque": np.abs(base.tau).max(axis=0).tolist(),
        "duration": plan.duration,
    }
    summary["vibration_ratio"] = (
        mb["residual_vibration"] / summary["residual_vibration"] if summary["residual_vibration"] > 0 else float("inf")
    )
    summary["quintic_min_duration"] = quintic_min_duration(arm, spec.initial, spec.final, spec.torque_limit)


def run_optimize(sc, out_dir, say=None, show_progress=True, baseline=True) -> dict:
    """Plan, write ``torques.csv``, ``replay.toml``, replay it (RK4 and adaptive, in C), compare with
    the rigid quintic of the same duration, write ``summary.json`` and ``plot.png``; returns the summary."""
    from ..backends.compiled import CompiledModel
    from .parse import load_scenario

    say = say or (lambda m: None)
    arm = sc.arm
    spec = parse_optimize(sc.raw.get("optimize"), arm)
    plan = plan_motion(arm, spec, show_progress=show_progress, say=say)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    header = "t," + ",".join(f"tau_{i + 1}" for i in range(arm.r))
    np.savetxt(
        out / "torques.csv", np.column_stack([plan.t, plan.tau]), delimiter=",", header=header, comments="", fmt="%.17g"
    )
    sim_dt = sc.simulation.dt if "simulation" in sc.raw and "dt" in sc.raw["simulation"] else np.inf
    coast, t_final, dt = replay_timing(arm, plan, spec.intervals, spec.coast_time, sim_dt)
    replay_path = out / "replay.toml"
    replay_path.write_text(replay_scenario(sc.raw["arm"], plan, t_final, dt, f"{sc.name}_replay"))
    rep = load_scenario(replay_path)  # the written scenario is what is replayed
    cm = CompiledModel(rep.arm)
    s = rep.simulation
    say(f"replaying {replay_path.name} through the C loop (RK4 dt = {dt:.3g} s, and adaptive) to t = {t_final:.3g} s")
    try:
        run_rk4, run_ad = replay(cm, rep.input, s.t_final, s.initial_q, s.dt, s.output_dt)
    except FloatingPointError as exc:  # a failed plan's best iterate may not replay: still write what we have
        summary = _failed_replay_summary(plan, spec, exc)
        (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        return summary
    W = arm.tip_matrix()
    summary = _summary(arm, plan, spec, run_rk4, run_ad, dt, coast)
    runs = {"optimised": (run_rk4, W)}
    if baseline:
        base = replay_rigid_quintic(cm, spec.initial, spec.final, plan.duration, t_final, s.initial_q, dt)
        _add_baseline(summary, arm, plan, spec, base)
        runs["rigid quintic"] = (base, W)
    from ..view.plots import plot_plan
    from ..view.viewer import write_plan_geometry

    plot_plan(
        out / "plot.png",
        runs,
        plan.duration,
        arm.r,
        f"{sc.name}: {spec.objective}-optimal rest-to-rest plan vs rigid inverse-dynamics quintic",
    )
    write_plan_geometry(out, arm, run_rk4, runs.get("rigid quintic", (None,))[0], W, f"{sc.name}: plan")
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary
