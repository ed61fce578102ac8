"""Every table of a scenario file, declared once: the validators in ``scenario.py``,
``controllers.py`` and ``optimize.py`` walk these, and the reference tables of docs/scenario.md are
rendered from them (``python -m flexlink.runtime.app.schema --write-docs``)."""

from __future__ import annotations

import dataclasses
import math

from ...model.arm import FAMILIES, Link
from .core import ABSENT, REQUIRED, Key, Table
from .values import path_name, path_order, poles, title

__all__ = [
    "ARM",
    "CONTROLLER",
    "FRICTION",
    "IMC",
    "IMC_FAST",
    "IMC_GAINS",
    "IMC_NOISE",
    "IMC_TRAJECTORY",
    "INPUTS",
    "IPOPT",
    "LINK",
    "OPTIMIZE",
    "PLANT_FACTORS",
    "REDEFINITION",
    "REDEFINITION_GAINS",
    "REDEFINITION_PARAMETERS",
    "REDEFINITION_TRAJECTORY",
    "SIMULATION",
    "TOP",
]


def _link_default(name: str):
    """The model's own default of a ``Link`` field (one place for it)."""
    return next(f.default for f in dataclasses.fields(Link) if f.name == name)


def _zeros(size: str):
    return lambda ctx: [0.0] * ctx[size]


# ------------------------------------------------------------------------------------ the arm

LINK = Table(
    "arm.link",
    (
        Key(
            "length",
            "number",
            "length `L` of the link, joint to tip",
            "m",
            REQUIRED,
            low=0,
            low_open=True,
            limit="length",
        ),
        Key(
            "mass_per_length",
            "number",
            "mass per unit length of the beam, `rho * A` (see [Describe your own arm](own-arm.md))",
            "kg/m",
            REQUIRED,
            low=0,
            low_open=True,
            limit="mass_per_length",
        ),
        Key(
            "EI",
            "number",
            "bending stiffness in the plane of motion, `E * I`",
            "N m²",
            REQUIRED,
            low=0,
            low_open=True,
            limit="EI",
        ),
        Key(
            "modes",
            "whole",
            "number of assumed modes of this link (`0`: a rigid link)",
            default=_link_default("modes"),
            low=0,
            size="modes_per_link",
        ),
        Key(
            "mode_family",
            "choice",
            'mode shapes (see [Coordinates](coordinates.md)); `"user"`: the formulas in `shapes`',
            default=_link_default("mode_family"),
            choices=FAMILIES,
        ),
        Key(
            "mode_tip_load",
            "choice",
            'tip body in the clamped-mass boundary conditions: `"own"` (this link\'s tip body) or `"distal"` '
            "(everything outboard)",
            default=_link_default("mode_tip_load"),
            choices=("own", "distal"),
        ),
        Key(
            "tip_mass",
            "number",
            "point mass at the link's tip (the next motor, or the payload on the last link)",
            "kg",
            _link_default("tip_mass"),
            low=0,
            limit="tip_mass",
        ),
        Key(
            "tip_inertia",
            "number",
            "rotary inertia of the tip body about the tip; it turns with the tip slope",
            "kg m²",
            _link_default("tip_inertia"),
            low=0,
            limit="tip_inertia",
        ),
        Key(
            "hub_inertia",
            "number",
            "rotary inertia of the hub at the link's joint; it turns with the link's root",
            "kg m²",
            _link_default("hub_inertia"),
            low=0,
            limit="hub_inertia",
        ),
        Key(
            "joint_damping",
            "number",
            "viscous friction at the link's joint, torque `-joint_damping * dtheta`",
            "N m s/rad",
            _link_default("joint_damping"),
            low=0,
            limit="joint_damping",
        ),
        Key(
            "damping_ratio",
            "number",
            "structural damping ratio `zeta` of the link's modes: Rayleigh damping `beta K` with "
            "`beta = 2 zeta / omega_1` (`omega_1`: the arm's first joint-free frequency, rad/s)",
            default=_link_default("damping_ratio"),
            low=0,
            limit="damping_ratio",
        ),
        Key(
            "geometric_stiffening",
            "bool",
            "keep the link's foreshortening (second order in its deflection) in its energies: centrifugal "
            "stiffening under fast rotation, axial loads from the moving base and the tip body, gravity "
            "pre-stress (hanging links stiffen, upright ones soften). Needs the nonlinear model; a separate "
            "generated model (name suffix `_gs`)",
            default=_link_default("geometric_stiffening"),
        ),
        Key(
            "shapes",
            "strings",
            '`mode_family = "user"` only: one expression in `x` (m, from the joint) and `L` per mode, clamped '
            '(`phi(0) = phi\'(0) = 0`), for example `["(x/L)**2", "(x/L)**3"]`; normalized to 1 at the tip',
        ),
    ),
)

