"""Controller inputs of a scenario (``[input] type = "controller"``) and the controller registry.

Each controller is one entry of ``CONTROLLERS``: a parser that turns the ``[input]`` table into the
control layer's specification (one-line ``ScenarioError`` naming the field), and a runner that closes
the loop.  A new controller is a new entry here and its law in ``runtime/control/``.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..model.trajectories import PiecewiseAcceleration, PolynomialPath
from ..schema import check_table, polynomial_order, validate
from ..schema import tables as T
from .parse import ScenarioError, arm_sizes

if TYPE_CHECKING:  # the control layer is imported only by a scenario whose input is a controller
    from ..control.imc import ControllerSpec

__all__ = [
    "CONTROLLERS",
    "Controller",
    "controller_entry",
    "parse_controller_input",
    "parse_redefinition_input",
    "parse_trajectory",
]


def parse_controller_input(raw: dict, arm) -> ControllerSpec:
    """``[input] type = "controller"`` with ``controller = "imc" | "rlc"`` (its keys: ``schema.tables.IMC``)."""
    from ..control.imc import ControllerSpec

    r, nL = arm.r, arm.nq - arm.r
    check_table(T.IMC, raw, "input")
    if sum(arm.modes) == 0:
        raise ScenarioError("arm.link: the integral-manifold controllers need at least one flexible link")
    v = validate(T.IMC, raw, "input", arm_sizes(arm))
    tr, fast = v["trajectory"], v["fast"]
    if tr["kind"] < 9:
        warnings.warn(
            "input.trajectory: the IMC needs r_d in C^4; poly5/poly7 have jumps in their "
            "higher derivatives at the ends",
            stacklevel=2,
        )
    dur = tr["duration"]
    path = PolynomialPath(tr["final"], dur if np.size(dur) > 1 else float(np.ravel(dur)[0]), tr["kind"], tr["initial"])
    spec = ControllerSpec(v["controller"], path, v["gains"]["kp"], v["gains"]["kd"])
    spec.fast_design = fast["design"]
    spec.q_weight, spec.r_weight = fast["q_weight"], fast["r_weight"]
    if spec.fast_design == "poles":
        if "poles" not in fast:
            raise ScenarioError("input.fast.poles: design = 'poles' needs the fast-time controller poles")
        spec.poles = fast["poles"]
        if spec.poles.size != 2 * nL:
            raise ScenarioError(
                f"input.fast.poles: the boundary layer has {2 * nL} states, got {spec.poles.size} poles"
            )
    if "observer_poles" in fast:
        spec.observer_poles = fast["observer_poles"]
        if spec.observer_poles.size != 2 * nL:
            raise ScenarioError(f"input.fast.observer_poles: needs {2 * nL} poles, got {spec.observer_poles.size}")
    spec.observer_factor = fast["observer_factor"]
    spec.observer_placement = fast["observer_placement"]
    spec.schedule_joint = fast["schedule_joint"] - 1
    rng = fast["schedule_range"]
    if rng[1] < rng[0]:
        rng = rng[::-1]
    spec.schedule_range = (float(rng[0]), float(rng[1]))
    pts = fast.get("schedule_points", 1 if rng[0] == rng[1] else 14)
    if pts == 1 and rng[0] != rng[1]:
        raise ScenarioError(
            f"input.fast.schedule_points: must be a whole number >= 2 for a range (1 for a point), got {pts!r}"
        )
    spec.schedule_points = pts
    spec.actuators = sorted({a - 1 for a in fast["actuators"]})
    if "saturation" in v:
        spec.saturation = v["saturation"]
    if "noise" in v:
        nz = v["noise"]
        spec.noise = np.concatenate([nz["theta"], nz["dtheta"], nz["lambda"]])
        spec.noise_seed = nz["seed"]
        if "theta_resolution" in nz or "lambda_resolution" in nz:
            spec.resolution = np.concatenate(
                [nz.get("theta_resolution", np.zeros(r)), np.zeros(r), nz.get("lambda_resolution", np.zeros(nL))]
            )
    _parse_sampling(v, spec)
    if "plant_factors" in v:
        spec.plant_factors = {k: v["plant_factors"][k] for k in raw["plant_factors"]}
    return spec


def _parse_sampling(v: dict, spec: ControllerSpec) -> None:
    """``sample_time`` (s, > 0) and ``delay_samples`` (0 or 1), already checked against the schema:
    the sampled-data controller; the quantisation resolutions need it (the continuous loop has no
    sample to quantise)."""
    if "sample_time" in v:
        spec.sample_time = v["sample_time"]
    if "delay_samples" in v:
        if spec.sample_time is None:
            raise ScenarioError("input.delay_samples: needs input.sample_time (a delay of whole samples)")
        spec.delay_samples = v["delay_samples"]
    if spec.resolution is not None and spec.sample_time is None:
        raise ScenarioError(
            "input.noise.theta_resolution: quantisation needs input.sample_time (the sampled-data loop)"
        )


def parse_trajectory(raw: dict):
    """``[input.trajectory]``: ``kind = "poly5" | "poly7" | "poly9" | "polyN"`` (N odd) with ``final``,
    ``duration`` (and ``initial``), or ``kind = "piecewise_acceleration"`` with ``breaks`` and one
    polynomial (coefficients in local time, lowest first) per interval, optionally scaled so the
    displacement at the last break is ``final``."""
    v = validate(T.REDEFINITION_TRAJECTORY, raw, "input.trajectory")
    kind = v["kind"]
    if kind.startswith("poly") or kind == "quintic":
        order = polynomial_order("input.trajectory.kind", kind)
        if "final" not in v or "duration" not in v:
            raise ScenarioError("input.trajectory.final: a polynomial path needs final and duration")
        return PolynomialPath(v["final"], v["duration"], order, v["initial"])
    if kind == "piecewise_acceleration":
        if "breaks" not in v or "coefficients" not in v:
            raise ScenarioError("input.trajectory.breaks: a piecewise acceleration needs breaks and coefficients")
        breaks, coeffs = v["breaks"].tolist(), v["coefficients"]
        try:
            path = PiecewiseAcceleration(breaks, coeffs)
        except ValueError as exc:
            raise ScenarioError(f"input.trajectory.{exc}") from None
        if "final" in v:
            y_end = float(np.ravel(path(path.duration))[0])
            if y_end == 0.0:
                raise ScenarioError(
                    "input.trajectory.final: the given acceleration has zero displacement; cannot scale"
                )
            k = v["final"] / y_end
            path = PiecewiseAcceleration(breaks, [[k * x for x in c] for c in coeffs])
        if abs(path.final_velocity) > 1e-9 * max(1.0, abs(float(np.ravel(path(path.duration))[0]))):
            raise ScenarioError(
                f"input.trajectory.coefficients: not rest-to-rest (final velocity {path.final_velocity:g})"
            )
        return path
    raise ScenarioError(f"input.trajectory.kind: must be 'polyN' (N odd) or 'piecewise_acceleration', got {kind!r}")


def parse_redefinition_input(raw: dict, arm) -> dict:
    """``[input] controller = "output_redefinition"`` (its keys: ``schema.tables.REDEFINITION``)."""
    from ..control.imc import ControllerSpec

    if arm.r != 1:
        raise ScenarioError(f"input.controller: output_redefinition is for a single link; this arm has {arm.r} links")
    if arm.links[0].modes < 1:
        raise ScenarioError("arm.link[1].modes: the output redefinition needs at least one flexible mode")
    v = validate(T.REDEFINITION, raw, "input", arm_sizes(arm))
    path = parse_trajectory(v["trajectory"])
    red = v["redefinition"]
    if not red["c_fast"] < red["c_slow"] <= 1.0:
        raise ScenarioError(
            f"input.redefinition.c_fast: decays need 0 < c_fast < c_slow <= 1, got {red['c_fast']:g}, {red['c_slow']:g}"
        )
    friction = None
    if "friction" in v:
        from ..control.friction import FrictionSpec

        if arm.model != "linear":
            raise ScenarioError(
                "input.friction: the dry-friction plant is the linear single link (arm.model = 'linear')"
            )
        friction = FrictionSpec(**v["friction"])
        if friction.pwc_torque is not None and friction.pwc_torque <= friction.dry_friction:
            raise ScenarioError(
                f"input.friction.pwc_torque: must exceed dry_friction ({friction.dry_friction:g}), "
                f"got {friction.pwc_torque:g}"
            )
    sampling = {}
    if "sample_time" in v or "delay_samples" in v:  # the sampled-data law (the same keys as IMC/RLC)
        probe = ControllerSpec("output_redefinition", path, np.zeros(1), np.zeros(1))
        _parse_sampling(v, probe)
        if friction is not None:
            raise ScenarioError("input.sample_time: the sampled-data law is not combined with input.friction")
        sampling = {"sample_time": probe.sample_time, "delay_samples": probe.delay_samples}
    return dict(
        path=path,
        kp=v["gains"]["kp"],
        kd=v["gains"]["kd"],
        segments=red["segments"],
        h=red["h"],
        c_fast=red["c_fast"],
        c_slow=red["c_slow"],
        inversion_modes=red["inversion_modes"],
        friction=friction,
        match_velocity=red["match_velocity"],
        rest_at_end=red["rest_at_end"],
        **sampling,
    )


@dataclass(frozen=True)
class Controller:
    """A registered controller: ``parse(raw_input, arm) -> spec``; ``kind`` names the runner family
    (``"manifold"``: IMC/RLC on the CasADi closed loop; ``"redefinition"``: thesis ch3)."""

    name: str
    parse: Callable
    family: str
    summary: str


CONTROLLERS: dict[str, Controller] = {
    "imc": Controller(
        "imc",
        parse_controller_input,
        "manifold",
        "integral-manifold controller (slow law from the manifold terms + observer-based fast loop)",
    ),
    "rlc": Controller(
        "rlc",
        parse_controller_input,
        "manifold",
        "rigid-link controller (the same loop with the manifold terms set to zero)",
    ),
    "output_redefinition": Controller(
        "output_redefinition",
        parse_redefinition_input,
        "redefinition",
        "single-link causal inversion by output redefinition + joint PD",
    ),
}


def controller_entry(raw_input: dict) -> Controller:
    """The registry entry ``input.controller`` names (one-line error listing the available ones)."""
    kind = raw_input.get("controller")
    if isinstance(kind, str) and kind in CONTROLLERS:
        return CONTROLLERS[kind]
    names = ", ".join(repr(k) for k in CONTROLLERS)
    if kind == "pd":
        raise ScenarioError(f"input.controller: 'pd' is not available in this version yet (available: {names})")
    raise ScenarioError(f"input.controller: must be one of {names}, got {kind!r}")
