"""The scenario schema's machinery: a ``Key`` declares one key of a table (kind, unit, default, range
or allowed values, meaning), a ``Table`` a set of them; ``validate`` walks a raw TOML table against a
``Table`` and returns the converted values, raising one-line ``ScenarioError``s that name the field.

Every type, range, default and unknown-key check of a scenario is made here, once.  What depends on
more than one key (lengths that depend on the arm, ``dt <= t_final``, keys that only count under one
``objective``) stays as code beside the parser that needs it, written once.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..model import limits
from ..model.limits import InputError as ScenarioError

__all__ = ["ABSENT", "REQUIRED", "Key", "ScenarioError", "Table", "check_table", "check_value", "number", "validate"]


class _Marker:
    def __init__(self, name: str) -> None:
        self.name = name

    def __repr__(self) -> str:
        return self.name


REQUIRED = _Marker("REQUIRED")  # the key must be given
ABSENT = _Marker("ABSENT")  # optional, without a default: an absent key stays absent from the result

# the kinds a key may have, and how the reference shows them
KINDS = {
    "number": "number",
    "whole": "whole number",
    "bool": "true or false",
    "string": "string",
    "choice": "one of",
    "numbers": "numbers",
    "strings": "list of strings",
    "rows": "list of lists of numbers",
    "wholes": "list of whole numbers",
    "table": "table",
    "tables": "list of tables",
    "any": "anything",
    "custom": "",
}


@dataclass(frozen=True)
class Key:
    """One key of a scenario table.

    ``kind``: one of ``KINDS``.  ``default``: ``REQUIRED``, ``ABSENT``, a value, or a function of the
    context (``r``, ``nq``, ...) giving it; ``doc_default`` is how the reference shows a default that
    is not a plain value.  ``low``/``high`` bound a number (or each of a list of numbers, or a whole
    number), open with ``low_open``/``high_open``; ``high`` may name a context size (``"r"``).
    ``choices``: the allowed values of a ``choice`` (or a ``whole``).  ``length``: the count of a
    ``numbers`` list, an int or a context name (``"r"``, ``"nq"``, ``"nL"``); ``broadcast``: one number
    stands for all of them; ``scalar_ok``: one number is kept as one number.  ``single``: a ``number``
    may be written as a one-element list.  ``table``: the sub-table a ``table``/``tables`` key holds.
    ``limit``/``size``: names in ``model/limits.py`` (``RANGES`` / ``LIMITS``) checked on a given
    value.  ``parse``: a ``custom`` kind's check, ``parse(where, value, ctx) -> value``, shown in the
    reference as ``doc_kind``.  ``missing``: the message when a required key is absent.
    """

    name: str
    kind: str
    meaning: str
    unit: str = "–"
    default: Any = ABSENT
    doc_default: str | None = None
    low: float | None = None
    low_open: bool = False
    high: float | str | None = None
    high_open: bool = False
    bound_note: str = ""
    choices: tuple = ()
    length: int | str | None = None
    broadcast: bool = False
    scalar_ok: bool = False
    single: bool = False
    table: Table | None = None
    limit: str | None = None
    size: str | None = None
    parse: Callable[[str, Any, Mapping[str, Any]], Any] | None = None
    doc_kind: str | None = None
    missing: str = "missing"

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"{self.name}: unknown kind {self.kind!r}")
        if (self.kind == "custom") != (self.parse is not None):
            raise ValueError(f"{self.name}: a custom key needs its parse function, and only it")
        if self.kind == "choice" and not self.choices:
            raise ValueError(f"{self.name}: a choice needs its choices")


@dataclass(frozen=True)
class Table:
    """A scenario table: its keys in the order they are checked.  ``base``: a table whose keys this
    one also accepts (shown in the reference under the base's own heading).  ``unknown``: how an
    unknown key is reported (``"{where}.{key}: unknown key (allowed: ...)"`` by default)."""

    name: str
    keys: tuple[Key, ...]
    base: Table | None = None
    unknown: str = "unknown key"

    def all_keys(self) -> tuple[Key, ...]:
        return (self.base.all_keys() if self.base else ()) + self.keys

    def names(self) -> set[str]:
        return {k.name for k in self.all_keys()}

    def __getitem__(self, name: str) -> Key:
        for k in self.all_keys():
            if k.name == name:
                return k
        raise KeyError(name)


# ---------------------------------------------------------------------------------- the checks


def _size(spec: str | float | None, ctx: Mapping[str, Any]):
    return ctx[spec] if isinstance(spec, str) else spec


def _alternatives(choices: tuple) -> str:
    shown = [repr(c) for c in choices]
    if len(shown) == 2:
        return f"{shown[0]} or {shown[1]}"
    return "one of " + ", ".join(shown)


def number(where: str, v: Any) -> float:
    """``v`` as a finite float (a bool is not a number)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ScenarioError(f"{where}: must be a number, got {v!r}")
    try:
        v = float(v)
    except OverflowError:
        raise ScenarioError(f"{where}: the number {str(v)[:12]}... is too large") from None
    if not math.isfinite(v):
        raise ScenarioError(f"{where}: must be finite, got {v}")
    return v


def _bounds(where: str, key: Key, v: float, ctx: Mapping[str, Any]) -> None:
    lo, hi = _size(key.low, ctx), _size(key.high, ctx)
    note = f" {key.bound_note}" if key.bound_note else ""
    if lo is not None and (v < lo or (key.low_open and v == lo)):
        raise ScenarioError(f"{where}: must be {'>' if key.low_open else '>='} {lo:g}, got {v:g}")
    if hi is not None and (v > hi or (key.high_open and v == hi)):
        raise ScenarioError(f"{where}: must be {'<' if key.high_open else '<='} {hi:g}{note}, got {v:g}")


def _whole(where: str, key: Key, v: Any, ctx: Mapping[str, Any]) -> int:
    lo, hi = _size(key.low, ctx), _size(key.high, ctx)
    bad = isinstance(v, bool) or not isinstance(v, int)
    if key.choices:
        if bad or v not in key.choices:
            raise ScenarioError(f"{where}: must be {_alternatives(key.choices)}, got {v!r}")
        return v
    if isinstance(key.high, str):  # a joint (or another counted thing) by its 1-based number
        if bad or not lo <= v <= hi:
            raise ScenarioError(f"{where}: must be a joint number {lo}..{hi}, got {v!r}")
        return v
    if bad or (lo is not None and v < lo):
        raise ScenarioError(f"{where}: must be a whole number{f' >= {lo}' if lo is not None else ''}, got {v!r}")
    if hi is not None and v > hi:
        raise ScenarioError(f"{where}: must be <= {hi}, got {v}")
    return v


def _numbers(where: str, key: Key, v: Any, ctx: Mapping[str, Any]) -> np.ndarray | float:
    n = _size(key.length, ctx)
    if not isinstance(v, (list, tuple)):
        if key.scalar_ok:
            x = number(where, v)
            _bounds(where, key, x, ctx)
            return x
        if n == 1 or (key.broadcast and n is not None):
            v = [v] * n
        else:
            raise ScenarioError(f"{where}: must be a list of numbers, got {v!r}")
    out = np.array([number(f"{where}[{i + 1}]", x) for i, x in enumerate(v)], dtype=float)
    if n is not None and out.size != n:
        raise ScenarioError(f"{where}: needs {n} values, got {out.size}")
    for i, x in enumerate(out):
        _bounds(f"{where}[{i + 1}]", key, float(x), ctx)
    return out


def check_value(where: str, key: Key, v: Any, ctx: Mapping[str, Any]) -> Any:
    """``v`` checked and converted as ``key`` declares (``where`` names it in the message)."""
    kind = key.kind
    if kind == "number":
        if key.single and isinstance(v, list):
            if len(v) != 1:
                raise ScenarioError(f"{where}: must be one number (or a list of one), got {len(v)} values")
            v = v[0]
        x = number(where, v)
        _bounds(where, key, x, ctx)
        return x
    if kind == "whole":
        return _whole(where, key, v, ctx)
    if kind == "bool":
        if not isinstance(v, bool):
            raise ScenarioError(f"{where}: must be true or false, got {v!r}")
        return v
    if kind == "string":
        if not isinstance(v, str):
            raise ScenarioError(f"{where}: must be a string, got {v!r}")
        return v
    if kind == "choice":
        if not isinstance(v, type(key.choices[0])) or isinstance(v, bool) or v not in key.choices:
            raise ScenarioError(f"{where}: must be {_alternatives(key.choices)}, got {v!r}")
        return v
    if kind == "numbers":
        return _numbers(where, key, v, ctx)
    if kind == "rows":
        if not isinstance(v, list) or not all(isinstance(row, list) for row in v):
            raise ScenarioError(f"{where}: must be a list of lists of numbers, got {v!r}")
        rows = []
        for i, row in enumerate(v):
            if not row and key.length is None:
                raise ScenarioError(f"{where}[{i + 1}]: must not be empty")
            rows.append(_numbers(f"{where}[{i + 1}]", key, row, ctx))
        return np.array(rows) if key.length is not None else [np.asarray(row).tolist() for row in rows]
    if kind == "wholes":
        lo, hi = _size(key.low, ctx), _size(key.high, ctx)
        what = f"joint numbers {lo}..{hi}" if isinstance(key.high, str) else f"whole numbers >= {lo}"
        try:
            if not isinstance(v, list) or not v:
                raise ScenarioError(where)
            return [_whole(where, key, x, ctx) for x in v]
        except ScenarioError:
            raise ScenarioError(f"{where}: a list of {what}, got {v!r}") from None
    if kind == "strings":
        if not isinstance(v, list):
            raise ScenarioError(f"{where}: must be a list of strings, got {v!r}")
        for j, text in enumerate(v):
            if not isinstance(text, str):
                raise ScenarioError(f"{where}[{j + 1}]: must be a string, got {text!r}")
        return list(v)
    if kind == "table":
        if key.table is None:
            if not isinstance(v, dict):
                raise ScenarioError(f"{where}: must be a table")
            return v
        return validate(key.table, v, where, ctx)
    if kind == "tables":
        if not isinstance(v, list) or not v:
            raise ScenarioError(f"{where}: at least one [[{where}]] table is needed")
        if key.size:
            limits.check_size(where, key.size, len(v))
        return [validate(key.table, t, f"{where}[{i + 1}]", ctx) if key.table else t for i, t in enumerate(v)]
    if kind == "custom":
        assert key.parse is not None  # a "custom" key declares its parser
        return key.parse(where, v, ctx)
    return v  # "any": not read by the computation


def check_table(table: Table, raw: Any, where: str) -> None:
    """``raw`` is a table holding only ``table``'s keys (else one line naming the first unknown one)."""
    if not isinstance(raw, dict):
        raise ScenarioError(f"{where}: must be a table")
    allowed = table.names()
    unknown = sorted(set(raw) - allowed)
    if unknown:
        raise ScenarioError(f"{where}.{unknown[0]}: {table.unknown} (allowed: {', '.join(sorted(allowed))})")


def validate(table: Table, raw: Any, where: str, ctx: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """``raw`` (a TOML table) checked against ``table``: ``{key: converted value}`` for every given
    key and every key with a default (absent optional keys without one stay absent).  The first
    mistake, in the table's key order after the unknown keys, raises ``ScenarioError`` naming it."""
    ctx = ctx or {}
    check_table(table, raw, where)
    out: dict[str, Any] = {}
    for key in table.all_keys():
        here = f"{where}.{key.name}"
        if key.name in raw:
            v = check_value(here, key, raw[key.name], ctx)
            if key.limit:
                limits.check_range(here, key.limit, v)
            if key.size and key.kind != "tables":  # a list is limited by its length
                limits.check_size(here, key.size, len(v) if isinstance(v, (list, np.ndarray)) else v)
            out[key.name] = v
        elif key.default is REQUIRED:
            raise ScenarioError(f"{here}: {key.missing}")
        elif key.default is not ABSENT:
            d = key.default(ctx) if callable(key.default) else key.default
            out[key.name] = check_value(here, key, d, ctx) if key.kind != "table" or key.table else d
    return out