ARM = Table(
    "arm",
    (
        Key(
            "link",
            "tables",
            "one `[[arm.link]]` table per link, from the shoulder outwards",
            default=REQUIRED,
            table=LINK,
            size="links",
            missing="at least one [[arm.link]] table is needed",
        ),
        Key(
            "gravity",
            "number",
            "gravitational acceleration along `-y` of the base frame (0: horizontal arm)",
            "m/s²",
            0.0,
            limit="gravity",
        ),
        Key(
            "hub_inertia",
            "number",
            "rotary inertia of the shoulder hub (added to link 1's `hub_inertia`)",
            "kg m²",
            0.0,
            low=0,
            limit="hub_inertia",
        ),
        Key(
            "model",
            "choice",
            '`"nonlinear"`: the full model; `"linear"`: the linearized single link (one link, `gravity = 0`)',
            default="nonlinear",
            choices=("nonlinear", "linear"),
        ),
        Key("name", "any", "label of the arm, ignored by the computation"),
    ),
)

# ----------------------------------------------------------------------------- the simulation

SIMULATION = Table(
    "simulation",
    (
        Key("t_final", "number", "end time (the run starts at 0)", "s", 1.0, low=0, low_open=True, limit="t_final"),
        Key(
            "integrator",
            "choice",
            '`"rk4"`: classical Runge–Kutta with fixed step `dt`; `"adaptive"`: Dormand–Prince with error '
            "control `rtol`, `atol`, restarted at every input discontinuity",
            default="rk4",
            choices=("rk4", "adaptive"),
        ),
        Key(
            "dt",
            "number",
            "the RK4 step (and the output spacing when `output_dt` is absent); must not exceed `t_final`",
            "s",
            1e-3,
            low=0,
            low_open=True,
        ),
        Key(
            "rtol",
            "number",
            "relative tolerance of the adaptive integrator",
            default=1e-8,
            low=0,
            low_open=True,
            limit="rtol",
        ),
        Key(
            "atol",
            "number",
            "absolute tolerance of the adaptive integrator (units of the state)",
            default=1e-10,
            low=0,
            low_open=True,
            limit="atol",
        ),
        Key(
            "output_dt",
            "number",
            "spacing of the output rows; values between steps are interpolated to the integrator's order",
            "s",
            doc_default="`dt`",
            low=0,
            low_open=True,
        ),
        Key(
            "initial_q",
            "numbers",
            "initial coordinates `q(0)`: `[theta_1..theta_r, lambda_11, ...]`",
            "rad, m",
            doc_default="zeros",
            length="nq",
        ),
        Key("initial_qd", "numbers", "initial rates `qd(0)`", "rad/s, m/s", doc_default="zeros", length="nq"),
    ),
)

# ------------------------------------------------------------------------- open-loop [input]


def _type(kind: str, meaning: str | None = None, default=REQUIRED) -> Key:
    return Key(
        "type",
        "choice",
        meaning or f'`"{kind}"`',
        default=default,
        doc_default=None if meaning else "–",
        choices=(kind,),
    )


ZERO = Table("input", (_type("zero", "no torque: the arm moves only from its initial state (and gravity)", "zero"),))

