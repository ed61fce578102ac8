"""Scenario files: parsing and validation with errors that name the field."""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..model import limits
from ..model.arm import Arm, Link
from ..model.limits import InputError, LimitError

__all__ = ["LimitError", "Scenario", "ScenarioError", "load_scenario", "parse_scenario", "polynomial_order"]


ScenarioError = InputError  # a user mistake in a scenario; the message names the field


ARM_KEYS = {"gravity", "hub_inertia", "model", "link", "name"}
LINK_KEYS = {
    "length",
    "mass_per_length",
    "EI",
    "modes",
    "mode_family",
    "mode_tip_load",
    "tip_mass",
    "tip_inertia",
    "hub_inertia",
    "joint_damping",
    "damping_ratio",
    "shapes",
    "geometric_stiffening",
}
SIM_KEYS = {"t_final", "integrator", "dt", "rtol", "atol", "output_dt", "initial_q", "initial_qd"}
INPUT_KEYS = {
    "rigid_inverse_dynamics": {"type", "path", "final", "initial", "duration"},
    "bang_bang": {"type", "amplitude", "switch", "stop"},
    "table": {"type", "t", "tau"},
    "zero": {"type"},
    "controller": None,  # validated by the controller modules (issues 4 and 5)
    "prescribed_motion": None,  # validated by parse_prescribed_input
}
TOP_KEYS = {"arm", "input", "simulation", "name", "description", "reference", "optimize"}


@dataclass
class Simulation:
    t_final: float = 1.0
    integrator: str = "rk4"
    dt: float = 1e-3
    rtol: float = 1e-8
    atol: float = 1e-10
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


