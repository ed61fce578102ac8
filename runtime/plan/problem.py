"""The planning problem: what is asked (``PlanSpec``), what comes back (``Plan``), and the choices made
before anything is built (the transcription, its sub-steps or elements, the Hessian).

The problem: joint torques that take the arm from rest at ``initial`` to rest at ``final`` (relative
joint angles): every rate zero and the state derivative zero at the end, which with gravity off means
every modal amplitude zero and the torque zero, and with gravity on means the static equilibrium of
the flexible arm at ``final`` (the modal amplitudes of its static sag and the holding torque).
``objective = "effort"`` minimises ``int |tau|^2 dt`` over a fixed ``duration``; ``"time"`` minimises
the duration under the bounds (``duration`` is the initial guess).

The torque is piecewise LINEAR on ``intervals`` knots (so the table the replay writes, which the
``table`` input interpolates linearly, is the optimised input itself).  Two transcriptions:

- RK4 multiple shooting (``plan.shooting``): inside each interval the generated ``state_derivative``
  is integrated by classical RK4 with enough sub-steps that ``h |lambda|_max <= rk4_h_omega``
  (default 0.25), ``lambda`` the eigenvalues of the model linearised at rest at the initial and final
  configurations (``plan.analysis.fastest_rate_at_equilibria``; the fastest is several hundred Hz on
  the 2-mode arms).  RK4's stability limit on the imaginary axis is ``h omega = 2.83``, but stability
  is not the criterion: the plan cancels the fast modes' motion at the end, so their PHASE must be
  right.  RK4's relative phase error is ``(h omega)^4 / 120`` per step and its amplitude error
  ``(h omega)^6 / 144``: at 1.0 the fastest mode is damped by 0.7 % per step, numerically, and the
  optimiser uses that damping (measured: the replay misses the target by 0.03 rad); at 0.5 the
  residual vibration of the replay was still 1/3 of the rigid quintic's; at 0.25 the phase error is
  3e-5 per step, 16x smaller again.  (Replayed with RK4 at the planner's own sub-step the plan is at
  rest to 1e-13: the whole gap to the true plant is this discretisation error, which is why the
  replay uses a finer step and an adaptive integrator.)
- Radau IIA orthogonal collocation (``plan.radau``), for stiff arms (``transcription = "auto"`` above
  ``RK4_MAX_SUBSTEPS`` sub-steps in all, or ``"radau"``): RK4's sub-step is bound by the fastest mode
  whether or not the move excites it, so with two modes per link (466 Hz on the ch2 Example 3 arm:
  5860 sub-steps for 0.5 s) the shooting problem becomes huge.  Radau is implicit, order ``2 d - 1``,
  L-stable, accurate at a few radians per element, and it damps a mode it cannot resolve instead of
  amplifying it.  The planner's model then damps what the arm does not, so the replay through the
  true plant (RK4 at a fine step and adaptive Dormand-Prince) decides.

Every sub-step or collocation state carries the path constraints (tip deflection, end-effector
tolerance, ``plan.constraints``), so the bounds hold between knots, not only at them.

Speed (``plan.solve``): the model (the arm's parameters folded in as constants) is one SX function;
the sub-steps are folded by ``mapaccum`` and mapped over the intervals, the collocation elements
mapped over all elements.  ipopt's oracle functions are interpreted by CasADi's virtual machine
(``compile = "none"``) or the state derivative at one point and every derivative ipopt needs of it
are compiled to C by CasADi's JIT (``compile = "c"``, flags ``$FLEXLINK_OPTIMIZE_CFLAGS``, default
``-O1 -ffp-contract=off``), called from the MX graph of the sub-steps or elements: seconds of
compiling, each iteration 2-3 times faster (bench/OPTIMIZE.md).  Compiling whole sub-steps or
elements instead took 170-740 s.  ``compile = "auto"`` (default) compiles Radau problems above
AUTO_COMPILE_MIN_VARIABLES.  The Hessian is exact for small problems and limited-memory (L-BFGS)
above ``EXACT_HESSIAN_MAX_SUBSTEPS`` sub-steps in total, and for minimum time on Radau
(``bench/optimize.py`` measures both).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from ..model.limits import InputError

__all__ = [
    "AUTO_COMPILE_MIN_VARIABLES",
    "EXACT_HESSIAN_MAX_POINTS",
    "EXACT_HESSIAN_MAX_SUBSTEPS",
    "JIT_FLAGS",
    "RK4_MAX_SUBSTEPS",
    "Discretisation",
    "Plan",
    "PlanSpec",
    "check_plan_size",
    "choose_discretisation",
    "choose_hessian",
    "n_variables",
]

EXACT_HESSIAN_MAX_SUBSTEPS = 4000  # exact measured to 2040 sub-steps (22 iterations); above, L-BFGS (memory)
# transcription = "auto": RK4 multiple shooting up to this many sub-steps in all (the 1-mode arms:
# 2040 on ch2 Ex3), Radau collocation above (the 2-mode ch2 Ex3 arm needs 5860 RK4 sub-steps)
RK4_MAX_SUBSTEPS = 2500
# Radau: the Lagrangian's Hessian is block-diagonal per element, so exact up to this many points
EXACT_HESSIAN_MAX_POINTS = 20000
# compile = "auto": the oracle is compiled (the state derivative at one point and its derivatives,
# seconds of compiling) for Radau problems above this many variables; below, the interpreter's
# solve is short enough that the compile would not pay (bench/OPTIMIZE.md)
AUTO_COMPILE_MIN_VARIABLES = 15000
# the JIT's flags: -O1 compiles the point function in seconds (-O0 measured no faster than the
# interpreter when whole sub-steps were compiled); no fused multiply-adds, so the C rounds like
# CasADi's virtual machine on every platform (GCC contracts a*b+c by default where FMA exists)
JIT_FLAGS = tuple(os.environ.get("FLEXLINK_OPTIMIZE_CFLAGS", "-O1 -ffp-contract=off").split())


class PlanSpec(Protocol):
    """What the planner reads of a validated ``[optimize]`` table (the scenario layer's
    ``OptimizeSpec`` has these fields; the planner never validates, it is handed checked values)."""

    objective: str
    final: np.ndarray
    initial: np.ndarray
    duration: float
    intervals: int
    torque_limit: np.ndarray
    torque_rate_limit: np.ndarray | None
    deflection_limit: np.ndarray | None
    end_effector_path_tolerance: float | None
    substeps: int | None
    rk4_h_omega: float
    hessian: str
    compile: str
    max_iter: int
    tolerance: float
    min_duration: float | None
    max_duration: float | None
    time_effort_weight: float
    transcription: str
    dynamics: str
    collocation_degree: int
    collocation_h_omega: float | None
    elements: int | None
    ipopt: dict[str, object]


@dataclass
class Plan:
    """A solved plan: the knot torques (linear in between) and states, and how it was obtained."""

    t: np.ndarray  # knot times (N + 1,)
    tau: np.ndarray  # torques at the knots (N + 1, r), linear in between
    x: np.ndarray  # states at the knots (N + 1, 2 nq)
    duration: float
    objective: float
    status: str
    success: bool
    iterations: int
    solve_time_s: float
    build_time_s: float
    substeps: int
    hessian: str
    compile: str
    omega_max: float
    q_initial: np.ndarray
    q_final: np.ndarray
    tau_final: np.ndarray
    stats: dict = field(default_factory=dict)


@dataclass
class Discretisation:
    """The transcription chosen for a problem: ``method`` ("rk4" or "radau"), ``m`` RK4 sub-steps per
    interval (with Radau, the count RK4 would have needed), ``K`` Radau elements per interval (0 with
    RK4) of degree ``d``, and ``h_omega`` the fastest mode's ``h |lambda|`` at the longest duration."""

    method: str
    N: int
    m: int
    K: int
    d: int
    omega: float
    T_max: float
    h_omega: float


