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
from .scenario import ScenarioError, _check_keys, _num, polynomial_order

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


def _values(where, v, n, positive=False):
    """``n`` numbers; a single number stands for all ``n`` (scenario._num checks each)."""
    v = v if isinstance(v, list) else [v] * n
    if len(v) != n:
        raise ScenarioError(f"{where}: needs {n} values, got {len(v)}")
    return np.array([_num(f"{where}[{i + 1}]", x, positive=positive) for i, x in enumerate(v)])


def _poles(where, v):
    if not isinstance(v, list) or not v:
        raise ScenarioError(f"{where}: must be a list of [re, im] pairs")
    out = []
    for i, z in enumerate(v):
        if not (
            isinstance(z, list)
            and len(z) == 2
            and all(isinstance(x, (int, float)) and not isinstance(x, bool) and np.isfinite(x) for x in z)
        ):
            raise ScenarioError(f"{where}[{i + 1}]: must be [re, im] (two finite numbers), got {z!r}")
        out.append(complex(z[0], z[1]))
    out = np.array(out)
    # a real gain places a set closed under conjugation (each complex pole with its conjugate, as often)
    if not np.array_equal(np.sort_complex(out), np.sort_complex(out.conj())):
        bad = next(i for i, z in enumerate(out) if np.count_nonzero(out == z.conjugate()) != np.count_nonzero(out == z))
        raise ScenarioError(
            f"{where}[{bad + 1}]: {v[bad]!r} has no conjugate [{out[bad].real:g}, "
            f"{-out[bad].imag:g}] in the list (complex poles come in conjugate pairs)"
        )
    return out


