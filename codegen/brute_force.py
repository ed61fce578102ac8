"""The whole chain's Lagrangian written directly in the independent coordinates (checks only).

No SFLMB blocks, no constraints, no complement: every material point of link ``i`` is placed by
the forward kinematics ``p = sum_{k<i} R(th_k) [L_k, w_k(L_k)] + R(th_i) [x, w_i(x)]`` in
``Z_D = [th_1, lam_1, ...]``, its velocity is differentiated directly, the energy is integrated
with the modal integrals and Lagrange's equations give ``M`` and the velocity terms.  Agreement
with ``chain.chain_model`` proves the SFLMB + NOC assembly.
"""
from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from .chain import Topology, relative_angle_map, tip_offsets
from .sflmb import _X, _shape_symbols, integrate_over_link, lagrange_bias, rotation
from .symbols import GRAVITY, link_symbols
from .trig import reduce_trig

__all__ = ["BruteForceChain", "brute_force_chain"]


@dataclass
class BruteForceChain:
    ZD: list
    ZDd: list
    T: sp.Expr
    V: sp.Expr
    M_D: sp.Matrix
    F_D: sp.Matrix   # velocity terms + gravity (no damping)
    K_D: sp.Matrix
    B_D: sp.Matrix


def brute_force_chain(topology: Topology) -> BruteForceChain:
    links = [link_symbols(i + 1, n) for i, n in enumerate(topology.modes)]
    ZD, ZDd = [], []
    for ls in links:
        ZD += [ls.th, *ls.lam]
        ZDd += [ls.dth, *ls.dlam]
    zd = sp.Matrix(ZDd)
    T = sp.Integer(0)
    Vg = sp.Integer(0)
    Vs = sp.Integer(0)
    base = sp.Matrix([0, 0])
    for ls in links:
        ph = _shape_symbols(ls.n)
        w = sum((ls.lam[j] * ph[j] for j in range(ls.n)), sp.Integer(0))
        p = base + rotation(ls.th) * sp.Matrix([_X, w])
        v = p.jacobian(ZD) * zd
        T += integrate_over_link((v.T * v)[0, 0] / 2, ls, ph)
        tip = {_X: ls.L, **{ph[j]: ls.phiL[j] for j in range(ls.n)}}
        vt = v.subs(tip)
        slope_rate = ls.dth + sum((ls.dphiL[j] * ls.dlam[j] for j in range(ls.n)), sp.Integer(0))
        T += ls.mt * (vt.T * vt)[0, 0] / 2 + ls.Jt * slope_rate**2 / 2 + ls.Ih * ls.dth**2 / 2
        if topology.gravity:
            Vg += GRAVITY * (integrate_over_link(p[1], ls, ph) + ls.mt * p[1].subs(tip))
        if ls.n:
            lam = sp.Matrix(ls.lam)
            Vs += (lam.T * ls.K * lam)[0, 0] / 2
        base = base + tip_offsets(ls, ls.th, ls.lam)
    T = reduce_trig(T)
    M = sp.hessian(T, ZDd).applyfunc(reduce_trig)
    h = lagrange_bias(T, ZD, ZDd)
    G = sp.Matrix([sp.diff(Vg, c) for c in ZD])
    F = reduce_trig(h + G)
    K = sp.hessian(Vs, ZD) if Vs != 0 else sp.zeros(len(ZD), len(ZD))
    # virtual work of the joint torques on the relative angles
    B = sp.Matrix(relative_angle_map(links)).jacobian(ZD).T
    return BruteForceChain(ZD, ZDd, T, Vs + Vg, M, F, K, B)
