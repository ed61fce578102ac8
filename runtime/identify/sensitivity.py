"""Simulation of a generated model at measured sample times together with its exact parameter
sensitivities.

The state derivative ``f(x, u, p)`` of the generated CasADi model is augmented with its forward
sensitivity ``S' = f_x S + f_p P`` along ``k`` directions ``P`` (``np x k``) in the model's parameter
vector ``p``, and the pair is integrated with classical RK4.  For an explicit Runge-Kutta method the
method applied to the variational equations IS the derivative of the discrete map (every stage of the
variational system is the derivative of the corresponding stage), so ``S`` is the exact derivative of
the simulated samples, to rounding, not an approximation of the continuous sensitivity.

Torques are linear between the given nodes (as the ``table`` input interpolates them); a sample
interval longer than ``max_step`` is split into equal sub-steps, the torque at the sub-step nodes
interpolated linearly (exactly the same input).

Two engines evaluate the same arithmetic: ``"casadi"`` (CasADi's virtual machine on a ``mapaccum`` of
the RK4 step, no compiler needed) and ``"c"`` (the augmented right-hand side generated to C by
CasADi and driven by a small RK4 loop in C, built once through the project's cffi build cache).
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import cache, lru_cache
from typing import Any

import numpy as np

from ..backends.casadi_backend import casadi_functions
from ..model.arm import Arm
from ..model.parameters import parameter_names

__all__ = ["OUTPUT_KINDS", "SensitivityModel", "fine_grid", "output_columns"]

OUTPUT_KINDS = ("theta", "dtheta", "tip_w", "ee_x", "ee_y")


def model_name(arm: Arm) -> str:
    return arm.topology().name


def output_columns(arm: Arm) -> tuple[str, ...]:
    """Every measurable column name of ``arm`` (``theta_i``, ``dtheta_i``, ``tip_w_i``, ``ee_x``, ``ee_y``)."""
    r = arm.r
    cols = [f"theta_{i + 1}" for i in range(r)] + [f"dtheta_{i + 1}" for i in range(r)]
    cols += [f"tip_w_{i + 1}" for i in range(r)] + ["ee_x", "ee_y"]
    return tuple(cols)


def fine_grid(t: np.ndarray, tau: np.ndarray, max_step: float):
    """``(h (M,), u (M+1, r), sample_index (N,))``: the RK4 steps over the sample times ``t``, each sample
    interval split into ``ceil(dt / max_step)`` equal steps, the torques at the step nodes by linear
    interpolation between the samples (the ``table`` input's interpolation), and where each sample sits
    on the fine grid."""
    dt = np.diff(t)
    m = np.maximum(1, np.ceil(dt / max_step * (1 - 1e-12)).astype(int))
    idx = np.concatenate([[0], np.cumsum(m)])
    h = np.repeat(dt / m, m)
    # node times of the fine grid: sample t_i plus j h_i, j = 0..m_i - 1, then the last sample
    frac = np.concatenate([np.arange(mi) / mi for mi in m] + [np.zeros(1)])
    seg = np.concatenate([np.repeat(np.arange(len(dt)), m), [len(dt) - 1]])
    frac[-1] = 1.0
    u = tau[seg] + frac[:, None] * (tau[np.minimum(seg + 1, len(t) - 1)] - tau[seg])
    return h, u, idx


class SensitivityModel:
    """The generated model of ``arm``'s topology with ``k`` sensitivity directions.

    ``simulate(x0, S0, h, u, p, P)`` returns the states ``X (M+1, nx)`` and sensitivities
    ``S (M+1, nx, k)`` on the fine grid; ``outputs(X, S, p, P, columns)`` the measured columns and
    their derivatives ``(N, c)``, ``(N, c, k)``.
    """

    def __init__(self, arm: Arm, k: int, engine: str = "casadi"):
        import casadi as ca

        if engine not in ("casadi", "c"):
            raise ValueError(f"engine: must be 'casadi' or 'c', got {engine!r}")
        self.name = model_name(arm)
        self.nq, self.r, self.k = arm.nq, arm.r, int(k)
        self.nx = 2 * arm.nq
        self.modes = arm.modes
        names = parameter_names(arm.modes, arm.stiffening)
        self.np = len(names)
        self.engine = engine
        fns = casadi_functions(self.name)
        self._faug = _augmented(self.name, self.k)
        self._phiL = [[names.index(f"phiL{i + 1}_{j + 1}") for j in range(n)] for i, n in enumerate(arm.modes)]
        # the output map y = g(x, p) and its directional derivative along (S, P)
        nq, nx, k = self.nq, self.nx, self.k
        x, S = ca.SX.sym("x", nx), ca.SX.sym("S", nx, k)
        p, P = ca.SX.sym("p", self.np), ca.SX.sym("P", self.np, k)
        ee = fns["end_effector"](x[:nq], x[nq:], p)
        ys = [x[i] for i in range(self.r)] + [x[nq + i] for i in range(self.r)]
        off = self.r
        for i, n in enumerate(arm.modes):
            ys.append(sum((p[self._phiL[i][j]] * x[off + j] for j in range(n)), ca.SX(0)))
            off += n
        ys += [ee[0], ee[1]]
        y = ca.vertcat(*ys)
        dy = ca.jtimes(y, ca.vertcat(x, p), ca.vertcat(S, P))
        self._out = ca.Function("flexid_out", [x, S, p, P], [y, dy])
        self.columns = output_columns(arm)
        self._mapped: dict[int, Any] = {}
        self._c = _compiled_driver(self.name, self.k) if engine == "c" else None

    # ------------------------------------------------------------------ simulation
    def simulate(self, x0, S0, h, u, p, P):
        """States ``(M+1, nx)`` and sensitivities ``(M+1, nx, k)`` on the fine grid ``h (M,)``, ``u (M+1, r)``."""
        x0 = np.asarray(x0, float)
        S0 = np.asarray(S0, float).reshape(self.nx, self.k)
        p, P = np.asarray(p, float), np.asarray(P, float).reshape(self.np, self.k)
        M = h.size
        if self._c is not None:
            return self._c(x0, S0, h, u, p, P)
        sim = _mapaccum(self.name, self.k, M)
        Xs, Ss = sim(x0, S0, u[:-1].T, u[1:].T, h[None, :], p, P)
        X = np.vstack([x0[None, :], np.array(Xs).T])
        S = np.concatenate([S0[None], np.array(Ss).reshape(self.nx, M, self.k).transpose(1, 0, 2)])
        return X, S

    def outputs(self, X, S, p, P, columns: Sequence[str]):
        """``(Y (N, c), dY (N, c, k))`` of the named columns at the states ``X (N, nx)``, ``S (N, nx, k)``.

        The joint angles, their rates and the tip deflections are linear in the state (``tip_w_i`` the
        sum over link ``i``'s modes of ``phiL_ij lambda_ij``), so they and their derivatives along
        ``(S, P)`` are formed here in numpy; only the end effector's columns go through CasADi."""
        if not any(c in ("ee_x", "ee_y") for c in columns):
            return self._linear_outputs(np.asarray(X), np.asarray(S), np.asarray(p), np.asarray(P), columns)
        N = X.shape[0]
        f = self._mapped.get(N)
        if f is None:  # building the map costs about as much as a call: one per record length
            f = self._mapped[N] = self._out.map(N)
        # map's inputs are horizontally stacked: column block n of Sm is sample n's (nx, k)
        Sm = np.asarray(S).transpose(1, 0, 2).reshape(self.nx, N * self.k)
        Y, dY = f(X.T, Sm, p, np.tile(np.asarray(P).reshape(self.np, self.k), (1, N)))
        Y = np.array(Y).T
        dY = np.array(dY).reshape(len(self.columns), N, self.k).transpose(1, 0, 2)
        sel = [self.columns.index(c) for c in columns]
        return Y[:, sel], dY[:, sel, :]

    def _linear_outputs(self, X, S, p, P, columns: Sequence[str]):
        P = P.reshape(self.np, self.k)
        Y = np.empty((X.shape[0], len(columns)))
        dY = np.empty((X.shape[0], len(columns), self.k))
        for n, c in enumerate(columns):
            kind, index = c.rsplit("_", 1)
            i = int(index) - 1
            if kind in ("theta", "dtheta"):
                j = i if kind == "theta" else self.nq + i
                Y[:, n], dY[:, n, :] = X[:, j], S[:, j, :]
                continue
            off = self.r + sum(self.modes[:i])  # tip_w: link i's modal coordinates
            y = np.zeros(X.shape[0])
            dy = np.zeros((X.shape[0], self.k))
            for j, a in enumerate(self._phiL[i]):
                y = y + p[a] * X[:, off + j]
                dy = dy + X[:, off + j, None] * P[a][None, :] + p[a] * S[:, off + j, :]
            Y[:, n], dY[:, n, :] = y, dy
        return Y, dY


@cache
def _augmented(name: str, k: int):
    """``faug(x, S, u, p, P) -> (f, f_x S + f_p P)`` of model ``name`` (CasADi SX)."""
    import casadi as ca

    fsd = casadi_functions(name)["state_derivative"]
    nx, r, npar = fsd.size1_in(0), fsd.size1_in(1), fsd.size1_in(2)
    x, S, u = ca.SX.sym("x", nx), ca.SX.sym("S", nx, k), ca.SX.sym("u", r)
    p, P = ca.SX.sym("p", npar), ca.SX.sym("P", npar, k)
    xd = fsd(x, u, p)
    Sd = ca.jtimes(xd, ca.vertcat(x, p), ca.vertcat(S, P))
    return ca.Function(f"flexid_{name.replace('-', '_')}_k{k}", [x, S, u, p, P], [xd, Sd])


@cache
def _step(name: str, k: int):
    """One RK4 step of the augmented system, torque linear over the step (mid-point: the mean)."""
    import casadi as ca

    faug = _augmented(name, k)
    nx, r, npar = faug.size1_in(0), faug.size1_in(2), faug.size1_in(3)
    x, S = ca.SX.sym("x", nx), ca.SX.sym("S", nx, k)
    ua, ub, h = ca.SX.sym("ua", r), ca.SX.sym("ub", r), ca.SX.sym("h")
    p, P = ca.SX.sym("p", npar), ca.SX.sym("P", npar, k)
    um = (ua + ub) / 2
    k1x, k1S = faug(x, S, ua, p, P)
    k2x, k2S = faug(x + h / 2 * k1x, S + h / 2 * k1S, um, p, P)
    k3x, k3S = faug(x + h / 2 * k2x, S + h / 2 * k2S, um, p, P)
    k4x, k4S = faug(x + h * k3x, S + h * k3S, ub, p, P)
    x1 = x + h / 6 * (k1x + 2 * k2x + 2 * k3x + k4x)
    S1 = S + h / 6 * (k1S + 2 * k2S + 2 * k3S + k4S)
    return ca.Function("flexid_step", [x, S, ua, ub, h, p, P], [x1, S1])


@lru_cache(maxsize=8)
def _mapaccum(name: str, k: int, M: int):
    return _step(name, k).mapaccum("flexid_sim", M, 2)  # x and S both accumulate


# ------------------------------------------------------------------------------ the C engine

_DRIVER = r"""
#include <string.h>
#include "flexid_decl.h"

/* RK4 of the augmented system over M steps; X (M+1) x NX and S (M+1) x (NX K) row by row,
   each S row CasADi's column-major NX x K block.  Returns 0, or the 1-based step whose state
   became non-finite. */
long flexid_run(const double *x0, const double *S0, const double *h, const double *u, long M,
                const double *p, const double *P, double *X, double *S) {
    const long nx = NX, ns = NX * K;
    double xa[NX], Sa[NX * K], k1x[NX], k1S[NX * K], k2x[NX], k2S[NX * K], k3x[NX], k3S[NX * K],
           k4x[NX], k4S[NX * K], um[NU];
    static __thread double w[SZ_W];
    static __thread long long int iw[SZ_IW + 1];
    const double *arg[SZ_ARG + 5];
    double *res[SZ_RES + 2];
    memcpy(X, x0, sizeof(double) * nx);
    memcpy(S, S0, sizeof(double) * ns);
    for (long n = 0; n < M; n++) {
        const double *x = X + n * nx, *s = S + n * ns, *ua = u + n * NU, *ub = u + (n + 1) * NU;
        double *x1 = X + (n + 1) * nx, *s1 = S + (n + 1) * ns, hh = h[n];
        for (int j = 0; j < NU; j++) um[j] = 0.5 * (ua[j] + ub[j]);
#define EVAL(XX, SS, UU, KX, KS) do { arg[0] = XX; arg[1] = SS; arg[2] = UU; arg[3] = p; arg[4] = P; \
        res[0] = KX; res[1] = KS; FAUG(arg, res, iw, w, 0); } while (0)
        EVAL(x, s, ua, k1x, k1S);
        for (long i = 0; i < nx; i++) xa[i] = x[i] + 0.5 * hh * k1x[i];
        for (long i = 0; i < ns; i++) Sa[i] = s[i] + 0.5 * hh * k1S[i];
        EVAL(xa, Sa, um, k2x, k2S);
        for (long i = 0; i < nx; i++) xa[i] = x[i] + 0.5 * hh * k2x[i];
        for (long i = 0; i < ns; i++) Sa[i] = s[i] + 0.5 * hh * k2S[i];
        EVAL(xa, Sa, um, k3x, k3S);
        for (long i = 0; i < nx; i++) xa[i] = x[i] + hh * k3x[i];
        for (long i = 0; i < ns; i++) Sa[i] = s[i] + hh * k3S[i];
        EVAL(xa, Sa, ub, k4x, k4S);
        int bad = 0;
        for (long i = 0; i < nx; i++) {
            x1[i] = x[i] + hh / 6 * (k1x[i] + 2 * k2x[i] + 2 * k3x[i] + k4x[i]);
            bad |= !(x1[i] - x1[i] == 0);
        }
        for (long i = 0; i < ns; i++) s1[i] = s[i] + hh / 6 * (k1S[i] + 2 * k2S[i] + 2 * k3S[i] + k4S[i]);
        if (bad) return n + 1;
    }
    return 0;
}
"""

# -O1: the augmented right-hand side is ~15k straight-line instructions; -O2 takes minutes to compile
# it for a few per cent of run time
C_FLAGS = ("-O1", "-std=c99", "-fno-math-errno", "-g0")


@cache
def _compiled_driver(name: str, k: int):
    import casadi as ca

    from ..backends.build import build_extension

    faug = _augmented(name, k)
    cname = faug.name()
    cg = ca.CodeGenerator(f"{cname}.c", {"with_header": False, "casadi_real": "double", "casadi_int": "long long int"})
    cg.add(faug)
    nx, nu = faug.size1_in(0), faug.size1_in(2)
    decl = (
        f"#define NX {nx}\n#define K {k}\n#define NU {nu}\n#define SZ_W {max(faug.sz_w(), 1)}\n"
        f"#define SZ_IW {max(faug.sz_iw(), 1)}\n#define SZ_ARG {faug.sz_arg()}\n#define SZ_RES {faug.sz_res()}\n"
        f"#define FAUG {cname}\n"
        f"int {cname}(const double** arg, double** res, long long int* iw, double* w, int mem);\n"
    )
    cdef = (
        "long flexid_run(const double *x0, const double *S0, const double *h, const double *u, long M, "
        "const double *p, const double *P, double *X, double *S);\n"
    )
    mod = build_extension(
        f"flexid_{cname}",
        {f"{cname}.c": cg.dump(), "flexid_driver.c": _DRIVER, "flexid_decl.h": decl + cdef},
        cdef,
        "flexid_decl.h",
        C_FLAGS,
    )
    ffi, lib = mod.ffi, mod.lib

    def run(x0, S0, h, u, p, P):
        M = h.size
        X = np.empty((M + 1, nx))
        S = np.empty((M + 1, nx * k))
        args = [
            np.ascontiguousarray(x0, float),
            np.ascontiguousarray(S0.ravel(order="F"), float),
            np.ascontiguousarray(h, float),
            np.ascontiguousarray(u, float),
            np.ascontiguousarray(p, float),
            np.ascontiguousarray(np.asarray(P).ravel(order="F"), float),
        ]
        ptr = [ffi.cast("double *", ffi.from_buffer(a)) for a in args]
        bad = lib.flexid_run(
            ptr[0],
            ptr[1],
            ptr[2],
            ptr[3],
            M,
            ptr[4],
            ptr[5],
            ffi.cast("double *", ffi.from_buffer(X)),
            ffi.cast("double *", ffi.from_buffer(S)),
        )
        if bad:
            X[bad:] = np.nan
        return X, S.reshape(M + 1, k, nx).transpose(0, 2, 1)

    return run


def engine_info() -> dict[str, str]:
    return {"casadi": "CasADi virtual machine", "c": "CasADi-generated C, RK4 loop in C (" + " ".join(C_FLAGS) + ")"}
