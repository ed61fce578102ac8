"""``flexlink export-controller SCENARIO --out DIR [--sample-time TS]``: the scenario's IMC or RLC as
standalone C (``runtime/control/export.py``; the templates under ``templates/c/controller/``)."""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

from ..scenario.controllers import controller_entry
from ..scenario.parse import ScenarioError
from .errors import UsageError

__all__ = ["EXPORTABLE", "export_controller"]

EXPORTABLE = ("imc", "rlc")


def export_controller(sc, out, sample_time=None, say=None) -> dict:
    """Write the exported controller of scenario ``sc`` into ``out`` (atomically); its summary."""
    from ..control.errors import DesignError
    from ..control.export import STATUS_CODES, export_sources, plan, sil_context
    from ..control.imc import design
    from ..scenario.run import _topology_and_assembly
    from .outdir import atomic_output

    if sc.input.get("type") != "controller":
        raise ScenarioError('input.type: export-controller needs a closed-loop scenario (type = "controller")')
    entry = controller_entry(sc.input)
    if entry.name not in EXPORTABLE:
        raise ScenarioError(f"input.controller: export-controller exports 'imc' and 'rlc', got {entry.name!r}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        spec = entry.parse(sc.input, sc.arm)
    Ts = sample_time if sample_time is not None else spec.sample_time
    if Ts is None:
        raise UsageError("--sample-time: needed (the scenario has no input.sample_time), e.g. --sample-time 1e-3")
    if not (isinstance(Ts, float) and math.isfinite(Ts) and Ts > 0):
        raise UsageError(f"--sample-time: must be a positive number of seconds, got {Ts!r}")
    try:
        des = design(sc.arm, spec)
    except DesignError as exc:
        raise ScenarioError(str(exc)) from None
    if say:
        say(f"exporting the {entry.name} controller of {sc.name} at Ts = {Ts:g} s")
    pl = plan(sc.arm, spec, des, _topology_and_assembly(sc.arm)[0].name, Ts, sc.name)
    files = export_sources(pl, sil_context(sc.arm, spec, sc.simulation, Ts))
    summary = {
        "controller": entry.name,
        "scenario": sc.name,
        "sample_time": Ts,
        "ny": pl.ny,
        "nu": pl.nu,
        "state_size": pl.nz,
        "observer_substeps": pl.substeps,
        "schedule_points": int(pl.grid.size),
        "status_codes": {str(k): v for k, v in STATUS_CODES.items()},
        "files": sorted(files),
    }
    with atomic_output(out) as tmp:
        for rel, text in files.items():
            path = Path(tmp) / rel
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text)
        (Path(tmp) / "controller.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary
