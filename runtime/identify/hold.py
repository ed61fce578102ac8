"""Which parameters a continuation stage holds at their current value (``fit``'s stages).

A stage on a short prefix of the records can leave a quantity undetermined (a damping ratio on a
prefix a few periods of its mode long): free, the stage fits the noise into it, and the compensating
moves of the others (on bench/identify_basins.py's draw 102: link 1's EI 3% low, 33 standard errors,
against link 2's damping ratio at 2.4 times its truth) carry the fit into a basin the later stages do
not leave.  Such a stage holds every quantity its prefix does not determine and fits the others; the
first later stage whose prefix determines it frees it again.  The last stage (the whole record) and
the reweighting stages always fit everything.

"Determined" is read off the stage's own information at its start point: the standard errors
``sqrt diag (J' J)^-1`` of the log-scaled quantities (relative errors) in the stage's weights, with
``s^2 = 1`` (the weights are the noise levels -- given, or the first estimate, within a few per cent
of the noise; the residual variance at a start away from the minimum measures the model's error, not
the noise).  The bound is the first guess's own uncertainty: a guess 30% off (``0.7 .. 1/0.7`` times
the truth, ``starts.START_BOX_LOW``) is uncertain by ``log(1 / 0.7) = 0.357`` in the log; a prefix that
cannot pin a quantity more tightly than that box tells the fit nothing new about it and can only fit
noise into it.  Holding is greedy: the worst determined quantity is held, the others' standard errors
recomputed without it (holding one removes its correlation with the rest, so they can become
determined), and so on while one exceeds the bound.  Only log-scaled physical quantities are ever held
(an initial state's unknown has no relative scale), and never one the whole record does not determine
either (the identifiability warning names those; holding it until the last stage would not help).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = ["HOLD_BOUND", "held"]

# 0.357: the first guess's own uncertainty (see above; the box of starts.START_BOX_LOW = 0.7, not
# imported: starts imports fit, which imports this module)
HOLD_BOUND = math.log(1.0 / 0.7)


def relative_se(J: np.ndarray, free: Sequence[int]) -> np.ndarray:
    """``sqrt diag (J_f' J_f)^-1`` over the columns ``free`` (inf where the information is singular)."""
    free = list(free)
    if not free:
        return np.zeros(0)
    _, sig, Vt = np.linalg.svd(J[:, free], full_matrices=False)
    tiny = sig <= (sig[0] if sig.size else 0.0) * max(J.shape) * np.finfo(float).eps
    inv = np.where(tiny, 0.0, 1.0 / np.where(tiny, 1.0, sig) ** 2)
    var = np.einsum("ij,i,ij->j", Vt, inv, Vt)
    se = np.sqrt(np.maximum(var, 0.0))
    if np.any(tiny):  # a direction the prefix does not see at all: its quantities are undetermined
        se = np.where(np.abs(Vt[tiny]).max(axis=0) > 1e-6, np.inf, se)
    return se


def held(J: np.ndarray, candidates: Sequence[int], bound: float = HOLD_BOUND) -> list[int]:
    """The columns of ``J`` (a stage's weighted Jacobian at its start) to hold: of ``candidates`` (the
    holdable quantities), greedily the one with the largest standard error while it exceeds ``bound``,
    each time recomputing the others' without the held ones.  Sorted."""
    k = J.shape[1]
    out: list[int] = []
    cand = set(candidates)
    while True:
        free = [j for j in range(k) if j not in out]
        se = relative_se(J, free)
        worst, worst_se = None, bound
        for i, j in enumerate(free):
            if j in cand and not se[i] <= worst_se:  # nan/inf count as undetermined
                worst, worst_se = j, se[i] if math.isfinite(se[i]) else math.inf
        if worst is None or len(free) == 1:
            return sorted(out)
        out.append(worst)
