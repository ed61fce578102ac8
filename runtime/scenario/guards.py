"""Checks that run before the work, and messages for runs that fail.

``load_checked``: every command validates the whole scenario file the same way (the arm, the
simulation and the whole ``[input]`` table, controllers included), with the size limits of
``flexlink.runtime.model.limits``.  ``check_step_size``: RK4's step against the fastest mode of the arm, up front
(the closed loop has its own check on its poles).  ``blowup_message``: what a failed integration
says (where, which coordinates, the step against the fastest mode, what to try).
"""

from __future__ import annotations

import warnings

import numpy as np

from ..model.limits import check_size
from ..model.stability import RK4_MARGIN, blowup_message, fastest_linear_rate
from .controllers import controller_entry
from .parse import ScenarioError, load_scenario

__all__ = [
    "blowup_message",
    "check_redefinition_step",
    "check_step_size",
    "fastest_linear_rate",
    "load_checked",
    "validate_input",
]


def validate_input(sc):
    """Validate the controller part of ``[input]`` (the open-loop kinds are checked by the parser)."""
    if sc.input.get("type") != "controller":
        return None
    entry = controller_entry(sc.input)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # parse only: simulate repeats the parse and shows the warnings
        spec = entry.parse(sc.input, sc.arm)
    Ts = spec.sample_time if entry.family == "manifold" else spec.get("sample_time")
    if Ts is not None:  # the sampled-data loop: Ts a whole number of plant steps
        from ..control.errors import DesignError
        from ..control.sampled import check_sample_time

        if sc.simulation.integrator != "rk4":
            raise ScenarioError(
                "input.sample_time: the sampled-data loop integrates the plant with simulation.integrator = 'rk4'"
            )
        try:
            check_sample_time(Ts, sc.simulation.dt)
        except DesignError as exc:
            raise ScenarioError(str(exc)) from None
    return spec


def load_checked(path):
    """``load_scenario`` plus the whole ``[input]`` table and an ``[optimize]`` table if there is
    one: what every command runs first (so a broken section is refused by every command alike)."""
    sc = load_scenario(path)
    validate_input(sc)
    if "optimize" in sc.raw:
        from .optimize import parse_optimize

        parse_optimize(sc.raw["optimize"], sc.arm)
    return sc


def check_step_size(sc) -> float | None:
    """Refuse an RK4 step beyond the stability bound of the arm's fastest mode (open loop)."""
    s = sc.simulation
    rate = fastest_linear_rate(sc.arm, s.initial_q)
    if s.integrator == "adaptive":
        # an explicit Dormand-Prince step is stability-limited to |s| h < ~3.3 on a stiff mode, so the
        # run needs at least t_final |s| / 3.3 steps whatever the tolerances: bound that up front
        check_size(
            "simulation.integrator",
            "steps",
            s.t_final * rate / 3.3,
            f"the adaptive integrator's steps (at least t_final |s| / 3.3 with the fastest mode's "
            f"|s| = {rate:.4g} rad/s)",
        )
        return rate
    if rate * s.dt > RK4_MARGIN:
        raise ScenarioError(
            f"simulation.dt: the arm's fastest mode has |s| = {rate:.4g} rad/s ({rate / (2 * np.pi):.4g} Hz), so "
            f"RK4 needs dt < {RK4_MARGIN / rate:.3g} s to stay stable (got {s.dt:g}); use a smaller dt or "
            'integrator = "adaptive"'
        )
    return rate


def check_redefinition_step(sc, kp: float, kd: float) -> float | None:
    """The output redefinition's closed loop (the joint PD on the arm): RK4's step against the fastest
    of the arm's own modes and the PD loop's poles on the arm's linear model, up front."""
    s = sc.simulation
    if s.integrator != "rk4":
        return None
    from ..control.inversion import closed_loop_matrix
    from ..model.analysis import linear_state_space
    from ..model.arm import Arm

    A, B, _ = linear_state_space(Arm(sc.arm.links, 0.0, sc.arm.hub_inertia, "linear"))
    with np.errstate(all="ignore"):
        poles = np.linalg.eigvals(closed_loop_matrix(A, B, kp, kd))
    poles = poles[np.isfinite(poles)]
    rate = max(fastest_linear_rate(sc.arm, s.initial_q), float(np.abs(poles).max()) if poles.size else 0.0)
    if rate * s.dt > RK4_MARGIN:
        raise ScenarioError(
            f"simulation.dt: the closed loop (the arm's modes and the joint PD, kp = {kp:g}, kd = {kd:g}) reaches "
            f"|s| = {rate:.4g} rad/s, so RK4 needs dt < {RK4_MARGIN / rate:.3g} s to stay stable (got {s.dt:g}); "
            'use a smaller dt or integrator = "adaptive"'
        )
    return rate
