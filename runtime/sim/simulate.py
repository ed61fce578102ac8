"""Open-loop inputs, integrators and outputs of a simulation run."""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from ..model.numeric import NumericModel, numeric_model
from ..model.paths import RestToRest

if TYPE_CHECKING:  # pandas and matplotlib are imported where they are used
    import os

    import pandas as pd
    from matplotlib.figure import Figure

    from ..backends.compiled import CompiledModel
    from ..model.arm import Arm

__all__ = [
    "SimulationResult",
    "compiled_result",
    "deviation_index",
    "initial_state",
    "integrate",
    "open_loop_input",
    "rigid_inverse_dynamics_torque",
    "run_open_loop",
]


# ------------------------------------------------------------------------------------- inputs

# an open-loop torque: times (N,) -> torques (N, r)
TorqueFunction = Callable[[Any], np.ndarray]


def rigid_inverse_dynamics_torque(
    arm: Arm, initial: ArrayLike, final: ArrayLike, duration: ArrayLike, order: int = 5
) -> tuple[TorqueFunction, RestToRest]:
    """Torques of the rigid counterpart following a rest-to-rest path; rigid holding torque after."""
    rigid = numeric_model(arm.rigid_counterpart())
    path = RestToRest(initial, final, duration, order)

    def tau(t):
        t = np.atleast_1d(t)
        return rigid.inverse_dynamics(path(t), path(t, 1), path(t, 2))

    return tau, path


def open_loop_input(spec: dict[str, Any], arm: Arm) -> tuple[TorqueFunction, list[float]]:
    """``(tau(t) -> (N, r), breakpoints)`` for an ``[input]`` table already validated."""
    r = arm.r
    kind = spec["type"]
    if kind == "zero":
        return (lambda t: np.zeros((np.size(t), r))), []
    if kind == "rigid_inverse_dynamics":
        order = 5 if spec["path"] == "quintic" else int(spec["path"][4:])  # validated: "polyN"
        f, _ = rigid_inverse_dynamics_torque(arm, spec["initial"], spec["final"], spec["duration"], order)
        return f, [spec["duration"]]
    if kind == "bang_bang":
        a, sw, st = spec["amplitude"], spec["switch"], spec["stop"]

        def f(t):
            t = np.atleast_1d(t)[:, None]
            return np.where(t < sw, a, np.where(t < st, -a, 0.0))

        return f, sorted(set(np.concatenate([sw, st]).tolist()))
    if kind == "table":
        tt, tau = spec["t"], spec["tau"]

        def f(t):
            t = np.atleast_1d(t)
            return np.stack([np.interp(t, tt, tau[:, j]) for j in range(r)], axis=1)

        return f, list(tt)
    raise ValueError(f"input.type {kind!r} is not an open-loop input")


# ---------------------------------------------------------------------------------- integrators


def _hermite(t0, t1, y0, y1, f0, f1, ts):
    h = t1 - t0
    s = (ts - t0) / h
    h00 = 2 * s**3 - 3 * s**2 + 1
    h10 = s**3 - 2 * s**2 + s
    h01 = -2 * s**3 + 3 * s**2
    h11 = s**3 - s**2
    return h00[:, None] * y0 + h10[:, None] * h * f0 + h01[:, None] * y1 + h11[:, None] * h * f1


def _stamp(exc: FloatingPointError, t: float) -> None:
    """Give a failure met inside the right-hand side (the model's own, e.g. an indefinite mass matrix)
    the time and the description the run's one-line message reports (attributes attached to any
    FloatingPointError, numpy's own included)."""
    if getattr(exc, "t_fail", None) is None:
        # setattr: attributes FloatingPointError does not declare (a plain assignment is a type error)
        setattr(exc, "t_fail", t)  # noqa: B010
    if getattr(exc, "what", None) is None:
        setattr(exc, "what", str(exc))  # noqa: B010


def _failure(message: str, t_fail: float, what: str) -> FloatingPointError:
    """The integrator's own failure: ``message``, with the time and description ``_stamp`` would give."""
    exc = FloatingPointError(message)
    _stamp(exc, t_fail)
    setattr(exc, "what", what)  # noqa: B010
    return exc