def choose_discretisation(spec: PlanSpec, omega: float, say: Callable[[str], None]) -> Discretisation:
    """The transcription, sub-steps and elements for ``spec`` given the fastest rate ``omega`` (rad/s);
    one progress line says what was chosen.  Explicit ``substeps`` that RK4 cannot integrate stably are
    an ``InputError`` (the same bound as ``simulate``'s step check)."""
    N = spec.intervals
    T_max = spec.max_duration if spec.objective == "time" else spec.duration
    assert T_max is not None  # parse_optimize requires max_duration (time) or duration (effort)
    if spec.substeps is not None:
        m = spec.substeps
    else:
        m = max(1, math.ceil(omega * T_max / N / spec.rk4_h_omega)) if omega > 0 else 1
    h_omega = omega * T_max / (N * m)
    method = spec.transcription
    if method == "auto" and spec.dynamics == "inverse":
        method = "radau"  # the implicit equations are collocated; RK4 shooting needs the forward dynamics
    elif method == "auto":
        method = "rk4" if N * m <= RK4_MAX_SUBSTEPS or spec.substeps is not None else "radau"
    from ..model.stability import RK4_MARGIN

    if method == "rk4" and spec.substeps is not None and h_omega > RK4_MARGIN:
        # the same bound as simulate's step check: RK4's stability region ends at |h s| = 2.8
        raise InputError(
            f"optimize.substeps: {m} sub-steps per interval give h |s| = {h_omega:.3g} for the "
            f"fastest mode ({omega:.4g} rad/s) at the longest duration, beyond RK4's stable "
            f"{RK4_MARGIN:g}; use at least {math.ceil(omega * T_max / N / RK4_MARGIN)} or leave "
            "substeps out (rk4_h_omega sizes them)"
        )
    d = spec.collocation_degree
    if method == "radau":
        from .radau import DAMPING_BUDGET, element_h_omega, numerical_damping

        hw = spec.collocation_h_omega or element_h_omega(omega * T_max, d)
        K = spec.elements or (max(1, math.ceil(omega * T_max / N / hw)) if omega > 0 else 1)
        h_omega = omega * T_max / (N * K)
        damping = numerical_damping(omega * T_max, h_omega, d) if omega > 0 else 0.0
        say(
            f"fastest linearised rate {omega:.1f} rad/s ({omega / 2 / np.pi:.1f} Hz): RK4 would need {N * m} "
            f"sub-steps (auto: RK4 up to {RK4_MAX_SUBSTEPS}); Radau IIA collocation, degree {d}, {K} elements per interval, "
            f"h |lambda| = {h_omega:.3f} per element at the longest duration (numerical damping of that mode "
            f"over the move {100 * damping:.2g} %"
            + (
                f", budget {100 * DAMPING_BUDGET:g} %)"
                if spec.collocation_h_omega is None and not spec.elements
                else ")"
            )
        )
    else:
        K = 0
        say(
            f"fastest linearised rate {omega:.1f} rad/s ({omega / 2 / np.pi:.1f} Hz): RK4 multiple shooting, {m} "
            f"sub-steps per interval, h |lambda| = {h_omega:.3f} at the longest duration"
        )
    return Discretisation(method, N, m, K, d, omega, T_max, h_omega)


