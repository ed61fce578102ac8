"""Scenario files (INTERFACE.md): parsing and validation with errors that name the field."""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Optional

import numpy as np

from .arm import Arm, Link

__all__ = ["ScenarioError", "Scenario", "load_scenario", "parse_scenario"]


class ScenarioError(ValueError):
    """A user mistake in a scenario; the message names the field (``arm.link[2].EI: ...``)."""


ARM_KEYS = {"gravity", "hub_inertia", "model", "link", "name"}
LINK_KEYS = {"length", "mass_per_length", "EI", "modes", "mode_family", "mode_tip_load", "tip_mass",
             "tip_inertia", "hub_inertia", "joint_damping", "damping_ratio", "shapes"}
SIM_KEYS = {"t_final", "integrator", "dt", "rtol", "atol", "output_dt", "initial_q", "initial_qd"}
INPUT_KEYS = {
    "rigid_inverse_dynamics": {"type", "path", "final", "initial", "duration"},
    "bang_bang": {"type", "amplitude", "switch", "stop"},
    "table": {"type", "t", "tau"},
    "zero": {"type"},
    "controller": None,  # validated by the controller modules (issues 4 and 5)
}
TOP_KEYS = {"arm", "input", "simulation", "name", "description", "reference", "optimize"}


@dataclass
class Simulation:
    t_final: float = 1.0
    integrator: str = "rk4"
    dt: float = 1e-3
    rtol: float = 1e-8
    atol: float = 1e-10
    output_dt: Optional[float] = None
    initial_q: Optional[np.ndarray] = None
    initial_qd: Optional[np.ndarray] = None


@dataclass
class Scenario:
    arm: Arm
    input: Dict[str, Any]
    simulation: Simulation
    name: str = "scenario"
    raw: Dict[str, Any] = field(default_factory=dict)


