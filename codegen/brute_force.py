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
from .sflmb import (_X, _psi_symbols, _shape_symbols, foreshortening, integrate_gs, integrate_over_link,
                    lagrange_bias, rotation, truncate_order)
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


def _brute_force_gs_link(ls, ph, w, base, ZD, zd, gravity, acc):
    """A stiffened link's energies placed directly in ``Z_D`` (second order in its own ``lam``).

    The base is exact forward kinematics (outboard links' foreshortening included through
    ``tip_offsets``); only the link's own coordinates are truncated, as in its SFLMB."""
    psi = _psi_symbols(ls.n)
    p = base + rotation(ls.th) * sp.Matrix([_X + foreshortening(ls.lam, psi), w])
    v = p.jacobian(ZD) * zd
    own = [*ls.lam, *ls.dlam]
    tip = {_X: ls.L, **{ph[j]: ls.phiL[j] for j in range(ls.n)},
           **{psi[j, k]: ls.PsiL[j, k] for j in range(ls.n) for k in range(ls.n)}}
    vt = v.subs(tip)
    slope_rate = ls.dth + sum((ls.dphiL[j] * ls.dlam[j] for j in range(ls.n)), sp.Integer(0))
    acc["T"] = (integrate_gs(truncate_order((v.T * v)[0, 0] / 2, own), ls, ph, psi)
                + ls.mt * truncate_order((vt.T * vt)[0, 0] / 2, own)
                + ls.Jt * slope_rate**2 / 2 + ls.Ih * ls.dth**2 / 2)
    acc["Vg"] = sp.Integer(0)
    if gravity:
        acc["Vg"] = GRAVITY * (integrate_gs(truncate_order(p[1], own), ls, ph, psi)
                               + ls.mt * truncate_order(p[1].subs(tip), own))


def brute_force_chain(topology: Topology) -> BruteForceChain:
    links = [link_symbols(i + 1, n, gs) for i, (n, gs) in enumerate(zip(topology.modes, topology.stiffening))]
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
        if ls.gs:
            _brute_force_gs_link(ls, ph, w, base, ZD, zd, topology.gravity, acc := {})
            T += acc["T"]
            Vg += acc["Vg"]
            lam = sp.Matrix(ls.lam)
            Vs += (lam.T * ls.K * lam)[0, 0] / 2
            base = base + tip_offsets(ls, ls.th, ls.lam)
            continue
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