BANG_BANG = Table(
    "input",
    (
        _type("bang_bang"),
        Key(
            "amplitude",
            "numbers",
            "torque magnitude per joint (negative reverses the sequence)",
            "N m",
            REQUIRED,
            length="r",
        ),
        Key("switch", "numbers", "time at which each joint's torque reverses (≥ 0)", "s", REQUIRED, length="r"),
        Key(
            "stop", "numbers", "time at which each joint's torque ends (each ≥ its `switch`)", "s", REQUIRED, length="r"
        ),
    ),
)

RIGID_INVERSE_DYNAMICS = Table(
    "input",
    (
        _type("rigid_inverse_dynamics"),
        Key(
            "path",
            "custom",
            "the polynomial whose first `(N-1)/2` derivatives vanish at both ends",
            default="quintic",
            parse=path_name,
            doc_kind='`"quintic"` (= `"poly5"`) or `"polyN"`, `N` odd 3..21',
        ),
        Key("final", "numbers", "joint angles at `t = duration`", "rad", REQUIRED, length="r"),
        Key("initial", "numbers", "joint angles at `t = 0`", "rad", _zeros("r"), doc_default="zeros", length="r"),
        Key("duration", "number", "time of the move", "s", 1.0, low=0, low_open=True),
    ),
)

TABLE = Table(
    "input",
    (
        _type("table"),
        Key("t", "numbers", "strictly increasing times", "s", REQUIRED, size="table_rows"),
        Key("tau", "rows", "one row of `r` torques per time", "N m", REQUIRED, length="r"),
    ),
)

PRESCRIBED = Table(
    "input",
    (
        _type("prescribed_motion"),
        Key("joint", "whole", "the driven joint (1-based)", default=1, low=1, high="r"),
        Key(
            "profile",
            "choice",
            '`"spin_up"`: `theta(t) = (omega / T) [t^2 / 2 + (T / 2 pi)^2 (cos(2 pi t / T) - 1)]` for '
            '`t <= T`, then `omega (t - T / 2)`; `"table"`: through the samples `t`, `angle` by a C2 cubic spline',
            default=REQUIRED,
            choices=("spin_up", "table"),
        ),
        Key(
            "omega",
            "number",
            "spin-up: the final angular rate",
            "rad/s",
            missing="missing (needed by profile = 'spin_up')",
        ),
        Key(
            "ramp_time",
            "number",
            "spin-up: `T`, the duration of the smooth ramp to `omega`",
            "s",
            low=0,
            low_open=True,
            missing="missing (needed by profile = 'spin_up')",
        ),
        Key("t", "numbers", "table: sample times, strictly increasing", "s"),
        Key("angle", "numbers", "table: the driven joint's relative angle at each `t`", "rad"),
        Key(
            "others",
            "table",
            "a table `[input.others]` with an open-loop input (`zero`, `bang_bang` or `table`) for the other joints",
            doc_default="zero torque",
        ),
    ),
    unknown="unknown key for a prescribed_motion input",
)

# ------------------------------------------------------------------------ closed-loop [input]

CONTROLLER = Table(
    "input",
    (
        Key("type", "choice", '`"controller"`', default=REQUIRED, doc_default="–", choices=("controller",)),
        Key(
            "controller",
            "choice",
            '`"imc"` (integral-manifold controller), `"rlc"` (the same loop with the manifold correction set to '
            'zero: a rigid-link controller), or `"output_redefinition"` (single link, causal inversion)',
            default=REQUIRED,
            choices=("imc", "rlc", "output_redefinition"),
        ),
    ),
)

IMC_TRAJECTORY = Table(
    "input.trajectory",
    (
        Key(
            "kind",
            "custom",
            "the controller needs four smooth derivatives: `poly9` or higher; lower orders warn",
            default="poly9",
            parse=path_order,
            doc_kind='`"polyN"`, `N` odd 3..21',
        ),
        Key("final", "numbers", "end of each output", "rad", REQUIRED, length="r", broadcast=True),
        Key(
            "initial",
            "numbers",
            "start of each output",
            "rad",
            _zeros("r"),
            doc_default="zeros",
            length="r",
            broadcast=True,
        ),
        Key("duration", "numbers", "time of the move", "s", REQUIRED, low=0, low_open=True, length="r", scalar_ok=True),
    ),
)