def integrate(
    rhs: Callable,
    y0: np.ndarray,
    t_final: float,
    t_out: np.ndarray,
    method: str = "rk4",
    dt: float = 1e-3,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    breakpoints: Iterable[float] = (),
    on_progress: Callable[[float], None] | None = None,
) -> tuple[np.ndarray, int]:
    """Integrate ``y' = rhs(t, y)`` and return states at ``t_out`` and the number of steps.

    ``rk4``: fixed step ``dt`` (the last step shortened to land on ``t_final``); outputs between
    steps by cubic Hermite interpolation, which is of the method's own order.
    ``adaptive``: scipy's DOP853 with ``rtol, atol``, restarted at every input breakpoint so
    discontinuous torques do not cost accuracy; its step count is reported as right-hand-side
    evaluations.
    """
    n_out = t_out.size
    Y = np.empty((n_out, y0.size))
    if method == "rk4":
        n_steps = int(np.ceil(t_final / dt - 1e-9))
        t, y = 0.0, y0.astype(float).copy()
        f = rhs(t, y)
        k = 0
        while k < n_out and t_out[k] <= 0.0:
            Y[k] = y
            k += 1
        report = max(1, n_steps // 20)
        for step in range(n_steps):
            h = min(dt, t_final - t)
            t1 = t + h if step < n_steps - 1 else t_final
            try:
                k1 = f
                k2 = rhs(t + h / 2, y + h / 2 * k1)
                k3 = rhs(t + h / 2, y + h / 2 * k2)
                k4 = rhs(t + h, y + h * k3)
                y1 = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
                if not np.all(np.isfinite(y1)):
                    raise _failure(
                        f"the state became non-finite at t = {t1:.6g} s "
                        f"(step dt = {dt:g} s too large for the stiffest mode?)",
                        t1,
                        "the state became non-finite",
                    )
                f1 = rhs(t1, y1)
            except FloatingPointError as exc:
                _stamp(exc, t1)
                raise
            j = k
            while j < n_out and t_out[j] <= t1 + 1e-12:
                j += 1
            if j > k:
                Y[k:j] = _hermite(t, t1, y, y1, f, f1, t_out[k:j])
                k = j
            t, y, f = t1, y1, f1
            if on_progress and (step + 1) % report == 0:
                on_progress(t / t_final)
        while k < n_out:
            Y[k] = y
            k += 1
        return Y, n_steps
    if method == "adaptive":
        from scipy.integrate import solve_ivp

        from ..model.limits import LIMITS, allow_large

        budget = [12 * LIMITS["steps"].value]  # DOP853: 12 evaluations a step; bounded like RK4's steps
        inner = rhs

        def rhs(t, y):
            budget[0] -= 1
            if budget[0] < 0 and not allow_large():
                raise _failure(
                    f"adaptive integration needed more than {LIMITS['steps'].value:,.0f} steps (the step-count limit)",
                    float(t),
                    "the adaptive integrator reached the step-count limit",
                )
            try:
                return inner(t, y)
            except FloatingPointError as exc:
                _stamp(exc, float(t))
                raise

        edges = [0.0] + sorted(b for b in breakpoints if 0.0 < b < t_final) + [t_final]
        filled = np.zeros(n_out, bool)
        y = y0.astype(float).copy()
        steps = 0
        for a, b in itertools.pairwise(edges):
            last = b == t_final
            sel = (t_out >= a) & ((t_out <= b) if last else (t_out < b))
            t_eval = np.unique(np.concatenate([t_out[sel], [b]]))
            sol = solve_ivp(rhs, (a, b), y, method="DOP853", rtol=rtol, atol=atol, t_eval=t_eval)
            if sol.status != 0:
                raise _failure(
                    f"adaptive integration failed at t = {sol.t[-1]:.6g} s: {sol.message}",
                    float(sol.t[-1]),
                    f"adaptive integration failed: {sol.message}",
                )
            Y[sel] = sol.y.T[np.searchsorted(t_eval, t_out[sel])]
            filled |= sel
            y = sol.y[:, -1]
            steps += int(sol.nfev)
            if on_progress:
                on_progress(b / t_final)
        if not filled.all():  # never return np.empty's leftovers as states
            raise RuntimeError(f"adaptive integration: output time {t_out[~filled][0]!r} outside [0, {t_final!r}]")
        return Y, steps
    raise ValueError(f"integrator must be 'rk4' or 'adaptive', got {method!r}")


# -------------------------------------------------------------------------------------- outputs


def deviation_index(t: np.ndarray, D: np.ndarray) -> float:
    """``||D|| = int |D| dt / (t_f max |D|)`` (2-55) over the sampled run."""
    peak = float(np.max(D))
    if peak == 0.0:
        return 0.0
    return float(np.trapezoid(D, t) / ((t[-1] - t[0]) * peak))


@dataclass
class SimulationResult:
    """One run, sampled at the output times: ``N`` rows, ``nq`` coordinates, ``r`` joints.

    ``t`` (N,) s; ``q`` (N, nq) and ``qd`` (N, nq): ``[theta (rad), lambda (m)]`` and their rates;
    ``tau`` (N, r) joint torques, N m; ``ee``, ``ee_v`` (N, 2) end-effector position (m) and velocity
    (m/s); ``shadow`` (N, 2) the rigid arm's end effector at the same joint angles (m); ``energy``
    (N,) J; ``steps`` integrator steps; ``wall_time_s`` s.  ``status`` is ``"ok"`` for a completed
    run (a failed one raises ``FloatingPointError`` instead) and ``message`` carries the run's notes
    (a backend fallback, warnings); ``modes`` (modes per link) names the columns.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray
    ee: np.ndarray
    ee_v: np.ndarray
    shadow: np.ndarray
    energy: np.ndarray
    steps: int
    wall_time_s: float
    status: str = "ok"
    message: str = ""
    modes: tuple[int, ...] | None = None

    @property
    def deviation(self) -> np.ndarray:
        """``|ee - shadow|`` (N,), m: how far the flexible end effector is from the rigid one."""
        return np.linalg.norm(self.ee - self.shadow, axis=1)

    @property
    def x(self) -> np.ndarray:
        """The state ``[q, qd]`` (N, 2 nq)."""
        return np.hstack([self.q, self.qd])

    def columns(self) -> list[str]:
        """Column names of ``to_dataframe()``: ``timeseries.csv``'s, then ``tau_i``."""
        nq, r = self.q.shape[1], self.tau.shape[1]
        modes = self.modes if self.modes is not None else None
        if modes is not None and (len(modes) != r or r + sum(modes) != nq):
            modes = None
        if modes is None:
            states = [f"q_{k + 1}" for k in range(nq)] + [f"qd_{k + 1}" for k in range(nq)]
        else:
            lam = [f"lam_{i + 1}_{j + 1}" for i, n in enumerate(modes) for j in range(n)]
            states = (
                [f"theta_{i + 1}" for i in range(r)]
                + lam
                + [f"dtheta_{i + 1}" for i in range(r)]
                + ["d" + x for x in lam]
            )
        return (
            ["t"]
            + states
            + ["ee_x", "ee_y", "ee_vx", "ee_vy", "shadow_x", "shadow_y", "energy"]
            + [f"tau_{i + 1}" for i in range(r)]
        )

    def to_dataframe(self) -> pd.DataFrame:
        """The run as a ``pandas.DataFrame``, one row per output time (needs pandas)."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("to_dataframe() needs pandas: pip install pandas") from None
        data = np.column_stack([self.t, self.q, self.qd, self.ee, self.ee_v, self.shadow, self.energy, self.tau])
        return pd.DataFrame(data, columns=self.columns())

    def plot(self, path: str | os.PathLike[str] | None = None, title: str = "") -> Figure:
        """Joint angles, modal coordinates, end-effector path against the rigid shadow, torques;
        returns the matplotlib ``Figure`` (saved to ``path`` when given)."""
        import matplotlib.pyplot as plt

        r = self.tau.shape[1]
        names = self.columns()
        fig, ax = plt.subplots(2, 2, figsize=(11, 7.5))
        for k in range(r):
            ax[0, 0].plot(self.t, self.q[:, k], label=names[1 + k])
        for k in range(r, self.q.shape[1]):
            ax[0, 1].plot(self.t, self.q[:, k] * 1e3, label=names[1 + k])
        ax[1, 0].plot(self.ee[:, 0], self.ee[:, 1], label="end effector")
        ax[1, 0].plot(self.shadow[:, 0], self.shadow[:, 1], "--", label="rigid shadow")
        ax[1, 0].axis("equal")
        for k in range(r):
            ax[1, 1].plot(self.t, self.tau[:, k], label=f"tau_{k + 1}")
        ax[0, 0].set(xlabel="t (s)", ylabel="rad", title="joint angles")
        ax[0, 1].set(xlabel="t (s)", ylabel="mm", title="modal coordinates")
        ax[1, 0].set(xlabel="x (m)", ylabel="y (m)", title="end-effector path")
        ax[1, 1].set(xlabel="t (s)", ylabel="N m", title="joint torques")
        for a in ax.flat:
            a.grid(alpha=0.3)
            if a.lines:
                a.legend(fontsize=8)
        if title:
            fig.suptitle(title)
        fig.tight_layout()
        if path is not None:
            fig.savefig(path, dpi=110)
        return fig

    def summary(self) -> dict:
        D = self.deviation
        return {
            "deviation_index": deviation_index(self.t, D),
            "max_deviation": float(D.max()),
            "final_time": float(self.t[-1]),
            "steps": int(self.steps),
            "wall_time_s": float(self.wall_time_s),
        }


def output_times(t_final: float, dt: float, output_dt: float | None) -> np.ndarray:
    step = output_dt if output_dt else dt
    n = int(np.floor(t_final / step + 1e-9))
    t = np.arange(n + 1) * step
    if t[-1] < t_final - 1e-12:
        t = np.append(t, t_final)
    # n * step can round above t_final (12 * 0.1 = 1.2000000000000002): the last sample IS t_final,
    # or the adaptive integrator (which samples within [0, t_final]) would never fill it
    t[-1] = min(t[-1], t_final)
    return t


def _initial_state(nq, q0, qd0) -> np.ndarray:
    q0 = np.zeros(nq) if q0 is None else np.asarray(q0, float)
    qd0 = np.zeros(nq) if qd0 is None else np.asarray(qd0, float)
    return np.concatenate([q0, qd0])


def _result(model, t_out, X, tau, steps, wall) -> SimulationResult:
    """A run's outputs from its sampled states, through ``model``'s batched output functions."""
    q, qd = X[:, : model.nq], X[:, model.nq :]
    ee, ee_v = model.end_effector(q, qd)
    return SimulationResult(
        t_out, q, qd, tau, ee, ee_v, model.shadow(q), model.energy(q, qd), steps, wall, modes=tuple(model.arm.modes)
    )


def initial_state(nq: int, q0: ArrayLike | None, qd0: ArrayLike | None) -> np.ndarray:
    """``x0 = [q0; qd0]`` (zeros where not given): the initial state every open-loop run starts from."""
    return _initial_state(nq, q0, qd0)


def compiled_result(
    model: CompiledModel, t_out: np.ndarray, X: np.ndarray, U: np.ndarray, steps: int, wall: float
) -> SimulationResult:
    """The ``SimulationResult`` of a compiled run's sampled states ``X`` and torques ``U``, its outputs
    through ``model``'s batched functions: ``run_open_loop_compiled``'s, for runs made elsewhere
    (``CompiledModel.simulate_batch``)."""
    return _result(model, t_out, X, U, steps, wall)


def run_open_loop(
    model: NumericModel,
    tau_fn: TorqueFunction,
    t_final: float,
    q0: ArrayLike | None = None,
    qd0: ArrayLike | None = None,
    method: str = "rk4",
    dt: float = 1e-3,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    output_dt: float | None = None,
    breakpoints: Iterable[float] = (),
    on_progress: Callable[[float], None] | None = None,
) -> SimulationResult:
    """Simulate ``M q'' + F + K q = [tau(t); 0]`` on the numeric path."""
    nq = model.nq

    def rhs(t, y):
        q, qd = y[:nq], y[nq:]
        qdd = model.forward_dynamics(q, qd, tau_fn(t))[0]
        return np.concatenate([qd, qdd])

    t_out = output_times(t_final, dt, output_dt)
    start = time.perf_counter()
    Y, steps = integrate(
        rhs, _initial_state(nq, q0, qd0), t_final, t_out, method, dt, rtol, atol, breakpoints, on_progress
    )
    return _result(model, t_out, Y, tau_fn(t_out), steps, time.perf_counter() - start)


def run_open_loop_compiled(
    model: CompiledModel,
    spec: dict[str, Any],
    t_final: float,
    q0: ArrayLike | None = None,
    qd0: ArrayLike | None = None,
    method: str = "rk4",
    dt: float = 1e-3,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    output_dt: float | None = None,
    breakpoints: Iterable[float] = (),
    on_progress: Callable[[float], None] | None = None,
) -> SimulationResult:
    """The same run as ``run_open_loop`` with the loop, the input and the outputs in C.

    ``model`` is a ``flexlink.runtime.compiled.CompiledModel``; ``spec`` the validated ``[input]`` table.
    RK4 is the numeric path's algorithm step for step (same step sequence, same Hermite sampling);
    ``adaptive`` is Dormand-Prince 5(4) in C, not scipy's DOP853, so the two agree to the tolerance.
    """
    t_out = output_times(t_final, dt, output_dt)
    start = time.perf_counter()
    X, U, steps = model.simulate(
        spec, t_final, t_out, _initial_state(model.nq, q0, qd0), method, dt, rtol, atol, breakpoints, on_progress
    )
    return _result(model, t_out, X, U, steps, time.perf_counter() - start)
