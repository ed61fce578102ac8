"""The replay: a plan's torque table run through the true plant (the generated C model, RK4 at a fine
step and adaptive Dormand-Prince), the rigid quintic of the same duration beside it, and the residual
motion of each over the coasting window.

The planner's discretisation (RK4 sub-steps, Radau elements) is not the plant: the replay is the only
honest check of a plan, and ``flexlink optimize`` always runs it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .problem import Plan

__all__ = [
    "REPLAY_ATOL",
    "REPLAY_RTOL",
    "replay",
    "replay_rigid_quintic",
    "replay_timing",
    "residual_metrics",
    "torque_table",
]

# the adaptive replay's tolerances: far below the residual vibrations a plan is judged on (um)
REPLAY_RTOL, REPLAY_ATOL = 1e-9, 1e-12


def torque_table(plan: Plan) -> dict:
    """The plan's torques as a ``table`` input (knot times and torques, linear in between): the
    optimised input itself."""
    return {"type": "table", "t": plan.t, "tau": plan.tau}


def replay(cm: Any, inp: dict, t_final: float, initial_q: Any, dt: float, output_dt: float | None) -> tuple:
    """``(run_rk4, run_adaptive)``: the ``table`` input ``inp`` through the compiled model ``cm`` to
    ``t_final``, by RK4 at ``dt`` and adaptively (with the table's knots as breakpoints)."""
    from ..sim.simulate import run_open_loop_compiled

    breaks = list(inp["t"])
    run_rk4 = run_open_loop_compiled(cm, inp, t_final, initial_q, None, "rk4", dt, output_dt=output_dt)
    run_ad = run_open_loop_compiled(
        cm,
        inp,
        t_final,
        initial_q,
        None,
        "adaptive",
        dt,
        rtol=REPLAY_RTOL,
        atol=REPLAY_ATOL,
        output_dt=output_dt,
        breakpoints=breaks,
    )
    return run_rk4, run_ad


def replay_rigid_quintic(
    cm: Any, initial: Any, final: Any, duration: float, t_final: float, initial_q: Any, dt: float
) -> Any:
    """The rigid inverse-dynamics quintic from ``initial`` to ``final`` in ``duration`` through the
    same plant, RK4 at ``dt`` to ``t_final`` (the baseline a plan is compared with)."""
    from ..sim.simulate import run_open_loop_compiled

    qspec = {
        "type": "rigid_inverse_dynamics",
        "path": "poly5",
        "initial": initial,
        "final": final,
        "duration": duration,
    }
    return run_open_loop_compiled(cm, qspec, t_final, initial_q, None, "rk4", dt, output_dt=dt, breakpoints=[duration])


def residual_metrics(arm: Any, t: np.ndarray, q: np.ndarray, duration: float, final: Any, q_final_eq: Any) -> dict:
    """Residual motion of a run over its coasting window ``t >= duration``.

    ``residual_vibration``: ``max_i max_t |w_i(t) - w_i*|`` (m), ``w_i`` link ``i``'s tip deflection in
    its base frame and ``w_i*`` its static value at rest at ``final`` (0 with gravity off).
    ``final_abs_error``: ``max_j max_t |theta_j(t) - final_j|`` (rad) over the same window."""
    W = arm.tip_matrix()
    win = t >= duration - 1e-12
    w = q @ W.T
    w_eq = W @ q_final_eq
    return {
        "residual_vibration": float(np.max(np.abs(w[win] - w_eq))),
        "final_abs_error": float(np.max(np.abs(q[win, : arm.r] - final))),
        "end_abs_error": float(np.max(np.abs(q[-1, : arm.r] - final))),
        "max_tip_deflection": float(np.max(np.abs(w))),
    }


def replay_timing(arm: Any, plan: Plan, intervals: int, coast_time: float | None, sim_dt: float) -> tuple:
    """``(coast, t_final, dt)`` of the replay: the coast after the move (``coast_time``, or the longer
    of the move and three periods of the slowest locked-joint mode at ``final``), its end, and the RK4
    step: half the planner's RK4 sub-step (with Radau, the sub-step RK4 would have needed, ``h |lambda|
    = rk4_h_omega / 2``: stable and phase-accurate for the fastest mode), or ``sim_dt`` if smaller."""
    from ..model.analysis import frequencies

    locked = frequencies(arm, plan.q_final)["locked_hz"]
    coast = coast_time or (max(plan.duration, 3.0 / min(locked)) if locked else plan.duration)
    t_final = plan.duration + coast
    h_sub = plan.duration / (intervals * plan.substeps)
    return coast, t_final, min(sim_dt, h_sub / 2)
