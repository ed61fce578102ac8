"""Rest-to-rest motion planning on the flexible model (``flexlink optimize``).

The ``[optimize]`` section of a scenario asks for the joint torques that take the arm from rest at
``initial`` to rest at ``final`` (relative joint angles): every rate zero and the state derivative
zero at the end, which with gravity off means every modal amplitude zero and the torque zero, and
with gravity on means the static equilibrium of the flexible arm at ``final`` (the modal amplitudes
of its static sag and the holding torque).  ``objective = "effort"`` minimises ``int |tau|^2 dt``
over a fixed ``duration``; ``"time"`` minimises the duration under the bounds (``duration`` is the
initial guess).

Transcription: direct multiple shooting on ``intervals`` knots of a piecewise LINEAR torque (so the
written table, replayed through the ``table`` input, which interpolates linearly, is the optimised
input itself).  Inside each interval the generated ``state_derivative`` is integrated by classical
RK4 with enough sub-steps that ``h |lambda|_max <= rk4_h_omega`` (default 0.25), ``lambda`` the
eigenvalues of the model linearised at rest at the initial and final configurations (the
joints-free modes: the fastest is several hundred Hz on the 2-mode arms).  RK4's stability limit
on the imaginary axis is ``h omega = 2.83``, but stability is not the criterion: the plan cancels
the fast modes' motion at the end, so their PHASE must be right.  RK4's relative phase error is
``(h omega)^4 / 120`` per step and its amplitude error ``(h omega)^6 / 144``: at 1.0 the fastest
mode is damped by 0.7 % per step, numerically, and the optimiser uses that damping (measured: the
replay misses the target by 0.03 rad); at 0.5 the residual vibration of the replay was still 1/3
of the rigid quintic's; at 0.25 the phase error is 3e-5 per step, 16x smaller again.  (Replayed
with RK4 at the planner's own sub-step the plan is at rest to 1e-13: the whole gap to the true
plant is this discretisation error, which is why the replay uses a finer step and an adaptive
integrator.)  Every sub-step state carries the path constraints (tip deflection, end-effector
tolerance), so the bounds hold between knots, not only at them.

Stiff arms (``transcription = "auto"`` above ``RK4_MAX_SUBSTEPS`` sub-steps in all, or ``"radau"``):
RK4's sub-step is bound by the fastest mode whether or not the move excites it, so with two modes per
link (466 Hz on the ch2 Example 3 arm: 5860 sub-steps for 0.5 s) the shooting problem becomes huge.
There the transcription is Radau IIA orthogonal collocation (``optimize_collocation``): implicit,
order ``2 d - 1``, L-stable, accurate at a few radians per element, and it damps a mode it cannot
resolve instead of amplifying it.  The planner's model then damps what the arm does not, so the
replay through the true plant (RK4 at the fine step above and adaptive Dormand-Prince) decides.

Speed: the model (the arm's parameters folded in as constants) is one SX function; the sub-steps
are folded by ``mapaccum`` and mapped over the intervals, the collocation elements mapped over all
elements.  ipopt's oracle functions are interpreted by CasADi's virtual machine (``compile =
"none"``) or the state derivative at one point and every derivative ipopt needs of it are compiled
to C by CasADi's JIT (``compile = "c"``, flags ``$FLEXLINK_OPTIMIZE_CFLAGS``, default ``-O1 -ffp-contract=off``), called
from the MX graph of the sub-steps or elements: seconds of compiling, each iteration 2-3 times
faster (bench/OPTIMIZE.md).  Compiling whole sub-steps or elements instead took 170-740 s.
``compile = "auto"`` (default) compiles Radau problems above AUTO_COMPILE_MIN_VARIABLES.  The Hessian
is exact for small problems and limited-memory (L-BFGS) above ``EXACT_HESSIAN_MAX_SUBSTEPS`` sub-steps
in total, and for minimum time on Radau (``bench/optimize.py`` measures both).
"""

from __future__ import annotations

import ctypes
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..model.parameters import parameter_vector
from .scenario import ScenarioError, arm_sizes
from .schema import check_table, validate
from .schema import tables as T

__all__ = [
    "EXACT_HESSIAN_MAX_SUBSTEPS",
    "OptimizeSpec",
    "Plan",
    "parse_optimize",
    "plan_motion",
    "quintic_min_duration",
    "residual_metrics",
    "run_optimize",
]

EXACT_HESSIAN_MAX_SUBSTEPS = 4000  # exact measured to 2040 sub-steps (22 iterations); above, L-BFGS (memory)
# transcription = "auto": RK4 multiple shooting up to this many sub-steps in all (the 1-mode arms:
# 2040 on ch2 Ex3), Radau collocation above (the 2-mode ch2 Ex3 arm needs 5860 RK4 sub-steps)
RK4_MAX_SUBSTEPS = 2500
# Radau: the Lagrangian's Hessian is block-diagonal per element, so exact up to this many points
EXACT_HESSIAN_MAX_POINTS = 20000
# the JIT's flags: -O1 compiles the point function in seconds (-O0 measured no faster than the
# interpreter when whole sub-steps were compiled); no fused multiply-adds, so the C rounds like
# CasADi's virtual machine on every platform (GCC contracts a*b+c by default where FMA exists)
# compile = "auto": the oracle is compiled (the state derivative at one point and its derivatives,
# seconds of compiling) for Radau problems above this many variables; below, the interpreter's
# solve is short enough that the compile would not pay (bench/OPTIMIZE.md)
AUTO_COMPILE_MIN_VARIABLES = 15000
JIT_FLAGS = tuple(os.environ.get("FLEXLINK_OPTIMIZE_CFLAGS", "-O1 -ffp-contract=off").split())


