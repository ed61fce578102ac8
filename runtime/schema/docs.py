"""The reference tables of docs/scenario.md, rendered from the schema.  The page keeps its prose;
each table sits between ``<!-- schema:NAME -->`` and ``<!-- /schema -->`` and is replaced by the
rendering of ``DOC_TABLES[NAME]``."""

from __future__ import annotations

import math
import re
from pathlib import Path

from ..model.limits import RANGES
from . import tables as T
from .core import ABSENT, KINDS, REQUIRED, Key, Table

__all__ = ["DOC_PAGE", "DOC_TABLES", "render_docs", "render_table"]

DOC_PAGE = Path(__file__).resolve().parents[2] / "docs" / "scenario.md"  # a source checkout's docs/

# marker name -> the table rendered there (only its own keys: a table's base has its own marker)
DOC_TABLES: dict[str, Table] = {
    "top": T.TOP,
    "arm": T.ARM,
    "arm.link": T.LINK,
    "simulation": T.SIMULATION,
    "input.zero": T.ZERO,
    "input.bang_bang": T.BANG_BANG,
    "input.rigid_inverse_dynamics": T.RIGID_INVERSE_DYNAMICS,
    "input.table": T.TABLE,
    "input.prescribed_motion": T.PRESCRIBED,
    "input.controller": T.CONTROLLER,
    "imc": T.IMC,
    "imc.trajectory": T.IMC_TRAJECTORY,
    "imc.gains": T.IMC_GAINS,
    "imc.fast": T.IMC_FAST,
    "imc.noise": T.IMC_NOISE,
    "imc.plant_factors": T.PLANT_FACTORS,
    "redefinition": T.REDEFINITION,
    "redefinition.trajectory": T.REDEFINITION_TRAJECTORY,
    "redefinition.gains": T.REDEFINITION_GAINS,
    "redefinition.redefinition": T.REDEFINITION_PARAMETERS,
    "redefinition.friction": T.FRICTION,
    "optimize": T.OPTIMIZE,
    "optimize.ipopt": T.IPOPT,
}

_BLOCK = re.compile(r"<!-- schema:([A-Za-z0-9_.]+) -->\n.*?<!-- /schema -->", re.DOTALL)


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if v != 0 and not 1e-2 <= abs(v) < 1e4:
            mantissa, exponent = f"{v:e}".split("e")
            mantissa = mantissa.rstrip("0").rstrip(".")
            return f"{mantissa}e{int(exponent)}"
        return repr(v)
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    return str(v)


def _default(key: Key) -> str:
    if key.doc_default is not None:
        return key.doc_default
    if key.default is REQUIRED:
        return "required"
    if key.default is ABSENT or callable(key.default):
        return "–"
    if key.kind == "table":
        return "all defaults"
    return f"`{_value(key.default)}`"


def _bound(v) -> str:
    if isinstance(v, str):
        return f"`{v}`"
    return f"{v:,}" if isinstance(v, int) else f"{v:g}"


def _range(key: Key) -> str:
    lo, hi = key.low, key.high
    if hi is not None and not isinstance(hi, str) and not math.isfinite(hi):
        hi = None
    if lo is not None and hi is not None:
        if isinstance(hi, str):
            return f" {_bound(lo)}..{_bound(hi)}"
        return f" in {'(' if key.low_open else '['}{_bound(lo)}, {_bound(hi)}{')' if key.high_open else ']'}"
    if lo is not None:
        return f" {'>' if key.low_open else '≥'} {_bound(lo)}"
    if hi is not None:
        return f" {'<' if key.high_open else '≤'} {_bound(hi)}"
    return ""


def kind_text(key: Key) -> str:
    """How the reference shows a key's type, range and allowed values (and the range the model
    supports, ``model/limits.py``)."""
    text = _kind_text(key)
    if key.limit:
        lo, hi, _ = RANGES[key.limit]
        text += f"; supported {lo:g} to {hi:g}"
    return text


def _kind_text(key: Key) -> str:
    if key.doc_kind:
        return key.doc_kind
    if key.choices:
        shown = [f"`{_value(c)}`" for c in key.choices]
        return " or ".join(shown) if len(shown) <= 2 else ", ".join(shown[:-1]) + " or " + shown[-1]
    if key.kind == "whole" and isinstance(key.high, str):
        return f"joint number{_range(key)}"
    if key.kind == "wholes":
        return f"list of joint numbers{_range(key)}"
    if key.kind == "numbers":
        n = key.length
        count = f"`{n}` numbers" if isinstance(n, str) else (f"{n} numbers" if n else "list of numbers")
        if key.scalar_ok:
            count = f"a number, or {count}"
        elif key.broadcast:
            count += ", or one for all"
        return count + (f", each{_range(key)}" if _range(key) else "")
    if key.kind == "rows":
        return f"list of rows of `{key.length}` numbers" if key.length else "list of lists of numbers"
    if key.kind == "number" and key.single:
        return f"number{_range(key)} (or a list of one)"
    return KINDS[key.kind] + _range(key)


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def render_table(table: Table) -> str:
    """``table``'s own keys as a Markdown table: key, type, unit, default, meaning."""
    rows = ["| key | type | unit | default | meaning |", "|---|---|---|---|---|"]
    for key in table.keys:
        cells = (f"`{key.name}`", kind_text(key), key.unit, _default(key), key.meaning)
        rows.append("| " + " | ".join(_cell(c) for c in cells) + " |")
    return "\n".join(rows)


def render_docs(text: str) -> str:
    """``text`` (docs/scenario.md) with every marked table replaced by its rendering; an unknown
    marker name raises ``KeyError``."""

    def block(m: re.Match) -> str:
        return f"<!-- schema:{m.group(1)} -->\n{render_table(DOC_TABLES[m.group(1)])}\n<!-- /schema -->"

    return _BLOCK.sub(block, text)


def markers(text: str) -> list[str]:
    """The table names marked in ``text``, in order."""
    return [m.group(1) for m in _BLOCK.finditer(text)]
