"""How a report is written and how a regenerated report is compared with the committed one.

A report is the markdown its script writes. Regenerating it on another CPU, BLAS build or day must not
change what it says, but the last printed digit of a number may move: the runs differ by rounding
(FMA contraction, BLAS kernels, summation order), and a value printed to k digits changes when its
rounding error straddles a printing boundary. So two versions of a report are the same when

- their text (everything that is not a number) is identical, line by line, and
- every number agrees to one unit in its last printed digit (the coarser of the two printings), or to
  the tolerance a report states for that quantity, with its reason (``Tolerance`` below; the report
  lists them in its last section, so a reader sees how each number is checked).

Integers (no decimal point, no exponent) are counts and must be equal. Roots and conjugate pairs are
printed in a canonical order by the scripts (``flexlink.runtime.model.analysis.canonical_roots``), so order is
text. ``write_report`` leaves an existing report untouched when the new one is the same in this
sense, so ``make reports`` on an unchanged tree leaves ``git status`` clean on any machine.
"""
from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import List, Optional, Sequence

ROOT = Path(__file__).resolve().parents[1]

_NUMBER = re.compile(r"(?<![A-Za-z_\d.])[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?")


@dataclass(frozen=True)
class Tolerance:
    """A looser comparison for one quantity: the numbers in table column ``column`` (its header text,
    exactly) or, with ``column=None``, on lines containing ``line_contains``; relative ``rel``."""

    rel: float
    reason: str
    column: Optional[str] = None
    line_contains: Optional[str] = None

    def describe(self) -> str:
        where = f"column `{self.column}`" if self.column else f"lines with `{self.line_contains}`"
        return f"- {where}: relative {self.rel:g}. {self.reason}"


def out_dir() -> Path:
    """Where a script writes its report and figures (``FLEXLINK_REPORT_DIR``: a check writes elsewhere)."""
    return Path(os.environ.get("FLEXLINK_REPORT_DIR") or ROOT / "reports")


def footer(tolerances: Sequence[Tolerance] = ()) -> List[str]:
    lines = ["", "## How this report is checked", "",
             "`make reports` regenerates this file and rewrites it only when its content changes; the test "
             "suite regenerates it and compares: the text exactly, every count exactly, and every other number "
             "to one unit in its last printed digit, the precision each is printed to being coarser than the "
             "rounding differences between CPUs and BLAS builds"
             + (", except:" if tolerances else ".")]
    lines += [t.describe() for t in tolerances]
    return lines


def _ulp(token: str) -> float:
    """One unit in the last printed digit of a number token."""
    mant, _, exp = token.lower().partition("e")
    mant = mant.lstrip("+-")
    decimals = len(mant.partition(".")[2]) if "." in mant else 0
    return 10.0 ** (-decimals + (int(exp) if exp else 0))


def _is_count(token: str) -> bool:
    return "." not in token and "e" not in token.lower()


def _split(line: str):
    """(text skeleton, number tokens) of a line."""
    nums = _NUMBER.findall(line)
    return _NUMBER.sub("#", line), nums


def _cells(line: str) -> List[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def differences(committed: str, fresh: str, tolerances: Sequence[Tolerance] = ()) -> List[str]:
    """Human-readable differences between two versions of a report (empty: the same report)."""
    a, b = committed.splitlines(), fresh.splitlines()
    if len(a) != len(b):
        return [f"{len(a)} lines committed, {len(b)} regenerated"]
    out: List[str] = []
    header: Optional[List[str]] = None
    for k, (la, lb) in enumerate(zip(a, b), 1):
        if la.startswith("|") and k < len(a) and re.match(r"^\|\s*:?-", a[k] if k < len(a) else ""):
            header = _cells(la)
        elif not la.startswith("|"):
            header = None
        if la == lb:
            continue
        if la.startswith("|") and lb.startswith("|") and header is not None:
            ca, cb = _cells(la), _cells(lb)
            if len(ca) != len(cb):
                out.append(f"line {k}: {len(ca)} cells committed, {len(cb)} regenerated")
                continue
            pairs = [(x, y, header[i] if i < len(header) else None) for i, (x, y) in enumerate(zip(ca, cb))]
        else:
            pairs = [(la, lb, None)]
        for x, y, col in pairs:
            why = _compare(x, y, _rel_for(col, la, tolerances))
            if why:
                out.append(f"line {k}{f' ({col})' if col else ''}: {why}: {x!r} against {y!r}")
    return out


def _rel_for(column, line, tolerances) -> float:
    rel = 0.0
    for t in tolerances:
        if (t.column is not None and t.column == column) or (t.line_contains and t.line_contains in line):
            rel = max(rel, t.rel)
    return rel


def _compare(x: str, y: str, rel: float) -> Optional[str]:
    sx, nx = _split(x)
    sy, ny = _split(y)
    if sx != sy or len(nx) != len(ny):
        return "text differs"
    for u, v in zip(nx, ny):
        if u == v:
            continue
        if _is_count(u) and _is_count(v):
            return f"count {u} != {v}"
        fu, fv = float(u), float(v)
        tol = max(_ulp(u), _ulp(v)) * (1 + 1e-9) + rel * max(abs(fu), abs(fv))
        if abs(fu - fv) > tol:
            return f"{u} != {v} (tolerance {tol:.3g})"
    return None


def write_report(name: str, text: str, tolerances: Sequence[Tolerance] = ()) -> Path:
    """Write ``name`` (with its checking footer) into ``out_dir()``; an existing file that says the
    same (``differences`` empty) is left as it is."""
    text = text.rstrip("\n") + "\n" + "\n".join(footer(tolerances)) + "\n"
    path = out_dir() / name
    if path.exists() and not differences(path.read_text(), text, tolerances):
        return path
    path.write_text(text)
    return path