def n_variables(disc: Discretisation, nx: int, r: int) -> int:
    """The NLP's decision variables without the duration: knot states and torques, and with Radau
    every collocation state."""
    N, K, d = disc.N, disc.K, disc.d
    return nx * (N + 1) + r * (N + 1) + (nx * N * K * d if disc.method == "radau" else 0)


def check_plan_size(disc: Discretisation, n_vars: int) -> None:
    """The automatic sub-steps / elements and the variable count against the documented limits,
    before anything is built (``LimitError``, one line, ``--allow-large`` lifts it)."""
    from ..model.limits import check_size

    N, m, K, d = disc.N, disc.m, disc.K, disc.d
    where = "optimize.intervals"
    if disc.method == "radau":
        check_size(where, "optimize_steps", N * K * d, "the collocation points (intervals x elements x degree)")
    else:
        check_size(where, "optimize_steps", N * m, "the RK4 sub-steps (intervals x substeps)")
    check_size(where, "optimize_variables", n_vars)


def choose_hessian(spec: PlanSpec, disc: Discretisation, minimum_time: bool) -> str:
    """``"exact"`` or ``"limited-memory"``: the scenario's choice, or by the problem's size."""
    hessian = spec.hessian
    if hessian != "auto":
        return hessian
    if disc.method == "rk4":
        return "exact" if disc.N * disc.m <= EXACT_HESSIAN_MAX_SUBSTEPS else "limited-memory"
    if minimum_time:
        # minimum time on collocation: the exact Lagrangian Hessian (T multiplies every element's
        # dynamics) is far from convex and ipopt regularised it by 1e4-1e7 and crawled (tests'
        # two-link problem, 6 elements: 150 iterations without converging, any mu strategy or
        # MUMPS pivot tolerance); L-BFGS solved it in 69 iterations, 2.1 s, to the same duration
        # as RK4 shooting (0.44652 s against 0.44652 s)
        return "limited-memory"
    return "exact" if disc.N * disc.K * disc.d <= EXACT_HESSIAN_MAX_POINTS else "limited-memory"
