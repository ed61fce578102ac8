"""The cases of a study: the full grid of the ``--vary`` values crossed with seeded Monte-Carlo draws
of the ``--perturb`` values, each case a copy of the scenario's dict with its values replaced.

What a valid case is belongs to the caller: ``check_case(raw, name)`` raises ``InputError`` for a
case the scenario parser refuses, and every override is checked with it before anything runs.
"""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ..model.limits import InputError, check_size
from .paths import apply_override, get_path, parse_perturb, parse_vary

__all__ = ["CheckCase", "cases"]

CheckCase = Callable[[dict, str], object]  # (raw scenario dict, name) -> anything; raises InputError


def _check_sizes(raw: dict, vary: list, samples: int | None) -> None:
    """The study's size before any case is built: the product of the --vary counts times --samples,
    and the memory of as many copies of the scenario's table (bounded as a run's outputs are)."""
    n_cases = math.prod(len(vals) for _, vals in vary) * (samples or 1)
    check_size(
        "--vary" if vary else "--samples",
        "sweep_cases",
        n_cases,
        "the cases of the sweep (the product of the --vary counts" + (", times --samples)" if samples else ")"),
    )
    check_size(
        "--vary" if vary else "--samples",
        "memory_bytes",
        n_cases * (len(json.dumps(raw, default=str)) + 1000),
        "the estimated memory of the sweep's case tables (bytes)",
    )


def cases(
    raw: dict,
    name: str,
    check_case: CheckCase,
    vary: Sequence = (),
    perturb: Sequence = (),
    samples: int | None = None,
    seed: int = 0,
) -> tuple[list[dict], list[dict[str, Any]]]:
    """The case dicts and, for each, its varied values ``{PATH: value}``: the full grid of ``vary``,
    crossed with ``samples`` Monte-Carlo draws of ``perturb`` (the same draws for every grid point, so
    grid points are compared on common samples; a draw is ``value x (1 + spread x z)``, z from
    ``numpy.random.default_rng(seed)``).  Each override is checked on its own with ``check_case``
    first, so a bad PATH or value is reported by name before anything runs."""
    if samples is not None and (isinstance(samples, bool) or not isinstance(samples, int) or samples < 1):
        raise InputError(f"--samples: must be a whole number >= 1, got {samples!r}")
    if samples is not None:
        check_size("--samples", "sweep_cases", samples, "the Monte-Carlo cases (--samples)")
    vary = [parse_vary(v) for v in vary]
    perturb = [parse_perturb(p) for p in perturb]
    _check_sizes(raw, vary, samples)
    paths = [v[0] for v in vary] + [p[0] for p in perturb]
    dup = sorted({p for p in paths if paths.count(p) > 1})
    if dup:
        raise InputError(f"{dup[0]}: given more than once")
    if perturb and not samples:
        raise InputError("--perturb: needs --samples N (N >= 1)")
    if samples and not perturb:
        raise InputError("--samples: needs at least one --perturb PATH=normal:REL_SD")
    if not vary and not perturb:
        raise InputError("sweep: nothing to vary (give --vary PATH=... or --samples N --perturb PATH=...)")
    check_case(raw, name)  # the scenario itself

    def check(path: str, value: Any, flag: str) -> None:
        try:
            check_case(apply_override(raw, path, value), name)
        except InputError as exc:
            raise InputError(f"{flag} {path}={value!r}: {exc}") from None

    for path, values in vary:
        for v in values:
            check(path, v, "--vary")
    draws = {}
    if perturb:
        assert samples is not None  # checked above: --perturb needs --samples
        rng = np.random.default_rng(seed)
        for path, dist, rel in perturb:
            base = get_path(raw, path)
            if isinstance(base, bool) or not isinstance(base, (int, float)):
                raise InputError(f"--perturb {path}: the scenario's value must be a number, got {base!r}")
            u = rng.standard_normal(samples) if dist == "normal" else rng.uniform(-1.0, 1.0, samples)
            draws[path] = [float(base * (1.0 + rel * x)) for x in u]
            for v in draws[path]:
                check(path, v, "--perturb")
    grid = list(itertools.product(*[vals for _, vals in vary])) or [()]
    raws, labels = [], []
    for point in grid:
        for k in range(samples or 1):
            lab: dict[str, Any] = {path: v for (path, _), v in zip(vary, point)}
            if perturb:
                lab["sample"] = k + 1
                lab.update({path: draws[path][k] for path, _, _ in perturb})
            case = raw
            for path, v in lab.items():
                if path != "sample":
                    case = apply_override(case, path, v)
            raws.append(case)
            labels.append(lab)
    return raws, labels