def parse_controller_input(raw: dict, arm) -> ControllerSpec:
    """``[input] type = "controller"`` with ``controller = "imc" | "rlc"``."""
    from ..control.imc import PLANT_FACTOR_KEYS, ControllerSpec

    kind = raw.get("controller")
    r = arm.r
    allowed = {
        "type",
        "controller",
        "trajectory",
        "gains",
        "fast",
        "saturation",
        "noise",
        "plant_factors",
        "sample_time",
        "delay_samples",
    }
    bad = sorted(set(raw) - allowed)
    if bad:
        raise ScenarioError(f"input.{bad[0]}: unknown key (allowed: {', '.join(sorted(allowed))})")
    if sum(arm.modes) == 0:
        raise ScenarioError("arm.link: the integral-manifold controllers need at least one flexible link")
    tr = raw.get("trajectory")
    if not isinstance(tr, dict):
        raise ScenarioError("input.trajectory: missing [input.trajectory]")
    bad = sorted(set(tr) - {"kind", "final", "initial", "duration"})
    if bad:
        raise ScenarioError(f"input.trajectory.{bad[0]}: unknown key")
    order = polynomial_order("input.trajectory.kind", tr.get("kind", "poly9"))
    if order < 9:
        warnings.warn(
            "input.trajectory: the IMC needs r_d in C^4; poly5/poly7 have jumps in their "
            "higher derivatives at the ends",
            stacklevel=2,
        )
    if "final" not in tr or "duration" not in tr:
        raise ScenarioError("input.trajectory.final: needs final and duration")
    final = _values("input.trajectory.final", tr["final"], r)
    initial = _values("input.trajectory.initial", tr.get("initial", [0.0] * r), r)
    dur = _values(
        "input.trajectory.duration", tr["duration"], 1 if not isinstance(tr["duration"], list) else r, positive=True
    )
    path = PolynomialPath(final, dur if dur.size > 1 else dur[0], order, initial)
    gains = raw.get("gains", {})
    if not isinstance(gains, dict) or set(gains) - {"kp", "kd"}:
        raise ScenarioError("input.gains: a table with kp and kd")
    KP = _values("input.gains.kp", gains.get("kp", 0.25), r, positive=True)
    KD = _values("input.gains.kd", gains.get("kd", 1.0), r, positive=True)
    fast = raw.get("fast", {})
    allowed_fast = {
        "design",
        "q_weight",
        "r_weight",
        "poles",
        "observer_poles",
        "observer_factor",
        "observer_placement",
        "schedule_joint",
        "schedule_range",
        "schedule_points",
        "actuators",
    }
    if not isinstance(fast, dict):
        raise ScenarioError("input.fast: must be a table")
    bad = sorted(set(fast) - allowed_fast)
    if bad:
        raise ScenarioError(f"input.fast.{bad[0]}: unknown key (allowed: {', '.join(sorted(allowed_fast))})")
    spec = ControllerSpec(kind, path, KP, KD)
    spec.fast_design = fast.get("design", "lqr")
    if spec.fast_design not in ("lqr", "poles"):
        raise ScenarioError(f"input.fast.design: must be 'lqr' or 'poles', got {spec.fast_design!r}")
    spec.q_weight = float(_values("input.fast.q_weight", fast.get("q_weight", 1.0), 1, positive=True)[0])
    spec.r_weight = float(_values("input.fast.r_weight", fast.get("r_weight", 1.0), 1, positive=True)[0])
    nL = arm.nq - r
    if spec.fast_design == "poles":
        if "poles" not in fast:
            raise ScenarioError("input.fast.poles: design = 'poles' needs the fast-time controller poles")
        spec.poles = _poles("input.fast.poles", fast["poles"])
        if spec.poles.size != 2 * nL:
            raise ScenarioError(
                f"input.fast.poles: the boundary layer has {2 * nL} states, got {spec.poles.size} poles"
            )
    if "observer_poles" in fast:
        spec.observer_poles = _poles("input.fast.observer_poles", fast["observer_poles"])
        if spec.observer_poles.size != 2 * nL:
            raise ScenarioError(f"input.fast.observer_poles: needs {2 * nL} poles, got {spec.observer_poles.size}")
    spec.observer_factor = float(
        _values("input.fast.observer_factor", fast.get("observer_factor", 2.0), 1, positive=True)[0]
    )
    spec.observer_placement = fast.get("observer_placement", "yt")
    if spec.observer_placement not in ("yt", "modal"):
        raise ScenarioError(f"input.fast.observer_placement: must be 'yt' or 'modal', got {spec.observer_placement!r}")
    sj = fast.get("schedule_joint", 2 if r > 1 else 1)
    if isinstance(sj, bool) or not isinstance(sj, int) or not 1 <= sj <= r:
        raise ScenarioError(f"input.fast.schedule_joint: must be a joint number 1..{r}, got {sj!r}")
    spec.schedule_joint = sj - 1
    rng = _values("input.fast.schedule_range", fast.get("schedule_range", [0.0, 0.0]), 2)
    if rng[1] < rng[0]:
        rng = rng[::-1]
    spec.schedule_range = (float(rng[0]), float(rng[1]))
    pts = fast.get("schedule_points", 1 if rng[0] == rng[1] else 14)
    if isinstance(pts, bool) or not isinstance(pts, int) or pts < 1 or (pts == 1 and rng[0] != rng[1]):
        raise ScenarioError(
            f"input.fast.schedule_points: must be a whole number >= 2 for a range (1 for a point), got {pts!r}"
        )
    spec.schedule_points = pts
    acts = fast.get("actuators", list(range(1, r + 1)))
    if (
        not isinstance(acts, list)
        or not acts
        or any(isinstance(a, bool) or not isinstance(a, int) or not 1 <= a <= r for a in acts)
    ):
        raise ScenarioError(f"input.fast.actuators: a list of joint numbers 1..{r}, got {acts!r}")
    spec.actuators = sorted({a - 1 for a in acts})
    if "saturation" in raw:
        spec.saturation = _values("input.saturation", raw["saturation"], r, positive=True)
    if "noise" in raw:
        nz = raw["noise"]
        if not isinstance(nz, dict) or set(nz) - {
            "theta",
            "dtheta",
            "lambda",
            "seed",
            "theta_resolution",
            "lambda_resolution",
        }:
            raise ScenarioError(
                "input.noise: a table with theta, dtheta, lambda (standard deviations), seed, "
                "theta_resolution and lambda_resolution"
            )
        parts = [
            _values(f"input.noise.{k}", nz.get(k, 0.0), n)
            for k, n in (("theta", r), ("dtheta", r), ("lambda", arm.nq - r))
        ]
        spec.noise = np.concatenate(parts)
        if np.any(spec.noise < 0):
            raise ScenarioError("input.noise: standard deviations must be >= 0")
        seed = nz.get("seed", 0)
        if isinstance(seed, bool) or not isinstance(seed, int):
            raise ScenarioError(f"input.noise.seed: must be a whole number, got {seed!r}")
        spec.noise_seed = seed
        if "theta_resolution" in nz or "lambda_resolution" in nz:
            spec.resolution = np.concatenate(
                [
                    _values("input.noise.theta_resolution", nz.get("theta_resolution", 0.0), r),
                    np.zeros(r),
                    _values("input.noise.lambda_resolution", nz.get("lambda_resolution", 0.0), arm.nq - r),
                ]
            )
            if np.any(spec.resolution < 0):
                raise ScenarioError("input.noise.theta_resolution: resolutions must be >= 0 (0: not quantised)")
    _parse_sampling(raw, spec)
    if "plant_factors" in raw:
        pf = raw["plant_factors"]
        if not isinstance(pf, dict):
            raise ScenarioError(
                "input.plant_factors: a table of per-link factors (" + ", ".join(PLANT_FACTOR_KEYS) + ")"
            )
        bad = sorted(set(pf) - set(PLANT_FACTOR_KEYS))
        if bad:
            raise ScenarioError(f"input.plant_factors.{bad[0]}: unknown key (allowed: {', '.join(PLANT_FACTOR_KEYS)})")
        spec.plant_factors = {k: _values(f"input.plant_factors.{k}", v, r, positive=True) for k, v in pf.items()}
    return spec