def _num(where: str, v, positive=False, nonneg=False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ScenarioError(f"{where}: must be a number, got {v!r}")
    v = float(v)
    if not math.isfinite(v):
        raise ScenarioError(f"{where}: must be finite, got {v}")
    if positive and v <= 0:
        raise ScenarioError(f"{where}: must be > 0, got {v:g}")
    if nonneg and v < 0:
        raise ScenarioError(f"{where}: must be >= 0, got {v:g}")
    return v


def _vec(where: str, v, length: Optional[int] = None) -> np.ndarray:
    if not isinstance(v, (list, tuple)):
        v = [v] if length == 1 else v
    if not isinstance(v, (list, tuple)):
        raise ScenarioError(f"{where}: must be a list of numbers, got {v!r}")
    out = np.array([_num(f"{where}[{i + 1}]", x) for i, x in enumerate(v)], dtype=float)
    if length is not None and out.size != length:
        raise ScenarioError(f"{where}: needs {length} values, got {out.size}")
    return out


def _check_keys(where: str, table: dict, allowed: set):
    if not isinstance(table, dict):
        raise ScenarioError(f"{where}: must be a table")
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise ScenarioError(f"{where}.{unknown[0]}: unknown key (allowed: {', '.join(sorted(allowed))})")


def parse_arm(raw: dict) -> Arm:
    _check_keys("arm", raw, ARM_KEYS)
    links_raw = raw.get("link")
    if not isinstance(links_raw, list) or not links_raw:
        raise ScenarioError("arm.link: at least one [[arm.link]] table is needed")
    links: List[Link] = []
    for i, lr in enumerate(links_raw):
        where = f"arm.link[{i + 1}]"
        _check_keys(where, lr, LINK_KEYS)
        kw = {}
        for key in ("length", "mass_per_length", "EI"):
            if key not in lr:
                raise ScenarioError(f"{where}.{key}: missing")
            kw[key] = _num(f"{where}.{key}", lr[key], positive=True)
        for key in ("tip_mass", "tip_inertia", "hub_inertia", "joint_damping", "damping_ratio"):
            if key in lr:
                kw[key] = _num(f"{where}.{key}", lr[key], nonneg=True)
        modes = lr.get("modes", 2)
        if isinstance(modes, bool) or not isinstance(modes, int) or modes < 0:
            raise ScenarioError(f"{where}.modes: must be a whole number >= 0, got {modes!r}")
        kw["modes"] = modes
        for key in ("mode_family", "mode_tip_load"):
            if key in lr:
                if not isinstance(lr[key], str):
                    raise ScenarioError(f"{where}.{key}: must be a string")
                kw[key] = lr[key]
        if "shapes" in lr:
            kw["shapes"] = list(lr["shapes"])
        try:
            links.append(Link(**kw))
        except ValueError as exc:
            raise ScenarioError(f"{where}.{exc}") from None
    gravity = _num("arm.gravity", raw.get("gravity", 0.0))
    hub = _num("arm.hub_inertia", raw.get("hub_inertia", 0.0), nonneg=True)
    model = raw.get("model", "nonlinear")
    try:
        return Arm(links, gravity=gravity, hub_inertia=hub, model=model)
    except ValueError as exc:
        msg = str(exc)
        raise ScenarioError(msg if msg.startswith("arm.") else f"arm.{msg}") from None


def parse_input(raw: dict, arm: Arm) -> Dict[str, Any]:
    if not isinstance(raw, dict):
        raise ScenarioError("input: must be a table")
    kind = raw.get("type", "zero")
    if kind not in INPUT_KEYS:
        raise ScenarioError(f"input.type: must be one of {', '.join(INPUT_KEYS)}, got {kind!r}")
    allowed = INPUT_KEYS[kind]
    if allowed is not None:
        _check_keys("input", raw, allowed)
    r = arm.r
    out: Dict[str, Any] = {"type": kind}
    if kind == "rigid_inverse_dynamics":
        path = raw.get("path", "quintic")
        if path not in ("quintic", "poly5", "poly7", "poly9"):
            raise ScenarioError(f"input.path: must be 'quintic', 'poly7' or 'poly9', got {path!r}")
        out["path"] = {"quintic": "poly5"}.get(path, path)
        if "final" not in raw:
            raise ScenarioError("input.final: missing")
        out["final"] = _vec("input.final", raw["final"], r)
        out["initial"] = _vec("input.initial", raw.get("initial", [0.0] * r), r)
        out["duration"] = _num("input.duration", raw.get("duration", 1.0), positive=True)
    elif kind == "bang_bang":
        for key in ("amplitude", "switch", "stop"):
            if key not in raw:
                raise ScenarioError(f"input.{key}: missing")
            out[key] = _vec(f"input.{key}", raw[key], r)
        if np.any(out["switch"] < 0) or np.any(out["stop"] < out["switch"]):
            raise ScenarioError("input.stop: each stop must be >= its switch time >= 0")
    elif kind == "table":
        if "t" not in raw or "tau" not in raw:
            raise ScenarioError("input.t: a table input needs t and tau")
        t = _vec("input.t", raw["t"])
        if t.size < 1 or np.any(np.diff(t) <= 0):
            raise ScenarioError("input.t: must be strictly increasing")
        tau_raw = raw["tau"]
        if not isinstance(tau_raw, list) or len(tau_raw) != t.size:
            raise ScenarioError(f"input.tau: needs one row per time ({t.size}), got "
                                f"{len(tau_raw) if isinstance(tau_raw, list) else tau_raw!r}")
        out["t"] = t
        out["tau"] = np.array([_vec(f"input.tau[{k + 1}]", row, r) for k, row in enumerate(tau_raw)])
    elif kind == "controller":
        out.update(raw)
    return out


def parse_simulation(raw: dict, arm: Arm) -> Simulation:
    _check_keys("simulation", raw, SIM_KEYS)
    s = Simulation()
    s.t_final = _num("simulation.t_final", raw.get("t_final", 1.0), positive=True)
    s.integrator = raw.get("integrator", "rk4")
    if s.integrator not in ("rk4", "adaptive"):
        raise ScenarioError(f"simulation.integrator: must be 'rk4' or 'adaptive', got {s.integrator!r}")
    s.dt = _num("simulation.dt", raw.get("dt", 1e-3), positive=True)
    if s.dt > s.t_final:
        raise ScenarioError(f"simulation.dt: must not exceed t_final ({s.t_final:g}), got {s.dt:g}")
    s.rtol = _num("simulation.rtol", raw.get("rtol", 1e-8), positive=True)
    s.atol = _num("simulation.atol", raw.get("atol", 1e-10), positive=True)
    if "output_dt" in raw:
        s.output_dt = _num("simulation.output_dt", raw["output_dt"], positive=True)
    if "initial_q" in raw:
        s.initial_q = _vec("simulation.initial_q", raw["initial_q"], arm.nq)
    if "initial_qd" in raw:
        s.initial_qd = _vec("simulation.initial_qd", raw["initial_qd"], arm.nq)
    return s


def parse_scenario(raw: dict, name: str = "scenario") -> Scenario:
    _check_keys("scenario", raw, TOP_KEYS)
    if "arm" not in raw:
        raise ScenarioError("arm: missing [arm] table")
    arm = parse_arm(raw["arm"])
    inp = parse_input(raw.get("input", {"type": "zero"}), arm)
    sim = parse_simulation(raw.get("simulation", {}), arm)
    return Scenario(arm, inp, sim, raw.get("name", name), raw)


def load_scenario(path) -> Scenario:
    p = Path(path)
    if not p.is_file():
        raise ScenarioError(f"scenario: no such file {str(p)!r}")
    try:
        raw = tomllib.loads(p.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"scenario: {p.name} is not valid TOML ({exc})") from None
    return parse_scenario(raw, p.stem)