IMC_GAINS = Table(
    "input.gains",
    (
        Key(
            "kp",
            "numbers",
            "proportional gain per joint",
            "1/s²",
            0.25,
            low=0,
            low_open=True,
            length="r",
            broadcast=True,
        ),
        Key("kd", "numbers", "derivative gain per joint", "1/s", 1.0, low=0, low_open=True, length="r", broadcast=True),
    ),
)

IMC_FAST = Table(
    "input.fast",
    (
        Key(
            "design",
            "choice",
            '`"lqr"` (weights below) or `"poles"` (place `poles`)',
            default="lqr",
            choices=("lqr", "poles"),
        ),
        Key(
            "q_weight",
            "number",
            "LQR state weight (times the identity)",
            default=1.0,
            low=0,
            low_open=True,
            single=True,
            limit="q_weight",
        ),
        Key(
            "r_weight",
            "number",
            "LQR input weight (times the identity)",
            default=1.0,
            low=0,
            low_open=True,
            single=True,
            limit="r_weight",
        ),
        Key(
            "poles",
            "custom",
            '`design = "poles"`: the fast controller poles, two per mode',
            "1/s (fast time)",
            parse=poles,
            doc_kind="list of `[re, im]` pairs",
        ),
        Key(
            "observer_poles",
            "custom",
            "the observer poles, two per mode",
            "1/s (fast time)",
            parse=poles,
            doc_kind="list of `[re, im]` pairs",
        ),
        Key(
            "observer_factor",
            "number",
            "without `observer_poles`: the observer poles are this factor times the controller poles",
            default=2.0,
            low=0,
            low_open=True,
            single=True,
        ),
        Key(
            "observer_placement",
            "choice",
            "how the observer gain is chosen for its poles (with several measured modal amplitudes the poles "
            'alone do not fix it): `"yt"` scipy\'s `place_poles` (Yang–Tits), `"modal"` one pole pair per mode '
            "of the boundary layer, the slower pair on the slower mode",
            default="yt",
            choices=("yt", "modal"),
        ),
        Key(
            "schedule_joint",
            "whole",
            "the joint whose angle schedules the fast gains (1-based)",
            default=lambda ctx: 2 if ctx["r"] > 1 else 1,
            doc_default="`2` (`1` for one link)",
            low=1,
            high="r",
        ),
        Key(
            "schedule_range",
            "numbers",
            "range of that joint's angle over which gains are designed (a point: fixed gains)",
            "rad",
            [0.0, 0.0],
            doc_default="`[0, 0]`",
            length=2,
            broadcast=True,
        ),
        Key(
            "schedule_points",
            "whole",
            "number of design points in the range (gains interpolated between)",
            doc_default="`14` for a range, `1` for a point",
            low=1,
            size="schedule_points",
        ),
        Key(
            "actuators",
            "wholes",
            "the joints (1-based) that apply the fast feedback",
            default=lambda ctx: list(range(1, ctx["r"] + 1)),
            doc_default="all joints",
            low=1,
            high="r",
        ),
    ),
)

IMC_NOISE = Table(
    "input.noise",
    (
        Key(
            "theta",
            "numbers",
            "standard deviation on each measured joint angle",
            "rad",
            0.0,
            low=0,
            length="r",
            broadcast=True,
        ),
        Key(
            "dtheta",
            "numbers",
            "standard deviation on each measured joint rate",
            "rad/s",
            0.0,
            low=0,
            length="r",
            broadcast=True,
        ),
        Key(
            "lambda",
            "numbers",
            "standard deviation on each measured modal coordinate",
            "m",
            0.0,
            low=0,
            length="nL",
            broadcast=True,
        ),
        Key("seed", "whole", "seed of the random generator (runs are reproducible)", default=0),
        Key(
            "theta_resolution",
            "numbers",
            "with `sample_time`: the measured joint angles are rounded to whole multiples of this step (an "
            "encoder's resolution), after the noise",
            "rad",
            doc_default="`0` (none)",
            low=0,
            length="r",
            broadcast=True,
        ),
        Key(
            "lambda_resolution",
            "numbers",
            "with `sample_time`: the same for the measured modal coordinates",
            "m",
            doc_default="`0` (none)",
            low=0,
            length="nL",
            broadcast=True,
        ),
    ),
)

