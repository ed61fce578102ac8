"""``plan_motion``: the planning problem transcribed, handed to ipopt and its solution read back.

The steps, in order (``_plan_motion``): the static equilibria at ``initial`` and ``final`` and the
fastest linearised rate there (``plan.analysis``); the transcription and its size
(``plan.problem``); the oracle's compilation; the dynamics (``plan.shooting`` / ``plan.radau``), the
constraints, objective and bounds (``plan.constraints``); the warm start (``plan.warmstart``); the
solve; the ``Plan``.  The order of the symbolic construction is that of the derivation, so the same
scenario builds the same CasADi graphs and ipopt takes the same iterates.
"""

from __future__ import annotations

import ctypes
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..model.parameters import parameter_vector
from .analysis import fastest_rate_at_equilibria, model_name, state_matrix, static_equilibrium
from .constraints import Constraints, add_path_constraints, objective, variable_bounds
from .problem import (
    AUTO_COMPILE_MIN_VARIABLES,
    JIT_FLAGS,
    Discretisation,
    Plan,
    PlanSpec,
    check_plan_size,
    choose_discretisation,
    choose_hessian,
    n_variables,
)
from .shooting import rk4_interval
from .warmstart import initial_guess, start_duration

__all__ = ["OracleBuildFailed", "inverse_point_function", "plan_motion", "point_function"]


class _StdoutToStderr:
    """ipopt writes its iteration table to the C stdout; send it to stderr (stdout carries the JSON)."""

    def __init__(self, enabled=True):
        self.enabled = enabled

    def __enter__(self):
        if self.enabled:
            sys.stdout.flush()
            self.saved = os.dup(1)
            os.dup2(2, 1)
        return self

    def __exit__(self, *exc):
        if self.enabled:
            try:
                ctypes.CDLL(None).fflush(None)
            except (OSError, AttributeError):
                pass
            os.dup2(self.saved, 1)
            os.close(self.saved)
        return False


class OracleBuildFailed(RuntimeError):
    """CasADi's JIT could not compile the oracle (the compiler runs but fails on the code)."""


def point_function(ca: Any, fsd: Any, p: Any, nx: int, r: int, opts: dict | None = None) -> Any:
    """The model's state derivative at ONE point, ``f(x, u)`` with the parameters ``p`` folded in, as a
    CasADi Function; with JIT ``opts`` it and every derivative CasADi takes of it are compiled to C."""
    xs, us = ca.SX.sym("x", nx), ca.SX.sym("u", r)
    try:
        return ca.Function("flexlink_point", [xs, us], [fsd(xs, us, p)], opts or {})
    except RuntimeError as exc:
        if opts:
            raise OracleBuildFailed(str(exc).strip().splitlines()[-1][:200]) from None
        raise


def inverse_point_function(ca: Any, arm: Any, p: Any, opts: dict | None = None) -> Any:
    """The implicit equations of motion at ONE point, ``g(x, qdd, u) = M q'' + F + K q - B u`` with the
    parameters ``p`` folded in, from the recursive path's inverse dynamics (Newton-Euler sweeps: its
    ``M q'' + F`` holds Coriolis, gravity, joint and modal damping; ``K q`` and ``B u`` are added
    here, ``tests/test_optimize_inverse.py`` checks ``g(x, f(x, u), u) = 0``); with JIT ``opts``
    compiled to C like ``point_function``."""
    from ..backends.casadi_backend import casadi_functions

    fns = casadi_functions(model_name(arm), "recursive")
    nq, r = arm.nq, arm.r
    xs, a, us = ca.SX.sym("x", 2 * nq), ca.SX.sym("qdd", nq), ca.SX.sym("u", r)
    q, qd = xs[:nq], xs[nq:]
    res = fns["inverse_dynamics"](q, qd, a, p) + fns["stiffness"](q, qd, p) @ q - fns["input_matrix"](q, qd, p) @ us
    try:
        return ca.Function("flexlink_inverse_point", [xs, a, us], [res], opts or {})
    except RuntimeError as exc:
        if opts:
            raise OracleBuildFailed(str(exc).strip().splitlines()[-1][:200]) from None
        raise


