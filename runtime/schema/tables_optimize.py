"""The ``[optimize]`` table of a scenario file and its ipopt allowlist (see ``tables``)."""

from __future__ import annotations

import math

from .core import REQUIRED, Key, Table
from .tables_arm import zeros_of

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
            zeros_of("r"),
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
        Key(
            "dynamics",
            "choice",
            '`"forward"`: the collocation enforces `x\' = f(x, tau)` (the state derivative, through `M^-1`); '
            '`"inverse"`: Radau only, it enforces `q\' = qd` and the recursive inverse dynamics '
            "`M q'' + F + K q = B tau` at every collocation point (no `M` solve; needs `transcription = "
            '"radau"` or `"auto"`, which then always takes Radau)',
            default="forward",
            choices=("forward", "inverse"),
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