def _parse_sampling(raw: dict, spec: ControllerSpec) -> None:
    """``sample_time`` (s, > 0) and ``delay_samples`` (0 or 1): the sampled-data controller; the
    quantisation resolutions need it (the continuous loop has no sample to quantise)."""
    if "sample_time" in raw:
        spec.sample_time = _num("input.sample_time", raw["sample_time"], positive=True)
    if "delay_samples" in raw:
        d = raw["delay_samples"]
        if isinstance(d, bool) or d not in (0, 1):
            raise ScenarioError(f"input.delay_samples: must be 0 or 1, got {d!r}")
        if spec.sample_time is None:
            raise ScenarioError("input.delay_samples: needs input.sample_time (a delay of whole samples)")
        spec.delay_samples = int(d)
    if spec.resolution is not None and spec.sample_time is None:
        raise ScenarioError(
            "input.noise.theta_resolution: quantisation needs input.sample_time (the sampled-data loop)"
        )


TRAJ_KEYS = {"kind", "final", "initial", "duration", "breaks", "coefficients"}
RED_KEYS = {"segments", "h", "c_fast", "c_slow", "match_velocity", "rest_at_end", "inversion_modes"}
GAIN_KEYS = {"kp", "kd"}


def _scalar_or_single(where, v, **kw):
    if isinstance(v, list):
        if len(v) != 1:
            raise ScenarioError(f"{where}: the single link has one output, got {len(v)} values")
        v = v[0]
    return _num(where, v, **kw)


def parse_trajectory(raw: dict):
    """``[input.trajectory]``: ``kind = "poly5" | "poly7" | "poly9" | "polyN"`` (N odd) with ``final``,
    ``duration`` (and ``initial``), or ``kind = "piecewise_acceleration"`` with ``breaks`` and one
    polynomial (coefficients in local time, lowest first) per interval, optionally scaled so the
    displacement at the last break is ``final``."""
    _check_keys("input.trajectory", raw, TRAJ_KEYS)
    kind = raw.get("kind", "poly9")
    if not isinstance(kind, str):
        raise ScenarioError("input.trajectory.kind: must be a string")
    if kind.startswith("poly") or kind == "quintic":
        order = polynomial_order("input.trajectory.kind", kind)
        if "final" not in raw or "duration" not in raw:
            raise ScenarioError("input.trajectory.final: a polynomial path needs final and duration")
        return PolynomialPath(
            _scalar_or_single("input.trajectory.final", raw["final"]),
            _scalar_or_single("input.trajectory.duration", raw["duration"], positive=True),
            order,
            _scalar_or_single("input.trajectory.initial", raw.get("initial", 0.0)),
        )
    if kind == "piecewise_acceleration":
        if "breaks" not in raw or "coefficients" not in raw:
            raise ScenarioError("input.trajectory.breaks: a piecewise acceleration needs breaks and coefficients")
        breaks = [_num(f"input.trajectory.breaks[{i + 1}]", b) for i, b in enumerate(raw["breaks"])]
        coeffs = raw["coefficients"]
        if not isinstance(coeffs, list) or not all(isinstance(c, list) and c for c in coeffs):
            raise ScenarioError("input.trajectory.coefficients: must be a list of non-empty coefficient lists")
        coeffs = [
            [_num(f"input.trajectory.coefficients[{i + 1}][{j + 1}]", x) for j, x in enumerate(c)]
            for i, c in enumerate(coeffs)
        ]
        try:
            path = PiecewiseAcceleration(breaks, coeffs)
        except ValueError as exc:
            raise ScenarioError(f"input.trajectory.{exc}") from None
        if "final" in raw:
            y_end = float(np.ravel(path(path.duration))[0])
            if y_end == 0.0:
                raise ScenarioError(
                    "input.trajectory.final: the given acceleration has zero displacement; cannot scale"
                )
            k = _scalar_or_single("input.trajectory.final", raw["final"]) / y_end
            path = PiecewiseAcceleration(breaks, [[k * x for x in c] for c in coeffs])
        if abs(path.final_velocity) > 1e-9 * max(1.0, abs(float(np.ravel(path(path.duration))[0]))):
            raise ScenarioError(
                f"input.trajectory.coefficients: not rest-to-rest (final velocity {path.final_velocity:g})"
            )
        return path
    raise ScenarioError(f"input.trajectory.kind: must be 'polyN' (N odd) or 'piecewise_acceleration', got {kind!r}")


