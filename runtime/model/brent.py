"""Brent's method for a bracketed scalar root, in plain Python floats (no scipy import).

The mode families refine each sign change of their frequency equation with it.  It takes the same
steps, in the same floating-point order, as ``scipy.optimize.brentq`` (Brent 1973, ch. 4: inverse
quadratic extrapolation while the function values decrease, secant interpolation once the bracket
has flipped, bisection whenever a step would not shrink the bracket fast enough), so the roots are
the same doubles bit for bit (tests/test_startup.py compares the two on the shipped links and on
random brackets).  Written here so that a run on a compiled model does not load scipy.optimize and,
through it, scipy.linalg, scipy.sparse and scipy.spatial (about half a second of start-up).
"""

from __future__ import annotations

import math
from collections.abc import Callable

__all__ = ["brent_root"]

EPS = 2.220446049250313e-16  # float64 machine epsilon
MIN_RTOL = 4 * EPS  # below this the stopping test cannot be met reliably (scipy refuses it too)


def brent_root(
    fun: Callable[[float], float],
    a: float,
    b: float,
    xtol: float = 2e-12,
    rtol: float = MIN_RTOL,
    maxiter: int = 100,
) -> float:
    """A root of ``fun`` in ``[a, b]`` where ``fun(a)`` and ``fun(b)`` differ in sign.

    Stops when half the bracket is below ``(xtol + rtol |x|) / 2`` or ``fun(x) == 0``; raises
    ``RuntimeError`` after ``maxiter`` iterations without convergence and ``ValueError`` on a bad
    bracket, a tolerance out of range or a NaN value of ``fun``.
    """
    if xtol <= 0:
        raise ValueError(f"xtol too small ({xtol:g} <= 0)")
    if rtol < MIN_RTOL:
        raise ValueError(f"rtol too small ({rtol:g} < {MIN_RTOL:g})")

    def value(x: float) -> float:
        y = float(fun(x))
        if math.isnan(y):
            raise ValueError(f"the function value at x={x} is NaN")
        return y

    # x: the current estimate; p: the previous one; k: the other end of the bracket (the "contra-point")
    p, x = float(a), float(b)
    fp, fx = value(p), value(x)
    if fp * fx > 0:
        raise ValueError("f(a) and f(b) must have different signs")
    if fp == 0:
        return p
    if fx == 0:
        return x
    k = fk = 0.0
    step_before = step = 0.0  # the step before last and the last step
    for _ in range(maxiter):
        if fp != 0 and fx != 0 and math.copysign(1.0, fp) != math.copysign(1.0, fx):
            # the root lies between p and x: p becomes the contra-point
            k, fk = p, fp
            step_before = step = x - p
        if abs(fk) < abs(fx):  # keep the best estimate in x
            p, x, k = x, k, x
            fp, fx, fk = fx, fk, fx
        tol = (xtol + rtol * abs(x)) / 2
        half = (k - x) / 2
        if fx == 0 or abs(half) < tol:
            return x
        if abs(step_before) > tol and abs(fx) < abs(fp):
            if p == k:  # secant through x and p
                trial = -fx * (x - p) / (fx - fp)
            else:  # inverse quadratic through p, x, k
                slope_p = (fp - fx) / (p - x)
                slope_k = (fk - fx) / (k - x)
                trial = -fx * (fk * slope_k - fp * slope_p) / (slope_k * slope_p * (fk - fp))
            bound = 3 * abs(half) - tol
            if 2 * abs(trial) < min(abs(step_before), bound):
                step_before, step = step, trial
            else:
                step_before = step = half
        else:
            step_before = step = half
        p, fp = x, fx
        if abs(step) > tol:
            x += step
        else:
            x += tol if half > 0 else -tol
        fx = value(x)
    raise RuntimeError(f"brent_root: no convergence in {maxiter} iterations (last estimate {x!r})")
