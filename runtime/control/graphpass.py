"""Passes over a CasADi SX graph, instruction by instruction.

``parametric_reciprocals``: every division ``x / d`` whose divisor ``d`` does not depend on the
varying inputs (it is a parameter, a hoisted parameter-only value or a constant; in the closed loop's
law: the modal stiffnesses ``K_LL`` and the lengths, by which ``h10 = -mu K_LL^-1 (...)`` and its
time derivatives divide again and again) becomes ``x * r`` with ``r = 1 / d`` a new input, computed
once per parameter vector. A multiplication costs a fraction of a division's cycles. An SX graph
cannot say ``x * (1 / d)`` itself: CasADi folds it back into ``x / d`` on construction, so the
reciprocal has to enter as a symbol. Rounding: ``x * fl(1 / d)`` differs from ``fl(x / d)`` by at
most about one unit in the last place.
"""

from __future__ import annotations

from typing import Any

__all__ = ["parametric_reciprocals"]


def parametric_reciprocals(ca, f, fixed):
    """``(g, d)``: ``g`` is ``f`` with one extra (last) input ``r``, and every division by a value that
    depends only on the inputs numbered in ``fixed`` (and constants) replaced by a multiplication by
    an element of ``r``; ``d`` is the SX column of those divisors in ``f``'s own input symbols, so
    ``r = 1 / d``. Divisors are shared: one element of ``r`` per distinct divisor node."""
    fixed = set(fixed)
    ins = f.sx_in()
    if any(f.instruction_id(k) == ca.OP_CALL for k in range(f.n_instructions())):
        # an embedded function call (not an elementary operation): left as it is
        return ca.Function(f.name(), list(ins) + [ca.SX.sym("r", 0)], f.call(ins)), ca.SX(0, 1)
    val: dict[int, Any] = {}  # work-vector slot -> its SX value
    owner: dict[int, int] = {}
    varies: dict[int, bool] = {}
    recip: dict[Any, Any] = {}
    divisors: list[Any] = []
    syms: list[Any] = []
    outs = [ca.SX.zeros(f.sparsity_out(i)) for i in range(f.n_out())]
    for k in range(f.n_instructions()):
        op, a, o = f.instruction_id(k), f.instruction_input(k), f.instruction_output(k)
        if op == ca.OP_OUTPUT:
            outs[o[0]].nz[o[1]] = val[a[0]]
            continue
        if op == ca.OP_INPUT:
            v, var = ins[a[0]].nz[a[1]], a[0] not in fixed
        elif op == ca.OP_CONST:
            v, var = ca.SX(f.instruction_constant(k)), False
        else:
            args = [val[w] for w in a if w >= 0]
            src = [owner[w] for w in a if w >= 0]
            var = any(varies[s] for s in src)
            if op == ca.OP_DIV and not varies[src[1]] and varies[src[0]]:
                if src[1] not in recip:
                    recip[src[1]] = ca.SX.sym(f"r{len(syms)}")
                    syms.append(recip[src[1]])
                    divisors.append(args[1])
                v = args[0] * recip[src[1]]
            elif len(args) == 1:
                v = ca.SX.unary(op, args[0])
            else:
                v = ca.SX.binary(op, args[0], args[1])
        val[o[0]], owner[o[0]], varies[k] = v, k, var
    r = ca.vcat(syms) if syms else ca.SX.sym("r", 0)
    d = ca.vcat(divisors) if divisors else ca.SX(0, 1)
    g = ca.Function(f.name(), list(ins) + [r], outs)
    return g, d
