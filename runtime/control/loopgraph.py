"""Leaner CasADi graphs for the closed loop: the same arithmetic in fewer operations.

- ``spd_solve``, ``spd_inverse``: the project's one SX solver for symmetric positive-definite
  matrices (``flexlink.runtime.backends.spd``, re-exported here), used for the mass matrix and its
  ``Lambda = 0`` value.
- ``hoist``: the parts of a graph that depend only on the parameter vector (sums and products of
  masses, lengths, modal integrals, ``K_LL^-1``, the gain tables' arithmetic) are computed once per
  run instead of in every right-hand side (``casadi.extract_parametric``), and common subexpressions
  of what is left are merged (``casadi.cse``); a division by a parameter-only value becomes a product
  with its reciprocal, which is computed with the other hoisted values (``graphpass``).
- ``CompiledScheduledLoop``: the law, the path and the RK4 driver in one C translation unit.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..backends.spd import spd_inverse, spd_solve

if TYPE_CHECKING:  # numpy is imported where it is used
    import numpy as np

__all__ = ["hoist", "spd_inverse", "spd_solve"]


def hoist(ca, name, inputs, outputs, p, names_in=None, names_out=None, reciprocals=True):
    """``(main, pre)``: ``main(*inputs, c)`` computes ``outputs`` given ``c = pre(p)``, the parameter-only
    subexpressions of ``outputs`` (``p`` one of ``inputs``), with common subexpressions merged.
    ``reciprocals``: a division of a varying value by a parameter-only one becomes a multiplication by
    its reciprocal, which ``pre`` computes (``graphpass.parametric_reciprocals``)."""
    ex = ca.vertcat(*[ca.vec(o) for o in outputs])
    ex, syms, par = ca.extract_parametric(ex, p)
    c = ca.vcat(syms) if syms else ca.SX.sym("c", 0)
    ex = ca.cse(ex)
    cpar = ca.vcat(par) if par else ca.SX(0, 1)
    if reciprocals:
        # divisions by parameter-only values -> multiplications by their reciprocals, computed in pre
        from .graphpass import parametric_reciprocals

        i_p = next(k for k, v in enumerate(inputs) if v is p)
        g, d = parametric_reciprocals(ca, ca.Function(f"{name}_raw", list(inputs) + [c], [ex]), [i_p, len(inputs)])
        rsym = g.sx_in(len(inputs) + 1)
        ex = ca.cse(g(*inputs, c, rsym))
        c = ca.vertcat(c, rsym)
        cpar = ca.vertcat(cpar, 1 / ca.substitute(d, ca.vcat(syms) if syms else ca.SX(0, 1), cpar))
    shapes = [o.shape for o in outputs]
    outs, k = [], 0
    for a, b in shapes:
        outs.append(ca.reshape(ex[k : k + a * b], a, b))
        k += a * b
    main = ca.Function(name, list(inputs) + [c], outs)
    pre = ca.Function(f"{name}_pre", [p], [cpar])
    return main, pre


def scheduled_rk4_chunk(
    law, path, nx: int, steps: int, dt: float, name: str, grid, kc_slice, ko_slice, sched_index: int, samples: int = 1
):
    """``chunk(Xt, p, N) -> [Xt_1, ..., Xt_samples]``: ``samples`` times ``steps`` RK4 steps (column ``k``
    of ``N`` is the noise held over step ``k``; the state after every ``steps`` steps is returned, one
    column per output sample, so one C call covers many samples) of ``law(X, t, p, noise, gains, rd)``,
    the closed loop with the scheduled gains ``[vec(Kc); vec(Ko)]`` and the desired path ``rd =
    path(t)`` as inputs.

    - The gains are looked up at each stage by interval (``casadi.interpolant``, linear, held at the
      ends of ``grid``) from the tables in ``p`` (``p[kc_slice]``, ``p[ko_slice]``: one gain matrix after
      the other, each column-major), at the measured value ``X[sched_index] + noise[sched_index]`` of the
      scheduled joint: the hat-function sum over every schedule point that an SX graph needs is the same
      interpolation, with weight only on the two points around the measured angle.
    - ``path`` is evaluated twice per step, at ``t + dt / 2`` (stages 2 and 3) and ``t + dt`` (stage 4,
      carried to the next step's stage 1, whose time is that same number), and once per sample.
    - Parameter-only subexpressions of ``law`` are evaluated once per call (``hoist``).
    """
    import casadi as ca

    X, t, p, w, g, rd = law.sx_in()
    main, pre = hoist(ca, f"{name}_law", [X, t, p, w, g, rd], [law(X, t, p, w, g, rd)], p)
    n_p, n_n, n_rd = p.numel(), w.numel(), rd.numel()
    n_c = main.size1_in(6)
    grid = [float(v) for v in grid]
    m_kc = (kc_slice.stop - kc_slice.start) // len(grid)
    m_ko = (ko_slice.stop - ko_slice.start) // len(grid)
    Xt, pc, wm = (
        ca.MX.sym("Xt", nx + 1 + n_rd),
        ca.MX.sym("pc", n_p + n_c + len(grid) * (m_kc + m_ko)),
        ca.MX.sym("w", n_n),
    )
    P, C, tab = pc[:n_p], pc[n_p : n_p + n_c], pc[n_p + n_c :]
    if len(grid) > 1:
        f_g = ca.interpolant(f"{name}_gains", "linear", [grid], m_kc + m_ko)

    def f(Xs, ts, rds):
        if len(grid) > 1:
            s = ca.fmin(ca.fmax(Xs[sched_index] + wm[sched_index], grid[0]), grid[-1])
            gains = f_g(s, tab)
        else:
            gains = tab
        return main(Xs, ts, P, wm, gains, rds, C)

    Xs, ts, rd0 = Xt[:nx], Xt[nx], Xt[nx + 1 :]
    rd_half, rd_end = path(ts + dt / 2), path(ts + dt)
    k1 = f(Xs, ts, rd0)
    k2 = f(Xs + dt / 2 * k1, ts + dt / 2, rd_half)
    k3 = f(Xs + dt / 2 * k2, ts + dt / 2, rd_half)
    k4 = f(Xs + dt * k3, ts + dt, rd_end)
    step = ca.Function(
        f"{name}_step", [Xt, pc, wm], [ca.vertcat(Xs + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4), ts + dt, rd_end)]
    )
    fold = step.fold(steps)
    Xa, pa, Wa = ca.MX.sym("Xt", nx + 1), ca.MX.sym("pc", pc.numel()), ca.MX.sym("N", n_n, steps)
    Xe = fold(ca.vertcat(Xa, path(Xa[nx])), ca.repmat(pa, 1, steps), Wa)
    sample = ca.Function(f"{name}_sample", [Xa, pa, Wa], [Xe[: nx + 1]])
    block = sample.mapaccum(samples)
    Xm, pm, Wm = ca.MX.sym("Xt", nx + 1), ca.MX.sym("p", n_p), ca.MX.sym("N", n_n, steps * samples)
    # the gain tables point by point, [vec(Kc_k); vec(Ko_k)] for each schedule point k: one lookup
    per_point = [
        ca.vertcat(
            pm[kc_slice.start + k * m_kc : kc_slice.start + (k + 1) * m_kc],
            pm[ko_slice.start + k * m_ko : ko_slice.start + (k + 1) * m_ko],
        )
        for k in range(len(grid))
    ]
    pcm = ca.vertcat(pm, pre(pm), *per_point)
    return ca.Function(name, [Xm, pm, Wm], [block(Xm, ca.repmat(pcm, 1, samples), Wm)])


class CompiledScheduledLoop:
    """The loop of ``scheduled_rk4_chunk`` in C: the law and the path generated by CasADi, the RK4
    steps, the gain lookup and the path carry in the hand-written driver
    ``runtime/backends/c/closed_loop.c`` (no per-step copies of the parameter vector, which a CasADi
    fold over mapped inputs makes). ``advance(xt, p, noise, samples) -> (samples, nx + 1)``."""

    def __init__(
        self, law, path, nx: int, steps: int, dt: float, name: str, grid, kc_slice, ko_slice, sched_index: int
    ):
        import casadi as ca
        import numpy as np

        from ..backends.build import build_extension
        from ..backends.compiled import RUNTIME_C

        X, t, p, w, g, rd = law.sx_in()
        main, self.pre = hoist(ca, f"{name}_law", [X, t, p, w, g, rd], [law(X, t, p, w, g, rd)], p)
        ts = ca.SX.sym("t")
        path_fn = ca.Function(f"{name}_path", [ts], [path(ts)])
        cg = ca.CodeGenerator(
            f"{name}.c", {"with_header": False, "casadi_real": "double", "casadi_int": "long long int"}
        )
        cg.add(main)
        cg.add(path_fn)
        # one translation unit, as the plant's generated C and its runtime are, with the CasADi code's
        # symbols hidden: its helpers (casadi_sq, fmin, ...) and the law are then direct calls the
        # compiler may inline, not calls through the shared object's PLT (an exported function of a
        # -fPIC object may be interposed, so the compiler keeps every call to it)
        # (the C library's headers first: their functions keep default visibility)
        glue = (
            "#include <math.h>\n#include <stdlib.h>\n"
            "#if defined(__GNUC__)\n#pragma GCC visibility push(hidden)\n#endif\n"
            f'#include "{name}_casadi.c.inc"\n'
            f"#define CL_LAW {name}_law\n#define CL_LAW_WORK {name}_law_work\n"
            f"#define CL_PATH {name}_path\n#define CL_PATH_WORK {name}_path_work\n"
            '#include "closed_loop.c.inc"\n'
            "#if defined(__GNUC__)\n#pragma GCC visibility pop\n#endif\n"
        )
        cdef = (
            "int flexlink_closed_loop(const double *xt0, const double *p, const double *c, const double *tab, "
            "const double *grid, long n_grid, long m_gain, long sched, long nx, long nrd, long nn, double dt, "
            "long steps, long samples, const double *noise, double *out);\n"
        )
        header = f"{name}_loop.h"
        sources = {
            f"{name}_casadi.c.inc": cg.dump(),
            f"{name}_driver.c": glue,
            header: cdef,
            "closed_loop.c.inc": (RUNTIME_C / "closed_loop.c").read_text(),
        }
        self.module = build_extension(f"closed_loop_{name}", sources, cdef, header)
        self.ffi, self.lib = self.module.ffi, self.module.lib
        self.nx, self.steps, self.dt, self.sched = nx, steps, float(dt), sched_index
        self.nn, self.nrd = w.numel(), rd.numel()
        self.grid = np.ascontiguousarray(np.asarray(grid, float))
        self.kc, self.ko = kc_slice, ko_slice
        self._p: np.ndarray | None = None

    def _bind(self, p):
        """``c = pre(p)`` and the gain tables point by point, once per parameter vector."""
        import numpy as np

        if self._p is not None and np.array_equal(self._p, p):
            return
        n = self.grid.size
        kc = p[self.kc].reshape(n, -1)
        ko = p[self.ko].reshape(n, -1)
        self._p = np.array(p, float)
        self._c = np.ascontiguousarray(np.array(self.pre(self._p)).ravel())
        self._tab = np.ascontiguousarray(np.hstack([kc, ko]))
        self.m_gain = self._tab.shape[1]

    def advance(self, xt, p, noise, samples: int):
        import numpy as np

        self._bind(p)
        xt = np.ascontiguousarray(xt, float)
        nz = np.ascontiguousarray(np.asarray(noise, float).T)  # step after step
        out = np.empty((samples, self.nx + 1))
        P = self.ffi.from_buffer
        cast = lambda a: self.ffi.cast("double *", P(a))
        # locals: the arrays must outlive the C call even if another thread rebinds p meanwhile
        pv, c, tab, m_gain = self._p, self._c, self._tab, self.m_gain
        status = self.lib.flexlink_closed_loop(
            cast(xt),
            cast(pv),
            cast(c),
            cast(tab),
            cast(self.grid),
            self.grid.size,
            m_gain,
            self.sched,
            self.nx,
            self.nrd,
            self.nn,
            self.dt,
            self.steps,
            samples,
            cast(nz),
            cast(out),
        )
        if status:
            raise RuntimeError("the compiled closed loop failed" + (" (out of memory)" if status == 2 else ""))
        return out
