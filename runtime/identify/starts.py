"""Several starts of one fit (``identify(..., starts=N)``): the start points, the costs the fits are
compared by, and the table and warning of ``summary.json``'s ``starts``.

The first start is the scenario's values; the others are seeded draws, uniform in the log of each
physical quantity over ``[START_BOX_LOW, 1 / START_BOX_LOW]`` times its first value (inside its
bounds when given).  A first guess 30% off the truth (0.7 or 1.3 times it) means a truth 1/1.3-1/0.7
times the guess; the box ``0.7 .. 1/0.7`` (symmetric in the log) holds both sides.  Initial-state
unknowns (``fit_initial``) are not physical scales and keep their first value.

The fits are compared by their negative log-likelihood in the noise model's units: for a column
whose noise is given, ``0.5 RSS / sd^2`` (the fit's own cost); for one whose noise is estimated
(each start then reweights to its own level, so the fits' costs are in different units), the noise
level profiled out: ``(n / 2) log(RSS / n)``.  Twice a difference of these is the likelihood-ratio
statistic; with every noise given it is exactly twice the difference of the fits' costs.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from .fit import Experiment, FitResult, Parameter

__all__ = ["OTHER_MINIMUM_LR", "START_BOX_LOW", "check_starts", "compare_starts", "nll", "start_points"]

START_BOX_LOW = 0.7  # the draws' box: 0.7 .. 1/0.7 times each first value (see the module's text)
OTHER_MINIMUM_LR = 3.84  # chi-square with 1 degree of freedom, 95%: a start this far above the best is worse


def check_starts(starts) -> int:
    """``starts`` as an int >= 1, else an ``InputError`` naming ``--starts``."""
    from ..model.limits import InputError

    ok = isinstance(starts, (int, np.integer)) and not isinstance(starts, bool) and starts >= 1
    if not ok:
        raise InputError(f"--starts: must be a whole number >= 1 (the number of fits), got {starts!r}")
    return int(starts)


def start_points(params: Sequence[Parameter], n: int, seed: int = 0) -> list[list[Parameter]]:
    """``n`` parameter lists: ``params`` itself, then ``n - 1`` with log-scaled guesses drawn (seeded
    by ``seed``) in the box ``START_BOX_LOW .. 1/START_BOX_LOW`` times the first value, within bounds."""
    rng = np.random.default_rng(seed)
    half = -math.log(START_BOX_LOW)
    out = [list(params)]
    for _ in range(n - 1):
        draw = rng.uniform(-half, half, len(params))
        ps = []
        for p, u in zip(params, draw):
            if not p.log:
                ps.append(p)
                continue
            lo = -math.inf if p.lower is None else math.log(p.lower)
            hi = math.inf if p.upper is None else math.log(p.upper)
            phi = min(max(math.log(p.guess) + float(u), lo), hi)
            ps.append(replace(p, guess=math.exp(phi)))
        out.append(ps)
    return out


def nll(res: FitResult, experiments: Sequence[Experiment], noise: dict[str, float]) -> float:
    """The fit's negative log-likelihood (up to a constant shared by every start of the same records):
    ``0.5 RSS / sd^2`` for a column of given noise, ``(n / 2) log(RSS / n)`` for an estimated one."""
    total = 0.0
    for c, rms in res.residual_rms.items():
        n = sum(e.columns[c].size for e in experiments if c in e.columns)
        rss = n * rms**2
        if c in noise:
            total += 0.5 * rss / noise[c] ** 2
        else:
            total += 0.5 * n * math.log(max(rss / n, 1e-300))
    return total


def _outside(res: FitResult, best: FitResult) -> list[str]:
    """The quantities whose estimate in ``res`` lies outside ``best``'s 95% interval."""
    out = []
    for p, v in res.estimates.items():
        lo, hi = best.ci95[p]
        if not lo <= v <= hi:
            out.append(f"{p} {v:.6g} (best {best.estimates[p]:.6g}, interval {lo:.6g} .. {hi:.6g})")
    return out


def compare_starts(
    results: Sequence[FitResult],
    starts: Sequence[Sequence[Parameter]],
    experiments: Sequence[Experiment],
    noise: dict[str, float],
) -> tuple[int, list[dict], list[str]]:
    """``(index of the best fit, summary.json's starts table, warnings)``.  The best is the lowest
    ``nll`` (the first of equals); a start more than ``OTHER_MINIMUM_LR`` above it whose estimates lie
    outside the best's 95% intervals is named in a warning."""
    costs = [nll(r, experiments, noise) for r in results]
    finite = [i for i, c in enumerate(costs) if math.isfinite(c)]
    best = min(finite or range(len(costs)), key=lambda i: costs[i])
    n = len(results)
    table, warnings = [], []
    for k, (r, ps, c) in enumerate(zip(results, starts, costs)):
        lr = 2.0 * (c - costs[best])
        table.append(
            {
                "start": k + 1,
                "from": {p.path: p.guess for p in ps},
                "cost": c,
                "lr_to_best": lr,
                "status": r.status,
                "iterations": r.iterations,
                "estimates": r.estimates,
                "fit_time_s": r.fit_time_s,
            }
        )
        off = _outside(r, results[best]) if k != best else []
        if lr > OTHER_MINIMUM_LR and off:
            warnings.append(
                f"start {k + 1} of {n} ended in another minimum ({lr:.3g} units of likelihood-ratio statistic "
                f"above the best, start {best + 1}; outside the best's intervals: {'; '.join(off)}): the data "
                f"leave more than one basin; the reported fit is the best of {n}"
            )
    return best, table, warnings
