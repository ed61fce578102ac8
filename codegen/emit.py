"""Emission helpers shared by the symbolic and the scalable paths: a function as CSE'd outputs with the
prelude it needs, kept symbolic until a backend's printer writes it (C or Python for CasADi)."""

from __future__ import annotations

from typing import Any

import sympy as sp

__all__ = ["_c", "_composed", "_cse", "_dense", "_function", "_prelude", "_py", "_symmetric"]


def _c(expr) -> str:
    return expr if isinstance(expr, str) else sp.ccode(expr, standard="C99")


def _py(expr) -> str:
    """Python source for CasADi SX: ``sin``/``cos`` resolve to ``casadi``'s, rationals to floats."""
    return expr if isinstance(expr, str) else sp.pycode(expr, fully_qualified_modules=False).replace("math.", "")


def _cse(outputs):
    """``(temps, reduced)``: sympy's CSE of the expressions of ``outputs`` ``[(array, index, expr)]``."""
    return sp.cse([e for _, _, e in outputs], symbols=sp.numbered_symbols("t"), optimizations="basic")


def _kept_prelude(prelude, exprs):
    """The prelude entries ``exprs`` need (directly or through later entries), in order."""
    needed = set().union(*(sp.sympify(e).free_symbols for e in exprs)) if exprs else set()
    keep = []
    for sym, rhs, deps in reversed(prelude):
        if sym in needed:
            keep.append((str(sym), rhs))
            needed |= deps
    keep.reverse()
    return keep


def _function(
    name: str, doc: str, args: str, outputs, prelude, static: bool = False, batch_size: int = 0, cse=None
) -> dict:
    """One emitted function: ``outputs`` is ``[(array, index, expr)]``, CSE'd jointly.

    ``prelude`` is ``[(symbol, rhs, depends_on)]`` in order (``rhs`` an expression or an array
    reference); only the entries the expressions need (directly or through later entries) are kept.
    Everything stays symbolic: each backend prints it with its own printer.  ``cse``: the outputs'
    ``_cse`` when the caller has it already (to share it with a ``_composed`` function).
    """
    exprs = [e for _, _, e in outputs]
    temps, reduced = cse or _cse(outputs)
    ops = sum(sp.count_ops(e) for _, e in temps) + sum(sp.count_ops(e) for e in reduced)
    return {
        "name": name,
        "doc": doc,
        "args": args,
        "static": static,
        "ops": int(ops),
        "batch": batch_size,
        "unpack": _kept_prelude(prelude, exprs),
        "temps": [(str(t), e) for t, e in temps],
        "outputs": [(arr, i, e) for (arr, i, _), e in zip(outputs, reduced)],
    }


def _composed(
    name: str, doc: str, args: str, pieces, free_exprs, prelude, static: bool = False, batch_size: int = 0
) -> dict:
    """One emitted function made of pieces that were CSE'd once for other functions (``terms`` from
    the CSE of ``mass_matrix`` and of ``bias``), so no expression is CSE'd twice.

    ``pieces``: ``[(temps, outputs)]``, each a ``_cse``'s temporaries and ``[(array, index, expr)]``
    outputs written in them.  The temporaries are renamed so the pieces do not clash, one equal to an
    earlier one (say ``cos(rth2)`` in both) is replaced by it, only those the outputs need are kept
    (dead-code elimination) and the survivors are numbered ``t0, t1, ...``.  ``free_exprs``: the
    unreduced outputs' expressions (or any with the same free symbols), for the prelude.
    """
    fresh = sp.numbered_symbols("_cse_")
    temps: list[Any] = []
    seen: dict[Any, Any] = {}
    outs: list[Any] = []
    for ptemps, pouts in pieces:
        ren: dict[Any, Any] = {}
        for t, e in ptemps:
            e = e.xreplace(ren)
            if e in seen:
                ren[t] = seen[e]
            else:
                ren[t] = seen[e] = sym = next(fresh)
                temps.append((sym, e))
        outs += [(arr, i, sp.sympify(e).xreplace(ren)) for arr, i, e in pouts]
    need = set().union(*(e.free_symbols for _, _, e in outs)) if outs else set()
    kept = []
    for t, e in reversed(temps):
        if t in need:
            kept.append((t, e))
            need |= e.free_symbols
    kept.reverse()
    kept, outs = _recse(kept, outs)
    names = {t: sp.Symbol(f"t{k}") for k, (t, _) in enumerate(kept)}
    kept = [(names[t], e.xreplace(names)) for t, e in kept]
    outs = [(arr, i, e.xreplace(names)) for arr, i, e in outs]
    ops = sum(sp.count_ops(e) for _, e in kept) + sum(sp.count_ops(e) for _, _, e in outs)
    return {
        "name": name,
        "doc": doc,
        "args": args,
        "static": static,
        "ops": int(ops),
        "batch": batch_size,
        "unpack": _kept_prelude(prelude, free_exprs),
        "temps": [(str(t), e) for t, e in kept],
        "outputs": outs,
    }


def _recse(temps, outs):
    """A light second CSE over a composed function's temporaries and outputs (small expressions, so
    cheap): what the pieces share beyond equal temporaries (a product in both M's and F's) is computed
    once.  The old and new temporaries are put in dependency order."""
    exprs = [e for _, e in temps] + [e for _, _, e in outs]
    new, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("_cse2_"), optimizations="basic")
    defs = dict(new)
    defs.update((t, reduced[k]) for k, (t, _) in enumerate(temps))
    order, done = [], set()
    for root in [t for t, _ in temps] + [t for t, _ in new]:  # depth first, iteratively: deps first
        stack = [(root, False)]
        while stack:
            sym, ready = stack.pop()
            if sym in done:
                continue
            if ready:
                done.add(sym)
                order.append((sym, defs[sym]))
                continue
            stack.append((sym, True))
            stack += [
                (d, False) for d in sorted(defs[sym].free_symbols & defs.keys(), key=str, reverse=True) if d not in done
            ]
    n = len(temps)
    return order, [(arr, i, e) for (arr, i, _), e in zip(outs, reduced[n:])]


def _prelude(syms_by_array, extra=()):
    """Unpack ``{array: [symbols]}`` entries, then ``extra`` ``(symbol, expr)`` definitions."""
    out: list[tuple[Any, str, set[Any]]] = []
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
