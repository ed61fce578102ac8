"""The arm, the simulation and the open-loop inputs of a scenario file (see ``tables``)."""

from __future__ import annotations

import dataclasses

from ..model.arm import FAMILIES, Link
from .core import REQUIRED, Key, Table
from .values import path_name


def _link_default(name: str):
    """The model's own default of a ``Link`` field (one place for it)."""
    return next(f.default for f in dataclasses.fields(Link) if f.name == name)


def zeros_of(size: str):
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
        Key("initial", "numbers", "joint angles at `t = 0`", "rad", zeros_of("r"), doc_default="zeros", length="r"),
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