def _num(where: str, v, positive=False, nonneg=False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ScenarioError(f"{where}: must be a number, got {v!r}")
    try:
        v = float(v)
    except OverflowError:
        raise ScenarioError(f"{where}: the number {str(v)[:12]}... is too large") from None
    if not math.isfinite(v):
        raise ScenarioError(f"{where}: must be finite, got {v}")
    if positive and v <= 0:
        raise ScenarioError(f"{where}: must be > 0, got {v:g}")
    if nonneg and v < 0:
        raise ScenarioError(f"{where}: must be >= 0, got {v:g}")
    return v


def _vec(where: str, v, length: int | None = None) -> np.ndarray:
    if not isinstance(v, (list, tuple)):
        v = [v] if length == 1 else v
    if not isinstance(v, (list, tuple)):
        raise ScenarioError(f"{where}: must be a list of numbers, got {v!r}")
    out = np.array([_num(f"{where}[{i + 1}]", x) for i, x in enumerate(v)], dtype=float)
    if length is not None and out.size != length:
        raise ScenarioError(f"{where}: needs {length} values, got {out.size}")
    return out


MAX_POLY_ORDER = 21


def polynomial_order(where: str, kind) -> int:
    """The one rule for rest-to-rest polynomial names: ``"quintic"`` (= ``"poly5"``) or ``"polyN"``
    with N odd, 3 <= N <= 21 (derivatives 1 .. (N-1)/2 vanish at both ends)."""
    if kind == "quintic":
        return 5
    order = -1
    if isinstance(kind, str) and kind.startswith("poly") and kind[4:].isdigit() and len(kind) <= 8:
        order = int(kind[4:])
    if order < 3 or order % 2 == 0 or order > MAX_POLY_ORDER:
        raise ScenarioError(
            f"{where}: must be 'quintic' or 'polyN' with N odd, 3..{MAX_POLY_ORDER} "
            f"(e.g. 'poly5', 'poly9'), got {kind!r}"
        )
    return order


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
    limits.check_size("arm.link", "links", len(links_raw))
    links: list[Link] = []
    for i, lr in enumerate(links_raw):
        where = f"arm.link[{i + 1}]"
        _check_keys(where, lr, LINK_KEYS)
        kw = {}
        for key in ("length", "mass_per_length", "EI"):
            if key not in lr:
                raise ScenarioError(f"{where}.{key}: missing")
            kw[key] = _num(f"{where}.{key}", lr[key], positive=True)
            limits.check_range(f"{where}.{key}", key, kw[key])
        for key in ("tip_mass", "tip_inertia", "hub_inertia", "joint_damping", "damping_ratio"):
            if key in lr:
                kw[key] = _num(f"{where}.{key}", lr[key], nonneg=True)
                limits.check_range(f"{where}.{key}", key, kw[key])
        modes = lr.get("modes", 2)
        if isinstance(modes, bool) or not isinstance(modes, int) or modes < 0:
            raise ScenarioError(f"{where}.modes: must be a whole number >= 0, got {modes!r}")
        limits.check_size(f"{where}.modes", "modes_per_link", modes)
        kw["modes"] = modes
        for key in ("mode_family", "mode_tip_load"):
            if key in lr:
                if not isinstance(lr[key], str):
                    raise ScenarioError(f"{where}.{key}: must be a string")
                kw[key] = lr[key]
        if "shapes" in lr:
            if not isinstance(lr["shapes"], list):
                raise ScenarioError(f"{where}.shapes: must be a list of formulas in x and L, got {lr['shapes']!r}")
            for j, text in enumerate(lr["shapes"]):
                if not isinstance(text, str):
                    raise ScenarioError(f"{where}.shapes[{j + 1}]: must be a string formula in x and L, got {text!r}")
            kw["shapes"] = list(lr["shapes"])
        if "geometric_stiffening" in lr:
            if not isinstance(lr["geometric_stiffening"], bool):
                raise ScenarioError(
                    f"{where}.geometric_stiffening: must be true or false, got {lr['geometric_stiffening']!r}"
                )
            kw["geometric_stiffening"] = lr["geometric_stiffening"]
        try:
            links.append(Link(**kw))
        except ValueError as exc:
            raise ScenarioError(f"{where}.{exc}") from None
    limits.check_size(
        "arm.link",
        "coordinates",
        len(links) + sum(lk.modes for lk in links),
        "the number of coordinates (links + modes)",
    )
    gravity = _num("arm.gravity", raw.get("gravity", 0.0))
    limits.check_range("arm.gravity", "gravity", gravity)
    hub = _num("arm.hub_inertia", raw.get("hub_inertia", 0.0), nonneg=True)
    limits.check_range("arm.hub_inertia", "hub_inertia", hub)
    model = raw.get("model", "nonlinear")
    if not isinstance(model, str):
        raise ScenarioError(f"arm.model: must be 'nonlinear' or 'linear', got {model!r}")
    try:
        return Arm(links, gravity=gravity, hub_inertia=hub, model=model)
    except ValueError as exc:
        msg = str(exc)
        raise ScenarioError(msg if msg.startswith("arm.") else f"arm.{msg}") from None


def parse_input(raw: dict, arm: Arm) -> dict[str, Any]:
    if not isinstance(raw, dict):
        raise ScenarioError("input: must be a table")
    kind = raw.get("type", "zero")
    if not isinstance(kind, str) or kind not in INPUT_KEYS:
        raise ScenarioError(f"input.type: must be one of {', '.join(INPUT_KEYS)}, got {kind!r}")
    allowed = INPUT_KEYS[kind]
    if allowed is not None:
        _check_keys("input", raw, allowed)
    r = arm.r
    out: dict[str, Any] = {"type": kind}
    if kind == "rigid_inverse_dynamics":
        out["path"] = f"poly{polynomial_order('input.path', raw.get('path', 'quintic'))}"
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
        if isinstance(raw["t"], list):
            limits.check_size("input.t", "table_rows", len(raw["t"]))
        t = _vec("input.t", raw["t"])
        if t.size < 1 or np.any(np.diff(t) <= 0):
            raise ScenarioError("input.t: must be strictly increasing")
        tau_raw = raw["tau"]
        if not isinstance(tau_raw, list) or len(tau_raw) != t.size:
            raise ScenarioError(
                f"input.tau: needs one row per time ({t.size}), got "
                f"{len(tau_raw) if isinstance(tau_raw, list) else tau_raw!r}"
            )
        out["t"] = t
        out["tau"] = np.array([_vec(f"input.tau[{k + 1}]", row, r) for k, row in enumerate(tau_raw)])
    elif kind == "controller":
        out.update(raw)
    elif kind == "prescribed_motion":
        out.update(parse_prescribed_input(raw, arm))
    return out


def parse_prescribed_input(raw: dict, arm) -> dict:
    """Validate an ``[input] type = "prescribed_motion"`` table (errors name the field)."""
    allowed = {"type", "joint", "profile", "omega", "ramp_time", "t", "angle", "others"}
    for key in raw:
        if key not in allowed:
            raise ScenarioError(
                f"input.{key}: unknown key for a prescribed_motion input (allowed: {', '.join(sorted(allowed))})"
            )
    joint = raw.get("joint", 1)
    if isinstance(joint, bool) or not isinstance(joint, int) or not 1 <= joint <= arm.r:
        raise ScenarioError(f"input.joint: must be a joint number 1..{arm.r}, got {joint!r}")
    profile = raw.get("profile")
    out = {"type": "prescribed_motion", "joint": joint, "profile": profile}
    if profile == "spin_up":
        for key in ("omega", "ramp_time"):
            if key not in raw:
                raise ScenarioError(f"input.{key}: missing (needed by profile = 'spin_up')")
        out["omega"] = _num("input.omega", raw["omega"])
        out["ramp_time"] = _num("input.ramp_time", raw["ramp_time"], positive=True)
    elif profile == "table":
        if "t" not in raw or "angle" not in raw:
            raise ScenarioError("input.t: profile = 'table' needs t and angle")
        t = _vec("input.t", raw["t"])
        if t.size < 2 or np.any(np.diff(t) <= 0):
            raise ScenarioError("input.t: needs at least two strictly increasing times")
        out["t"] = t
        out["angle"] = _vec("input.angle", raw["angle"], t.size)
    else:
        raise ScenarioError(f"input.profile: must be 'spin_up' or 'table', got {profile!r}")
    if "others" in raw:
        if not isinstance(raw["others"], dict):
            raise ScenarioError("input.others: must be a table (an open-loop input for the other joints)")
        kind = raw["others"].get("type", "zero")
        if kind not in ("zero", "bang_bang", "table"):
            raise ScenarioError(f"input.others.type: must be 'zero', 'bang_bang' or 'table', got {kind!r}")
        try:
            out["others"] = parse_input(raw["others"], arm)
        except ScenarioError as exc:
            raise ScenarioError(str(exc).replace("input.", "input.others.", 1)) from None
    return out


def parse_simulation(raw: dict, arm: Arm) -> Simulation:
    _check_keys("simulation", raw, SIM_KEYS)
    s = Simulation()
    s.t_final = _num("simulation.t_final", raw.get("t_final", 1.0), positive=True)
    s.integrator = raw.get("integrator", "rk4")
    if not isinstance(s.integrator, str) or s.integrator not in ("rk4", "adaptive"):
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
    check_simulation_size(s, arm)
    return s


def check_simulation_size(s: Simulation, arm: Arm):
    """Ranges of t_final and the tolerances, and the step / output / memory limits (runtime/model/limits.py)."""
    limits.check_range("simulation.t_final", "t_final", s.t_final)
    limits.check_range("simulation.rtol", "rtol", s.rtol)
    limits.check_range("simulation.atol", "atol", s.atol)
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
    _check_keys("scenario", raw, TOP_KEYS)
    if "arm" not in raw:
        raise ScenarioError("arm: missing [arm] table")
    arm = parse_arm(raw["arm"])
    inp = parse_input(raw.get("input", {"type": "zero"}), arm)
    sim = parse_simulation(raw.get("simulation", {}), arm)
    title = raw.get("name", name)
    if not isinstance(title, str) or len(title) > 200:
        raise ScenarioError(f"name: must be a string of at most 200 characters, got {str(title)[:40]!r}")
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
