"""Evaluate a symbolic chain model numerically (sympy ``lambdify``): for checks and benchmarks."""

from __future__ import annotations

import numpy as np
import sympy as sp

from .chain import ChainModel, relative_substitution

__all__ = ["lambdify_model"]


def lambdify_model(model: ChainModel, which=("M", "F", "K", "B")):
    """Functions ``f(q, qd, p)`` for the relative-coordinate matrices named in ``which``.

    The matrices are functions of the absolute angles; the absolute angles and rates are computed
    from ``q, qd`` first, as the generated code does.
    """
    sub = relative_substitution(model)
    th_syms = list(sub.keys())
    args = [*model.q, *model.qd, *model.params, *th_syms]
    out = {}
    for name in which:
        expr = getattr(model, name)
        f = sp.lambdify(args, expr, "numpy", cse=True)
        g = sp.lambdify([*model.q, *model.qd, *model.params], sp.Matrix(list(sub.values())), "numpy")

        def call(q, qd, p, f=f, g=g):
            z = np.asarray(g(*q, *qd, *p), dtype=float).ravel()
            return np.asarray(f(*q, *qd, *p, *z), dtype=float)

        out[name] = call
    return out
