"""Running a scenario: the one path the CLI, the reports, the benchmarks and the sweeps share.

``run_scenario(scenario, backend)`` picks the backend (``flexlink.runtime.backends.select``), runs the open
loop or the registered controller, and returns a ``Run``: the ``SimulationResult``, the summary that
``summary.json`` holds, the controller's own run object (``detail``) and the notes to show the user.
``Run.write(out_dir)`` writes the output directory.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..backends.select import select
from ..model.deprecated import renamed_keyword
from ..model.numeric import numeric_model
from ..sim.simulate import SimulationResult, open_loop_input, run_open_loop, run_open_loop_compiled
from .parse import Scenario, ScenarioError

__all__ = [
    "Run",
    "deflection_check",
    "fe_model_runner",
    "model_hash",
    "open_loop_run",
    "open_loop_runner",
    "run_scenario",
]


@dataclass
class Run:
    """One scenario run: ``result`` (the ``SimulationResult``), ``summary`` (what ``summary.json``
    holds), ``kind`` (``"open_loop"`` or the controller's name), ``detail`` (the controller's own run
    object: tracking signals, design), ``notes`` (messages for the user); ``write(out_dir)``."""

    scenario: Scenario
    result: SimulationResult
    summary: dict
    kind: str  # "open_loop" or the controller's registry name
    detail: Any = None  # PrescribedResult / ControllerRun / RedefinitionRun for closed loops
    notes: list[str] = field(default_factory=list)
    plant: object = None  # the simulated Arm when it differs from the scenario's ([input.plant_factors])

    def write(self, out_dir, plot: bool = True) -> Path:
        """``timeseries.csv``, ``summary.json``, ``plot.png`` (+ ``tracking.*`` for controllers) and
        ``geometry.json`` (the drawn arm, ``flexlink.runtime.view.viewer``); ``plot=False`` writes every
        file but the figures (``plot.png``, ``tracking.png``) and never imports matplotlib."""
        from ..view.viewer import desired_end_effector, write_geometry

        out = self._write_tables(out_dir, plot)
        res = self.result
        write_geometry(out, self.plant or self.scenario.arm, res.t, res.q, res.ee, desired_end_effector(self))
        return out

    def _write_tables(self, out_dir, plot: bool = True):
        from .output import write_controller_run, write_prescribed_run, write_redefinition_run, write_run

        arm, name = self.scenario.arm, self.scenario.name
        if self.kind == "open_loop":
            return write_run(out_dir, self.result, arm, self.summary, title=name, plot=plot)
        if self.kind == "prescribed_motion":
            return write_prescribed_run(out_dir, self.detail, self.scenario.arm, self.summary, title=name, plot=plot)
        if self.kind == "output_redefinition":
            return write_redefinition_run(out_dir, self.detail, arm, self.summary, title=name, plot=plot)
        title = f"{name} ({self.kind})"
        return write_controller_run(out_dir, self.result, self.detail, arm, self.summary, title=title, plot=plot)


def _topology_and_assembly(arm):
    """``(Topology, "symbolic" | "noc")``: the arm's generated-model topology and the assembly the
    compiled runtime chooses for it."""
    from ..backends.compiled import choose_assembly

    topo = arm.topology()
    return topo, choose_assembly(topo)


def model_hash(arm) -> str:
    """The hash of the generated model this topology uses (as in generated/<model>/MODEL_HASH)."""
    from flexlink.codegen.hashes import model_hash as generated_hash

    topo, assembly = _topology_and_assembly(arm)
    return generated_hash(topo, assembly=assembly)


def _assembly(arm, backend: str) -> dict:
    """``{"assembly": "symbolic" | "noc"}`` for runs on the generated C (which path built the model)."""
    return {"assembly": _topology_and_assembly(arm)[1]} if backend == "c" else {}


def _say_default(message: str):
    import sys

    print(f"flexlink: {message}", file=sys.stderr, flush=True)


def open_loop_runner(sc: Scenario, backend: str = "auto", say: Callable[[str], None] = _say_default):
    """``(run(t_out=None, on_progress=None) -> SimulationResult, tau(t), backend name)`` of an open-loop
    scenario on the selected backend (also used by ``verify-fe`` with its own output times)."""
    if sc.input["type"] == "controller":
        raise ScenarioError("input.type: this command compares open-loop runs; closed-loop inputs are not supported")
    sel = select(sc.arm, backend, say=say)
    if sel.note:
        say(sel.note)
    s = sc.simulation
    tau, breaks = open_loop_input(sc.input, sc.arm)

    def run(output_dt=None, on_progress=None) -> SimulationResult:
        out_dt = output_dt if output_dt is not None else s.output_dt
        if sel.compiled is not None:
            return run_open_loop_compiled(
                sel.compiled,
                sc.input,
                s.t_final,
                s.initial_q,
                s.initial_qd,
                s.integrator,
                s.dt,
                s.rtol,
                s.atol,
                out_dt,
                breaks,
                on_progress,
            )
        return run_open_loop(
            numeric_model(sc.arm),
            tau,
            s.t_final,
            s.initial_q,
            s.initial_qd,
            s.integrator,
            s.dt,
            s.rtol,
            s.atol,
            out_dt,
            breaks,
            on_progress,
        )

    return run, tau, sel.name


def _prescribed(sc: Scenario, backend, on_progress, say) -> Run:
    """A joint driven along a prescribed angle; the model in C (``--backend c``, the loop in
    Python) or numpy (default and ``auto``: the loop dominates, so C buys little here)."""
    from ..sim.prescribed import prescribed_summary, run_prescribed

    sel = select(sc.arm, backend, say=say) if backend == "c" else select(sc.arm, "numeric")
    model = sel.compiled if sel.compiled is not None else numeric_model(sc.arm)
    s = sc.simulation
    pr = run_prescribed(
        model,
        sc.arm,
        sc.input,
        s.t_final,
        s.initial_q,
        s.initial_qd,
        s.integrator,
        s.dt,
        s.rtol,
        s.atol,
        s.output_dt,
        on_progress,
    )
    summary = prescribed_summary(pr, sc.arm)
    summary.update(
        {
            "model_hash": model_hash(sc.arm),
            "scenario": sc.name,
            "integrator": s.integrator,
            "backend": "c (model functions in C, loop in Python)" if sel.compiled is not None else "numeric",
        }
    )
    if pr.diverged:  # the one rule (runtime.model.stability.RANGE_RULE): a failed run, nothing written
        from ..model.errors import RunError

        raise RunError(
            f"{pr.message}; nothing written (runtime.sim.prescribed.run_prescribed returns the run up to there)"
        )
    return Run(sc, pr.result, summary, "prescribed_motion", pr, [])


def _open_loop(sc: Scenario, backend, on_progress, say) -> Run:
    from ..model.errors import RunError
    from ..model.stability import blowup_message
    from .guards import check_step_size

    check_step_size(sc)  # RK4's step against the arm's fastest mode, before any work
    run, _, name = open_loop_runner(sc, backend, say)
    s = sc.simulation
    try:
        res = run(on_progress=on_progress)
    except (FloatingPointError, np.linalg.LinAlgError) as exc:
        t_fail = getattr(exc, "t_fail", None)  # the numeric path's blow-ups (the C path says it itself)
        if t_fail is None:
            raise
        raise RunError(
            blowup_message(sc.arm, getattr(exc, "what", "the state became non-finite"), t_fail, s.dt, s.integrator)
        ) from None
    return open_loop_run(sc, res, name)


def open_loop_run(sc: Scenario, res: SimulationResult, backend_name: str, hash_: str | None = None) -> Run:
    """The ``Run`` of an open-loop result and its summary (``_open_loop``'s, and the batched sweep's:
    one function, so both give the same numbers); ``backend_name`` is the selected backend's name,
    ``hash_`` the arm's ``model_hash`` when the caller has it (the batched sweep: one per model)."""
    summary = res.summary()
    summary.update(
        {
            "model_hash": model_hash(sc.arm) if hash_ is None else hash_,
            "backend": backend_name,
            "scenario": sc.name,
            "integrator": sc.simulation.integrator,
            **_assembly(sc.arm, backend_name),
            "max_abs_torque": np.abs(res.tau).max(axis=0).tolist(),
            "energy_final": float(res.energy[-1]),
        }
    )
    return Run(sc, res, summary, "open_loop")