# per-link factors on the simulated arm (the control layer's PLANT_FACTOR_KEYS; a test holds them equal)
PLANT_FACTORS = Table(
    "input.plant_factors",
    tuple(
        Key(
            name,
            "numbers",
            f"factor on each link's `{name}` of the simulated arm",
            default=ABSENT,
            low=0,
            low_open=True,
            length="r",
            broadcast=True,
        )
        for name in ("EI", "mass_per_length", "tip_mass", "tip_inertia", "hub_inertia")
    ),
)

_SAMPLE_TIME = Key("sample_time", "number", "", "s", doc_default="none (continuous)", low=0, low_open=True)
_DELAY = Key("delay_samples", "whole", "", doc_default="`0`", choices=(0, 1))

IMC = Table(
    "input",
    (
        Key(
            "trajectory",
            "table",
            "the `[input.trajectory]` table below",
            default=REQUIRED,
            table=IMC_TRAJECTORY,
            missing="missing [input.trajectory]",
        ),
        Key("gains", "table", "the `[input.gains]` table", default={}, doc_default="defaults below", table=IMC_GAINS),
        Key("fast", "table", "the `[input.fast]` table", default={}, doc_default="defaults below", table=IMC_FAST),
        Key(
            "saturation",
            "numbers",
            "torque limit per joint; the commanded torque is clipped",
            "N m",
            doc_default="none",
            low=0,
            low_open=True,
            length="r",
            broadcast=True,
        ),
        Key("noise", "table", "the `[input.noise]` table: measurement noise", doc_default="none", table=IMC_NOISE),
        dataclasses.replace(
            _SAMPLE_TIME,
            meaning="the sampled-data controller: the exported discrete-time step ([Exported controller](export.md)) "
            "runs at `t_k = k sample_time` and its torque is held until the next sample; the plant stays "
            'continuous (RK4 at `simulation.dt`, which must divide `sample_time` exactly and `integrator = "rk4"`). '
            "Without it the loop is the continuous one",
        ),
        dataclasses.replace(
            _DELAY,
            meaning="with `sample_time`: `1` applies each sample's torque one sample later (one sample of "
            "computation delay; zero torque until the first result), `0` at once",
        ),
        Key(
            "plant_factors",
            "table",
            "the `[input.plant_factors]` table: model error. Per-link factors (`r` values, or one for all) on "
            "`EI`, `mass_per_length`, `tip_mass`, `tip_inertia`, `hub_inertia` of the SIMULATED arm; the "
            "controller is designed on, and keeps, the file's arm",
            doc_default="none",
            table=PLANT_FACTORS,
        ),
    ),
    base=CONTROLLER,
)

REDEFINITION_TRAJECTORY = Table(
    "input.trajectory",
    (
        Key("kind", "string", '`"polyN"` (`N` odd 3..21) or `"piecewise_acceleration"`', default="poly9"),
        Key("initial", "number", "polynomial paths: start displacement", "m", 0.0, single=True),
        Key(
            "final",
            "number",
            "end displacement; for `piecewise_acceleration`, optional: scales the accelerations so the "
            "displacement at the last break is `final`",
            "m",
            doc_default="required for `polyN`",
            single=True,
        ),
        Key(
            "duration",
            "number",
            "time of the move",
            "s",
            doc_default="required for `polyN`",
            low=0,
            low_open=True,
            single=True,
        ),
        Key(
            "breaks",
            "numbers",
            "increasing interval boundaries, starting at 0",
            "s",
            doc_default="required for `piecewise_acceleration`",
        ),
        Key(
            "coefficients",
            "rows",
            "one list per interval: the acceleration's polynomial coefficients in local time, lowest order first; "
            "the path must end at rest",
            "m/s², m/s³, ...",
            doc_default="required for `piecewise_acceleration`",
        ),
    ),
)

REDEFINITION_GAINS = Table(
    "input.gains",
    (
        Key("kp", "number", "proportional gain", "N m/rad", 15.0, low=0, single=True),
        Key("kd", "number", "derivative gain", "N m s/rad", 30.0, low=0, single=True),
    ),
)