@dataclass
class OptimizeSpec:
    objective: str
    final: np.ndarray
    initial: np.ndarray
    duration: float
    intervals: int
    torque_limit: np.ndarray
    torque_rate_limit: np.ndarray | None = None
    deflection_limit: np.ndarray | None = None
    end_effector_path_tolerance: float | None = None
    substeps: int | None = None
    rk4_h_omega: float = 0.25
    hessian: str = "auto"
    compile: str = "auto"
    coast_time: float | None = None
    max_iter: int = 500
    tolerance: float = 1e-8
    min_duration: float | None = None
    max_duration: float | None = None
    time_effort_weight: float = 1e-3
    transcription: str = "auto"
    collocation_degree: int = 5
    collocation_h_omega: float | None = None  # None: from the damping budget (element_h_omega)
    elements: int | None = None
    ipopt: dict[str, object] = field(default_factory=dict)


def parse_optimize(raw, arm) -> OptimizeSpec:
    """The ``[optimize]`` table, validated against ``schema.tables.OPTIMIZE``; errors name the field
    (``ScenarioError``)."""
    if raw is None:
        raise ScenarioError("optimize: missing [optimize] table")
    check_table(T.OPTIMIZE, raw, "optimize")
    if arm.model != "nonlinear":
        raise ScenarioError(f"arm.model: optimize plans on the nonlinear model, got {arm.model!r}")
    v = validate(T.OPTIMIZE, raw, "optimize", arm_sizes(arm))
    if v["objective"] != "time":
        for key in ("min_duration", "max_duration", "time_effort_weight"):
            if key in raw:
                raise ScenarioError(f"optimize.{key}: only with objective = 'time'")
    s = OptimizeSpec(**v)
    _check_counts(s)
    if s.objective == "time":
        s.min_duration = s.min_duration or 0.1 * s.duration
        s.max_duration = s.max_duration or 1.5 * s.duration
        if not s.min_duration <= s.duration <= s.max_duration:
            raise ScenarioError(
                f"optimize.duration: the initial guess {s.duration:g} s must lie in "
                f"[min_duration, max_duration] = [{s.min_duration:g}, {s.max_duration:g}]"
            )
    return s


# ----------------------------------------------------------------------------------- the model


def _model_name(arm) -> str:
    from flexlink.codegen.chain import Topology

    return Topology(arm.modes, bool(arm.gravity), arm.stiffening).name


def static_equilibrium(arm, angles) -> tuple:
    """``(q, tau)``: the flexible arm at rest at relative joint ``angles`` (modal sag and holding torque).

    Newton on ``qdd(q, 0, tau) = 0`` in the unknowns ``lam, tau``; with gravity off it is ``(0, 0)``."""
    import casadi as ca

    nq, r = arm.nq, arm.r
    q = np.concatenate([np.asarray(angles, float), np.zeros(nq - r)])
    tau = np.zeros(r)
    if not arm.gravity:
        return q, tau
    from ..backends.casadi_backend import casadi_functions

    fd = casadi_functions(_model_name(arm))["forward_dynamics"]
    z = ca.SX.sym("z", nq)
    qq = ca.vertcat(ca.DM(q[:r]), z[: nq - r])
    res = fd(qq, ca.DM.zeros(nq), z[nq - r :], parameter_vector(arm))
    newton = ca.Function("eq", [z], [res, ca.jacobian(res, z)])
    zk = np.zeros(nq)
    for _ in range(50):
        g, J = (np.array(a) for a in newton(zk))
        step = np.linalg.solve(J, g.ravel())
        zk = zk - step
        if np.max(np.abs(step)) < 1e-13 * (1 + np.max(np.abs(zk))):
            break
    q[r:] = zk[: nq - r]
    return q, zk[nq - r :]


def _state_matrix(arm, q, tau) -> np.ndarray:
    """The state derivative's Jacobian at rest at ``(q, tau)``."""
    import casadi as ca

    from ..backends.casadi_backend import casadi_functions

    f = casadi_functions(_model_name(arm))["state_derivative"]
    x, u = ca.SX.sym("x", 2 * arm.nq), ca.SX.sym("u", arm.r)
    A = ca.Function("A", [x, u], [ca.jacobian(f(x, u, parameter_vector(arm)), x)])
    return np.array(A(np.concatenate([q, np.zeros(arm.nq)]), tau))


def fastest_rate(arm, configurations) -> float:
    """``max |eig|`` (rad/s) of the state derivative linearised at rest at each configuration."""
    import casadi as ca

    from ..backends.casadi_backend import casadi_functions

    f = casadi_functions(_model_name(arm))["state_derivative"]
    nx = 2 * arm.nq
    x, u = ca.SX.sym("x", nx), ca.SX.sym("u", arm.r)
    A = ca.Function("A", [x, u], [ca.jacobian(f(x, u, parameter_vector(arm)), x)])
    out = 0.0
    for q, tau in configurations:
        ev = np.linalg.eigvals(np.array(A(np.concatenate([q, np.zeros(arm.nq)]), tau)))
        out = max(out, float(np.max(np.abs(ev))))
    return out


# ------------------------------------------------------------------------------------ the plan


@dataclass
class Plan:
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


class _OracleBuildFailed(RuntimeError):
    """CasADi's JIT could not compile the oracle (the compiler runs but fails on the code)."""