def _manifold_controller(sc: Scenario, entry, backend, on_progress, say, spec_overrides=None, diagnostics=None) -> Run:
    from ..control.imc import controller_metrics, plant_arm, run_controller

    spec = entry.parse(sc.input, sc.arm)
    for key, value in (spec_overrides or {}).items():  # a study's variations of the parsed design
        if not hasattr(spec, key):
            raise ScenarioError(f"input: the {entry.name} controller has no setting {key!r}")
        setattr(spec, key, value)
    sel = select(sc.arm, backend, closed_loop=True)
    if sel.note:
        say(sel.note)
    name = _topology_and_assembly(sc.arm)[0].name
    if spec.sample_time is not None:  # the exported discrete-time controller on the continuous plant
        from ..control.sampled import run_sampled

        run = run_sampled(sc.arm, spec, sc.simulation, name, sel.name, on_progress, say=say)
    else:
        run = run_controller(sc.arm, spec, sc.simulation, name, sel.name, on_progress, say=say, **(diagnostics or {}))
    plant = plant_arm(sc.arm, spec)
    nm = numeric_model(plant)  # the simulated arm ([input.plant_factors])
    ee, ee_v = nm.end_effector(run.q, run.qd)
    res = SimulationResult(
        run.t, run.q, run.qd, run.tau, ee, ee_v, nm.shadow(run.q), nm.energy(run.q, run.qd), run.steps, run.wall_time_s
    )
    summary = res.summary()
    summary.update(controller_metrics(run, sc.arm, ee))
    sj = spec.schedule_joint
    left = spec.schedule_points > 1 and bool(
        np.any(run.q[:, sj] < spec.schedule_range[0] - 1e-9) or np.any(run.q[:, sj] > spec.schedule_range[1] + 1e-9)
    )
    summary.update(
        {
            "controller": entry.name,
            "model_hash": model_hash(sc.arm),
            "backend": "c (CasADi-generated closed loop)" if sel.name == "c" else "casadi (interpreted)",
            "scenario": sc.name,
            "integrator": "rk4",
            "trajectory_end": float(spec.path.duration),
            "schedule_range_left": left,
        }
    )
    if spec.sample_time is not None:
        codes = run.samples.status
        summary.update(
            {
                "sample_time": float(spec.sample_time),
                "delay_samples": spec.delay_samples,
                "controller": entry.name,
                "backend": "exported C controller (sampled data), plant "
                + ("CasADi-generated C" if sel.name == "c" else "CasADi (interpreted)"),
                "controller_status": {str(c): int(np.sum(codes == c)) for c in np.unique(codes)},
            }
        )
    notes = []
    if left:
        notes.append(
            f"warning: joint {sj + 1} left the gain schedule's range {list(spec.schedule_range)}; "
            "the gains were held at the table's ends"
        )
    return Run(sc, res, summary, entry.name, run, notes, plant=plant)


