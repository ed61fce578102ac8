"""Rest-to-rest polynomial paths (poly5 = quintic, poly7, poly9) and their time derivatives."""

from __future__ import annotations

from functools import cache
from math import comb

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["RestToRest", "rest_to_rest_coefficients"]


@cache
def rest_to_rest_coefficients(order: int) -> np.ndarray:
    """Coefficients ``c_k`` of ``s(u) = sum c_k u^k`` on ``[0, 1]``: ``s(0) = 0``, ``s(1) = 1`` and
    derivatives ``1 .. (order - 1)/2`` zero at both ends (order 5, 7, 9: up to 2, 3, 4)."""
    if order % 2 != 1 or order < 3:
        raise ValueError(f"order must be odd and >= 3, got {order}")
    k = (order - 1) // 2  # number of zero derivatives at each end
    # s(u) = u^(k+1) sum_j a_j u^j, the classical closed form
    c = np.zeros(order + 1)
    for j in range(k + 1):
        c[k + 1 + j] = (-1) ** j * comb(k + j, j) * comb(2 * k + 1, k - j)
    return c


class RestToRest:
    """``x(t) = x0 + (x1 - x0) s(t / T)`` for ``0 <= t <= T``, held at ``x1`` afterwards (vectorized)."""

    def __init__(self, initial: ArrayLike, final: ArrayLike, duration: ArrayLike, order: int = 5):
        self.x0 = np.atleast_1d(np.asarray(initial, dtype=float))
        self.x1 = np.atleast_1d(np.asarray(final, dtype=float))
        self.T = np.broadcast_to(np.asarray(duration, dtype=float), self.x0.shape).copy()
        self.order = order
        self.c = rest_to_rest_coefficients(order)

    def __call__(self, t: ArrayLike, derivative: int = 0) -> np.ndarray:
        """Value (or ``derivative``-th time derivative) at scalar or array ``t``: shape (..., n)."""
        t = np.asarray(t, dtype=float)[..., None]
        u = np.clip(t / self.T, 0.0, 1.0)
        poly = np.polynomial.polynomial.Polynomial(self.c)
        s = poly.deriv(derivative)(u) if derivative else poly(u)
        out = (self.x1 - self.x0) * s / self.T**derivative
        if derivative == 0:
            out = out + self.x0
        else:
            out = np.where(t > self.T, 0.0, out)
        return out
