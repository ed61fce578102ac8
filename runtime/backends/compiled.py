"""The compiled runtime: a generated C model bound to an arm's parameters, with numpy-friendly calls.

``CompiledModel(arm)`` binds the library of the arm's topology (``flexlink.runtime.backends.library``:
the model's C found in ``generated/`` or derived into the cache, compiled with the C runtime and
loaded through cffi) to the arm's parameter vector — lengths, masses and EI are parameters, so only
the number of modes per link and gravity on/off select the library.

Every evaluation takes single states ``(nq,)`` or batches ``(N, nq)`` and runs one C call per batch.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..model.parameters import parameter_vector
from .library import (
    AUTO_SYMBOLIC_LINKS,
    RUNTIME_C,
    Library,
    choose_assembly,
    load_library,
    model_directory,
    runtime_sources,
)
from .threads import default_threads, threads_for

__all__ = [
    "AUTO_SYMBOLIC_LINKS",
    "RUNTIME_C",
    "STATUS",
    "CompiledModel",
    "Library",
    "SimulationError",
    "choose_assembly",
    "default_threads",
    "load_library",
    "model_directory",
    "runtime_sources",
    "threads_for",
]

STATUS = {
    1: "the state became non-finite",
    2: "the mass matrix is not positive definite",
    3: "the step size fell below 1e-14 t",
    4: "interrupted",
    5: "invalid argument",
}
KINDS = {"zero": 0, "bang_bang": 1, "table": 2, "rigid_inverse_dynamics": 3}


class SimulationError(FloatingPointError):
    pass


def _rows(a, width: int, what: str) -> np.ndarray:
    a = np.ascontiguousarray(np.atleast_2d(np.asarray(a, dtype=float)))
    if a.shape[-1] != width or a.ndim != 2:
        raise ValueError(f"{what}: expected shape (N, {width}) or ({width},), got {np.shape(a)}")
    return a


_NDARRAY = np.ndarray


class _OneState:
    """Buffers of one-state calls: ``xu = [q; qd; u]`` with views ``q, qd, x = [q; qd], u``, the outputs
    ``fd_out`` (1, nq) and ``sd_out`` (2 nq,), their C pointers cast once, and the packed C wrappers."""

    __slots__ = (
        "fd",
        "fd_out",
        "p",
        "pfd",
        "pp",
        "psd",
        "pxu",
        "q",
        "qd",
        "sd",
        "sd_out",
        "shape",
        "u",
        "ushape",
        "x",
        "xshape",
        "xu",
    )

    def __init__(self, lib, p, nq, r):
        ptr = lib.ptr
        self.p, self.pp = p, ptr(p)  # p is kept: the pointer points into it
        self.xu = np.zeros(2 * nq + r)
        self.q, self.qd, self.x, self.u = self.xu[:nq], self.xu[nq : 2 * nq], self.xu[: 2 * nq], self.xu[2 * nq :]
        self.fd_out, self.sd_out = np.zeros((1, nq)), np.zeros(2 * nq)
        self.pxu, self.pfd, self.psd = ptr(self.xu), ptr(self.fd_out), ptr(self.sd_out)
        self.fd, self.sd = lib.fn("forward_dynamics_xu"), lib.fn("state_derivative_xu")
        self.shape, self.xshape, self.ushape = (nq,), (2 * nq,), (r,)


def _put_u(one: _OneState, u):
    """The torques into the one-state buffer: a scalar (every joint) or exactly ``r`` values."""
    if type(u) is _NDARRAY and u.shape == one.ushape:
        one.u[...] = u
        return
    a = np.asarray(u, dtype=float)
    if a.shape != () and a.shape != one.ushape:
        raise ValueError(f"tau: expected a number or shape {one.ushape}, got {a.shape}")
    one.u[...] = a


class CompiledModel:
    """An arm bound to its compiled model: the numeric path's interface, evaluated in C.

    Every method takes one state (``q``, ``qd`` of shape ``(nq,)``, ``tau`` ``(r,)``) or a batch
    (``(N, nq)``, ``(N, r)``) and returns a batch: ``mass_matrix`` ``(N, nq, nq)``, ``bias`` (Coriolis,
    centrifugal, gravity, damping) ``(N, nq)``, ``forward_dynamics`` ``q''`` ``(N, nq)``, ``energy``
    ``(N,)`` J, ``tips`` ``(N, r, 2)`` m, ``end_effector`` (position, velocity) ``(N, 2)`` each,
    ``shadow`` ``(N, 2)``, ``chord_angles`` ``(N, r)`` rad.  ``p`` (optional) replaces the arm's
    parameter vector: ``(np,)`` for all rows or ``(N, np)`` one per row.  ``simulate`` runs a whole
    open-loop simulation in C.

    ``assembly``: ``"auto"`` (default; ``$FLEXLINK_ASSEMBLY`` if set), ``"symbolic"`` (the whole chain
    expanded into one expression), ``"noc"`` (one-link kernels assembled in C, for any number of
    links) or ``"recursive"`` (the same, with the forward dynamics by the O(r) articulated-body
    recursion); ``self.assembly`` says which one was built.
    """

    def __init__(
        self,
        arm,
        say: Callable[[str], None] | None = None,
        assembly: str | None = None,
        threads: int | None = None,
    ):
        if threads is not None and (not isinstance(threads, int) or threads < 1):
            raise ValueError(f"threads: expected a positive integer, got {threads!r}")
        #: threads of the batched forward dynamics and RK4 (``default_threads()`` unless given)
        self.threads = threads if threads is not None else default_threads()
        if arm.model != "nonlinear":
            raise ValueError(
                f"arm.model: the compiled backend generates the nonlinear model; "
                f"{arm.model!r} runs on the numeric path (--backend numeric)"
            )
        self.arm = arm
        self.lib = load_library(arm.topology(), say, assembly)
        self.assembly = self.lib.assembly
        self.nq, self.r = self.lib.nq, self.lib.r
        self.p = np.ascontiguousarray(parameter_vector(arm))
        self.p_rigid = np.ascontiguousarray(parameter_vector(arm.rigid_counterpart()))
        if self.p.size != self.lib.np or self.p_rigid.size != self.lib.np_rigid:
            raise RuntimeError(
                f"parameter vector of {self.lib.topology.name} has {self.lib.np} entries, "
                f"the arm gives {self.p.size}: generated code and runtime disagree"
            )
        self.model_hash = self.lib.model_hash
        self._tls = threading.local()  # the one-state buffers, one set per thread (cffi drops the GIL)

    # ------------------------------------------------------------------ evaluation
    def _params(self, p, n):
        if p is None:
            return self.p, 0
        p = np.ascontiguousarray(np.asarray(p, dtype=float))
        if p.ndim == 1 and p.size == self.lib.np:
            return p, 0
        if p.shape == (n, self.lib.np):
            return p, self.lib.np
        raise ValueError(f"p: expected ({self.lib.np},) or ({n}, {self.lib.np}), got {p.shape}")

    def evaluate(
        self,
        name: str,
        q: ArrayLike,
        qd: ArrayLike | None = None,
        p: ArrayLike | None = None,
        shape: tuple[int, ...] = (),
    ) -> np.ndarray:
        """Batched ``name`` (mass_matrix, bias, energy, ...) over rows of ``q, qd``: (N, *shape), one
        value per row for ``shape = ()``."""
        q = _rows(q, self.nq, "q")
        qd = np.zeros_like(q) if qd is None else _rows(qd, self.nq, "qd")
        if qd.shape != q.shape:
            raise ValueError(f"qd: shape {qd.shape} differs from q's {q.shape}")
        n = q.shape[0]
        pp, stride = self._params(p, n)
        size = int(np.prod(shape))
        out = np.empty((n, size))
        self.lib.fn(f"{name}_batch")(n, self.lib.ptr(q), self.lib.ptr(qd), self.lib.ptr(pp), stride, self.lib.ptr(out))
        return out.reshape((n, *shape))

    def mass_matrix(self, q: ArrayLike, p: ArrayLike | None = None) -> np.ndarray:
        return self.evaluate("mass_matrix", q, None, p, (self.nq, self.nq))

    def bias(self, q: ArrayLike, qd: ArrayLike, p: ArrayLike | None = None) -> np.ndarray:
        return self.evaluate("bias", q, qd, p, (self.nq,))

    def terms(self, q: ArrayLike, qd: ArrayLike, p: ArrayLike | None = None) -> tuple[np.ndarray, np.ndarray]:
        return self.mass_matrix(q, p), self.bias(q, qd, p)

    @property
    def Kq(self) -> np.ndarray:
        return self.evaluate("stiffness", np.zeros(self.nq), None, None, (self.nq, self.nq))[0]

    @property
    def B(self) -> np.ndarray:
        return self.evaluate("input_matrix", np.zeros(self.nq), None, None, (self.nq, self.r))[0]

    def abs_terms(
        self, z: ArrayLike, zd: ArrayLike, p: ArrayLike | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``M^, F^, K^, B^`` in absolute coordinates ``Z_D`` (2-54)."""
        n = self.nq
        return (
            self.evaluate("abs_mass_matrix", z, zd, p, (n, n)),
            self.evaluate("abs_bias", z, zd, p, (n,)),
            self.evaluate("abs_stiffness", z, zd, p, (n, n)),
            self.evaluate("abs_input_matrix", z, zd, p, (n, self.r)),
        )

    # ------------------------------------------------------------------ one state, cheaply
    # One call per state (solve_ivp's way) costs Python overhead on top of the C; each step below was
    # timed (bench/run.py's single-call rows, before and after).  The state goes into ONE preallocated
    # buffer xu = [q; qd; u] through prebuilt views (numpy converts the dtype and checks the length), a C
    # wrapper takes that one pointer, the result is a fresh copy of a preallocated output of the final
    # shape; the pointers are cast once.
    def _single(self) -> _OneState:
        """The calling thread's one-state buffers, views and C pointers (made once per thread; again
        when ``self.p`` was replaced).  Per thread because the C call runs without the GIL: buffers
        shared between threads would be overwritten mid-call."""
        try:
            one = self._tls.one
        except AttributeError:
            one = None
        if one is None or one.p is not self.p:
            one = self._tls.one = _OneState(self.lib, self.p, self.nq, self.r)
        return one

    def state_derivative(self, x: ArrayLike, u: ArrayLike) -> np.ndarray:
        """``x' = f(x, u)`` for ONE state ``x = [q; qd]`` (2 nq,) and torques ``u`` (r,), with the
        arm's parameters: the cheap single call (preallocated buffers, no per-call conversion)."""
        one = self._single()
        if type(x) is not _NDARRAY or x.shape != one.xshape:
            x = np.asarray(x, dtype=float)
            if x.shape != one.xshape:
                raise ValueError(f"x: expected shape {one.xshape}, got {x.shape}")
        one.x[...] = x
        _put_u(one, u)
        if one.sd(one.pxu, one.pp, one.psd):
            raise SimulationError(f"state_derivative: the mass matrix is not positive definite at x = {one.x}")
        return one.sd_out.copy()

    def rhs(self, t: float, x: ArrayLike, u: ArrayLike | None = None) -> np.ndarray:
        """``rhs(t, x, u)`` for ``scipy.integrate.solve_ivp`` (``u`` defaults to zero torque):
        ``solve_ivp(lambda t, x: cm.rhs(t, x, policy(t, x)), ...)``."""
        return self.state_derivative(x, 0.0 if u is None else u)

    def forward_dynamics(self, q: ArrayLike, qd: ArrayLike, tau: ArrayLike, p: ArrayLike | None = None) -> np.ndarray:
        """``q''`` (N, nq) for rows of ``q, qd, tau`` (one state: shape (1, nq)); ``p`` a parameter
        vector, or one per row."""
        one = self._single()
        if p is None and type(q) is _NDARRAY and type(qd) is _NDARRAY and q.shape == qd.shape == one.shape:
            one.q[...] = q
            one.qd[...] = qd
            _put_u(one, tau)
            if one.fd(one.pxu, one.pp, one.pfd):
                raise SimulationError("forward dynamics: the mass matrix of row 0 is not positive definite")
            return one.fd_out.copy()
        q, qd = _rows(q, self.nq, "q"), _rows(qd, self.nq, "qd")
        tau = _rows(tau, self.r, "tau")
        n = q.shape[0]
        if tau.shape[0] != n:
            tau = np.ascontiguousarray(np.broadcast_to(tau, (n, self.r)))
        pp, stride = self._params(p, n)
        out = np.empty((n, self.nq))
        bad = self.lib.fn("forward_dynamics_batch_threads")(
            n,
            self.lib.ptr(q),
            self.lib.ptr(qd),
            self.lib.ptr(tau),
            self.lib.ptr(pp),
            stride,
            self.lib.ptr(out),
            threads_for(self.threads, n),
        )
        if bad:
            raise SimulationError(f"forward dynamics: the mass matrix of row {bad - 1} is not positive definite")
        return out

    def rk4_hold(
        self,
        x: ArrayLike,
        u: ArrayLike,
        h: float,
        substeps: int,
        p: ArrayLike | None = None,
        end_effector: bool = False,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Advance rows of ``x = [q; qd]`` (N, 2 nq) by ``substeps`` RK4 steps of ``h`` with the
        torques ``u`` (N, r) held, in ONE C call; returns ``(x_new, status, ee)``: ``status`` (N,) 0, or
        1 (non-finite) / 2 (mass matrix not positive definite) for a row that failed and kept its
        state, ``ee`` (N, 4) the end effector ``[x, y, vx, vy]`` after the step (None unless asked)."""
        x = _rows(x, 2 * self.nq, "x").copy()
        n = x.shape[0]
        u = _rows(u, self.r, "u")
        if u.shape[0] != n:
            u = np.ascontiguousarray(np.broadcast_to(u, (n, self.r)))
        if not (h > 0) or int(substeps) < 1:
            raise ValueError(f"rk4_hold: needs h > 0 and substeps >= 1, got h = {h!r}, substeps = {substeps!r}")
        pp, stride = self._params(p, n)
        status = np.zeros(n, dtype=np.intc)
        ee = np.empty((n, 4)) if end_effector else None
        ffi = self.lib.ffi
        self.lib.fn("rk4_hold_batch_threads")(
            n,
            self.lib.ptr(x),
            self.lib.ptr(u),
            self.lib.ptr(pp),
            stride,
            float(h),
            int(substeps),
            self.lib.ptr(ee) if ee is not None else ffi.NULL,
            ffi.cast("int *", ffi.from_buffer(status)),
            min(n, threads_for(self.threads, 4 * int(substeps) * n)),  # 4 evaluations per row and step
        )
        return x, status, ee

    def inverse_dynamics(self, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike, p: ArrayLike | None = None) -> np.ndarray:
        """``M(q) q'' + F(q, q')`` (N, nq) for rows of ``q, qd, qdd``: the generalized forces of a motion
        (``K q`` left out: ``B u = M q'' + F + K q``), by the recursive Newton-Euler sweeps in C, O(r)
        (docs/recursive.md).  The recursive path's (``assembly = "recursive"``); one C call per row."""
        fn = getattr(self.lib.lib, f"{self.lib.cname}_inverse_dynamics", None)
        if fn is None:
            raise ValueError(f"inverse_dynamics: the recursive path's; this model is on the {self.assembly!r} path")
        q, qd, qdd = _rows(q, self.nq, "q"), _rows(qd, self.nq, "qd"), _rows(qdd, self.nq, "qdd")
        n = q.shape[0]
        pp, stride = self._params(p, n)
        out = np.empty((n, self.nq))
        ptr = self.lib.ptr
        for k in range(n):  # one row at a time (a batch wrapper is not written yet)
            fn(ptr(q[k]), ptr(qd[k]), ptr(qdd[k]), ptr(pp[k] if stride else pp), ptr(out[k]))
        return out

    def energy(self, q: ArrayLike, qd: ArrayLike, p: ArrayLike | None = None) -> np.ndarray:
        return self.evaluate("energy", q, qd, p, (1,))[:, 0]

    def tips(self, q: ArrayLike, p: ArrayLike | None = None) -> np.ndarray:
        return self.evaluate("tips", q, None, p, (self.r, 2))

    def tip_velocities(self, q: ArrayLike, qd: ArrayLike, p: ArrayLike | None = None) -> np.ndarray:
        return self.evaluate("tip_velocities", q, qd, p, (self.r, 2))

    def end_effector(self, q: ArrayLike, qd: ArrayLike, p: ArrayLike | None = None) -> tuple[np.ndarray, np.ndarray]:
        out = self.evaluate("end_effector", q, qd, p, (4,))
        return out[:, :2], out[:, 2:]

    def shadow(self, q: ArrayLike, p: ArrayLike | None = None) -> np.ndarray:
        return self.evaluate("shadow", q, None, p, (2,))

    def chord_angles(self, q: ArrayLike, p: ArrayLike | None = None) -> np.ndarray:
        return self.evaluate("chord", q, None, p, (self.r,))

    def rigid_inverse_dynamics(self, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike) -> np.ndarray:
        """Torques of the rigid counterpart (its own parameter vector) for joint paths, (N, r)."""
        q, qd, qdd = (_rows(a, self.r, n) for a, n in ((q, "q"), (qd, "qd"), (qdd, "qdd")))
        out = np.empty_like(q)
        f = self.lib.fn("rigid_inverse_dynamics")
        pr = self.lib.ptr(self.p_rigid)
        for k in range(q.shape[0]):
            f(self.lib.ptr(q[k]), self.lib.ptr(qd[k]), self.lib.ptr(qdd[k]), pr, self.lib.ptr(out[k]))
        return out

    # ------------------------------------------------------------------ simulation
    def input_struct(
        self, spec: dict[str, Any], p_rigid: np.ndarray | None = None, into: Any = None
    ) -> tuple[Any, list[np.ndarray]]:
        """A ``flexlink_input`` for an ``[input]`` table (validated), with the arrays it points to.
        ``p_rigid``: the rigid counterpart's parameters (default: this arm's); ``into``: a struct to
        fill (an element of a ``flexlink_input[]``) instead of a new one."""
        ffi, r = self.lib.ffi, self.r
        kind = spec["type"]
        if kind not in KINDS:
            raise ValueError(f"input.type {kind!r} is not an open-loop input")
        s = ffi.new("flexlink_input *") if into is None else into
        s.kind = KINDS[kind]
        keep = []

        def arr(a):
            a = np.ascontiguousarray(np.asarray(a, dtype=float).ravel())
            keep.append(a)
            return self.lib.ptr(a)

        if kind == "bang_bang":
            s.u = arr(np.concatenate([np.broadcast_to(spec[k], (r,)) for k in ("amplitude", "switch", "stop")]))
        elif kind == "table":
            t = np.asarray(spec["t"], float)
            s.n, s.t, s.u = t.size, arr(t), arr(np.asarray(spec["tau"], float).reshape(t.size, r))
        elif kind == "rigid_inverse_dynamics":
            from ..model.paths import rest_to_rest_coefficients

            order = 5 if spec["path"] == "quintic" else int(spec["path"][4:])  # validated: "polyN"
            c = rest_to_rest_coefficients(order)
            init = np.broadcast_to(np.asarray(spec.get("initial", np.zeros(r)), float), (r,))
            s.u = arr(
                np.concatenate([init, np.broadcast_to(spec["final"], (r,)), np.broadcast_to(spec["duration"], (r,))])
            )
            s.n, s.c = c.size, arr(c)
            s.p_rigid = self.lib.ptr(self.p_rigid) if p_rigid is None else arr(p_rigid)
        return s, keep

    def simulate(
        self,
        spec: dict,
        t_final: float,
        t_out,
        x0=None,
        method="rk4",
        dt=1e-3,
        rtol=1e-8,
        atol=1e-10,
        breakpoints=(),
        on_progress: Callable[[float], None] | None = None,
    ):
        """Run the whole simulation in C; returns ``(X (n_out, 2 nq), U (n_out, r), steps)``.

        ``spec`` is an ``[input]`` table as the scenario parser leaves it; ``flexlink.simulate`` takes
        the same table from Python, validates it and returns a ``SimulationResult``."""
        ffi = self.lib.ffi
        nx = 2 * self.nq
        x0 = np.zeros(nx) if x0 is None else np.ascontiguousarray(np.asarray(x0, float))
        if x0.shape != (nx,):
            raise ValueError(f"initial state: expected {nx} values, got {x0.shape}")
        t_out = np.ascontiguousarray(np.asarray(t_out, float))
        breaks = np.ascontiguousarray(np.sort(np.asarray(list(breakpoints), float)))
        if method not in ("rk4", "adaptive"):
            raise ValueError(f"integrator must be 'rk4' or 'adaptive', got {method!r}")
        s, keep = self.input_struct(spec)
        X = np.empty((t_out.size, nx))
        U = np.empty((t_out.size, self.r))
        steps, t_fail = ffi.new("long *"), ffi.new("double *")

        # always a callback (every 5% of the run): Python runs a pending Ctrl-C handler there, and the
        # KeyboardInterrupt it raises makes the callback return 1, which stops the C loop (status 4)
        def report(frac):
            if on_progress:
                on_progress(min(frac, 1.0))
            return 0

        cb = ffi.callback("int(double)", report, onerror=lambda *exc: 1)
        status = self.lib.fn("simulate")(
            s,
            self.lib.ptr(self.p),
            self.lib.ptr(x0),
            float(t_final),
            0 if method == "rk4" else 1,
            float(dt),
            float(rtol),
            float(atol),
            self.lib.ptr(breaks) if breaks.size else ffi.NULL,
            breaks.size,
            self.lib.ptr(t_out),
            t_out.size,
            self.lib.ptr(X),
            self.lib.ptr(U),
            steps,
            t_fail,
            cb,
        )
        del keep
        if status == 4:
            raise KeyboardInterrupt
        if status in (1, 2, 3):
            from ..model.stability import blowup_message

            what = {
                1: "the state became non-finite",
                2: "the mass matrix became indefinite: the state left the range the model resolves",
                3: "the adaptive step size fell below 1e-14 t",
            }[status]
            raise SimulationError(blowup_message(self.arm, what, t_fail[0], dt, method, t_out, X))
        if status:
            raise SimulationError(f"{STATUS.get(status, f'status {status}')} at t = {t_fail[0]:.6g} s")
        if on_progress:
            on_progress(1.0)
        return X, U, int(steps[0])

    def simulate_batch(
        self,
        spec: dict | Sequence[dict],
        t_final: float,
        t_out,
        x0: ArrayLike | None = None,
        p: ArrayLike | None = None,
        method: str = "rk4",
        dt: float = 1e-3,
        rtol: float = 1e-8,
        atol: float = 1e-10,
        breakpoints=(),
        on_progress: Callable[[float], None] | None = None,
        p_rigid: ArrayLike | None = None,
        threads: int | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``n`` whole open-loop runs in C on ``threads`` threads (default ``self.threads``); returns
        ``(X (n, n_out, 2 nq), U (n, n_out, r), steps (n,), status (n,))``.

        Row ``k`` is ``simulate`` of ``spec`` (one ``[input]`` table for all rows, or one per row),
        ``x0[k]`` (``(n, 2 nq)``; None: rest), ``p[k]`` (``(n, np)``; None: this arm's) and, for the
        ``rigid_inverse_dynamics`` input, ``p_rigid[k]`` (``(n, np_rigid)``; None: this arm's), bit for
        bit.  ``status[k]``: 0, or the code of the row's failure (``STATUS``; the row's outputs past
        its failure are undefined); a failed row does not stop the others.  The C batch is called on
        chunks of ``4 x threads`` rows: ``on_progress(fraction of rows done)`` after each, and a Ctrl-C
        stops between chunks (KeyboardInterrupt)."""
        ffi = self.lib.ffi
        nx, npar = 2 * self.nq, self.lib.np
        specs = [spec] if isinstance(spec, dict) else list(spec)
        n = None if len(specs) == 1 else len(specs)
        for name, a in (("x0", x0), ("p", p), ("p_rigid", p_rigid)):
            if a is not None:
                rows = np.shape(a)[0] if np.ndim(a) == 2 else None
                if rows is None:
                    raise ValueError(f"{name}: expected one row per run (a 2-D array), got shape {np.shape(a)}")
                if n is not None and rows != n:
                    raise ValueError(f"{name}: {rows} rows, but {n} runs")
                n = rows
        if n is None:
            raise ValueError("simulate_batch: give x0, p or a list of input tables (one row per run)")
        x0 = np.zeros((n, nx)) if x0 is None else _rows(x0, nx, "x0")
        pp = np.broadcast_to(self.p, (n, npar)) if p is None else _rows(p, npar, "p")
        pp = np.ascontiguousarray(pp)
        if pp.shape[0] != n or x0.shape[0] != n:
            raise ValueError(f"x0 and p: expected {n} rows")
        if p_rigid is not None:
            p_rigid = _rows(p_rigid, self.lib.np_rigid, "p_rigid")
        if len(specs) not in (1, n):
            raise ValueError(f"spec: expected one input table or {n}, got {len(specs)}")
        if method not in ("rk4", "adaptive"):
            raise ValueError(f"integrator must be 'rk4' or 'adaptive', got {method!r}")
        t_out = np.ascontiguousarray(np.asarray(t_out, float))
        breaks = np.ascontiguousarray(np.sort(np.asarray(list(breakpoints), float)))
        per_row = len(specs) > 1 or p_rigid is not None
        structs = ffi.new("flexlink_input[]", n if per_row else 1)
        keep = []
        for k in range(n if per_row else 1):
            _, kept = self.input_struct(
                specs[k if len(specs) > 1 else 0], None if p_rigid is None else p_rigid[k], into=structs[k]
            )
            keep.append(kept)
        n_out = t_out.size
        X = np.empty((n, n_out, nx))
        U = np.empty((n, n_out, self.r))
        steps = np.zeros(n, dtype=f"i{ffi.sizeof('long')}")  # C long
        t_fail = np.zeros(n)
        status = np.zeros(n, dtype=np.intc)
        nt = threads if threads is not None else self.threads
        if not isinstance(nt, int) or nt < 1:
            raise ValueError(f"threads: expected a positive integer, got {nt!r}")
        chunk = 4 * nt  # rows per C call: a Ctrl-C and the progress bar wait at most one chunk's runs
        fn, ptr = self.lib.fn("simulate_batch_threads"), self.lib.ptr
        long_p = ffi.cast("long *", ffi.from_buffer(steps))
        int_p = ffi.cast("int *", ffi.from_buffer(status))
        in_stride = 1 if per_row else 0
        for lo in range(0, n, chunk):
            m = min(chunk, n - lo)
            fn(
                m,
                structs + lo * in_stride,
                in_stride,
                ptr(pp[lo]),
                npar,
                ptr(x0[lo]),
                nx,
                float(t_final),
                0 if method == "rk4" else 1,
                float(dt),
                float(rtol),
                float(atol),
                ptr(breaks) if breaks.size else ffi.NULL,
                breaks.size,
                ptr(t_out),
                n_out,
                ptr(X[lo]),
                ptr(U[lo]),
                long_p + lo,
                ptr(t_fail[lo:]),
                int_p + lo,
                min(nt, m),
            )
            if on_progress:
                on_progress((lo + m) / n)
        del keep
        return X, U, steps, status
