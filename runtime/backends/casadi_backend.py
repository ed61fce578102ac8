"""CasADi views of a generated model: the SX ``Function``s emitted beside the C
(``generated/<model>/<name>_casadi.py``), and CasADi's own C code generation of them, compiled
through the same cffi build cache."""

from __future__ import annotations

import importlib.util
from functools import cache
from types import ModuleType
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from .build import build_extension
from .library import _topology, model_directory

if TYPE_CHECKING:  # casadi is imported where it is used
    import casadi

__all__ = ["CasadiCompiled", "casadi_functions"]


@cache
def _module(name: str, assembly: str | None = None):
    topo = _topology(name)
    cname = topo.name.replace("-", "_")
    path = model_directory(topo, assembly=assembly) / f"{cname}_casadi.py"
    spec = importlib.util.spec_from_file_location(f"_flexlink_casadi_{cname}_{path.parent.name}", path)
    if spec is None or spec.loader is None:
        raise ImportError(f"{path} is not a loadable Python module")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _matrix(ca, entries, n, m):
    out = ca.SX(n, m)
    for k, e in enumerate(entries):
        out[k // m, k % m] = e
    return out


def _spd_solve(ca, Ml, rhs, n):
    """``M^-1 b`` for a symmetric positive definite ``M`` given by its lower triangle (row-major entries
    ``Ml``): Cholesky on SX, the algorithm of the C runtime.  CasADi's default SX ``solve`` is a QR
    factorization without pivoting, which on an ill-conditioned mass matrix (many links, high modes:
    cond(M) ~ 1e9) loses digits the Cholesky keeps."""
    L = [[0] * n for _ in range(n)]
    for j in range(n):
        d = Ml[j * n + j]
        for k in range(j):
            d = d - L[j][k] * L[j][k]
        d = ca.sqrt(d)
        L[j][j] = d
        for i in range(j + 1, n):
            s = Ml[i * n + j]
            for k in range(j):
                s = s - L[i][k] * L[j][k]
            L[i][j] = s / d
    y: list[Any] = []
    for i in range(n):
        s = rhs[i]
        for k in range(i):
            s = s - L[i][k] * y[k]
        y.append(s / L[i][i])
    x = [0] * n
    for i in range(n - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, n):
            s = s - L[k][i] * x[k]
        x[i] = s / L[i][i]
    return ca.vertcat(*x)


_SQUARE = ("mass_matrix", "stiffness", "abs_mass_matrix", "abs_stiffness")
_INPUT = ("input_matrix", "abs_input_matrix")


def assemble_functions(mod: ModuleType) -> dict[str, Any]:
    """``{name: casadi.Function}`` of a generated CasADi module (its math: ``BATCH``, ``TERMS``,
    ``RIGID_TERMS`` and the sizes): dense SX matrices, forward dynamics by a Cholesky solve on SX, or by
    the module's ``FORWARD`` functions where it has them."""
    import casadi as ca

    NQ, NU = mod.NQ, mod.NU
    q, qd, u = ca.SX.sym("q", NQ), ca.SX.sym("qd", NQ), ca.SX.sym("u", NU)
    p, p_rigid, qdd_r = ca.SX.sym("p", mod.NP), ca.SX.sym("p_rigid", mod.NP_RIGID), ca.SX.sym("qdd", NU)
    qr, qdr = ca.SX.sym("q", NU), ca.SX.sym("qd", NU)
    fns = {}
    for key, (fn, size) in mod.BATCH.items():
        n, m = (NQ, NQ) if key in _SQUARE else (NQ, NU) if key in _INPUT else (size, 1)
        a, b = ("z", "zd") if key.startswith("abs_") else ("q", "qd")
        fns[key] = ca.Function(f"{mod.NAME}_{key}", [q, qd, p], [_matrix(ca, fn(q, qd, p), n, m)], [a, b, "p"], ["out"])
    own = getattr(mod, "FORWARD", {})  # a module's own forward dynamics (the recursive path's recursion)
    for key, terms in mod.TERMS.items():
        a, b = ("z", "zd") if key.startswith("abs_") else ("q", "qd")
        if key in own:
            qdd = ca.vertcat(*own[key](q, qd, u, p))
        else:
            Ml, rhs = terms(q, qd, u, p)
            qdd = _spd_solve(ca, Ml, rhs, NQ)
        fns[key] = ca.Function(f"{mod.NAME}_{key}", [q, qd, u, p], [qdd], [a, b, "u", "p"], ["qdd"])
        sd = key.replace("forward_dynamics", "state_derivative")
        fns[sd] = ca.Function(
            f"{mod.NAME}_{sd}", [ca.vertcat(q, qd), u, p], [ca.vertcat(qd, qdd)], ["x", "u", "p"], ["xdot"]
        )
    for key, fn in getattr(mod, "INVERSE", {}).items():  # the recursive path's M q'' + F (Newton-Euler)
        qdd = ca.SX.sym("qdd", NQ)
        fns[key] = ca.Function(
            f"{mod.NAME}_{key}", [q, qd, qdd, p], [ca.vertcat(*fn(q, qd, qdd, p))], ["q", "qd", "qdd", "p"], ["out"]
        )
    Mr, Fr = mod.RIGID_TERMS(qr, qdr, p_rigid)
    tau = _matrix(ca, Mr, NU, NU) @ qdd_r + ca.vertcat(*Fr)
    fns["rigid_inverse_dynamics"] = ca.Function(
        f"{mod.NAME}_rigid_inverse_dynamics", [qr, qdr, qdd_r, p_rigid], [tau], ["q", "qd", "qdd", "p_rigid"], ["tau"]
    )
    return fns


@cache
def casadi_functions(name: str, assembly: str | None = None) -> dict[str, Any]:
    """``{function name: casadi.Function}`` for model ``name`` (built once per process); ``assembly`` as
    for ``compiled.load_library`` (the scalable path's graphs are assembled on SX from the kernels)."""
    return assemble_functions(_module(name, assembly))


class CasadiCompiled:
    """One CasADi function generated to C by ``casadi.CodeGenerator`` and called through cffi.

    Inputs and outputs are dense column vectors/matrices (CasADi's column-major layout)."""

    def __init__(self, name: str | casadi.Function, function: str | None = None):
        """``CasadiCompiled("r2_n2-2", "mass_matrix")``, or ``CasadiCompiled(casadi_function)``."""
        import casadi as ca

        if isinstance(name, str):
            if function is None:
                raise TypeError("CasadiCompiled(model name, function name), or CasadiCompiled(casadi.Function)")
            f = casadi_functions(name)[function]
        else:
            f = name
        cname = f.name()
        cg = ca.CodeGenerator(
            f"{cname}.c", {"with_header": False, "casadi_real": "double", "casadi_int": "long long int"}
        )
        cg.add(f)
        src = cg.dump()
        cdef = f"int {cname}(const double** arg, double** res, long long int* iw, double* w, int mem);\n"
        header = f"{cname}_decl.h"
        sources = {f"{cname}.c": src, header: cdef}
        self.module = build_extension(f"casadi_{cname}", sources, cdef, header)
        self.ffi, self.fn = self.module.ffi, getattr(self.module.lib, cname)
        self.f = f
        self.n_in, self.n_out = f.n_in(), f.n_out()
        self.sz_in = [f.size_in(i) for i in range(self.n_in)]
        self.sz_out = [f.size_out(i) for i in range(self.n_out)]
        self.iw = np.zeros(max(f.sz_iw(), 1), dtype=np.int64)
        self.w = np.zeros(max(f.sz_w(), 1))
        self._args = self.ffi.new("double*[]", max(f.sz_arg(), 1))
        self._res = self.ffi.new("double*[]", max(f.sz_res(), 1))
        self._outs = [np.zeros(s[0] * s[1]) for s in self.sz_out]
        for i, o in enumerate(self._outs):
            self._res[i] = self.ffi.cast("double *", self.ffi.from_buffer(o))
        self._iw = self.ffi.cast("long long int *", self.ffi.from_buffer(self.iw))
        self._w = self.ffi.cast("double *", self.ffi.from_buffer(self.w))

    def __call__(self, *inputs: ArrayLike) -> list[np.ndarray]:
        keep = []
        for i, a in enumerate(inputs):
            a = np.ascontiguousarray(np.asarray(a, dtype=float).ravel(order="F"))
            keep.append(a)
            self._args[i] = self.ffi.cast("double *", self.ffi.from_buffer(a))
        if self.fn(self._args, self._res, self._iw, self._w, 0):
            raise RuntimeError(f"{self.f.name()} failed")
        return [o.reshape(s, order="F").copy() for o, s in zip(self._outs, self.sz_out)]
