"""Desired trajectories with their time derivatives (the scenario's ``[input.trajectory]``).

``PolynomialPath``: rest-to-rest ``polyN`` (N odd; derivatives 1 .. (N-1)/2 zero at both ends), from
``initial`` to ``final`` in ``duration``, held afterwards.  ``PiecewiseAcceleration``: the
acceleration given as polynomials on consecutive intervals (the thesis's ch3 Ex2/Ex3 use cubics),
integrated exactly for velocity and position.  Both evaluate any derivative order, vectorized; a
``piece`` hint selects one-sided values at interval ends.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.polynomial import polynomial as P
from numpy.typing import ArrayLike

from .paths import RestToRest

__all__ = ["PiecewiseAcceleration", "PolynomialPath"]


class PolynomialPath(RestToRest):
    """``y(t) = y0 + (y1 - y0) s(t / T)`` (``flexlink.runtime.paths.RestToRest``) with the piecewise-path
    interface of this module: ``breaks``, ``duration`` and a ``piece`` argument (the path is smooth
    inside ``[0, T]``, so it is ignored)."""

    def __init__(self, final: ArrayLike, duration: ArrayLike, order: int = 9, initial: ArrayLike = 0.0):
        final = np.atleast_1d(np.asarray(final, float))
        super().__init__(np.broadcast_to(np.asarray(initial, float), final.shape), final, duration, order)
        self.breaks = [0.0, self.duration]

    @property
    def duration(self) -> float:
        return float(self.T.max())

    def __call__(self, t: ArrayLike, derivative: int = 0, piece: int | None = None) -> np.ndarray:
        return super().__call__(t, derivative)


class PiecewiseAcceleration:
    """``y''(t) = sum_l c_il (t - b_i)^l`` on ``[b_i, b_{i+1})``; zero acceleration after the last break."""

    def __init__(
        self,
        breaks: Sequence[float],
        coefficients: Sequence[Sequence[float]],
        initial: float = 0.0,
        initial_velocity: float = 0.0,
    ):
        b = np.asarray(breaks, float)
        if b.ndim != 1 or b.size < 2 or np.any(np.diff(b) <= 0):
            raise ValueError("breaks: must be at least two strictly increasing times")
        if len(coefficients) != b.size - 1:
            raise ValueError(f"coefficients: need one polynomial per interval ({b.size - 1}), got {len(coefficients)}")
        self.breaks = b.tolist()
        self.acc = [np.asarray(c, float) for c in coefficients]
        # position polynomials per piece, in local time: integrate twice with the running state
        self.pos = []
        y, v = float(initial), float(initial_velocity)
        for i, c in enumerate(self.acc):
            p = np.zeros(c.size + 2)
            p[2:] = c / (np.arange(c.size) + 1) / (np.arange(c.size) + 2)
            p[0], p[1] = y, v
            self.pos.append(p)
            h = b[i + 1] - b[i]
            y, v = P.polyval(h, p), P.polyval(h, P.polyder(p))
        self.pos.append(np.array([y, v]))  # after the last break: constant velocity (zero when at rest)
        self.final_velocity = v

    @property
    def duration(self) -> float:
        return self.breaks[-1]

    def _piece(self, t):
        return np.clip(np.searchsorted(self.breaks, t, side="right") - 1, 0, len(self.pos) - 1)

    def __call__(self, t: ArrayLike, derivative: int = 0, piece: int | None = None) -> np.ndarray:
        t = np.asarray(t, float)
        idx = np.full(t.shape, piece) if piece is not None else self._piece(t)
        out = np.zeros(t.shape)
        for i, p in enumerate(self.pos):
            sel = idx == i
            if np.any(sel):
                c = P.polyder(p, derivative) if derivative else p
                out[sel] = P.polyval(t[sel] - self.breaks[min(i, len(self.breaks) - 1)], c) if c.size else 0.0
        return out[..., None]
