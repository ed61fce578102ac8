"""RK4 multiple shooting: one interval of ``m`` classical RK4 sub-steps of the state derivative, the
torque linear across the interval (the transcription's accuracy argument: ``plan.problem``)."""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["rk4_interval"]


def rk4_interval(ca: Any, fx: Any, nx: int, r: int, m: int, symbolic: bool = True) -> Any:
    """``interval(x, u0, u1, H)``: the ``nx x m`` states after each of ``m`` RK4 sub-steps of an
    interval of length ``H`` from ``x``, the torque linear from ``u0`` to ``u1``.

    ``fx(x, u)`` is the state derivative: an SX expression builder (``symbolic``) or a compiled CasADi
    Function of one point (then the sub-step is an MX graph of calls to it).  The sub-steps are
    folded by ``mapaccum``; map the result over the intervals with ``interval.map(N)``."""
    Sym = ca.SX if symbolic else ca.MX
    x, u0, u1 = Sym.sym("x", nx), Sym.sym("u0", r), Sym.sym("u1", r)
    s, H = Sym.sym("s"), Sym.sym("H")
    ds = 1.0 / m
    h = H * ds
    ua, um, ub = u0 + s * (u1 - u0), u0 + (s + ds / 2) * (u1 - u0), u0 + (s + ds) * (u1 - u0)
    k1 = fx(x, ua)
    k2 = fx(x + h / 2 * k1, um)
    k3 = fx(x + h / 2 * k2, um)
    k4 = fx(x + h * k3, ub)
    step = ca.Function("rk4_step", [x, u0, u1, s, H], [x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
    acc = step.mapaccum("rk4_interval", m)
    xm, u0m, u1m, Hm = ca.MX.sym("x", nx), ca.MX.sym("u0", r), ca.MX.sym("u1", r), ca.MX.sym("H")
    svals = ca.DM(np.arange(m) / m).T
    Xs = acc(xm, ca.repmat(u0m, 1, m), ca.repmat(u1m, 1, m), svals, ca.repmat(Hm, 1, m))
    return ca.Function("interval", [xm, u0m, u1m, Hm], [Xs])
