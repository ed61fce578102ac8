"""Dotted scenario paths on plain dicts, and the ``--vary`` / ``--perturb`` specifications.

A path names one value of a scenario's TOML table: ``arm.link.2.tip_mass`` (tables by key, arrays of
tables and lists by a 1-based index).  Values on a command line are read as TOML values (numbers,
booleans, strings, arrays; a bare word is a string) and never evaluated as code.
"""

from __future__ import annotations

import math
import tomllib
from copy import deepcopy
from typing import Any

import numpy as np

from ..model.limits import InputError, check_size

__all__ = ["apply_override", "get_path", "parse_perturb", "parse_vary", "split_path"]


def split_path(path: str) -> list[str]:
    """The segments of a dotted path (``InputError`` if it is not one)."""
    parts = path.split(".")
    if not path or any(p == "" for p in parts):
        raise InputError(f"{path!r}: not a dotted scenario path (e.g. arm.link.2.tip_mass)")
    return parts


def _index(path: str, where: str, seg: str, seq: list) -> int:
    try:
        i = int(seg)
    except ValueError:
        raise InputError(f"{path}: {where} is a list, so a 1-based index must follow it, got {seg!r}") from None
    if not 1 <= i <= len(seq):
        raise InputError(f"{path}: {where} has {len(seq)} entries, index {i} is out of range (1-based)")
    return i - 1


def get_path(raw: dict, path: str) -> Any:
    """The value at ``path`` in the raw scenario dict (``InputError`` naming the path if absent)."""
    node: Any = raw
    done: list[str] = []
    for seg in split_path(path):
        where = ".".join(done) or "scenario"
        if isinstance(node, list):
            node = node[_index(path, where, seg, node)]
        elif isinstance(node, dict):
            if seg not in node:
                raise InputError(f"{path}: the scenario has no {'.'.join(done + [seg])}")
            node = node[seg]
        else:
            raise InputError(f"{path}: {where} is a value, not a table")
        done.append(seg)
    return node


def apply_override(raw: dict, path: str, value: Any) -> dict:
    """A copy of ``raw`` with ``path`` set to ``value`` (missing tables are created; the scenario
    parser then decides whether the key is allowed)."""
    out = deepcopy(raw)
    node: Any = out
    segs = split_path(path)
    done: list[str] = []
    for k, seg in enumerate(segs):
        last = k == len(segs) - 1
        where = ".".join(done) or "scenario"
        if isinstance(node, list):
            i = _index(path, where, seg, node)
            if last:
                node[i] = value
            else:
                node = node[i]
        elif isinstance(node, dict):
            if last:
                node[seg] = value
            else:
                if seg not in node:
                    node[seg] = {}
                node = node[seg]
        else:
            raise InputError(f"{path}: {where} is a value, not a table")
        done.append(seg)
    return out


def _split_top(text: str) -> list[str]:
    """Split on commas outside brackets and quotes."""
    out, depth, quote, cur = [], 0, None, ""
    for ch in text:
        if quote:
            quote = None if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch == "[":
            depth += 1
        elif ch == "]":
            depth -= 1
        elif ch == "," and depth == 0:
            out.append(cur)
            cur = ""
            continue
        cur += ch
    out.append(cur)
    return [s.strip() for s in out]


def _value(token: str) -> Any:
    """A TOML value (number, boolean, string, array); a bare word is a string. Never evaluated."""
    try:
        return tomllib.loads(f"v = {token}")["v"]
    except tomllib.TOMLDecodeError:
        return token


def parse_vary(spec: str | tuple[str, Any]) -> tuple[str, list]:
    """``"PATH=START:STOP:COUNT"`` (COUNT evenly spaced values, ends included) or ``"PATH=v1,v2,..."``;
    or ``(path, values)`` from Python, values a list or one of those strings."""
    if isinstance(spec, str):
        if "=" not in spec:
            raise InputError(f"--vary {spec}: expected PATH=START:STOP:COUNT or PATH=v1,v2,...")
        path, text = (s.strip() for s in spec.split("=", 1))
    else:
        path, text = spec
    split_path(path)
    if not isinstance(text, str):
        values = [v.item() if isinstance(v, np.generic) else v for v in np.atleast_1d(np.asarray(text, dtype=object))]
        if not values:
            raise InputError(f"--vary {path}: no values")
        return path, values
    if text.count(":") == 2 and "[" not in text and '"' not in text:
        a, b, n = (_value(s.strip()) for s in text.split(":"))
        if not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in (a, b)):
            raise InputError(f"--vary {path}={text}: START and STOP must be numbers")
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise InputError(f"--vary {path}={text}: COUNT must be a whole number >= 1")
        check_size(f"--vary {path}", "sweep_cases", n, "the cases of this --vary (its COUNT)")  # before linspace
        vals = np.linspace(a, b, n) if n > 1 else np.array([a], dtype=float)
        if isinstance(a, int) and isinstance(b, int) and np.all(vals == np.round(vals)):
            return path, [int(v) for v in np.round(vals)]
        return path, [float(v) for v in vals]
    values = [_value(s) for s in _split_top(text)]
    if any(v == "" for v in values):
        raise InputError(f"--vary {path}={text}: empty value")
    return path, values


def parse_perturb(spec: str | tuple[str, Any]) -> tuple[str, str, float]:
    """``"PATH=normal:REL_SD"`` (value x (1 + REL_SD z), z standard normal) or
    ``"PATH=uniform:REL_HALFWIDTH"`` (value x (1 + h u), u uniform on [-1, 1])."""
    if isinstance(spec, str):
        if "=" not in spec:
            raise InputError(f"--perturb {spec}: expected PATH=normal:REL_SD or PATH=uniform:REL_HALFWIDTH")
        path, text = (s.strip() for s in spec.split("=", 1))
    else:
        path, text = spec
    split_path(path)
    if isinstance(text, str):
        if ":" not in text:
            raise InputError(f"--perturb {path}={text}: expected normal:REL_SD or uniform:REL_HALFWIDTH")
        dist, rel = text.split(":", 1)
        rel = _value(rel.strip())
    else:
        dist, rel = text
    dist = str(dist).strip()
    if dist not in ("normal", "uniform"):
        raise InputError(f"--perturb {path}: distribution must be 'normal' or 'uniform', got {dist!r}")
    if isinstance(rel, bool) or not isinstance(rel, (int, float)) or not math.isfinite(rel) or rel < 0:
        raise InputError(f"--perturb {path}: the relative spread must be a number >= 0, got {rel!r}")
    return path, dist, float(rel)
