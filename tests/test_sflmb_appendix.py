"""The derived SFLMB matrices for n = 2 equal thesis Appendices 2.I-2.III entry by entry.

The appendices are OCR'd; below is our clean reading of every printed matrix, in the thesis's own
decomposition: ``M_l = sum (M_l)_1..5``, ``C_l = sum (C_l)_1..5`` for the link, the tip mass's
translational terms by the substitution ``rho -> mt delta(x - L)`` (2-14 ... 2-16), the tip's
rotational terms (Appendix 2.II), ``G_l`` and ``(K_l)_s`` (Appendix 2.III).  Integral names follow
codegen/symbols.py: ``m, S (= int rho x), I (= int rho x^2), a_j (= Phi_j0), b_j, Phi_jk, K_jk``.
The hub inertia ``Ih`` is not part of the SFLMB appendices (Remark 2.3 adds it to the theta entry).
"""
import pytest
import sympy as sp

from flexlink.codegen.sflmb import sflmb
from flexlink.codegen.symbols import link_symbols
from flexlink.codegen.trig import is_zero


def appendix_link(m, S, I, a, b, Phi, lam, dlam, th, dth):
    """Appendix 2.I: (M_l)_1..5 and (C_l)_1..5 for q = [X0, Y0, th, lam1, lam2]."""
    c, s = sp.cos(th), sp.sin(th)
    Z = lambda: sp.zeros(5, 5)
    M1 = Z(); M1[0, 0] = M1[1, 1] = m
    M2 = Z(); M2[2, 2] = I
    M2[2, 3] = M2[3, 2] = b[0]; M2[2, 4] = M2[4, 2] = b[1]
    M2[3, 3] = Phi[0][0]; M2[3, 4] = M2[4, 3] = Phi[0][1]; M2[4, 4] = Phi[1][1]
    M3 = Z()
    M3[2, 2] = lam[0] * (lam[0] * Phi[0][0] + lam[1] * Phi[0][1]) + lam[1] * (lam[0] * Phi[1][0] + lam[1] * Phi[1][1])
    C3 = Z()
    C3[2, 2] = dlam[0] * (lam[0] * Phi[0][0] + lam[1] * Phi[0][1]) + dlam[1] * (lam[0] * Phi[1][0] + lam[1] * Phi[1][1])
    C3[2, 3] = dth * (lam[0] * Phi[0][0] + lam[1] * Phi[0][1])
    C3[2, 4] = dth * (lam[0] * Phi[0][1] + lam[1] * Phi[1][1])
    C3[3, 2] = -dth * (lam[0] * Phi[0][0] + lam[1] * Phi[0][1])
    C3[4, 2] = -dth * (lam[0] * Phi[0][1] + lam[1] * Phi[1][1])
    wa = lam[0] * a[0] + lam[1] * a[1]
    dwa = dlam[0] * a[0] + dlam[1] * a[1]
    M4 = Z()
    M4[0, 2] = M4[2, 0] = -wa * c
    M4[1, 2] = M4[2, 1] = -wa * s
    C4 = Z()
    C4[0, 2] = dth * wa * s; C4[0, 3] = -dth * c * a[0]; C4[0, 4] = -dth * c * a[1]
    C4[1, 2] = -dth * wa * c; C4[1, 3] = -dth * s * a[0]; C4[1, 4] = -dth * s * a[1]
    C4[2, 0] = -dwa * c; C4[2, 1] = -dwa * s
    C4[3, 0] = dth * c * a[0]; C4[3, 1] = dth * s * a[0]
    C4[4, 0] = dth * c * a[1]; C4[4, 1] = dth * s * a[1]
    M5 = Z()
    M5[0, 2] = M5[2, 0] = -S * s; M5[0, 3] = M5[3, 0] = -a[0] * s; M5[0, 4] = M5[4, 0] = -a[1] * s
    M5[1, 2] = M5[2, 1] = S * c; M5[1, 3] = M5[3, 1] = a[0] * c; M5[1, 4] = M5[4, 1] = a[1] * c
    C5 = Z()
    C5[0, 2] = -(dth * S + dwa) * c
    C5[1, 2] = -(dth * S + dwa) * s
    C5[2, 0] = dwa * c; C5[2, 1] = dwa * s
    C5[3, 0] = -dth * a[0] * c; C5[3, 1] = -dth * a[0] * s
    C5[4, 0] = -dth * a[1] * c; C5[4, 1] = -dth * a[1] * s
    return M1 + M2 + M3 + M4 + M5, C3 + C4 + C5


def appendix_gravity(g, m, S, a, lam, th):
    """Appendix 2.III: G_l."""
    c, s = sp.cos(th), sp.sin(th)
    return sp.Matrix([0, m * g, g * S * c - g * (lam[0] * a[0] + lam[1] * a[1]) * s, g * a[0] * c, g * a[1] * c])


def test_sflmb_n2_matches_appendices():
    ls = link_symbols(1, 2)
    blk = sflmb(ls, gravity=True)
    assert _mismatches(blk, ls, *_appendix_matrices(ls)) == []


