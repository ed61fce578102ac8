"""Canonical form of polynomials in sines and cosines: ``sin(a)^2 -> 1 - cos(a)^2``.

After the rewrite every sine appears to at most the first power, and that representation of a
trigonometric polynomial is unique, so two expressions are equal iff their reduced difference
expands to zero.  Used to shorten derived matrices and to prove symbolic identities.
"""

from __future__ import annotations

import sympy as sp

__all__ = ["is_zero", "reduce_trig"]


def reduce_trig(expr):
    """Rewrite ``sin(u)**k`` (k >= 2) with ``sin(u)**2 = 1 - cos(u)**2`` and expand."""
    if isinstance(expr, sp.MatrixBase):
        return expr.applyfunc(reduce_trig)
    expr = sp.expand(expr)
    sines = {f for f in expr.atoms(sp.sin)}
    if not sines:
        return expr
    expr = expr.subs({s**2: 1 - sp.cos(s.args[0]) ** 2 for s in sines})
    return sp.expand(expr)


def is_zero(expr) -> bool:
    """True when ``expr`` (a scalar or a matrix) is identically zero as a trig polynomial."""
    if isinstance(expr, sp.MatrixBase):
        return all(is_zero(e) for e in expr)
    return reduce_trig(expr) == 0
