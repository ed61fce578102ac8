"""One flexible link on a moving base (SFLMB, docs/derivation.md section 3, thesis section 2.2).

The energies are written for a material point ``p(x) = P0 + R(theta) [x, w(x)]`` and integrated
over the link symbolically: the integrand is a polynomial in ``x`` and the shape values
``phi_j(x)``, and each monomial is replaced by its modal integral (``1 -> m``, ``x -> S``,
``x^2 -> I``, ``phi_j -> a_j``, ``x phi_j -> b_j``, ``phi_j phi_k -> Phi_jk``).  The matrices then
follow from Lagrange's equations: ``M`` as the Hessian of ``T`` in the rates, ``C`` from the
Christoffel symbols of ``M`` (Remark 2.1), ``G`` and ``K`` from ``V``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import sympy as sp

from .symbols import GRAVITY, LinkSymbols
from .trig import reduce_trig

__all__ = ["SFLMB", "christoffel_matrix", "integrate_over_link", "lagrange_bias", "rotation", "sflmb", "sflmb_energies"]

_X = sp.Symbol("x_", real=True)  # position along the link


def rotation(theta) -> sp.Matrix:
    return sp.Matrix([[sp.cos(theta), -sp.sin(theta)], [sp.sin(theta), sp.cos(theta)]])


def _shape_symbols(n: int) -> list[sp.Symbol]:
    return [sp.Symbol(f"phi_{j + 1}_", real=True) for j in range(n)]


def _psi_symbols(n: int) -> sp.Matrix:
    """Symmetric placeholders for ``psi_jk(x) = int_0^x phi_j' phi_k' dxi`` (geometric stiffening)."""
    M = sp.zeros(n, n)
    for j in range(n):
        for k in range(j, n):
            M[j, k] = M[k, j] = sp.Symbol(f"psi_{j + 1}{k + 1}_", real=True)
    return M


def foreshortening(lam, psi) -> sp.Expr:
    """``u_c = -1/2 int_0^x (w')^2 dxi = -1/2 lam' psi(x) lam`` (docs/derivation.md, section 8)."""
    lv = sp.Matrix(lam)
    return -(lv.T * psi * lv)[0, 0] / 2


def truncate_order(expr: sp.Expr, coords, order: int = 2) -> sp.Expr:
    """Drop the monomials of total degree > ``order`` in ``coords`` (the consistent second-order model)."""
    poly = sp.Poly(sp.expand(expr), *coords)
    return sum(
        (c * sp.prod([g**e for g, e in zip(coords, mon)]) for mon, c in poly.terms() if sum(mon) <= order),
        sp.Integer(0),
    )


def integrate_gs(integrand: sp.Expr, ls: LinkSymbols, shape_syms, psi: sp.Matrix) -> sp.Expr:
    """``int_0^L rho * integrand dx`` where the integrand may also be linear in ``psi_jk(x)`` (times
    ``1`` or ``x``, nothing else: the truncation to second order leaves no other ``psi`` terms)."""
    n = ls.n
    pset = {psi[j, k]: (j, k) for j in range(n) for k in range(j, n)}
    expr = sp.expand(integrand)
    rest = expr.subs({s: 0 for s in pset})
    out = integrate_over_link(rest, ls, shape_syms)
    for s, (j, k) in pset.items():
        c = sp.expand(expr.diff(s))
        if c == 0:
            continue
        if c.free_symbols & (set(pset) | set(shape_syms)):
            raise ValueError("psi appears beyond linear order after truncation")
        c0 = c.subs(_X, 0)
        c1 = sp.expand(c - c0)
        c1x = sp.expand(c1 / _X)
        if c1x.has(_X):
            raise ValueError("psi multiplied by x^2 or more")
        out += c0 * ls.Dg[j, k] + c1x * ls.Eg[j, k]
    return out


def integrate_over_link(integrand: sp.Expr, ls: LinkSymbols, shape_syms: Sequence[sp.Symbol]) -> sp.Expr:
    """``int_0^L rho * integrand dx`` for a polynomial of degree <= 2 in ``x`` and the shapes."""
    table: dict[tuple, sp.Expr] = {}
    n = len(shape_syms)
    gens = [_X, *shape_syms]

    def key(degx, *degs):
        return (degx, *degs)

    zero = [0] * n
    table[key(0, *zero)] = ls.m
    table[key(1, *zero)] = ls.S
    table[key(2, *zero)] = ls.I
    for j in range(n):
        e = zero.copy()
        e[j] = 1
        table[key(0, *e)] = ls.a[j]
        table[key(1, *e)] = ls.b[j]
        for k in range(n):
            f = e.copy()
            f[k] += 1
            table[key(0, *f)] = ls.Phi[j, k]
    poly = sp.Poly(sp.expand(integrand), *gens)
    out = sp.Integer(0)
    for monom, coeff in poly.terms():
        if monom not in table:
            raise ValueError(f"integrand has a monomial of degree > 2: {monom}")
        out += coeff * table[monom]
    return out


@dataclass
class SFLMB:
    """Lagrangian and matrices of one link: ``M q'' + C q' + G + K q = Q`` in ``q = [X0, Y0, th, lam]``."""

    link: LinkSymbols
    T: sp.Expr
    V_strain: sp.Expr
    V_gravity: sp.Expr
    M: sp.Matrix
    C: sp.Matrix
    G: sp.Matrix
    K: sp.Matrix

    @property
    def q(self):
        return self.link.q

    @property
    def qd(self):
        return self.link.qd


def sflmb_energies(ls: LinkSymbols, gravity: bool = True):
    """Kinetic energy ``T``, strain energy and gravity potential of one SFLMB."""
    n = ls.n
    ph = _shape_symbols(n)
    w = sum((ls.lam[j] * ph[j] for j in range(n)), sp.Integer(0))
    if ls.gs:
        return _sflmb_energies_gs(ls, gravity, ph, w)
    P0 = sp.Matrix([ls.X0, ls.Y0])
    Rm = rotation(ls.th)
    p = P0 + Rm * sp.Matrix([_X, w])
    q, qd = ls.q, ls.qd
    v = p.jacobian(q) * sp.Matrix(qd)
    T_link = integrate_over_link((v.T * v)[0, 0] / 2, ls, ph)
    # the tip body: point mass at x = L, rotary inertia turning with the tip slope
    tip_subs = {_X: ls.L, **{ph[j]: ls.phiL[j] for j in range(n)}}
    vt = v.subs(tip_subs)
    slope_rate = ls.dth + sum((ls.dphiL[j] * ls.dlam[j] for j in range(n)), sp.Integer(0))
    T = T_link + ls.mt * (vt.T * vt)[0, 0] / 2 + ls.Jt * slope_rate**2 / 2 + ls.Ih * ls.dth**2 / 2
    lam = sp.Matrix(ls.lam)
    V_strain = (lam.T * ls.K * lam)[0, 0] / 2 if n else sp.Integer(0)
    if gravity:
        Y = p[1]
        V_gravity = GRAVITY * (integrate_over_link(Y, ls, ph) + ls.mt * Y.subs(tip_subs))
    else:
        V_gravity = sp.Integer(0)
    return sp.expand(T), V_strain, sp.expand(V_gravity)


def _sflmb_energies_gs(ls: LinkSymbols, gravity: bool, ph, w):
    """The same energies with the foreshortening ``u_c`` in the axial position of every point.

    ``p(x) = P0 + R(theta) [x + u_c(x), w(x)]``; the kinetic energy and the gravity potential are
    truncated to second order in the link's own ``lam, lam'`` (the order of the strain energy), which
    keeps exactly the terms linear in ``u_c``: ``P0' . d/dt(R e1 int rho u_c)`` (axial inertial load
    of the moving base), ``theta'^2 int rho x u_c`` (centrifugal stiffening), the same at the tip body,
    and ``g sin(theta) (int rho u_c + mt u_c(L))`` (gravity pre-stress).
    """
    n = ls.n
    psi = _psi_symbols(n)
    uc = foreshortening(ls.lam, psi)
    P0 = sp.Matrix([ls.X0, ls.Y0])
    Rm = rotation(ls.th)
    p = P0 + Rm * sp.Matrix([_X + uc, w])
    q, qd = ls.q, ls.qd
    v = p.jacobian(q) * sp.Matrix(qd)
    own = [*ls.lam, *ls.dlam]
    T_link = integrate_gs(truncate_order((v.T * v)[0, 0] / 2, own), ls, ph, psi)
    tip_subs = {
        _X: ls.L,
        **{ph[j]: ls.phiL[j] for j in range(n)},
        **{psi[j, k]: ls.PsiL[j, k] for j in range(n) for k in range(n)},
    }
    vt = v.subs(tip_subs)
    slope_rate = ls.dth + sum((ls.dphiL[j] * ls.dlam[j] for j in range(n)), sp.Integer(0))
    T = T_link + ls.mt * truncate_order((vt.T * vt)[0, 0] / 2, own) + ls.Jt * slope_rate**2 / 2 + ls.Ih * ls.dth**2 / 2
    lam = sp.Matrix(ls.lam)
    V_strain = (lam.T * ls.K * lam)[0, 0] / 2
    if gravity:
        Y = p[1]
        V_gravity = GRAVITY * (
            integrate_gs(truncate_order(Y, own), ls, ph, psi) + ls.mt * truncate_order(Y.subs(tip_subs), own)
        )
    else:
        V_gravity = sp.Integer(0)
    return sp.expand(T), V_strain, sp.expand(V_gravity)


def christoffel_matrix(M: sp.Matrix, q: Sequence[sp.Symbol], qd: Sequence[sp.Symbol]) -> sp.Matrix:
    """``C_ij = sum_k c_ijk qd_k``, ``c_ijk = (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) / 2``."""
    N = len(q)
    dM = [M.diff(qk) for qk in q]
    C = sp.zeros(N, N)
    for i in range(N):
        for j in range(N):
            s = sp.Integer(0)
            for k in range(N):
                c = dM[k][i, j] + dM[j][i, k] - dM[i][j, k]
                if c != 0:
                    s += c * qd[k]
            C[i, j] = reduce_trig(s / 2)
    return C


def lagrange_bias(T: sp.Expr, q, qd) -> sp.Matrix:
    """Velocity terms of Lagrange's equations: ``d/dt(dT/dqd) - dT/dq`` at zero acceleration."""
    p = sp.Matrix([sp.diff(T, v) for v in qd])
    h = p.jacobian(q) * sp.Matrix(qd) - sp.Matrix([sp.diff(T, c) for c in q])
    return h.applyfunc(sp.expand)


def sflmb(ls: LinkSymbols, gravity: bool = True) -> SFLMB:
    """Derive ``M_SM, C_SM, G_SM, K_SM`` (2-21 ... 2-28) of one link from its energies."""
    T, Vs, Vg = sflmb_energies(ls, gravity)
    T = reduce_trig(T)
    q, qd = ls.q, ls.qd
    M = sp.hessian(T, qd).applyfunc(reduce_trig)
    C = christoffel_matrix(M, q, qd)
    G = sp.Matrix([sp.expand(sp.diff(Vg, c)) for c in q])
    K = sp.hessian(Vs, q) if ls.n else sp.zeros(len(q), len(q))
    return SFLMB(ls, T, Vs, Vg, M, C, G, K)