def _appendix_matrices(ls):
    """The appendices' M, C, G, K of one link with n = 2: the link (Appendix 2.I), the tip mass's
    translation by the substitution rho -> mt delta(x - L) in the same expressions (2-14 ... 2-16),
    the tip's rotation with the tip slopes (Appendix 2.II), the hub (Remark 2.3), G and K (2.III)."""
    lam, dlam, th, dth = ls.lam, ls.dlam, ls.th, ls.dth
    Phi = [[ls.Phi[0, 0], ls.Phi[0, 1]], [ls.Phi[1, 0], ls.Phi[1, 1]]]
    Ml, Cl = appendix_link(ls.m, ls.S, ls.I, ls.a, ls.b, Phi, lam, dlam, th, dth)
    mt, L, pL = ls.mt, ls.L, ls.phiL
    Mt, Ct = appendix_link(mt, mt * L, mt * L**2, [mt * pL[0], mt * pL[1]], [mt * L * pL[0], mt * L * pL[1]],
                           [[mt * pL[j] * pL[k] for k in range(2)] for j in range(2)], lam, dlam, th, dth)
    Jt, d = ls.Jt, ls.dphiL
    Mr = sp.zeros(5, 5)
    Mr[2, 2] = Jt
    Mr[2, 3] = Mr[3, 2] = Jt * d[0]; Mr[2, 4] = Mr[4, 2] = Jt * d[1]
    Mr[3, 3] = Jt * d[0] ** 2; Mr[3, 4] = Mr[4, 3] = Jt * d[0] * d[1]; Mr[4, 4] = Jt * d[1] ** 2
    Mh = sp.zeros(5, 5)
    Mh[2, 2] = ls.Ih
    from flexlink.codegen.symbols import GRAVITY as g
    G_app = appendix_gravity(g, ls.m, ls.S, ls.a, lam, th) + appendix_gravity(
        g, mt, mt * L, [mt * pL[0], mt * pL[1]], lam, th)
    K_app = sp.zeros(5, 5)
    K_app[3, 3] = ls.K[0, 0]; K_app[3, 4] = K_app[4, 3] = ls.K[0, 1]; K_app[4, 4] = ls.K[1, 1]
    return Ml + Mt + Mr + Mh, Cl + Ct, G_app, K_app


def _mismatches(blk, ls, M_app, C_app, G_app, K_app):
    """The entries where the derivation and the appendix reading differ (an empty list: they agree)."""
    bad = []
    for i in range(5):
        for j in range(5):
            if not is_zero(blk.M[i, j] - M_app[i, j]):
                bad.append(f"M[{i},{j}]")
            if not is_zero(blk.K[i, j] - K_app[i, j]):
                bad.append(f"K[{i},{j}]")
        if not is_zero(blk.G[i] - G_app[i]):
            bad.append(f"G[{i}]")
    # The thesis's C is not the Christoffel one entry by entry (both are valid factorizations);
    # the Coriolis/centrifugal vector C q' must agree exactly, and so must the Christoffel matrix
    # on every entry the appendix's decomposition shares with it (the lam-theta block).
    qd = sp.Matrix(ls.qd)
    if not is_zero(blk.C * qd - C_app * qd):
        bad.append("C q'")
    for i in range(2, 5):
        for j in range(2, 5):
            if not is_zero(blk.C[i, j] - C_app[i, j]):
                bad.append(f"C[{i},{j}]")
    return bad


@pytest.mark.parametrize("slip", ["tip slope term", "Coriolis sign", "gravity coupling"])
def test_appendix_comparison_catches_a_one_term_slip(slip):
    """The comparison above is not vacuous: one plausible slip in the reading (a dropped tip-slope
    term, a flipped Coriolis sign, a dropped gravity coupling) is reported at the entry it touches."""
    ls = link_symbols(1, 2)
    blk = sflmb(ls, gravity=True)
    M_app, C_app, G_app, K_app = _appendix_matrices(ls)
    assert _mismatches(blk, ls, M_app, C_app, G_app, K_app) == []
    if slip == "tip slope term":
        M_app[2, 4] -= ls.Jt * ls.dphiL[1]
        expect = "M[2,4]"
    elif slip == "Coriolis sign":
        C_app[3, 2] = -C_app[3, 2]
        expect = "C[3,2]"
    else:
        G_app[3] = 0
        expect = "G[3]"
    assert expect in _mismatches(blk, ls, M_app, C_app, G_app, K_app)


def test_tip_mass_is_the_delta_substitution():
    """T(m, S, I, a, b, Phi; mt) = T(m + mt, S + mt L, ...; 0): the tip mass is rho -> rho + mt delta."""
    ls = link_symbols(1, 3)
    blk = sflmb(ls, gravity=True)
    mt, L, pL = ls.mt, ls.L, ls.phiL
    sub = {ls.m: ls.m + mt, ls.S: ls.S + mt * L, ls.I: ls.I + mt * L**2}
    for j in range(3):
        sub[ls.a[j]] = ls.a[j] + mt * pL[j]
        sub[ls.b[j]] = ls.b[j] + mt * L * pL[j]
        for k in range(3):
            sub[ls.Phi[j, k]] = ls.Phi[j, k] + mt * pL[j] * pL[k]
    folded = blk.M.subs(mt, 0).xreplace(sub)
    assert is_zero(folded - blk.M)
