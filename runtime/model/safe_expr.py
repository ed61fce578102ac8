"""Whitelisted parsing of the formulas a scenario file may contain (user mode shapes).

Nothing from a scenario file is evaluated as code.  A formula is parsed by Python's ``ast`` module
(which only parses), every node is checked against a short whitelist, and the sympy expression is
built node by node here; ``sympy.sympify`` / ``eval`` are never called on user text.

Allowed: the names ``x`` and ``L`` (and the constant ``pi``), numeric literals, ``+ - * / **``,
unary minus/plus, parentheses, and one-argument calls of ``sin cos tan sinh cosh tanh exp sqrt log``.
An exponent must be a constant (numbers with ``+ - * /``) of magnitude at most ``MAX_EXPONENT``.
"""

from __future__ import annotations

import ast
from collections.abc import Sequence
from fractions import Fraction
from typing import Any, cast

import numpy as np

__all__ = [
    "FUNCTIONS",
    "MAX_EXPONENT",
    "MAX_FORMULA_CHARS",
    "MAX_FORMULA_NODES",
    "ExpressionError",
    "parse_formula",
    "shape_expression",
]

FUNCTIONS = ("sin", "cos", "tan", "sinh", "cosh", "tanh", "exp", "sqrt", "log")
NAMES = ("x", "L")
CONSTANTS = ("pi",)
MAX_FORMULA_CHARS = 500
MAX_FORMULA_NODES = 200
MAX_FORMULA_DEPTH = 40
MAX_EXPONENT = 64
ALLOWED = f"the names x and L, numbers, + - * / **, parentheses and {', '.join(FUNCTIONS)}, pi"


class ExpressionError(ValueError):
    """A formula outside the whitelist (the message says what is allowed)."""


def _const(node, depth=0) -> Fraction:
    """The value of a constant exponent subtree (numbers with + - * / only), exactly."""
    if depth > MAX_FORMULA_DEPTH:
        raise ExpressionError("the exponent is nested too deeply")
    if isinstance(node, ast.Constant) and type(node.value) in (int, float):
        value = cast("int | float", node.value)
        if not np.isfinite(value):
            raise ExpressionError(f"the number {value!r} is not finite")
        return Fraction(value)
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        v = _const(node.operand, depth + 1)
        return -v if isinstance(node.op, ast.USub) else v
    if isinstance(node, ast.BinOp) and isinstance(node.op, (ast.Add, ast.Sub, ast.Mult, ast.Div)):
        a, b = _const(node.left, depth + 1), _const(node.right, depth + 1)
        if isinstance(node.op, ast.Add):
            return a + b
        if isinstance(node.op, ast.Sub):
            return a - b
        if isinstance(node.op, ast.Mult):
            return a * b
        if b == 0:
            raise ExpressionError("division by zero in an exponent")
        return a / b
    raise ExpressionError("an exponent must be a constant number (numbers with + - * /), e.g. (x/L)**2 or x**(3/2)")


def _number(value):
    import sympy as sp

    if type(value) is bool or type(value) not in (int, float):
        raise ExpressionError(f"{value!r} is not allowed (allowed: {ALLOWED})")
    if isinstance(value, float):
        if not np.isfinite(value):
            raise ExpressionError(f"the number {value!r} is not finite")
        return sp.Rational(repr(value))  # exact decimal: 0.5 is 1/2, so clamping checks are exact
    return sp.Integer(value)


def _build(node, syms, depth=0):
    import sympy as sp

    if depth > MAX_FORMULA_DEPTH:
        raise ExpressionError(f"nested more than {MAX_FORMULA_DEPTH} levels deep")
    if isinstance(node, ast.Constant):
        return _number(node.value)
    if isinstance(node, ast.Name):
        if node.id in syms:
            return syms[node.id]
        if node.id == "pi":
            return sp.pi
        raise ExpressionError(f"unknown name {node.id!r} (allowed: {ALLOWED})")
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        v = _build(node.operand, syms, depth + 1)
        return -v if isinstance(node.op, ast.USub) else v
    if isinstance(node, ast.BinOp):
        if isinstance(node.op, ast.Pow):
            base = _build(node.left, syms, depth + 1)
            ex = _const(node.right)
            if abs(ex) > MAX_EXPONENT:
                raise ExpressionError(f"the exponent {float(ex):g} is beyond +-{MAX_EXPONENT}")
            return base ** sp.Rational(ex.numerator, ex.denominator)
        ops = {
            ast.Add: lambda a, b: a + b,
            ast.Sub: lambda a, b: a - b,
            ast.Mult: lambda a, b: a * b,
            ast.Div: lambda a, b: a / b,
        }
        op = ops.get(type(node.op))
        if op is None:
            raise ExpressionError(f"the operator {type(node.op).__name__} is not allowed (allowed: {ALLOWED})")
        return op(_build(node.left, syms, depth + 1), _build(node.right, syms, depth + 1))
    if isinstance(node, ast.Call):
        if not isinstance(node.func, ast.Name) or node.func.id not in FUNCTIONS:
            what = repr(node.func.id) if isinstance(node.func, ast.Name) else "this call"
            raise ExpressionError(f"{what} is not an allowed function (allowed: {', '.join(FUNCTIONS)})")
        if node.keywords or len(node.args) != 1:
            raise ExpressionError(f"{node.func.id}() takes exactly one argument")
        return getattr(sp, node.func.id)(_build(node.args[0], syms, depth + 1))
    raise ExpressionError(f"{type(node).__name__} syntax is not allowed (allowed: {ALLOWED})")