def _redefinition_controller(
    sc: Scenario, entry, backend, on_progress, say, spec_overrides=None, diagnostics=None
) -> Run:
    from ..control.redefinition import run_output_redefinition

    spec = entry.parse(sc.input, sc.arm)
    for key, value in (spec_overrides or {}).items():
        if key not in spec:
            raise ScenarioError(f"input: the {entry.name} controller has no setting {key!r}")
        spec[key] = value
    from .guards import check_redefinition_step

    check_redefinition_step(sc, spec["kp"], spec["kd"])  # RK4's step against the closed loop, before any work
    compiled = None
    if sc.arm.model == "nonlinear":
        sel = select(sc.arm, backend, say=say)
        if sel.note:
            say(f"{sel.note} (the plant)")
        compiled = sel.compiled
    else:
        select(sc.arm, backend)  # --backend c on the linear model: the one-line refusal
    run = run_output_redefinition(sc.arm, spec, sc.simulation, on_progress, compiled, say=say)
    summary = run.summary
    summary.update(
        {
            "model_hash": model_hash(sc.arm),
            "backend": summary["plant"],
            "scenario": sc.name,
            "integrator": sc.simulation.integrator,
        }
    )
    if spec.get("sample_time") is not None:
        summary.update({"sample_time": float(spec["sample_time"]), "delay_samples": spec["delay_samples"]})
    return Run(sc, run.result, summary, entry.name, run)


_FAMILIES = {"manifold": _manifold_controller, "redefinition": _redefinition_controller}

DEFLECTION_WARNING = 0.10  # tip deflection / link length beyond which the assumed modes lose accuracy
# tip deflection / link length beyond which a link's foreshortening (of order w^2 / L: 1e-4 L here) is worth
# keeping: ch2 Ex3 (2.7%) is 2.5e-4 m off a geometrically exact FE without geometric_stiffening and
# 3e-5 m with it (reports/gaps.md, section 7)
FORESHORTENING_NOTE = 0.01