def parse_redefinition_input(raw: dict, arm) -> dict:
    from ..control.imc import ControllerSpec

    if arm.r != 1:
        raise ScenarioError(f"input.controller: output_redefinition is for a single link; this arm has {arm.r} links")
    if arm.links[0].modes < 1:
        raise ScenarioError("arm.link[1].modes: the output redefinition needs at least one flexible mode")
    _check_keys(
        "input",
        raw,
        {"type", "controller", "trajectory", "gains", "redefinition", "friction", "sample_time", "delay_samples"},
    )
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
            raise ScenarioError(
                f"input.redefinition.{name}: must be a whole number >= {1 if name == 'segments' else 0}, got {v!r}"
            )
    from ..model.limits import check_size

    check_size("input.redefinition.segments", "redefinition_segments", segments)
    check_size("input.redefinition.h", "redefinition_order", h)
    c_fast = _num("input.redefinition.c_fast", red.get("c_fast", 1e-4), positive=True)
    c_slow = _num("input.redefinition.c_slow", red.get("c_slow", 1.0), positive=True)
    if not c_fast < c_slow <= 1.0:
        raise ScenarioError(
            f"input.redefinition.c_fast: decays need 0 < c_fast < c_slow <= 1, got {c_fast:g}, {c_slow:g}"
        )
    flags = {}
    for key in ("match_velocity", "rest_at_end"):
        v = red.get(key, False)
        if not isinstance(v, bool):
            raise ScenarioError(f"input.redefinition.{key}: must be true or false")
        flags[key] = v
    inv_modes = red.get("inversion_modes", arm.links[0].modes)
    if isinstance(inv_modes, bool) or not isinstance(inv_modes, int) or inv_modes < 1:
        raise ScenarioError(f"input.redefinition.inversion_modes: must be a whole number >= 1, got {inv_modes!r}")
    check_size("input.redefinition.inversion_modes", "modes_per_link", inv_modes)
    friction = None
    if "friction" in raw:
        from ..control.friction import FrictionSpec

        fr = raw["friction"]
        _check_keys("input.friction", fr, {"dry_friction", "compensation", "pwc_torque", "pwc_tolerance", "rest_time"})
        if arm.model != "linear":
            raise ScenarioError(
                "input.friction: the dry-friction plant is the linear single link (arm.model = 'linear')"
            )
        friction = FrictionSpec(
            dry_friction=_num("input.friction.dry_friction", fr.get("dry_friction", 0.0), nonneg=True),
            compensation=_num("input.friction.compensation", fr.get("compensation", 0.0)),
            pwc_torque=(
                _num("input.friction.pwc_torque", fr["pwc_torque"], positive=True) if "pwc_torque" in fr else None
            ),
            pwc_tolerance=_num("input.friction.pwc_tolerance", fr.get("pwc_tolerance", 1e-4), positive=True),
            rest_time=_num("input.friction.rest_time", fr.get("rest_time", 0.05), positive=True),
        )
        if friction.pwc_torque is not None and friction.pwc_torque <= friction.dry_friction:
            raise ScenarioError(
                f"input.friction.pwc_torque: must exceed dry_friction ({friction.dry_friction:g}), "
                f"got {friction.pwc_torque:g}"
            )
    sampling = {}
    if "sample_time" in raw or "delay_samples" in raw:  # the sampled-data law (the same keys as IMC/RLC)
        probe = ControllerSpec("output_redefinition", path, np.zeros(1), np.zeros(1))
        _parse_sampling(raw, probe)
        if friction is not None:
            raise ScenarioError("input.sample_time: the sampled-data law is not combined with input.friction")
        sampling = {"sample_time": probe.sample_time, "delay_samples": probe.delay_samples}
    return dict(
        path=path,
        kp=kp,
        kd=kd,
        segments=segments,
        h=h,
        c_fast=c_fast,
        c_slow=c_slow,
        inversion_modes=inv_modes,
        friction=friction,
        **flags,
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
    if kind in CONTROLLERS:
        return CONTROLLERS[kind]
    names = ", ".join(repr(k) for k in CONTROLLERS)
    if kind == "pd":
        raise ScenarioError(f"input.controller: 'pd' is not available in this version yet (available: {names})")
    raise ScenarioError(f"input.controller: must be one of {names}, got {kind!r}")
