"""Emission helpers shared by the symbolic and the scalable paths: a function as CSE'd outputs with the
prelude it needs, kept symbolic until a backend's printer writes it (C or Python for CasADi)."""
from __future__ import annotations

from typing import Dict

import sympy as sp

__all__ = ["_c", "_py", "_function", "_prelude", "_symmetric", "_dense"]


def _c(expr) -> str:
    return expr if isinstance(expr, str) else sp.ccode(expr, standard="C99")


def _py(expr) -> str:
    """Python source for CasADi SX: ``sin``/``cos`` resolve to ``casadi``'s, rationals to floats."""
    return expr if isinstance(expr, str) else sp.pycode(expr, fully_qualified_modules=False).replace("math.", "")


def _function(name: str, doc: str, args: str, outputs, prelude, static: bool = False,
              batch_size: int = 0) -> Dict:
    """One emitted function: ``outputs`` is ``[(array, index, expr)]``, CSE'd jointly.

    ``prelude`` is ``[(symbol, rhs, depends_on)]`` in order (``rhs`` an expression or an array
    reference); only the entries the expressions need (directly or through later entries) are kept.
    Everything stays symbolic: each backend prints it with its own printer.
    """
    exprs = [e for _, _, e in outputs]
    temps, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("t"), optimizations="basic")
    ops = sum(sp.count_ops(e) for _, e in temps) + sum(sp.count_ops(e) for e in reduced)
    needed = set().union(*(sp.sympify(e).free_symbols for e in exprs)) if exprs else set()
    keep = []
    for sym, rhs, deps in reversed(prelude):
        if sym in needed:
            keep.append((str(sym), rhs))
            needed |= deps
    keep.reverse()
    return {
        "name": name, "doc": doc, "args": args, "static": static, "ops": int(ops), "batch": batch_size,
        "unpack": keep,
        "temps": [(str(t), e) for t, e in temps],
        "outputs": [(arr, i, e) for (arr, i, _), e in zip(outputs, reduced)],
    }


def _prelude(syms_by_array, extra=()):
    """Unpack ``{array: [symbols]}`` entries, then ``extra`` ``(symbol, expr)`` definitions."""
    out = []
    for arr, syms in syms_by_array.items():
        out += [(s, f"{arr}[{k}]", set()) for k, s in enumerate(syms)]
    out += [(s, e, e.free_symbols) for s, e in extra]
    return out


def _symmetric(arr: str, Mx: sp.Matrix, lower_only: bool = False):
    n = Mx.shape[0]
    pairs = [(i, j) for i in range(n) for j in range(i + 1)]
    out = [(arr, i * n + j, Mx[i, j]) for i, j in pairs]
    if not lower_only:
        out += [(arr, j * n + i, Mx[i, j]) for i, j in pairs if i != j]
    return out


def _dense(arr: str, Mx: sp.Matrix):
    return [(arr, k, e) for k, e in enumerate(Mx)]
