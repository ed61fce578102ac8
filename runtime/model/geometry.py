"""The arm's drawn geometry: each link's deformed centreline from its own mode shapes and amplitudes.

A point at distance ``x`` from link ``i``'s joint sits, in the link's base frame (rotated by the
absolute angle ``th_i`` of ``Z_D = P q``, ``flexlink.runtime.model.numeric``), at

    (x + u_c(x),  w(x)),   w(x) = sum_j lam_ij phi_ij(x),   u_c(x) = -lam' psi(x) lam / 2

(``u_c`` only with geometric stiffening, ``psi_jk(x) = int_0^x phi_j' phi_k'``, the foreshortening of
``flexlink.runtime.model.modes.stiffening_integrals``; without it the axial coordinate is ``x``).  The next
link's joint is this link's point at ``x = L``, so the last point of the last link is the end effector
of ``NumericModel.end_effector`` (and of the generated ``ee`` function) up to round-off.

The rigid arm at the same relative joint angles (``theta`` only, the modes at zero) is the chain of
straight links of ``rigid_joints``; its last point is the rigid shadow.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .arm import Arm
from .modes import _gauss_nodes
from .numeric import numeric_model

__all__ = ["DEFAULT_POINTS", "centrelines", "rigid_centrelines", "rigid_joints", "stations"]

DEFAULT_POINTS = 24  # points per link, joint and tip included


def stations(arm: Arm, points: int = DEFAULT_POINTS) -> list:
    """Per link, the ``points`` distances from its joint (m) where the centreline is sampled,
    evenly spaced from 0 to ``L_i``."""
    if points < 2:
        raise ValueError(f"points: at least 2 per link (joint and tip), got {points}")
    return [np.linspace(0.0, lk.length, points) for lk in arm.links]


def _psi(shapes, x: np.ndarray, order: int = 24) -> np.ndarray:
    """``psi(x_k) = int_0^{x_k} phi' phi'^T`` at the increasing stations ``x`` (k, n, n): a Gauss rule
    of ``order`` points on each interval between stations, summed (the modal integrals' rule)."""
    n = shapes.n
    out = np.zeros((x.size, n, n))
    for k in range(1, x.size):
        xg, wg = _gauss_nodes(x[k] - x[k - 1], 1, order)
        d = shapes(xg + x[k - 1], 1)
        out[k] = out[k - 1] + (d * wg) @ d.T
    return 0.5 * (out + np.transpose(out, (0, 2, 1)))


def centrelines(arm: Arm, q: ArrayLike, points: int = DEFAULT_POINTS) -> np.ndarray:
    """Deformed centrelines ``(N, r, points, 2)`` (m, base frame) of the states ``q`` (N, nq) or (nq,):
    point ``k`` of link ``i`` is the material point at ``stations(arm)[i][k]`` from its joint."""
    nm = numeric_model(arm)
    q = np.atleast_2d(np.asarray(q, float))
    ZD = nm.to_ZD(q)
    N = q.shape[0]
    out = np.zeros((N, arm.r, points, 2))
    base = np.zeros((N, 2))
    for i, x in enumerate(stations(arm, points)):
        th = ZD[:, nm.zd_th[i]]
        lam = ZD[:, nm.zd_lam[i]]
        shapes = arm.shapes(i)
        w = lam @ shapes(x, 0) if shapes.n else np.zeros((N, points))
        ax = np.broadcast_to(x, (N, points)).copy()
        if arm.stiffening[i]:
            ax -= 0.5 * np.einsum("nj,kjl,nl->nk", lam, _psi(shapes, x), lam)
        c, s = np.cos(th)[:, None], np.sin(th)[:, None]
        out[:, i, :, 0] = base[:, 0:1] + c * ax - s * w
        out[:, i, :, 1] = base[:, 1:2] + s * ax + c * w
        base = out[:, i, -1, :]
    return out


def rigid_joints(arm: Arm, q: ArrayLike) -> np.ndarray:
    """Joints of the rigid arm at the same relative joint angles, ``(N, r + 1, 2)``: the base (0, 0),
    then each link's rigid tip (the last is the rigid shadow of the end effector)."""
    q = np.atleast_2d(np.asarray(q, float))
    psi = np.cumsum(q[:, : arm.r], axis=1)
    L = np.array([lk.length for lk in arm.links])
    steps = np.stack([np.cos(psi) * L, np.sin(psi) * L], axis=2)
    return np.concatenate([np.zeros((q.shape[0], 1, 2)), np.cumsum(steps, axis=1)], axis=1)


def rigid_centrelines(arm: Arm, q: ArrayLike, points: int = DEFAULT_POINTS) -> np.ndarray:
    """The rigid arm's links sampled at the same stations as ``centrelines``, ``(N, r, points, 2)``."""
    J = rigid_joints(arm, q)
    out = np.zeros((J.shape[0], arm.r, points, 2))
    for i, x in enumerate(stations(arm, points)):
        f = (x / arm.links[i].length)[None, :, None]
        out[:, i] = J[:, i, None, :] + f * (J[:, i + 1, None, :] - J[:, i, None, :])
    return out
