"""Checks that run before the work, and messages for runs that fail.

``load_checked``: every command validates the whole scenario file the same way (the arm, the
simulation and the whole ``[input]`` table, controllers included), with the size limits of
``runtime/limits.py``.  ``check_step_size``: RK4's step against the fastest mode of the arm, up front
(the closed loop has its own check on its poles).  ``blowup_message``: what a failed integration
says (where, which coordinates, the step against the fastest mode, what to try).
"""
from __future__ import annotations

import warnings
from typing import Optional

import numpy as np

__all__ = ["load_checked", "validate_input", "fastest_rate", "check_step_size", "blowup_message",
           "RK4_MARGIN"]

# RK4's stability region reaches |h s| = 2.785 on the negative real axis and 2.828 on the imaginary
# axis; 2.5 leaves a margin for the nonlinear terms (the same bound the closed loop uses).
RK4_MARGIN = 2.5


def validate_input(sc):
    """Validate the controller part of ``[input]`` (the open-loop kinds are checked by the parser)."""
    from .scenario import ScenarioError
    if sc.input.get("type") != "controller":
        return None
    kind = sc.input.get("controller")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # parse only: simulate repeats the parse and shows the warnings
        if kind == "output_redefinition":
            from .redefinition_control import parse_redefinition_input
            return parse_redefinition_input(sc.input, sc.arm)
        if kind in ("imc", "rlc"):
            from .imc import parse_controller_input
            from .limits import check_range, check_size
            spec = parse_controller_input(sc.input, sc.arm)
            check_size("input.fast.schedule_points", "schedule_points", spec.schedule_points)
            check_range("input.fast.q_weight", "q_weight", spec.q_weight)
            check_range("input.fast.r_weight", "r_weight", spec.r_weight)
            return spec
    if kind == "pd":
        raise ScenarioError("input.controller: 'pd' is not available in this version yet "
                            "(available: 'imc', 'rlc', 'output_redefinition')")
    raise ScenarioError(f"input.controller: must be 'imc', 'rlc', 'pd' or 'output_redefinition', got {kind!r}")


def load_checked(path):
    """``load_scenario`` plus the whole ``[input]`` table: what every command runs first."""
    from .scenario import load_scenario
    sc = load_scenario(path)
    validate_input(sc)
    return sc


def fastest_rate(arm, q0=None) -> float:
    """The largest |s| (rad/s) of the arm linearized at ``q0`` at rest: ``M s^2 + D s + K``.

    ``D`` is the derivative of the bias at rest (joint damping and the Rayleigh modal damping; the
    centrifugal terms are quadratic and drop out of the central difference).
    """
    from scipy.linalg import eigvals

    from .numeric import NumericModel
    model = NumericModel(arm)
    n = model.nq
    q = np.zeros(n) if q0 is None else np.asarray(q0, float).copy()
    M = model.mass_matrix(q)[0]
    K = model.Kq
    eps = 1e-6
    D = np.stack([(model.terms(q, eps * e)[1][0] - model.terms(q, -eps * e)[1][0]) / (2 * eps)
                  for e in np.eye(n)], axis=1)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-np.linalg.solve(M, K), -np.linalg.solve(M, D)]])
    with np.errstate(all="ignore"):
        s = eigvals(A)
    s = s[np.isfinite(s)]
    return float(np.abs(s).max()) if s.size else 0.0


def check_step_size(sc) -> Optional[float]:
    """Refuse an RK4 step beyond the stability bound of the arm's fastest mode (open loop)."""
    from .scenario import ScenarioError
    from .limits import check_size
    s = sc.simulation
    rate = fastest_rate(sc.arm, s.initial_q)
    if s.integrator == "adaptive":
        # an explicit Dormand-Prince step is stability-limited to |s| h < ~3.3 on a stiff mode, so the
        # run needs at least t_final |s| / 3.3 steps whatever the tolerances: bound that up front
        check_size("simulation.integrator", "steps", s.t_final * rate / 3.3,
                   f"the adaptive integrator's steps (at least t_final |s| / 3.3 with the fastest mode's "
                   f"|s| = {rate:.4g} rad/s)")
        return rate
    if rate * s.dt > RK4_MARGIN:
        raise ScenarioError(
            f"simulation.dt: the arm's fastest mode has |s| = {rate:.4g} rad/s ({rate / (2 * np.pi):.4g} Hz), so "
            f"RK4 needs dt < {RK4_MARGIN / rate:.3g} s to stay stable (got {s.dt:g}); use a smaller dt or "
            'integrator = "adaptive"')
    return rate


def blowup_message(arm, what: str, t_fail: float, dt: float, method: str, t_out=None, X=None) -> str:
    """The one line for an integration that blew up."""
    from .output import timeseries_header
    names = timeseries_header(arm.modes)[1:1 + 2 * arm.nq]
    coords = ""
    if X is not None and t_out is not None:
        good = np.nonzero(np.asarray(t_out) < t_fail)[0]
        if good.size:
            last = X[good[-1]]
            bad = ~np.isfinite(last)
            if bad.any():
                coords = f"; non-finite: {', '.join(n for n, b in zip(names, bad) if b)}"
            else:
                order = np.argsort(-np.abs(last))[:3]
                coords = "; largest before the failure: " + ", ".join(
                    f"{names[i]} = {last[i]:.3g}" for i in order)
    msg = f"the integration blew up at t = {t_fail:.6g} s ({what}{coords})"
    if method == "rk4":
        try:
            rate = fastest_rate(arm)
        except Exception:  # the message must not fail: the rate is a hint only
            rate = None
        if rate is not None and rate * dt < 1.0:
            msg += (f"; dt = {dt:g} s is well within RK4's stability for the fastest mode at rest "
                    f"(|s| = {rate:.4g} rad/s, |s| dt = {rate * dt:.3g}, the bound is 2.8), so most likely the "
                    "motion itself leaves the range of the model (large deflections or speeds: check the input "
                    'torques and the initial state); integrator = "adaptive" shows whether the step matters')
        else:
            if rate is not None:
                msg += (f"; dt = {dt:g} s against the fastest mode's |s| = {rate:.4g} rad/s "
                        f"(|s| dt = {rate * dt:.3g}; RK4 needs well below 2.8)")
            msg += '; try a smaller simulation.dt or integrator = "adaptive"'
    else:
        msg += "; the motion leaves the model's range (check the input torques and initial state)"
    return msg