def plan_motion(arm: Any, spec: PlanSpec, show_progress: bool = True, say: Callable[[str], None] | None = None) -> Plan:
    """Solve the rest-to-rest problem of ``spec`` on ``arm``'s generated CasADi model.

    ``compile = "auto"``: the oracle is compiled for Radau problems above AUTO_COMPILE_MIN_VARIABLES
    when there is a C compiler, and stays interpreted (one progress line says why) if the compiler
    fails on it; ``compile = "c"``: a failure is an error (``CompilerNotFound``, one line)."""
    import shutil
    import tempfile

    from ..backends.build import CompilerNotFound

    say_ = say or (lambda m: None)
    jit_dir: list[str | None] = [None]

    def make_dir():
        jit_dir[0] = tempfile.mkdtemp(prefix="flexlink_jit_")  # CasADi writes sources and objects here
        return jit_dir[0]

    try:
        try:
            return _plan_motion(arm, spec, show_progress, say, make_dir, allow_c=True)
        except OracleBuildFailed as exc:
            if spec.compile == "c":
                raise CompilerNotFound(
                    f'optimize: the C compiler could not build the oracle ({exc}); use compile = "none"'
                ) from None
            say_(f"the C compiler could not build the oracle ({exc}): the oracle stays interpreted")
            return _plan_motion(arm, spec, show_progress, say, make_dir, allow_c=False)
    finally:
        if jit_dir[0]:
            shutil.rmtree(jit_dir[0], ignore_errors=True)


# ------------------------------------------------------------------------------- the steps


def _use_compiler(spec: PlanSpec, disc: Discretisation, n_vars: int, allow_c: bool, say) -> bool:
    """Whether the oracle is compiled to C: asked for, or ``auto`` on a large Radau problem, and a C
    compiler present (its absence is an error only with ``compile = "c"``)."""
    from ..backends.build import CompilerNotFound, require_compiler

    compile_c = allow_c and (
        spec.compile == "c"
        or (spec.compile == "auto" and disc.method == "radau" and n_vars > AUTO_COMPILE_MIN_VARIABLES)
    )
    if compile_c:
        try:
            require_compiler()
        except CompilerNotFound:
            if spec.compile == "c":
                raise
            say("no C compiler: the oracle stays interpreted")
            compile_c = False
    return compile_c


def _jit_options(make_dir: Callable[[], str]) -> dict:
    """CasADi's JIT options for the point function and its derivatives to second order."""
    from ..backends.build import compiler

    jit = {
        "jit": True,
        "compiler": "shell",
        "jit_name": "jit",
        "jit_cleanup": True,
        "jit_options": {
            "compiler": compiler(),
            "flags": list(JIT_FLAGS),
            "verbose": False,
            "directory": make_dir(),
            "cleanup": True,
        },
    }
    # the state derivative at ONE point and every derivative CasADi takes of it (to second
    # order) compiled to C; the sub-steps / elements are MX graphs of calls to it
    return dict(jit, der_options=dict(jit, der_options=dict(jit, der_options=jit)))


@dataclass
class _NLP:
    """The transcribed problem: decision variables ``w`` (blocks ``X, U[, T][, Z]``), objective ``J``,
    constraints ``con``, and what the warm start and the read-back need."""

    w: list
    J: Any
    con: Constraints
    lbw: list
    ubw: list
    x0: np.ndarray
    lim: np.ndarray
    Tvar: Any
    Sx: np.ndarray | None


