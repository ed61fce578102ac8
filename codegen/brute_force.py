"""The whole chain's Lagrangian written directly in the independent coordinates (checks only).

No SFLMB blocks, no constraints, no complement: every material point of link ``i`` is placed by
the forward kinematics ``p = sum_{k<i} R(th_k) [L_k, w_k(L_k)] + R(th_i) [x, w_i(x)]`` in
``Z_D = [th_1, lam_1, ...]``, its velocity is differentiated directly, the energy is integrated
with the modal integrals and Lagrange's equations give ``M`` and the velocity terms.  Agreement
with ``chain.chain_model`` proves the SFLMB + NOC assembly.

An oracle must not share the code it checks: the kinematics (rotations, tip offsets, relative
angles), the integration of the energy over a link and the velocity terms (Christoffel symbols of
the brute-force ``M``, not the derivative of ``T`` the SFLMB derivation uses) are this module's own.
Only the stiffened link's foreshortening integrals (``psi_jk``) reuse the SFLMB helpers.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import sympy as sp

from .chain import Topology
from .sflmb import _psi_symbols, foreshortening, integrate_gs, truncate_order
from .symbols import GRAVITY, link_symbols
from .trig import reduce_trig

__all__ = ["BruteForceChain", "brute_force_chain"]

_X = sp.Symbol("x_", real=True)  # position along a link (the stiffened helpers use the same symbol)


def _rot(angle) -> sp.Matrix:
    c, s = sp.cos(angle), sp.sin(angle)
    return sp.Matrix([[c, -s], [s, c]])


def _shapes(n: int):
    return [sp.Symbol(f"phi_{j + 1}_", real=True) for j in range(n)]


def _link_integral(integrand: sp.Expr, ls, ph) -> sp.Expr:
    """``int_0^L rho * integrand dx`` term by term: each term of the expanded integrand is a number
    times a power of ``x`` times at most two shape values, and maps onto one modal integral."""
    out = sp.Integer(0)
    for term in sp.Add.make_args(sp.expand(integrand)):
        coeff, xpow, shapes = sp.Integer(1), 0, []
        for factor in sp.Mul.make_args(term):
            base, exp = factor.as_base_exp()
            if base == _X:
                xpow += int(exp)
            elif base in ph:
                shapes += [ph.index(base)] * int(exp)
            else:
                coeff *= factor
        if xpow + len(shapes) > 2:
            raise ValueError(f"the energy integrand has a term of degree > 2 in x and the shapes: {term}")
        if not shapes:
            integral = (ls.m, ls.S, ls.I)[xpow]
        elif len(shapes) == 1:
            integral = (ls.a, ls.b)[xpow][shapes[0]]
        else:
            integral = ls.Phi[shapes[0], shapes[1]]
        out += coeff * integral
    return out


def _tip(ls, th, lam) -> sp.Matrix:
    """Link tip relative to its base; with stiffening the axis is shortened by ``lam' PsiL lam / 2``."""
    axial = ls.L
    if ls.gs:
        axial -= sum(ls.PsiL[j, k] * lam[j] * lam[k] for j in range(ls.n) for k in range(ls.n)) / 2
    return _rot(th) * sp.Matrix([axial, sum((ls.phiL[j] * lam[j] for j in range(ls.n)), sp.Integer(0))])


def _christoffel_terms(M: sp.Matrix, q, qd) -> sp.Matrix:
    """``h_i = sum_jk G_ijk qd_j qd_k``, ``G_ijk = (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) / 2``."""
    n = len(q)
    dM = [M.diff(c) for c in q]
    h = sp.zeros(n, 1)
    for i in range(n):
        h[i] = sum(
            ((dM[k][i, j] + dM[j][i, k] - dM[i][j, k]) / 2 * qd[j] * qd[k] for j in range(n) for k in range(n)),
            sp.Integer(0),
        )
    return h


@dataclass
class BruteForceChain:
    ZD: list
    ZDd: list
    T: sp.Expr
    V: sp.Expr
    M_D: sp.Matrix
    F_D: sp.Matrix  # velocity terms + gravity (no damping)
    K_D: sp.Matrix
    B_D: sp.Matrix


