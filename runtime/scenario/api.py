"""Python entry points that validate like a scenario file: ``simulate(arm, input, t_final, ...)``.

The input and simulation settings are the ``[input]`` and ``[simulation]`` tables of a scenario
as Python values (numbers, lists, numpy arrays, dicts), checked by the same parsers, so a mistake
raises the same one-line ``ScenarioError`` (``input.path: must be 'quintic' or 'polyN' ...``).
A callable ``input`` is a state-feedback policy ``tau = input(t, x)``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..sim.dynamics import simulate_policy
from ..sim.simulate import SimulationResult
from .parse import Scenario, ScenarioError, parse_input, parse_simulation
from .run import run_scenario

__all__ = ["simulate"]


def _plain(v):
    """numpy values as the TOML types the parsers check (arrays -> lists, numpy scalars -> float/int)."""
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, np.generic):
        return v.item()
    return v


def simulate(
    arm,
    input: dict | Callable | None = None,
    t_final: float = 1.0,
    *,
    backend: str = "auto",
    name: str = "python",
    **simulation,
) -> SimulationResult:
    """Run ``arm`` under ``input`` for ``t_final`` seconds; returns the ``SimulationResult``.

    ``input``: an ``[input]`` table as a dict (``{"type": "bang_bang", "amplitude": [1.0],
    "switch": [0.1], "stop": [0.2]}``, or a controller), ``None`` for no torque, or a callable
    policy ``tau = input(t, x)`` with ``x = [q; qd]``.  ``simulation``: the other ``[simulation]``
    keys (``integrator``, ``dt``, ``rtol``, ``atol``, ``output_dt``, ``initial_q``, ``initial_qd``).
    ``backend``: ``"auto"``, ``"c"`` or ``"numeric"``.  Notes (a backend fallback, warnings) go
    to ``result.message``.
    """
    sim = parse_simulation(_plain({"t_final": t_final, **simulation}), arm)
    if callable(input):
        return simulate_policy(
            arm,
            input,
            sim.t_final,
            sim.initial_q,
            sim.initial_qd,
            sim.integrator,
            sim.dt,
            sim.rtol,
            sim.atol,
            sim.output_dt,
            backend,
        )
    if input is not None and not isinstance(input, dict):
        raise ScenarioError(
            f"input: must be a table (dict), a policy tau = f(t, x) or None, got {type(input).__name__}"
        )
    raw = _plain(input if input is not None else {"type": "zero"})
    sc = Scenario(arm, parse_input(raw, arm), sim, name, {"input": raw})
    notes: list[str] = []
    run = run_scenario(sc, backend, say=notes.append)
    res = run.result
    res.message = "; ".join(notes + list(run.notes))
    if res.modes is None:
        res.modes = tuple(arm.modes)
    return res
