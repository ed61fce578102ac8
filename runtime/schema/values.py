"""Value checks of the schema's ``custom`` keys: rest-to-rest polynomial names, pole lists, the run's
title.  Each is one function, used by the tables in ``tables.py``."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from .core import ScenarioError, number

__all__ = ["MAX_POLY_ORDER", "poles", "polynomial_order", "title"]

MAX_POLY_ORDER = 21


def polynomial_order(where: str, kind: Any) -> int:
    """The one rule for rest-to-rest polynomial names: ``"quintic"`` (= ``"poly5"``) or ``"polyN"``
    with N odd, 3 <= N <= 21 (derivatives 1 .. (N-1)/2 vanish at both ends)."""
    if kind == "quintic":
        return 5
    order = -1
    if isinstance(kind, str) and kind.startswith("poly") and kind[4:].isdigit() and len(kind) <= 8:
        order = int(kind[4:])
    if order < 3 or order % 2 == 0 or order > MAX_POLY_ORDER:
        raise ScenarioError(
            f"{where}: must be 'quintic' or 'polyN' with N odd, 3..{MAX_POLY_ORDER} "
            f"(e.g. 'poly5', 'poly9'), got {kind!r}"
        )
    return order


def path_name(where: str, v: Any, ctx: Mapping[str, Any]) -> str:
    """A polynomial path's canonical name, ``"polyN"``."""
    return f"poly{polynomial_order(where, v)}"


def path_order(where: str, v: Any, ctx: Mapping[str, Any]) -> int:
    """A polynomial path's order N."""
    return polynomial_order(where, v)


def poles(where: str, v: Any, ctx: Mapping[str, Any]) -> np.ndarray:
    """A list of ``[re, im]`` pairs closed under conjugation, as complex numbers."""
    if not isinstance(v, list) or not v:
        raise ScenarioError(f"{where}: must be a list of [re, im] pairs")
    out = []
    for i, z in enumerate(v):
        try:
            if not isinstance(z, list) or len(z) != 2:
                raise ScenarioError("")
            re, im = (number(where, x) for x in z)
        except ScenarioError:
            raise ScenarioError(f"{where}[{i + 1}]: must be [re, im] (two finite numbers), got {z!r}") from None
        out.append(complex(re, im))
    arr = np.array(out)
    # a real gain places a set closed under conjugation (each complex pole with its conjugate, as often)
    if not np.array_equal(np.sort_complex(arr), np.sort_complex(arr.conj())):
        bad = next(i for i, z in enumerate(arr) if np.count_nonzero(arr == z.conjugate()) != np.count_nonzero(arr == z))
        raise ScenarioError(
            f"{where}[{bad + 1}]: {v[bad]!r} has no conjugate [{arr[bad].real:g}, "
            f"{-arr[bad].imag:g}] in the list (complex poles come in conjugate pairs)"
        )
    return arr


def title(where: str, v: Any, ctx: Mapping[str, Any]) -> str:
    """The run's label: a string of at most 200 characters."""
    if not isinstance(v, str) or len(v) > 200:
        raise ScenarioError(f"{where}: must be a string of at most 200 characters, got {str(v)[:40]!r}")
    return v
