"""The closed-loop inputs of a scenario file: the IMC / RLC and output-redefinition tables (see ``tables``)."""

from __future__ import annotations

import dataclasses

from .core import ABSENT, REQUIRED, Key, Table
from .tables_arm import BANG_BANG, PRESCRIBED, RIGID_INVERSE_DYNAMICS, TABLE, ZERO, zeros_of
from .values import path_order, poles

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
            zeros_of("r"),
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