def parse_formula(text: str, names: Sequence[str] = NAMES) -> tuple[Any, dict[str, Any]]:
    """The sympy expression of ``text``; ``ExpressionError`` for anything outside the whitelist.

    Returns ``(expr, symbols)`` with ``symbols`` a dict name -> sympy Symbol.
    """
    import sympy as sp

    if not isinstance(text, str):
        raise ExpressionError(f"must be a string formula, got {text!r}")
    if len(text) > MAX_FORMULA_CHARS:
        raise ExpressionError(f"the formula has {len(text)} characters (limit {MAX_FORMULA_CHARS})")
    if not text.strip():
        raise ExpressionError("empty formula")
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except (SyntaxError, ValueError, RecursionError, MemoryError) as exc:
        raise ExpressionError(f"not a formula ({type(exc).__name__}: {getattr(exc, 'msg', exc)})") from None
    count = sum(1 for _ in ast.walk(tree))
    if count > MAX_FORMULA_NODES:
        raise ExpressionError(f"the formula has {count} terms (limit {MAX_FORMULA_NODES})")
    syms = {n: sp.Symbol(n) for n in names}
    return _build(tree.body, syms), syms


def shape_expression(text: str, length: float, samples: int = 401) -> tuple[list[Any], Any]:
    """A mode shape ``phi(x)`` of a link of length ``length``, checked; returns ``(phi, x)``.

    Checks: the whitelist (``parse_formula``); only ``x`` remains once ``L`` is substituted; phi, phi',
    phi'' and phi''' are finite on ``[0, L]`` (so ``1/x`` or ``sqrt(x)`` are refused); the clamp
    ``phi(0) = phi'(0) = 0``; phi is not identically zero.
    """
    import sympy as sp

    expr, syms = parse_formula(text)
    x, Ls = syms["x"], syms["L"]
    e = expr.subs(Ls, float(length))
    ders = [e]
    for _ in range(3):
        ders.append(sp.diff(ders[-1], x))
    grid = np.linspace(0.0, float(length), samples)
    for k, d in enumerate(ders):
        if d.has(sp.zoo, sp.oo, -sp.oo, sp.nan):
            raise ExpressionError(f"{'phi' + chr(39) * k} is singular on [0, L]")
        f = sp.lambdify(x, d, "numpy")
        with np.errstate(all="ignore"):
            try:
                v = np.broadcast_to(np.asarray(f(grid), dtype=complex), grid.shape)
            except (ZeroDivisionError, OverflowError, TypeError, ValueError) as exc:
                raise ExpressionError(f"{'phi' + chr(39) * k} cannot be evaluated on [0, L] ({exc})") from None
        if not np.all(np.isfinite(v)):
            bad = grid[~np.isfinite(v)][0]
            raise ExpressionError(f"{'phi' + chr(39) * k} is not finite at x = {bad:.6g} (must be finite on [0, L])")
        if np.any(np.abs(v.imag) > 1e-12 * (1.0 + np.abs(v.real))):
            raise ExpressionError(f"{'phi' + chr(39) * k} is not real on [0, L]")
        if k == 0:
            scale = np.abs(v.real).max()
            if scale == 0.0:
                raise ExpressionError("the shape is identically zero")
        if k < 2 and abs(v.real[0]) > 1e-9 * max(1.0, scale * (1.0 if k == 0 else 1.0 / length)):
            what = "phi(0)" if k == 0 else "phi'(0)"
            raise ExpressionError(f"{what} = {v.real[0]:.3g}: the shape is not clamped (phi(0) = phi'(0) = 0 required)")
    return ders, x