def _brute_force_gs_link(ls, ph, w, base, ZD, zd, gravity, acc):
    """A stiffened link's energies placed directly in ``Z_D`` (second order in its own ``lam``).

    The base is exact forward kinematics (outboard links' foreshortening included through
    ``tip_offsets``); only the link's own coordinates are truncated, as in its SFLMB."""
    psi = _psi_symbols(ls.n)
    p = base + _rot(ls.th) * sp.Matrix([_X + foreshortening(ls.lam, psi), w])
    v = p.jacobian(ZD) * zd
    own = [*ls.lam, *ls.dlam]
    tip = {
        _X: ls.L,
        **{ph[j]: ls.phiL[j] for j in range(ls.n)},
        **{psi[j, k]: ls.PsiL[j, k] for j in range(ls.n) for k in range(ls.n)},
    }
    vt = v.subs(tip)
    slope_rate = ls.dth + sum((ls.dphiL[j] * ls.dlam[j] for j in range(ls.n)), sp.Integer(0))
    acc["T"] = (
        integrate_gs(truncate_order((v.T * v)[0, 0] / 2, own), ls, ph, psi)
        + ls.mt * truncate_order((vt.T * vt)[0, 0] / 2, own)
        + ls.Jt * slope_rate**2 / 2
        + ls.Ih * ls.dth**2 / 2
    )
    acc["Vg"] = sp.Integer(0)
    if gravity:
        acc["Vg"] = GRAVITY * (
            integrate_gs(truncate_order(p[1], own), ls, ph, psi) + ls.mt * truncate_order(p[1].subs(tip), own)
        )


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
        ph = _shapes(ls.n)
        w = sum((ls.lam[j] * ph[j] for j in range(ls.n)), sp.Integer(0))
        if ls.gs:
            acc: dict[str, Any] = {}
            _brute_force_gs_link(ls, ph, w, base, ZD, zd, topology.gravity, acc)
            T += acc["T"]
            Vg += acc["Vg"]
            lam = sp.Matrix(ls.lam)
            Vs += (lam.T * ls.K * lam)[0, 0] / 2
            base = base + _tip(ls, ls.th, ls.lam)
            continue
        p = base + _rot(ls.th) * sp.Matrix([_X, w])
        v = p.jacobian(ZD) * zd
        T += _link_integral((v.T * v)[0, 0] / 2, ls, ph)
        tip = {_X: ls.L, **{ph[j]: ls.phiL[j] for j in range(ls.n)}}
        vt = v.subs(tip)
        slope_rate = ls.dth + sum((ls.dphiL[j] * ls.dlam[j] for j in range(ls.n)), sp.Integer(0))
        T += ls.mt * (vt.T * vt)[0, 0] / 2 + ls.Jt * slope_rate**2 / 2 + ls.Ih * ls.dth**2 / 2
        if topology.gravity:
            Vg += GRAVITY * (_link_integral(p[1], ls, ph) + ls.mt * p[1].subs(tip))
        if ls.n:
            lam = sp.Matrix(ls.lam)
            Vs += (lam.T * ls.K * lam)[0, 0] / 2
        base = base + _tip(ls, ls.th, ls.lam)
    T = reduce_trig(T)
    M = sp.hessian(T, ZDd).applyfunc(reduce_trig)
    h = _christoffel_terms(M, ZD, ZDd)
    G = sp.Matrix([sp.diff(Vg, c) for c in ZD])
    F = reduce_trig(h + G)
    K = sp.hessian(Vs, ZD) if Vs != 0 else sp.zeros(len(ZD), len(ZD))
    # virtual work of the joint torques on the relative angles
    # joint i turns link i against the TANGENT at link i-1's tip: th_i - th_{i-1} - w'_{i-1}(L)
    rel = [links[0].th] + [
        links[i].th
        - links[i - 1].th
        - sum((links[i - 1].dphiL[j] * links[i - 1].lam[j] for j in range(links[i - 1].n)), sp.Integer(0))
        for i in range(1, len(links))
    ]
    B = sp.Matrix(rel).jacobian(ZD).T
    return BruteForceChain(ZD, ZDd, T, Vs + Vg, M, F, K, B)