REDEFINITION_PARAMETERS = Table(
    "input.redefinition",
    (
        Key(
            "segments",
            "whole",
            "number of segments of the move, each redefined separately",
            default=8,
            low=1,
            size="redefinition_segments",
        ),
        Key(
            "h",
            "whole",
            "the redefined acceleration matches the desired one and its derivatives up to order `h` at both ends "
            "of each segment",
            default=2,
            low=0,
            size="redefinition_order",
        ),
        Key(
            "c_fast",
            "number",
            "the fastest exponential decays to this fraction over one segment",
            default=1e-4,
            low=0,
            low_open=True,
        ),
        Key(
            "c_slow",
            "number",
            "the slowest exponential decays to this fraction over one segment (`0 < c_fast < c_slow <= 1`)",
            default=1.0,
            low=0,
            low_open=True,
        ),
        Key(
            "match_velocity",
            "bool",
            "also match the redefined velocity and displacement at the segment ends",
            default=False,
        ),
        Key(
            "rest_at_end",
            "bool",
            "bring the internal dynamics (the deflections) to rest at the end of the move",
            default=False,
        ),
        Key(
            "inversion_modes",
            "whole",
            "number of modes of the linear model used for the inversion",
            default=lambda ctx: ctx["modes"],
            doc_default="the link's `modes`",
            low=1,
            size="modes_per_link",
        ),
    ),
)

FRICTION = Table(
    "input.friction",
    (
        Key("dry_friction", "number", "magnitude of the dry friction torque at the hub", "N m", 0.0, low=0),
        Key(
            "compensation",
            "number",
            "constant torque added to the control torque until the end of the move (signed; typically the dry "
            "friction, for a move in the positive direction)",
            "N m",
            0.0,
        ),
        Key(
            "pwc_torque",
            "number",
            "enables pulse-width control after the move: torque pulses of this size (> `dry_friction`) until the "
            "hub error is below `pwc_tolerance`",
            "N m",
            doc_default="none",
            low=0,
            low_open=True,
        ),
        Key("pwc_tolerance", "number", "hub angle error at which the pulses stop", "rad", 1e-4, low=0, low_open=True),
        Key("rest_time", "number", "time the hub must stay stuck to count as at rest", "s", 0.05, low=0, low_open=True),
    ),
)

REDEFINITION = Table(
    "input",
    (
        Key(
            "trajectory",
            "table",
            "the `[input.trajectory]` table below",
            default=REQUIRED,
            missing="missing [input.trajectory]",
        ),
        Key(
            "gains",
            "table",
            "the `[input.gains]` table (joint PD)",
            default={},
            doc_default="defaults below",
            table=REDEFINITION_GAINS,
        ),
        Key(
            "redefinition",
            "table",
            "the `[input.redefinition]` table",
            default={},
            doc_default="defaults below",
            table=REDEFINITION_PARAMETERS,
        ),
        Key(
            "friction",
            "table",
            "the `[input.friction]` table (stick-slip hub, linear model only)",
            doc_default="none",
            table=FRICTION,
        ),
        dataclasses.replace(
            _SAMPLE_TIME,
            meaning="the sampled-data law: feedforward and PD evaluated at `t_k = k sample_time` on the state there "
            "and held until the next sample (the plant by RK4 at `simulation.dt`, which must divide it; not with "
            "`friction`). This law runs in Python; only `imc`/`rlc` have an exported C controller",
        ),
        dataclasses.replace(
            _DELAY,
            meaning="with `sample_time`: `1` applies each torque one sample late (zero torque until the first)",
        ),
    ),
    base=CONTROLLER,
)

# the [input] table by its type (None: the controller's own table, chosen by input.controller)
INPUTS: dict[str, Table | None] = {
    "rigid_inverse_dynamics": RIGID_INVERSE_DYNAMICS,
    "bang_bang": BANG_BANG,
    "table": TABLE,
    "zero": ZERO,
    "controller": None,
    "prescribed_motion": PRESCRIBED,
}

# ------------------------------------------------------------------------------- [optimize]