def deflection_check(run: Run) -> Run:
    """``max_tip_deflection_ratio`` in the summary (largest tip deflection over link length, per link)
    and a note when it passes 10%: the assumed-mode model is a small-deflection model. A run that
    left the model's range (``flexlink.runtime.model.stability.RANGE_RULE``, at any output sample) fails."""
    from ..model.errors import RunError
    from ..model.stability import RANGE_RULE, range_violation, tip_deflections

    arm = run.scenario.arm
    bad = range_violation(arm, run.result.q, run.result.t)
    if bad is not None:
        raise RunError(f"the model left its range ({RANGE_RULE}): {bad[1]}; nothing written")
    L = np.array([lk.length for lk in arm.links])
    ratio = np.abs(tip_deflections(arm, run.result.q)).max(axis=0) / L
    run.summary["max_tip_deflection_ratio"] = ratio.tolist()
    worst = int(np.argmax(ratio))
    if ratio[worst] > DEFLECTION_WARNING:
        run.notes.append(
            f"warning: link {worst + 1}'s tip deflection reaches {100 * ratio[worst]:.0f}% of its "
            "length, beyond the small-deflection range of the assumed modes; consider "
            "`flexlink verify-fe` to compare with a geometrically exact model"
        )
    short = [
        i
        for i, lk in enumerate(arm.links)
        if lk.modes and not lk.geometric_stiffening and ratio[i] > FORESHORTENING_NOTE
    ]
    if short:
        i = max(short, key=lambda k: ratio[k])
        w = ratio[i] * L[i]
        run.notes.append(
            f"note: link {i + 1}'s tip deflects {100 * ratio[i]:.1f}% of its length; its foreshortening "
            f"(of order w^2/L = {w * w / L[i]:.2g} m) is left out unless geometric_stiffening = true "
            "(docs/limits.md: modes and stiffening)"
        )
    return run


def run_scenario(
    sc: Scenario,
    backend: str = "auto",
    on_progress: Callable[[float], None] | None = None,
    say: Callable[[str], None] = _say_default,
    spec_overrides: dict | None = None,
    diagnostics: dict | None = None,
    *,
    progress: Callable[[float], None] | None = None,
) -> Run:
    """Run the validated scenario ``sc`` on ``backend`` (``"auto"``, ``"c"``, ``"numeric"``).

    ``on_progress(fraction)`` is called as the run advances (0 to 1); ``say(message)`` gets the
    one-line notes (a build, a fallback).  ``progress=`` is the old name of ``on_progress=``
    (deprecated: a DeprecationWarning, removed in the next release).

    ``spec_overrides`` replace settings of a controller's parsed specification (studies that vary a
    design, e.g. ``{"r_weight": 0.01}``); ``diagnostics`` go to the closed-loop builder
    (``plant_first_order``).

    Design errors of a controller become ``ScenarioError`` naming the setting; a run that blows up
    raises ``FloatingPointError``; an unavailable backend ``BackendUnavailable``.
    """
    on_progress = renamed_keyword("run_scenario", "progress", "on_progress", progress, on_progress)
    if sc.input["type"] == "prescribed_motion":
        return _prescribed(sc, backend, on_progress, say)
    if sc.input["type"] != "controller":
        return deflection_check(_open_loop(sc, backend, on_progress, say))
    # the control layer is imported only for a controller: an open-loop run never loads it
    from ..control.errors import DesignError
    from .controllers import controller_entry

    try:
        entry = controller_entry(sc.input)
        return deflection_check(
            _FAMILIES[entry.family](sc, entry, backend, on_progress, say, spec_overrides, diagnostics)
        )
    except DesignError as exc:
        raise ScenarioError(str(exc)) from None


def fe_model_runner(sc: Scenario, backend: str = "auto", say: Callable[[str], None] = _say_default):
    """``model_run(t_out) -> (SimulationResult, tau)`` for ``verify-fe``: the assumed-mode model on
    the selected backend, sampled at ``t_out``'s spacing."""
    run, tau, _ = open_loop_runner(sc, backend, say)

    def model_run(t_out):
        return run(output_dt=float(t_out[1] - t_out[0])), tau

    return model_run