def _transcribe(ca, arm, spec, disc, fns, fx, p, shoot, point_opts, compile_c, eq) -> _NLP:
    """Decision variables, the dynamics' equations (RK4 continuity, or Radau continuity and
    collocation equations), the path constraints, the objective and the bounds."""
    (q0, tau0), (q1, tau1) = eq
    nq, r, nx, N = arm.nq, arm.r, 2 * arm.nq, disc.N
    X = ca.MX.sym("X", nx, N + 1)
    U = ca.MX.sym("U", r, N + 1)
    Tvar = ca.MX.sym("T") if spec.objective == "time" else None
    T = Tvar if Tvar is not None else spec.duration
    Hk = T / N
    con = Constraints()
    Z, Sx = None, None
    if disc.method == "rk4":
        XS = shoot(X[:, :N], U[:, :N], U[:, 1:], ca.repmat(Hk, 1, N))  # nx x (N m)
        con.add(ca, XS[:, disc.m - 1 :: disc.m] - X[:, 1:], 0.0, 0.0)  # continuity
    else:
        from .radau import build_radau, state_scale

        Sx = state_scale(state_matrix(arm, q0, tau0), nq, r)
        inverse = spec.dynamics == "inverse"
        if inverse:  # the implicit equations, from the recursive path's Newton-Euler sweeps
            point = inverse_point_function(ca, arm, p, point_opts) if compile_c else None
            fx = inverse_point_function(ca, arm, p)
        else:
            point = point_function(ca, fns["state_derivative"], p, nx, r, point_opts) if compile_c else None
        Z, XS, continuity, defects = build_radau(fx, X, U, Hk, N, disc.K, disc.d, nx, r, point, Sx, inverse)
        con.add(ca, continuity, 0.0, 0.0)
        con.add(ca, defects, 0.0, 0.0)  # collocation equations
    add_path_constraints(ca, con, spec, arm, fns, p, XS, U, Hk)
    J = objective(ca, spec, U, Hk, Tvar)
    b = variable_bounds(spec, nq, r, q0, q1, tau1, Tvar is not None)
    w = [ca.vec(X), ca.vec(U)] + ([Tvar] if Tvar is not None else [])
    if Z is not None:  # the collocation states come last
        w.append(ca.vec(Z))
        b.lbw.append(-np.inf * np.ones(Z.numel()))
        b.ubw.append(np.inf * np.ones(Z.numel()))
    return _NLP(w, J, con, b.lbw, b.ubw, b.x0, b.lim, Tvar, Sx)


def _solver_options(spec: PlanSpec, disc: Discretisation, hessian: str, show_progress: bool) -> dict:
    """ipopt's options: the planner's defaults, then the scenario's own (allowlisted when parsed)."""
    opts: dict[str, Any] = {
        "ipopt.max_iter": spec.max_iter,
        "ipopt.tol": spec.tolerance,
        "ipopt.print_level": 5 if show_progress else 0,
        "ipopt.hessian_approximation": hessian,
        "ipopt.sb": "yes",
        "print_time": False,
        "ipopt.acceptable_tol": 1e-6,
        "ipopt.mu_strategy": "adaptive",
    }
    if hessian == "limited-memory":
        opts["ipopt.limited_memory_max_history"] = 20
    if disc.method == "radau":
        # a path constraint on the collocation states enters the KKT matrix as a slack row with small
        # coefficients: at MUMPS's default pivot tolerance (1e-6) its inertia came out wrong and ipopt
        # regularised the Hessian by 1e12 and stalled, even with the bound inactive; 1e-4 is stable
        opts["ipopt.mumps_pivtol"] = 1e-4
    opts.update({f"ipopt.{k}": v for k, v in spec.ipopt.items()})
    return opts


def _read_back(arm, spec, disc, nlp_x, nlp_g, sol, st, timing, hessian, compile_c, eq, omega, warm) -> Plan:
    """The ``Plan`` from ipopt's solution vector and statistics."""
    (q0, _), (q1, tau1) = eq
    nx, r, N = 2 * arm.nq, arm.r, disc.N
    build_time, solve_time, solve_cpu = timing
    minimum_time = spec.objective == "time"
    wopt = np.array(sol["x"]).ravel()
    Xo = wopt[: nx * (N + 1)].reshape((nx, N + 1), order="F")
    Uo = wopt[nx * (N + 1) : nx * (N + 1) + r * (N + 1)].reshape((r, N + 1), order="F")
    Topt = float(wopt[nx * (N + 1) + r * (N + 1)]) if minimum_time else spec.duration
    eff = float(np.sum(Uo[:, :-1] ** 2 + Uo[:, :-1] * Uo[:, 1:] + Uo[:, 1:] ** 2) * Topt / N / 3)
    return Plan(
        t=np.linspace(0, Topt, N + 1),
        tau=Uo.T.copy(),
        x=Xo.T.copy(),
        duration=Topt,
        objective=Topt if minimum_time else eff,
        status=str(st.get("return_status")),
        success=bool(st.get("success")),
        iterations=int(st.get("iter_count", -1)),
        solve_time_s=solve_time,
        build_time_s=build_time,
        substeps=disc.m,
        hessian=hessian,
        compile="c" if compile_c else "none",
        omega_max=omega,
        q_initial=q0,
        q_final=q1,
        tau_final=tau1,
        stats={
            "timers_cpu_s": {k[7:]: float(v) for k, v in st.items() if k.startswith("t_proc_")},
            "transcription": disc.method,
            "dynamics": spec.dynamics,
            "warm_start": "rk4 shooting" if warm is not None else "rigid quintic",
            "warm_start_duration": float(warm.duration) if warm is not None else None,
            "elements": disc.K,
            "collocation_degree": disc.d if disc.method == "radau" else None,
            "solve_cpu_s": solve_cpu,
            "effort": eff,
            "h_omega": disc.h_omega,
            "n_variables": int(nlp_x.shape[0]),
            "n_constraints": int(nlp_g.shape[0]),
        },
    )


