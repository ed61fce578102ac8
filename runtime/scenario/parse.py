"""Scenario files: parsing and validation with errors that name the field."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..model import limits
from ..model.arm import Arm, Link
from ..model.limits import InputError, LimitError
from ..schema import check_table, check_value, polynomial_order, validate
from ..schema import tables as T

__all__ = ["LimitError", "Scenario", "ScenarioError", "load_scenario", "parse_scenario", "polynomial_order"]


ScenarioError = InputError  # a user mistake in a scenario; the message names the field


@dataclass
class Simulation:
    """The ``[simulation]`` table (defaults: the schema's)."""

    t_final: float = T.SIMULATION["t_final"].default
    integrator: str = T.SIMULATION["integrator"].default
    dt: float = T.SIMULATION["dt"].default
    rtol: float = T.SIMULATION["rtol"].default
    atol: float = T.SIMULATION["atol"].default
    output_dt: float | None = None
    initial_q: np.ndarray | None = None
    initial_qd: np.ndarray | None = None


@dataclass
class Scenario:
    arm: Arm
    input: dict[str, Any]
    simulation: Simulation
    name: str = "scenario"
    raw: dict[str, Any] = field(default_factory=dict)


def parse_arm(raw: dict) -> Arm:
    """The ``[arm]`` table as an ``Arm`` (its keys: ``schema.tables.ARM`` and ``LINK``)."""
    v = validate(T.ARM, raw, "arm")
    links: list[Link] = []
    for i, kw in enumerate(v["link"]):
        try:
            links.append(Link(**kw))
        except ValueError as exc:
            raise ScenarioError(f"arm.link[{i + 1}].{exc}") from None
    limits.check_size(
        "arm.link",
        "coordinates",
        len(links) + sum(lk.modes for lk in links),
        "the number of coordinates (links + modes)",
    )
    try:
        return Arm(links, gravity=v["gravity"], hub_inertia=v["hub_inertia"], model=v["model"])
    except ValueError as exc:
        msg = str(exc)
        raise ScenarioError(msg if msg.startswith("arm.") else f"arm.{msg}") from None


def arm_sizes(arm: Arm) -> dict[str, int]:
    """The sizes the schema's lengths and defaults name: joints ``r``, coordinates ``nq``, modal
    coordinates ``nL``, and ``modes``, the first link's modes."""
    return {"r": arm.r, "nq": arm.nq, "nL": arm.nq - arm.r, "modes": arm.links[0].modes}


def parse_input(raw: dict, arm: Arm) -> dict[str, Any]:
    """The ``[input]`` table: its ``type`` picks the table it is checked against (``schema.tables.INPUTS``)."""
    if not isinstance(raw, dict):
        raise ScenarioError("input: must be a table")
    kind = raw.get("type", "zero")
    if not isinstance(kind, str) or kind not in T.INPUTS:
        raise ScenarioError(f"input.type: must be one of {', '.join(map(repr, T.INPUTS))}, got {kind!r}")
    if kind == "controller":  # validated by the controller's own parser (controllers.py)
        return {"type": kind, **raw}
    if kind == "prescribed_motion":
        return parse_prescribed_input(raw, arm)
    table = T.INPUTS[kind]
    assert table is not None  # only "controller" and "prescribed_motion" (above) have their own parsers
    out: dict[str, Any] = {"type": kind, **validate(table, raw, "input", arm_sizes(arm))}
    if kind == "bang_bang":
        if np.any(out["switch"] < 0) or np.any(out["stop"] < out["switch"]):
            raise ScenarioError("input.stop: each stop must be >= its switch time >= 0")
    elif kind == "table":
        t = out["t"]
        if t.size < 1 or np.any(np.diff(t) <= 0):
            raise ScenarioError("input.t: must be strictly increasing")
        if len(out["tau"]) != t.size:
            raise ScenarioError(f"input.tau: needs one row per time ({t.size}), got {len(out['tau'])}")
    return out


def parse_prescribed_input(raw: dict, arm) -> dict:
    """Validate an ``[input] type = "prescribed_motion"`` table (errors name the field)."""
    v = validate(T.PRESCRIBED, raw, "input", arm_sizes(arm))
    out = {"type": "prescribed_motion", "joint": v["joint"], "profile": v["profile"]}
    if v["profile"] == "spin_up":
        for key in ("omega", "ramp_time"):
            if key not in v:
                raise ScenarioError(f"input.{key}: {T.PRESCRIBED[key].missing}")
            out[key] = v[key]
    else:
        if "t" not in v or "angle" not in v:
            raise ScenarioError("input.t: profile = 'table' needs t and angle")
        t = v["t"]
        if t.size < 2 or np.any(np.diff(t) <= 0):
            raise ScenarioError("input.t: needs at least two strictly increasing times")
        if v["angle"].size != t.size:
            raise ScenarioError(f"input.angle: needs {t.size} values, got {v['angle'].size}")
        out["t"], out["angle"] = t, v["angle"]
    if "others" in v:
        kind = v["others"].get("type", "zero")
        if kind not in ("zero", "bang_bang", "table"):
            raise ScenarioError(f"input.others.type: must be 'zero', 'bang_bang' or 'table', got {kind!r}")
        try:
            out["others"] = parse_input(v["others"], arm)
        except ScenarioError as exc:
            raise ScenarioError(str(exc).replace("input.", "input.others.", 1)) from None
    return out


def parse_simulation(raw: dict, arm: Arm) -> Simulation:
    """The ``[simulation]`` table (its keys: ``schema.tables.SIMULATION``), with its size limits."""
    s = Simulation(**validate(T.SIMULATION, raw, "simulation", arm_sizes(arm)))
    if s.dt > s.t_final:
        raise ScenarioError(f"simulation.dt: must not exceed t_final ({s.t_final:g}), got {s.dt:g}")
    check_simulation_size(s, arm)
    return s


def check_simulation_size(s: Simulation, arm: Arm):
    """The step / output / memory limits (runtime/model/limits.py) of a checked ``[simulation]``."""
    if s.integrator == "rk4":
        limits.check_size(
            "simulation.dt",
            "steps",
            s.t_final / s.dt,
            f"t_final / dt = {s.t_final:g} / {s.dt:g}, the number of RK4 steps,",
        )
    rows = s.t_final / (s.output_dt or s.dt) + 1
    limits.check_size(
        "simulation.output_dt" if s.output_dt else "simulation.dt",
        "output_rows",
        rows,
        "the number of output samples (t_final / output_dt, or / dt without output_dt)",
    )
    # t, q, qd, tau, end effector and its velocity, shadow, energy, deviation; held about 3 times over
    # (states, derived outputs, the CSV formatting) before the files are written
    columns = 1 + 2 * arm.nq + arm.r + 4 + 2 + 2
    limits.check_size(
        "simulation.output_dt" if s.output_dt else "simulation.dt",
        "memory_bytes",
        3 * 8 * columns * rows,
        "the memory of the sampled outputs (bytes)",
    )


def parse_scenario(raw: dict, name: str = "scenario") -> Scenario:
    """A ``Scenario`` (``arm``, ``input``, ``simulation``, ``name``) from the TOML document as a dict;
    a mistake raises ``ScenarioError`` naming the field."""
    check_table(T.TOP, raw, "scenario")
    if "arm" not in raw:
        raise ScenarioError(f"arm: {T.TOP['arm'].missing}")
    arm = parse_arm(raw["arm"])
    inp = parse_input(raw.get("input", {"type": "zero"}), arm)
    sim = parse_simulation(raw.get("simulation", {}), arm)
    title = check_value("name", T.TOP["name"], raw.get("name", name), {})
    return Scenario(arm, inp, sim, title, raw)


def load_scenario(path) -> Scenario:
    """Read and validate the scenario file ``path`` (TOML); see the scenario reference for its keys."""
    p = Path(path)
    if not p.is_file():
        raise ScenarioError(f"scenario: no such file {str(p)!r}")
    try:
        size = p.stat().st_size
        limits.check_size("scenario", "scenario_bytes", size, f"the size of {p.name} (bytes)")
        data = p.read_bytes()
    except OSError as exc:
        raise ScenarioError(f"scenario: cannot read {str(p)!r} ({exc.strerror or exc})") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"scenario: {p.name} is not UTF-8 text (byte {exc.start}); save it as UTF-8") from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"scenario: {p.name} is not valid TOML ({exc})") from None
    except RecursionError:
        raise ScenarioError(f"scenario: {p.name} nests arrays or tables too deeply to be a scenario") from None
    return parse_scenario(raw, p.stem)