def point_function(ca, fsd, p, nx: int, r: int, opts=None):
    """The model's state derivative at ONE point, ``f(x, u)`` with the parameters ``p`` folded in, as a
    CasADi Function; with JIT ``opts`` it and every derivative CasADi takes of it are compiled to C."""
    xs, us = ca.SX.sym("x", nx), ca.SX.sym("u", r)
    try:
        return ca.Function("flexlink_point", [xs, us], [fsd(xs, us, p)], opts or {})
    except RuntimeError as exc:
        if opts:
            raise _OracleBuildFailed(str(exc).strip().splitlines()[-1][:200]) from None
        raise


def plan_motion(arm, spec: OptimizeSpec, progress=True, say=None) -> Plan:
    """Solve the rest-to-rest problem of ``spec`` on ``arm``'s generated CasADi model.

    ``compile = "auto"``: the oracle is compiled for Radau problems above AUTO_COMPILE_MIN_VARIABLES
    when there is a C compiler, and stays interpreted (one progress line says why) if the compiler
    fails on it; ``compile = "c"``: a failure is an error (``CompilerNotFound``, one line)."""
    import shutil
    import tempfile

    from ..backends.build import CompilerNotFound

    say_ = say or (lambda m: None)
    jit_dir = [None]

    def make_dir():
        jit_dir[0] = tempfile.mkdtemp(prefix="flexlink_jit_")  # CasADi writes sources and objects here
        return jit_dir[0]

    try:
        try:
            return _plan_motion(arm, spec, progress, say, make_dir, allow_c=True)
        except _OracleBuildFailed as exc:
            if spec.compile == "c":
                raise CompilerNotFound(
                    f'optimize: the C compiler could not build the oracle ({exc}); use compile = "none"'
                ) from None
            say_(f"the C compiler could not build the oracle ({exc}): the oracle stays interpreted")
            return _plan_motion(arm, spec, progress, say, make_dir, allow_c=False)
    finally:
        if jit_dir[0]:
            shutil.rmtree(jit_dir[0], ignore_errors=True)