def _plan_motion(arm, spec: PlanSpec, show_progress, say, make_dir, allow_c: bool) -> Plan:
    """One attempt at the plan (``plan_motion`` retries interpreted if the compiler fails)."""
    import casadi as ca

    from ..backends.casadi_backend import casadi_functions

    say = say or (lambda m: None)
    t_build = time.perf_counter()
    fns = casadi_functions(model_name(arm))
    fsd = fns["state_derivative"]
    p = ca.DM(parameter_vector(arm))
    nx, r = 2 * arm.nq, arm.r
    eq = (static_equilibrium(arm, spec.initial), static_equilibrium(arm, spec.final))
    omega = fastest_rate_at_equilibria(arm, list(eq))
    disc = choose_discretisation(spec, omega, say)
    n_vars = n_variables(disc, nx, r)
    check_plan_size(disc, n_vars)  # the automatic sub-steps / elements too, before building
    compile_c = _use_compiler(spec, disc, n_vars, allow_c, say)
    point_opts = _jit_options(make_dir) if compile_c else {}
    fx = lambda xx, uu: fsd(xx, uu, p)
    interval = shoot = None
    if disc.method == "rk4":
        if compile_c:
            fx = point_function(ca, fsd, p, nx, r, point_opts)
        interval = rk4_interval(ca, fx, nx, r, disc.m, symbolic=not compile_c)
        shoot = interval.map(disc.N)
    nlp_parts = _transcribe(ca, arm, spec, disc, fns, fx, p, shoot, point_opts, compile_c, eq)
    minimum_time = nlp_parts.Tvar is not None

    def solve_rk4(s):  # the RK4 start of minimum time on Radau: the same problem by shooting
        return _plan_motion(arm, s, False, say, make_dir, allow_c)

    T0, warm = start_duration(arm, spec, disc, minimum_time, solve_rk4, say)
    w0 = initial_guess(arm, spec, disc, T0, warm, interval, nlp_parts.x0, nlp_parts.lim, nlp_parts.Sx, minimum_time)
    hessian = choose_hessian(spec, disc, minimum_time)
    opts = _solver_options(spec, disc, hessian, show_progress)
    con = nlp_parts.con
    nlp = {"x": ca.vertcat(*nlp_parts.w), "f": nlp_parts.J, "g": ca.vertcat(*con.g)}
    say(
        f"{disc.N} intervals x "
        + (f"{disc.m} RK4 sub-steps" if disc.method == "rk4" else f"{disc.K} Radau elements x {disc.d} points")
        + f", {nlp['x'].shape[0]} variables, {nlp['g'].shape[0]} constraints, "
        f"{hessian} Hessian, oracle {'compiled to C (CasADi JIT)' if compile_c else 'interpreted (SX/MX VM)'}"
        + (
            ", inverse dynamics (recursive Newton-Euler) at the collocation points"
            if spec.dynamics == "inverse"
            else ""
        )
    )
    try:
        solver = ca.nlpsol("flexlink_optimize", "ipopt", nlp, opts)  # compiles the oracle's derivatives
    except RuntimeError as exc:
        if compile_c:
            raise OracleBuildFailed(str(exc).strip().splitlines()[-1][:200]) from None
        raise
    build_time = time.perf_counter() - t_build
    say(f"problem built in {build_time:.1f} s; solving")
    t0, c0 = time.perf_counter(), time.process_time()
    with _StdoutToStderr(show_progress):
        sol = solver(
            x0=np.concatenate([np.ravel(a) for a in w0]),
            lbx=np.concatenate([np.ravel(a) for a in nlp_parts.lbw]),
            ubx=np.concatenate([np.ravel(a) for a in nlp_parts.ubw]),
            lbg=np.concatenate(con.lbg),
            ubg=np.concatenate(con.ubg),
        )
    timing = (build_time, time.perf_counter() - t0, time.process_time() - c0)
    return _read_back(
        arm, spec, disc, nlp["x"], nlp["g"], sol, solver.stats(), timing, hessian, compile_c, eq, omega, warm
    )