_INT_MAX = 2**31 - 1
# [optimize.ipopt]: ipopt options a scenario may set, with ipopt's own ranges (an allowlist: nothing
# that names a file or a library, and only plain values; anything else, or a value ipopt would
# reject, is one line and exit 2)
IPOPT = Table(
    "optimize.ipopt",
    (
        Key("mu_strategy", "choice", "barrier parameter update", choices=("adaptive", "monotone")),
        Key("nlp_scaling_method", "choice", "problem scaling", choices=("gradient-based", "none")),
        Key("mu_init", "number", "initial barrier parameter", low=0, low_open=True, high=math.inf, high_open=True),
        Key("mumps_pivtol", "number", "MUMPS pivot tolerance", low=0, high=1),
        Key(
            "acceptable_tol",
            "number",
            "'acceptable' convergence tolerance",
            low=0,
            low_open=True,
            high=math.inf,
            high_open=True,
        ),
        Key("acceptable_iter", "whole", "iterations at the acceptable level before stopping", low=0, high=_INT_MAX),
        Key("max_cpu_time", "number", "CPU time limit", "s", low=0, low_open=True, high=math.inf, high_open=True),
        Key(
            "bound_push",
            "number",
            "initial distance from the bounds",
            low=0,
            low_open=True,
            high=math.inf,
            high_open=True,
        ),
        Key("bound_frac", "number", "initial relative distance from the bounds", low=0, low_open=True, high=0.5),
        Key(
            "constr_viol_tol",
            "number",
            "constraint violation tolerance",
            low=0,
            low_open=True,
            high=math.inf,
            high_open=True,
        ),
        Key(
            "dual_inf_tol",
            "number",
            "dual infeasibility tolerance",
            low=0,
            low_open=True,
            high=math.inf,
            high_open=True,
        ),
        Key("limited_memory_max_history", "whole", "L-BFGS history length", low=0, high=_INT_MAX),
    ),
    unknown="not an option a scenario may set",
)

OPTIMIZE = Table(
    "optimize",
    (
        Key(
            "objective",
            "choice",
            '`"effort"`: minimum `int abs(tau)^2 dt` over a fixed `duration`; `"time"`: the shortest duration '
            "within the bounds",
            default=REQUIRED,
            choices=("effort", "time"),
        ),
        Key("final", "numbers", "relative joint angles at the end", "rad", REQUIRED, length="r"),
        Key(
            "initial",
            "numbers",
            "relative joint angles at the start",
            "rad",
            _zeros("r"),
            doc_default="zeros",
            length="r",
        ),
        Key(
            "duration",
            "number",
            'the move\'s duration (`"time"`: the initial guess)',
            "s",
            REQUIRED,
            low=0,
            low_open=True,
        ),
        Key("intervals", "whole", "shooting intervals (torque knots are their ends)", default=REQUIRED, low=2),
        Key("torque_limit", "numbers", "abs(tau_i) bound per joint", "N m", REQUIRED, low=0, low_open=True, length="r"),
        Key(
            "torque_rate_limit",
            "numbers",
            "abs(d tau_i / dt) bound per joint",
            "N m/s",
            doc_default="none",
            low=0,
            low_open=True,
            length="r",
        ),
        Key(
            "deflection_limit",
            "numbers",
            "bound on each link's tip deflection (in its base frame), at every sub-step or collocation point",
            "m",
            doc_default="none",
            low=0,
            low_open=True,
            length="r",
        ),
        Key(
            "end_effector_path_tolerance",
            "number",
            "bound on the distance between the end effector and the rigid arm's at the same joint angles",
            "m",
            doc_default="none",
            low=0,
            low_open=True,
        ),
        Key(
            "substeps",
            "whole",
            'RK4 sub-steps per interval (overrides `rk4_h_omega`; implies RK4 under `"auto"`)',
            doc_default="from `rk4_h_omega`",
            low=1,
        ),
        Key(
            "rk4_h_omega",
            "number",
            "sub-step `h` such that `h abs(lambda_max) <= rk4_h_omega` for the fastest linearised mode",
            default=0.25,
            low=0,
            low_open=True,
            high=2.8,
            high_open=True,
            bound_note="(RK4's stability limit)",
        ),
        Key(
            "hessian",
            "choice",
            '`"auto"`: RK4: exact up to 4000 sub-steps in all; Radau: exact up to 20000 collocation points, and '
            'limited-memory for `objective = "time"`, where the exact Hessian stalled',
            default="auto",
            choices=("auto", "exact", "limited-memory"),
        ),
        Key(
            "compile",
            "choice",
            "`\"c\"`: the model's state derivative and the derivatives ipopt needs of it compiled to C by CasADi's "
            'JIT (seconds of compiling; each iteration 2-3 times faster); `"none"`: interpreted; `"auto"`: C for '
            "Radau problems above 15000 variables when a C compiler is present (and the interpreter, with a "
            "progress line saying why, if the compiler fails on it). The JIT's flags are "
            "`$FLEXLINK_OPTIMIZE_CFLAGS`, default `-O1 -ffp-contract=off`",
            default="auto",
            choices=("auto", "c", "none"),
        ),
        Key(
            "coast_time",
            "number",
            "time after `duration` over which the replay measures the residual vibration",
            "s",
            doc_default="the larger of `duration` and three periods-in-radians of the slowest locked mode "
            "(`3 / omega_min`)",
            low=0,
            low_open=True,
        ),
        Key("max_iter", "whole", "ipopt iterations", default=500, low=1),
        Key("tolerance", "number", "ipopt's convergence tolerance", default=1e-8, low=0, low_open=True),
        Key(
            "min_duration",
            "number",
            '`"time"`: lower bound of the duration',
            "s",
            doc_default="`0.1 duration`",
            low=0,
            low_open=True,
        ),
        Key(
            "max_duration",
            "number",
            '`"time"`: upper bound of the duration',
            "s",
            doc_default="`1.5 duration`",
            low=0,
            low_open=True,
        ),
        Key(
            "time_effort_weight",
            "number",
            '`"time"`: weight of the normalised effort added to the duration (selects one of the flat valley of '
            "bang-bang optima)",
            default=1e-3,
            low=0,
        ),
        Key(
            "transcription",
            "choice",
            '`"rk4"` (multiple shooting), `"radau"` (collocation) or `"auto"` (RK4 up to 2500 sub-steps in all)',
            default="auto",
            choices=("auto", "rk4", "radau"),
        ),
        Key("collocation_degree", "whole", "Radau points per element", default=5, low=1, high=9),
        Key(
            "collocation_h_omega",
            "number",
            "Radau element length `h` such that `h abs(lambda_max) <= collocation_h_omega`",
            doc_default="from the damping budget (at most `3.0`)",
            low=0,
            low_open=True,
        ),
        Key(
            "elements",
            "whole",
            "Radau elements per interval (overrides `collocation_h_omega`)",
            doc_default="from `collocation_h_omega`",
            low=1,
        ),
        Key(
            "ipopt",
            "table",
            "the `[optimize.ipopt]` table of ipopt options, from an allowlist (below); anything "
            "else is an error naming it",
            doc_default="none",
            table=IPOPT,
        ),
    ),
)

# ------------------------------------------------------------------------------ the top level

TOP = Table(
    "scenario",
    (
        Key(
            "name",
            "custom",
            "label of the run, used in the summary and plot titles",
            doc_default="file name without `.toml`",
            parse=title,
            doc_kind="string (at most 200 characters)",
        ),
        Key("description", "any", "free text, ignored by the computation"),
        Key(
            "reference",
            "any",
            "free-form table (for example published numbers to compare with), ignored by the computation",
        ),
        Key("arm", "table", "the `[arm]` table", default=REQUIRED, table=ARM, missing="missing [arm] table"),
        Key("input", "table", "the `[input]` table", doc_default='`type = "zero"`'),
        Key("simulation", "table", "the `[simulation]` table", doc_default="all defaults", table=SIMULATION),
        Key(
            "optimize",
            "table",
            "the `[optimize]` table of `flexlink optimize` (motion planning), below",
            table=OPTIMIZE,
        ),
    ),
)