def _plan_motion(arm, spec: OptimizeSpec, progress, say, make_dir, allow_c: bool) -> Plan:
    import casadi as ca

    from ..backends.casadi_backend import casadi_functions
    from ..backends.compiled import CompiledModel

    say = say or (lambda m: None)
    t_build = time.perf_counter()
    name = _model_name(arm)
    fns = casadi_functions(name)
    fsd = fns["state_derivative"]
    p = ca.DM(parameter_vector(arm))
    nq, r = arm.nq, arm.r
    nx, N = 2 * nq, spec.intervals
    q0, tau0 = static_equilibrium(arm, spec.initial)
    q1, tau1 = static_equilibrium(arm, spec.final)
    omega = fastest_rate(arm, [(q0, tau0), (q1, tau1)])
    T_max = spec.max_duration if spec.objective == "time" else spec.duration
    if spec.substeps is not None:
        m = spec.substeps
    else:
        m = max(1, math.ceil(omega * T_max / N / spec.rk4_h_omega)) if omega > 0 else 1
    h_omega = omega * T_max / (N * m)
    method = spec.transcription
    if method == "auto":
        method = "rk4" if N * m <= RK4_MAX_SUBSTEPS or spec.substeps is not None else "radau"
    from ..model.stability import RK4_MARGIN

    if method == "rk4" and spec.substeps is not None and h_omega > RK4_MARGIN:
        # the same bound as simulate's step check: RK4's stability region ends at |h s| = 2.8
        raise ScenarioError(
            f"optimize.substeps: {m} sub-steps per interval give h |s| = {h_omega:.3g} for the "
            f"fastest mode ({omega:.4g} rad/s) at the longest duration, beyond RK4's stable "
            f"{RK4_MARGIN:g}; use at least {math.ceil(omega * T_max / N / RK4_MARGIN)} or leave "
            "substeps out (rk4_h_omega sizes them)"
        )
    d = spec.collocation_degree
    if method == "radau":
        from .optimize_collocation import DAMPING_BUDGET, element_h_omega, numerical_damping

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

    n_vars = nx * (N + 1) + r * (N + 1) + (nx * N * K * d if method == "radau" else 0)
    _check_plan_size(N, m, K, d, method, n_vars)  # the automatic sub-steps / elements too, before building
    from ..backends.build import CompilerNotFound, compiler, require_compiler

    compile_c = allow_c and (
        spec.compile == "c" or (spec.compile == "auto" and method == "radau" and n_vars > AUTO_COMPILE_MIN_VARIABLES)
    )
    if compile_c:
        try:
            require_compiler()
        except CompilerNotFound:
            if spec.compile == "c":
                raise
            say("no C compiler: the oracle stays interpreted")
            compile_c = False
    fx = lambda xx, uu: fsd(xx, uu, p)
    point_opts = {}
    if compile_c:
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
        point_opts = dict(jit, der_options=dict(jit, der_options=dict(jit, der_options=jit)))
    if method == "rk4":
        # one RK4 sub-step, u linear across the interval
        Sym = ca.MX if compile_c else ca.SX
        if compile_c:
            fx = point_function(ca, fsd, p, nx, r, point_opts)
        x, u0, u1 = Sym.sym("x", nx), Sym.sym("u0", r), Sym.sym("u1", r)
        s, H = Sym.sym("s"), Sym.sym("H")
        ds = 1.0 / m
        h = H * ds
        ua, um, ub = u0 + s * (u1 - u0), u0 + (s + ds / 2) * (u1 - u0), u0 + (s + ds) * (u1 - u0)
        k1 = fx(x, ua)
        k2 = fx(x + h / 2 * k1, um)
        k3 = fx(x + h / 2 * k2, um)
        k4 = fx(x + h * k3, ub)
        step = ca.Function("rk4_step", [x, u0, u1, s, H], [x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
        acc = step.mapaccum("rk4_interval", m)
        xm, u0m, u1m, Hm = ca.MX.sym("x", nx), ca.MX.sym("u0", r), ca.MX.sym("u1", r), ca.MX.sym("H")
        svals = ca.DM(np.arange(m) / m).T
        Xs = acc(xm, ca.repmat(u0m, 1, m), ca.repmat(u1m, 1, m), svals, ca.repmat(Hm, 1, m))
        interval = ca.Function("interval", [xm, u0m, u1m, Hm], [Xs])
        shoot = interval.map(N)

    # decision variables
    X = ca.MX.sym("X", nx, N + 1)
    U = ca.MX.sym("U", r, N + 1)
    Tvar = ca.MX.sym("T") if spec.objective == "time" else None
    T = Tvar if Tvar is not None else spec.duration
    Hk = T / N
    g, lbg, ubg = [], [], []
    if method == "rk4":
        XS = shoot(X[:, :N], U[:, :N], U[:, 1:], ca.repmat(Hk, 1, N))  # nx x (N m)
        ends = XS[:, m - 1 :: m]
        Z = None
    else:
        from .optimize_collocation import build_radau, state_scale

        Sx = state_scale(_state_matrix(arm, q0, tau0), nq, r)
        point = point_function(ca, fsd, p, nx, r, point_opts) if compile_c else None
        Z, XS, continuity, defects = build_radau(fx, X, U, Hk, N, K, d, nx, r, point, Sx)  # XS: nx x (N K d)

    def add(expr, lo, hi):
        expr = ca.vec(expr)
        g.append(expr)
        n = expr.shape[0]
        lbg.append(np.broadcast_to(lo, (n,)) if np.ndim(lo) == 0 else np.asarray(lo, float))
        ubg.append(np.broadcast_to(hi, (n,)) if np.ndim(hi) == 0 else np.asarray(hi, float))

    if Z is None:
        add(ends - X[:, 1:], 0.0, 0.0)  # continuity
    else:
        add(continuity, 0.0, 0.0)
        add(defects, 0.0, 0.0)  # collocation equations
    npath = XS.shape[1]
    if spec.torque_rate_limit is not None:
        rl = np.repeat(spec.torque_rate_limit[:, None], N, axis=1).ravel(order="F")
        add((U[:, 1:] - U[:, :-1]) / Hk, -rl, rl)
    W = arm.tip_matrix()
    if spec.deflection_limit is not None:
        dl = np.tile(spec.deflection_limit, npath)
        add(ca.mtimes(ca.DM(W), XS[:nq, :]), -dl, dl)
    if spec.end_effector_path_tolerance is not None:
        ee = fns["end_effector"].map(npath)(XS[:nq, :], XS[nq:, :], ca.repmat(p, 1, npath))[:2, :]
        sh = fns["shadow"].map(npath)(XS[:nq, :], XS[nq:, :], ca.repmat(p, 1, npath))
        add(ca.sum1((ee - sh) ** 2), -np.inf, spec.end_effector_path_tolerance**2)

    # objective
    Ua, Ub = U[:, :-1], U[:, 1:]
    effort = ca.sum2(ca.sum1(Ua**2 + Ua * Ub + Ub**2)) * Hk / 3  # exact for linear pieces
    if Tvar is not None:
        # minimum time, regularised by the normalised effort int sum (tau_j / limit_j)^2 dt <= r T:
        # time-optimal controls are bang-bang with singular arcs, which leaves ipopt a flat valley;
        # the weight moves the optimum's duration by at most time_effort_weight * r (relative)
        Ua_n, Ub_n = Ua / spec.torque_limit, Ub / spec.torque_limit
        J = Tvar + spec.time_effort_weight * ca.sum2(ca.sum1(Ua_n**2 + Ua_n * Ub_n + Ub_n**2)) * Hk / 3
    else:
        J = effort

    # bounds: x0 fixed, joints and rates at the end fixed, torques within the limits
    lbX = -np.inf * np.ones((nx, N + 1))
    ubX = np.inf * np.ones((nx, N + 1))
    x0 = np.concatenate([q0, np.zeros(nq)])
    lbX[:, 0] = ubX[:, 0] = x0
    # at rest at the end: the static equilibrium at ``final`` (modal sag, zero rates, holding torque),
    # as bounds; equivalent to qd = 0, qdd = 0 there and better conditioned than qdd(x, u) = 0
    lbX[:nq, N] = ubX[:nq, N] = q1
    lbX[nq:, N] = ubX[nq:, N] = 0.0
    lim = np.repeat(spec.torque_limit[:, None], N + 1, axis=1)
    if np.any(np.abs(tau1) > spec.torque_limit):
        raise ScenarioError(f"optimize.torque_limit: below the holding torque {np.round(tau1, 6).tolist()} at final")
    w = [ca.vec(X), ca.vec(U)] + ([Tvar] if Tvar is not None else [])
    lbU, ubU = -lim.copy(), lim.copy()
    lbU[:, N] = ubU[:, N] = tau1
    lbw = [lbX.ravel(order="F"), lbU.ravel(order="F")]
    ubw = [ubX.ravel(order="F"), ubU.ravel(order="F")]
    if Tvar is not None:
        lbw.append([spec.min_duration])
        ubw.append([spec.max_duration])
    if Z is not None:  # the collocation states come last
        w.append(ca.vec(Z))
        lbw.append(-np.inf * np.ones(Z.numel()))
        ubw.append(np.inf * np.ones(Z.numel()))

    # warm start: the rigid inverse-dynamics quintic of the guessed duration; for minimum time, of the
    # shorter of the guess and the shortest quintic within the torque limits (the minimum-time valley
    # is flat: started from a long guess, ipopt can stop in a local minimum slower than that quintic)
    from ..model.paths import RestToRest

    T0 = spec.duration
    if Tvar is not None:
        try:
            tq = quintic_min_duration(arm, spec.initial, spec.final, spec.torque_limit)
            T0 = float(np.clip(min(T0, tq), spec.min_duration, spec.max_duration))
        except (ValueError, FloatingPointError):
            pass
    # Minimum time on Radau: started from the quintic, L-BFGS's path to the optimum depends on
    # rounding (the same problem converged on one CPU and ran out of iterations on another). When RK4
    # shooting of the same problem is cheap, its solution (a feasible point of a transcription of the
    # same dynamics) is the start instead, and Radau only refines it.
    warm = None
    if method == "radau" and Tvar is not None and spec.substeps is None and N * m <= RK4_MAX_SUBSTEPS:
        from dataclasses import replace

        say("minimum time on Radau: first RK4 shooting of the same problem, as the start")
        warm = _plan_motion(arm, replace(spec, transcription="rk4", hessian="auto"), False, say, make_dir, allow_c)
        if warm.success:
            T0 = float(warm.duration)
        else:
            say(f"the RK4 start did not converge ({warm.status}): Radau starts from the quintic")
            warm = None
    tk = np.linspace(0, T0, N + 1)
    path = RestToRest(spec.initial, spec.final, T0, 5)
    cm = CompiledModel(arm)
    tau_guess = warm.tau if warm is not None else cm.rigid_inverse_dynamics(path(tk), path(tk, 1), path(tk, 2))
    # the nodes are the flexible arm's own response to those torques (integrated by the same
    # sub-steps), so the guess has no continuity defects; only the end conditions are violated
    Ug = np.clip(tau_guess.T, -lim, lim)
    Xg = np.zeros((nx, N + 1))
    Xg[:, 0] = x0
    if method == "rk4":
        for k in range(N):
            Xg[:, k + 1] = np.array(interval(Xg[:, k], Ug[:, k], Ug[:, k + 1], T0 / N))[:, -1]
    else:
        # collocation: the plant's response to those torques, from the C loop (RK4 at a stable step),
        # sampled at the knots and the collocation points
        from .optimize_collocation import collocation_times

        tc = collocation_times(N, K, d, T0)
        m_fine = max(1, math.ceil(omega * T0 / N / 0.25)) if omega > 0 else 1
        table = {"type": "table", "t": tk.tolist(), "tau": Ug.T.tolist()}
        tall = np.unique(np.concatenate([tk, tc]))
        try:
            Xall, _, _ = cm.simulate(table, T0, tall, x0, "rk4", T0 / (N * m_fine))
        except FloatingPointError:
            Xall = np.full((tall.size, nx), np.nan)
        Xg = np.array([Xall[np.searchsorted(tall, t)] for t in tk]).T
        Zg = np.array([Xall[np.searchsorted(tall, t)] for t in tc]).T
        if not np.all(np.isfinite(Zg)):
            Zg = np.zeros((nx, tc.size))
            Zg[:r] = path(tc).T
            Zg[nq : nq + r] = path(tc, 1).T
    if not np.all(np.isfinite(Xg)):  # the guess diverged: fall back to the rigid path, modes at rest
        Xg[:] = 0.0
        Xg[:r] = path(tk).T
        Xg[nq : nq + r] = path(tk, 1).T
    w0 = [Xg.ravel(order="F"), Ug.ravel(order="F")]
    if Tvar is not None:
        w0.append([T0])
    if Z is not None:
        w0.append((Zg * Sx[:, None]).ravel(order="F"))

    total = N * m
    hessian = spec.hessian
    if hessian == "auto":
        if method == "rk4":
            hessian = "exact" if total <= EXACT_HESSIAN_MAX_SUBSTEPS else "limited-memory"
        elif Tvar is not None:
            # minimum time on collocation: the exact Lagrangian Hessian (T multiplies every element's
            # dynamics) is far from convex and ipopt regularised it by 1e4-1e7 and crawled (tests'
            # two-link problem, 6 elements: 150 iterations without converging, any mu strategy or
            # MUMPS pivot tolerance); L-BFGS solved it in 69 iterations, 2.1 s, to the same duration
            # as RK4 shooting (0.44652 s against 0.44652 s)
            hessian = "limited-memory"
        else:
            hessian = "exact" if N * K * d <= EXACT_HESSIAN_MAX_POINTS else "limited-memory"
    opts = {
        "ipopt.max_iter": spec.max_iter,
        "ipopt.tol": spec.tolerance,
        "ipopt.print_level": 5 if progress else 0,
        "ipopt.hessian_approximation": hessian,
        "ipopt.sb": "yes",
        "print_time": False,
        "ipopt.acceptable_tol": 1e-6,
        "ipopt.mu_strategy": "adaptive",
    }
    if hessian == "limited-memory":
        opts["ipopt.limited_memory_max_history"] = 20
    if method == "radau":
        # a path constraint on the collocation states enters the KKT matrix as a slack row with small
        # coefficients: at MUMPS's default pivot tolerance (1e-6) its inertia came out wrong and ipopt
        # regularised the Hessian by 1e12 and stalled, even with the bound inactive; 1e-4 is stable
        opts["ipopt.mumps_pivtol"] = 1e-4
    opts.update({f"ipopt.{k}": v for k, v in spec.ipopt.items()})  # the scenario's own (allowlisted)
    nlp = {"x": ca.vertcat(*w), "f": J, "g": ca.vertcat(*g)}
    say(
        f"{N} intervals x "
        + (f"{m} RK4 sub-steps" if method == "rk4" else f"{K} Radau elements x {d} points")
        + f", {nlp['x'].shape[0]} variables, {nlp['g'].shape[0]} constraints, "
        f"{hessian} Hessian, oracle {'compiled to C (CasADi JIT)' if compile_c else 'interpreted (SX/MX VM)'}"
    )
    try:
        solver = ca.nlpsol("flexlink_optimize", "ipopt", nlp, opts)  # compiles the oracle's derivatives
    except RuntimeError as exc:
        if compile_c:
            raise _OracleBuildFailed(str(exc).strip().splitlines()[-1][:200]) from None
        raise
    build_time = time.perf_counter() - t_build
    say(f"problem built in {build_time:.1f} s; solving")
    t0, c0 = time.perf_counter(), time.process_time()
    with _StdoutToStderr(progress):
        sol = solver(
            x0=np.concatenate([np.ravel(a) for a in w0]),
            lbx=np.concatenate([np.ravel(a) for a in lbw]),
            ubx=np.concatenate([np.ravel(a) for a in ubw]),
            lbg=np.concatenate(lbg),
            ubg=np.concatenate(ubg),
        )
    solve_time, solve_cpu = time.perf_counter() - t0, time.process_time() - c0
    st = solver.stats()
    wopt = np.array(sol["x"]).ravel()
    Xo = wopt[: nx * (N + 1)].reshape((nx, N + 1), order="F")
    Uo = wopt[nx * (N + 1) : nx * (N + 1) + r * (N + 1)].reshape((r, N + 1), order="F")
    Topt = float(wopt[nx * (N + 1) + r * (N + 1)]) if Tvar is not None else spec.duration
    eff = float(np.sum(Uo[:, :-1] ** 2 + Uo[:, :-1] * Uo[:, 1:] + Uo[:, 1:] ** 2) * Topt / N / 3)
    return Plan(
        t=np.linspace(0, Topt, N + 1),
        tau=Uo.T.copy(),
        x=Xo.T.copy(),
        duration=Topt,
        objective=Topt if Tvar is not None else eff,
        status=str(st.get("return_status")),
        success=bool(st.get("success")),
        iterations=int(st.get("iter_count", -1)),
        solve_time_s=solve_time,
        build_time_s=build_time,
        substeps=m,
        hessian=hessian,
        compile="c" if compile_c else "none",
        omega_max=omega,
        q_initial=q0,
        q_final=q1,
        tau_final=tau1,
        stats={
            "timers_cpu_s": {k[7:]: float(v) for k, v in st.items() if k.startswith("t_proc_")},
            "transcription": method,
            "warm_start": "rk4 shooting" if warm is not None else "rigid quintic",
            "warm_start_duration": float(warm.duration) if warm is not None else None,
            "elements": K,
            "collocation_degree": d if method == "radau" else None,
            "solve_cpu_s": solve_cpu,
            "effort": eff,
            "h_omega": h_omega,
            "n_variables": int(nlp["x"].shape[0]),
            "n_constraints": int(nlp["g"].shape[0]),
        },
    )


# ------------------------------------------------------------------------------------ baseline


def quintic_min_duration(arm, initial, final, torque_limit, samples=2001) -> float:
    """The shortest duration whose rigid inverse-dynamics quintic keeps ``|tau_j| <= torque_limit_j``.

    With gravity off the rigid torques of ``x(t / T)`` scale exactly: ``tau = M(q) x'' / T^2 + C(q, q')
    / T^2``, so ``max |tau_j|`` at ``T`` is that at ``T = 1`` over ``T^2`` and the answer is closed-form;
    with gravity it is found by bisection (the peak torque then is monotone in ``T`` only piecewise,
    so the bisection runs on a fine scan's first feasible bracket)."""
    from ..backends.compiled import CompiledModel
    from ..model.paths import RestToRest

    cm = CompiledModel(arm)
    s = np.linspace(0.0, 1.0, samples)

    def peak(T):
        path = RestToRest(initial, final, T, 5)
        tt = s * T
        return np.max(np.abs(cm.rigid_inverse_dynamics(path(tt), path(tt, 1), path(tt, 2))) / torque_limit)

    if not arm.gravity:
        return float(np.sqrt(peak(1.0)))
    Ts = np.geomspace(1e-2, 1e2, 400)
    ok = np.array([peak(T) <= 1.0 for T in Ts])
    if not ok.any():
        return float("inf")
    k = int(np.argmax(ok))
    if k == 0:
        return float(Ts[0])
    lo, hi = Ts[k - 1], Ts[k]
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if peak(mid) <= 1.0 else (mid, hi)
    return float(hi)


# ------------------------------------------------------------------------------------ the replay


def residual_metrics(arm, t, q, duration, final, q_final_eq) -> dict:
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


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def _toml_table(name, table) -> list[str]:
    lines = [f"[{name}]"]
    subs = []
    for k, v in table.items():
        if isinstance(v, dict):
            subs.append((f"{name}.{k}", v))
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            subs.extend((f"[{name}.{k}]", x) for x in v)
        else:
            lines.append(f"{k} = {_toml_value(v)}")
    out = lines + [""]
    for sub, t in subs:
        if sub.startswith("["):
            body = _toml_table(sub[1:-1], t)
            body[0] = f"[{body[0]}]"
            out += body
        else:
            out += _toml_table(sub, t)
    return out


def replay_scenario(raw_arm: dict, plan: Plan, t_final: float, dt: float, name: str) -> str:
    """The replay scenario: the arm, the optimised torques as a ``table`` input, and the coast."""
    lines = [
        f"name = {json.dumps(name)}",
        f"description = {json.dumps('Replay of the torques planned by flexlink optimize (table input, linear between knots).')}",
        "",
    ]
    lines += _toml_table("arm", raw_arm)
    lines += [
        "[input]",
        'type = "table"',
        f"t = {_toml_value(plan.t)}",
        "tau = [" + ", ".join(_toml_value(row) for row in plan.tau) + "]",
        "",
    ]
    sim = {"t_final": t_final, "integrator": "rk4", "dt": dt, "output_dt": dt}
    if np.any(plan.q_initial != 0):
        sim["initial_q"] = plan.q_initial
    lines += _toml_table("simulation", sim)
    return "\n".join(lines)


def _plot(path, runs: dict, duration, r, title):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(3, 1, figsize=(10, 10), sharex=True)
    styles = {"optimised": "-", "rigid quintic": "--"}
    for label, (res, W) in runs.items():
        ls = styles.get(label, ":")
        for i in range(r):
            ax[0].plot(res.t, res.tau[:, i], ls, label=f"tau_{i + 1} {label}")
            ax[1].plot(res.t, res.q[:, i], ls, label=f"theta_{i + 1} {label}")
            ax[2].plot(res.t, 1e3 * (res.q @ W.T)[:, i], ls, label=f"w_{i + 1} {label}")
    ax[0].set(ylabel="N m", title="joint torques")
    ax[1].set(ylabel="rad", title="relative joint angles")
    ax[2].set(ylabel="mm", xlabel="t (s)", title="link tip deflections (base frame)")
    for a in ax:
        a.axvline(duration, color="k", lw=0.8, alpha=0.5)
        a.grid(alpha=0.3)
        a.legend(fontsize=7, ncol=2)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _check_plan_size(N: int, m: int, K: int, d: int, method: str, n_vars: int) -> None:
    from ..model.limits import check_size

    field = "optimize.intervals"
    if method == "radau":
        check_size(field, "optimize_steps", N * K * d, "the collocation points (intervals x elements x degree)")
    else:
        check_size(field, "optimize_steps", N * m, "the RK4 sub-steps (intervals x substeps)")
    check_size(field, "optimize_variables", n_vars)


def _check_counts(s) -> None:
    """The counts given in ``[optimize]`` against the documented limits, before any work."""
    from ..model.limits import check_size

    check_size("optimize.intervals", "optimize_steps", s.intervals, "the shooting intervals")
    if s.substeps is not None:
        check_size(
            "optimize.substeps", "optimize_steps", s.intervals * s.substeps, "the RK4 sub-steps (intervals x substeps)"
        )
    if s.elements is not None:
        check_size(
            "optimize.elements",
            "optimize_steps",
            s.intervals * s.elements * s.collocation_degree,
            "the collocation points (intervals x elements x collocation_degree)",
        )


def _write_plan_geometry(out, arm, run, base, W, name):
    """``geometry.json`` of the replayed plan (``flexlink view DIR``) at up to 1000 of the RK4 replay's
    samples, with the rigid quintic's arm beside it (its state linearly interpolated to those times) and
    the torque / tip-deflection plots."""
    from .view import frame_indices, write_geometry

    r = arm.r
    k = frame_indices(run.t.size, 1000)  # the replay's fine samples, evenly strided: a file of a few MB
    t, q, tau, ee = run.t[k], run.q[k], run.tau[k], run.ee[k]
    series = [
        {
            "title": "joint torques (plan)",
            "unit": "N m",
            "names": [f"tau_{i + 1}" for i in range(r)],
            "values": list(tau[:, :r].T),
        }
    ]
    w, names, compare = [q @ W.T], [f"plan w_{i + 1}" for i in range(r)], None
    if base is not None:
        qb = np.column_stack([np.interp(t, base.t, base.q[:, j]) for j in range(base.q.shape[1])])
        compare = {"rigid quintic": (arm, qb)}
        w.append(qb @ W.T)
        names += [f"quintic w_{i + 1}" for i in range(r)]
    series.append(
        {"title": "tip deflections", "unit": "m", "names": names, "values": list(np.concatenate(w, axis=1).T)}
    )
    write_geometry(out, arm, t, q, ee, compare=compare, series=series, name=name)


def run_optimize(sc, out_dir, say=None, progress=True, baseline=True) -> dict:
    """Plan, write ``torques.csv``, ``replay.toml``, replay it (RK4 and adaptive, in C), compare with
    the rigid quintic of the same duration, write ``summary.json`` and ``plot.png``; returns the summary."""
    from ..backends.compiled import CompiledModel
    from ..model.analysis import frequencies
    from ..sim.simulate import run_open_loop_compiled
    from .scenario import load_scenario

    say = say or (lambda m: None)
    arm = sc.arm
    spec = parse_optimize(sc.raw.get("optimize"), arm)
    plan = plan_motion(arm, spec, progress=progress, say=say)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    header = "t," + ",".join(f"tau_{i + 1}" for i in range(arm.r))
    np.savetxt(
        out / "torques.csv", np.column_stack([plan.t, plan.tau]), delimiter=",", header=header, comments="", fmt="%.17g"
    )
    locked = frequencies(arm, plan.q_final)["locked_hz"]
    coast = spec.coast_time or (max(plan.duration, 3.0 / min(locked)) if locked else plan.duration)
    t_final = plan.duration + coast
    # the replay's RK4 step: half the planner's RK4 sub-step (with Radau, the sub-step RK4 would have
    # needed, h |lambda| = rk4_h_omega / 2: stable and phase-accurate for the fastest mode)
    h_sub = plan.duration / (spec.intervals * plan.substeps)
    dt = min(sc.simulation.dt if "simulation" in sc.raw and "dt" in sc.raw["simulation"] else np.inf, h_sub / 2)
    replay_path = out / "replay.toml"
    replay_path.write_text(replay_scenario(sc.raw["arm"], plan, t_final, dt, f"{sc.name}_replay"))
    rep = load_scenario(replay_path)  # the written scenario is what is replayed
    cm = CompiledModel(rep.arm)
    s = rep.simulation
    say(f"replaying {replay_path.name} through the C loop (RK4 dt = {dt:.3g} s, and adaptive) to t = {t_final:.3g} s")
    breaks = list(rep.input["t"])
    try:
        run_rk4 = run_open_loop_compiled(
            cm, rep.input, s.t_final, s.initial_q, None, "rk4", s.dt, output_dt=s.output_dt
        )
        run_ad = run_open_loop_compiled(
            cm,
            rep.input,
            s.t_final,
            s.initial_q,
            None,
            "adaptive",
            s.dt,
            rtol=1e-9,
            atol=1e-12,
            output_dt=s.output_dt,
            breakpoints=breaks,
        )
    except FloatingPointError as exc:  # a failed plan's best iterate may not replay: still write what we have
        summary = {
            "objective": plan.objective,
            "objective_kind": spec.objective,
            "duration": plan.duration,
            "solve_time_s": plan.solve_time_s,
            "iterations": plan.iterations,
            "status": plan.status,
            "success": False,
            "replay_error": str(exc),
            "transcription": plan.stats["transcription"],
        }
        (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        return summary
    W = arm.tip_matrix()
    m_rk4 = residual_metrics(arm, run_rk4.t, run_rk4.q, plan.duration, spec.final, plan.q_final)
    m_ad = residual_metrics(arm, run_ad.t, run_ad.q, plan.duration, spec.final, plan.q_final)
    summary = {
        "objective": plan.objective,
        "objective_kind": spec.objective,
        "duration": plan.duration,
        "effort": plan.stats["effort"],
        "solve_time_s": plan.solve_time_s,
        "solve_cpu_s": plan.stats["solve_cpu_s"],
        "build_time_s": plan.build_time_s,
        "iterations": plan.iterations,
        "status": plan.status,
        "success": plan.success,
        "final_abs_error": max(m_rk4["final_abs_error"], m_ad["final_abs_error"]),
        "residual_vibration": max(m_rk4["residual_vibration"], m_ad["residual_vibration"]),
        "max_abs_torque": np.abs(run_rk4.tau).max(axis=0).tolist(),
        "max_tip_deflection": np.abs(run_rk4.q @ W.T).max(axis=0).tolist(),
        "max_tip_deflection_adaptive": np.abs(run_ad.q @ W.T).max(axis=0).tolist(),
        "max_abs_torque_rate": (
            np.abs(np.diff(plan.tau, axis=0)).max(axis=0) / (plan.duration / spec.intervals)
        ).tolist(),
        "max_ee_deviation": float(run_rk4.deviation.max()),
        "replay": {
            "rk4": {**m_rk4, "dt": dt, "steps": run_rk4.steps},
            "adaptive": {**m_ad, "rtol": 1e-9, "steps": run_ad.steps},
        },
        "coast_time": coast,
        "intervals": spec.intervals,
        "substeps": plan.substeps,
        "hessian": plan.hessian,
        "compile": plan.compile,
        "omega_max": plan.omega_max,
        "h_omega": plan.stats["h_omega"],
        "transcription": plan.stats["transcription"],
        "warm_start": plan.stats["warm_start"],
        "warm_start_duration": plan.stats["warm_start_duration"],
        "elements_per_interval": plan.stats["elements"],
        "collocation_degree": plan.stats["collocation_degree"],
        "n_variables": plan.stats["n_variables"],
        "n_constraints": plan.stats["n_constraints"],
        "holding_torque": plan.tau_final.tolist(),
        "definitions": {
            "residual_vibration": "max over links and over the coasting window t >= duration of |w_i(t) - w_i*| (m), "
            "w_i the tip deflection of link i in its base frame, w_i* its static value at rest "
            "at final; the larger of the RK4 and adaptive replays",
            "final_abs_error": "max over joints and over the coasting window of |theta_j(t) - final_j| (rad); the larger "
            "of the two replays",
            "objective": "int |tau|^2 dt (N^2 m^2 s) for effort, the duration (s) for time",
        },
    }
    runs = {"optimised": (run_rk4, W)}
    if baseline:
        qspec = {
            "type": "rigid_inverse_dynamics",
            "path": "poly5",
            "initial": spec.initial,
            "final": spec.final,
            "duration": plan.duration,
        }
        base = run_open_loop_compiled(
            cm, qspec, t_final, s.initial_q, None, "rk4", dt, output_dt=dt, breakpoints=[plan.duration]
        )
        mb = residual_metrics(arm, base.t, base.q, plan.duration, spec.final, plan.q_final)
        summary["rigid_quintic"] = {
            **mb,
            "max_abs_torque": np.abs(base.tau).max(axis=0).tolist(),
            "duration": plan.duration,
        }
        summary["vibration_ratio"] = (
            mb["residual_vibration"] / summary["residual_vibration"]
            if summary["residual_vibration"] > 0
            else float("inf")
        )
        tq = quintic_min_duration(arm, spec.initial, spec.final, spec.torque_limit)
        summary["quintic_min_duration"] = tq
        runs["rigid quintic"] = (base, W)
    _plot(
        out / "plot.png",
        runs,
        plan.duration,
        arm.r,
        f"{sc.name}: {spec.objective}-optimal rest-to-rest plan vs rigid inverse-dynamics quintic",
    )
    _write_plan_geometry(out, arm, run_rk4, runs.get("rigid quintic", (None,))[0], W, f"{sc.name}: plan")
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary
