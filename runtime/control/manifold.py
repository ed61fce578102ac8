"""Integral-manifold controller terms (thesis 6-5 ... 6-38), derived symbolically.

The derivation works on the CasADi SX graph of a generated model (``generated/<m>/<m>_casadi.py``,
the same CSE'd expressions as the C), by algorithmic differentiation, which is exact:

- the ``eps`` expansions: ``(g)_2 / 2`` for ``g in {M, F}`` is the directional derivative of ``g``
  along ``(Lambda, Lambda') = (h10, h10')`` at ``Lambda = Lambda' = 0`` (the manifold
  ``Lambda = eps^2 z1``, ``Lambda' = eps z2`` with ``z1 = h10``, ``z2 = eps h21``, ``h21 = h10'``);
  ``(J)_2 = -(M)_0^-1 (M)_2 (M)_0^-1`` (6-31);
- the total time derivatives of ``h10`` along the rigid-manifold error dynamics
  ``e'' = -K_D e' - K_P e`` (so ``theta'' = a``), which bring in ``r_d'''`` and ``r_d''''``;
- ``tau0``, ``tau2``, ``V``, ``d``, ``h12`` (6-15e, 6-19 ... 6-21c) and ``A_z``, ``B_z`` (6-32 ... 6-38).

Why CasADi rather than sympy here: ``h10''`` of a two-link arm differentiates the model twice more;
on the SX graph that costs a few thousand nodes and no simplification, and the same graph gives the
``casadi.Function`` (for optimization) and, through ``casadi.CodeGenerator``, the C of the closed
loop. The numeric twin in ``runtime/verify/imc_numpy.py`` evaluates the same formulas with numpy and
finite differences, and the tests compare the two.
"""

from __future__ import annotations

__all__ = ["controller_terms", "linearized_model"]


def linearized_model(fns: dict, nq: int):
    """``M(q), F(q, qd)`` of the linear model: ``M`` at ``q = 0``, ``F`` its
    Jacobian in ``qd`` at rest times ``qd`` (the damping); same call signatures as the nonlinear."""
    import casadi as ca

    q, qd, p = ca.SX.sym("q", nq), ca.SX.sym("qd", nq), ca.SX.sym("p", fns["mass_matrix"].size1_in(2))
    z = ca.SX.zeros(nq)
    M0 = fns["mass_matrix"](z, z, p)
    D = ca.jacobian(fns["bias"](z, qd, p), qd)
    D = ca.substitute(D, qd, z)
    return (ca.Function("M_lin", [q, qd, p], [M0]), ca.Function("F_lin", [q, qd, p], [D @ qd]))


def controller_terms(
    fns: dict,
    r: int,
    nq: int,
    linear: bool = False,
    invariant_first_angle: bool = False,
    spd: bool = True,
    fused: bool = True,
):
    """``casadi.Function`` ``imc_terms(theta, dtheta, Lambda, rd[r x 5], p, KP[r], KD[r], mu)``.

    Outputs (one per name in ``OUTPUTS``): ``tau0, tau2, h10, h10d, h10dd, h12, V, d, Ft2, r_manifold,
    Az, Bz``; ``rd`` holds ``r_d, r_d', ..., r_d''''`` as columns. ``linear``: the controller's model
    is the linear one (``M`` constant, ``F`` = damping). ``invariant_first_angle``: the arm has no
    gravity, so ``M`` and ``F`` do not depend on the first joint angle (a rotation of the whole arm about
    its base): they are evaluated at ``theta_1 = 0``, which is exact and drops the first angle's
    trigonometry (and its derivatives, which vanish) from the graph. ``spd``: ``(M)_0^-1`` by an LDL^T
    factorization (``loopgraph.spd_inverse``) rather than ``casadi.inv``'s general form. ``fused``:
    each total time derivative and each ``eps`` expansion is one directional derivative along the
    whole seed (one forward sweep of the graph, ``jtimes`` of the stacked arguments) instead of a sum
    of one sweep per argument; the same derivative, with one tangent per node instead of several.
    """
    import casadi as ca

    from .loopgraph import spd_inverse

    SX = ca.SX
    nL = nq - r
    if nL < 1:
        raise ValueError("the integral-manifold controller needs at least one flexible mode")
    np_ = fns["mass_matrix"].size1_in(2)
    th, dth = SX.sym("theta", r), SX.sym("dtheta", r)
    lam_meas = SX.sym("Lambda", nL)
    lam, dlam = SX.sym("lam", nL), SX.sym("dlam", nL)
    rd = SX.sym("rd", r, 5)
    p = SX.sym("p", np_)
    KP, KD = SX.sym("KP", r), SX.sym("KD", r)
    mu = SX.sym("mu")
    eps2 = 1 / mu
    if linear:
        Mf, Ff = linearized_model(fns, nq)
    else:
        Mf, Ff = fns["mass_matrix"], fns["bias"]
    q = ca.vertcat(th, lam)
    qd = ca.vertcat(dth, dlam)
    qm = ca.vertcat(0, *[th[i] for i in range(1, r)], lam) if invariant_first_angle else q
    M = Mf(qm, qd, p)
    F = Ff(qm, qd, p)
    zero = SX.zeros(nL)
    at0 = lambda ex: ca.substitute(ca.substitute(ex, lam, zero), dlam, zero)
    M0, F0 = at0(M), at0(F)
    K = fns["stiffness"](SX.zeros(nq), SX.zeros(nq), p)
    KLL = K[r:, r:]
    Mtt0, MtL0 = M0[:r, :r], M0[:r, r:]
    Ft0, FL0 = F0[:r], F0[r:]
    e, de = th - rd[:, 0], dth - rd[:, 1]
    a = rd[:, 2] - KD * de - KP * e
    h10 = -mu * ca.solve(KLL, MtL0.T @ a + FL0)

    # total time derivative along the rigid-manifold flow: theta' = dtheta, dtheta' = a, rd_k' = rd_{k+1}
    def ddt(ex):
        if fused:
            return ca.jtimes(ex, ca.vertcat(th, dth, ca.vec(rd[:, :4])), ca.vertcat(dth, a, ca.vec(rd[:, 1:])))
        out = ca.jtimes(ex, th, dth) + ca.jtimes(ex, dth, a)
        for k in range(4):
            out += ca.jtimes(ex, rd[:, k], rd[:, k + 1])
        return out

    h10d = ddt(h10)
    h10dd = ddt(h10d)

    # eps expansions on the manifold: (g)_2 / 2 = dg/dLambda h10 + dg/dLambda' h10'
    def half2(ex):
        if fused:
            return at0(ca.jtimes(ex, ca.vertcat(lam, dlam), ca.vertcat(h10, h10d)))
        return at0(ca.jtimes(ex, lam, h10) + ca.jtimes(ex, dlam, h10d))

    M2 = 2 * ca.reshape(half2(ca.vec(M)), nq, nq)
    F2h = half2(F)
    Ft2h, FL2h = F2h[:r], F2h[r:]
    J0 = spd_inverse(ca, M0) if spd else ca.inv(M0)  # M0 is symmetric positive definite
    JtL0, JLL0 = J0[:r, r:], J0[r:, r:]
    tau0 = Mtt0 @ a + Ft0
    W = at0(ca.jacobian(fns["chord"](ca.vertcat(th, lam), SX.zeros(nq), p), lam))
    V = -(W @ h10dd + KD * (W @ h10d) + KP * (W @ h10))
    # (6-21c) and (6-15e) simplified with the identities (6-4): with P = [I, -G], P J0 = [Mtt0^-1, 0],
    # and J0 [tau0 - Ft0; -(FL0 + KLL h10 / mu)] = [a; 0] (the definition of h10), so
    #   d   = -Mtt0^-1 (M2)_tt a / 2
    #   h12 = -mu KLL^-1 (MLL0 h10'' + MtL0' V + (F_L)_2 / 2 + (M2)_Lt a / 2)
    # exactly; the literal forms lose digits to cancellation when M is ill-conditioned. The tests
    # compare these with the literal formulas evaluated numerically (runtime/verify/imc_numpy.py).
    M2tt, M2Lt = M2[:r, :r], M2[r:, :r]
    d = -ca.solve(Mtt0, M2tt @ a) / 2
    tau2 = Mtt0 @ V + M2tt @ a / 2 + MtL0 @ h10dd + Ft2h
    MLL0 = M0[r:, r:]
    h12 = -mu * ca.solve(KLL, MLL0 @ h10dd + MtL0.T @ V + FL2h + M2Lt @ a / 2)
    r_man = th + eps2 * (W @ h10)
    Az = ca.vertcat(ca.horzcat(SX.zeros(nL, nL), SX.eye(nL)), ca.horzcat(-JLL0 @ KLL / mu, SX.zeros(nL, nL)))
    Bz = ca.vertcat(SX.zeros(nL, r), JtL0.T)
    outs = {
        "tau0": tau0,
        "tau2": tau2,
        "h10": h10,
        "h10d": h10d,
        "h10dd": h10dd,
        "h12": h12,
        "V": V,
        "d": d,
        "Ft2": 2 * Ft2h,
        "r_manifold": r_man,
        "Az": Az,
        "Bz": Bz,
        "W": W,
        "Mtt0": Mtt0,
        "MtL0": MtL0,
        "M2": M2,
        "J0": J0,
    }
    outs = {k: at0(v) for k, v in outs.items()}  # no dependence on the internal lam/dlam symbols left
    names = list(outs)
    f = ca.Function(
        "imc_terms",
        [th, dth, lam_meas, rd, p, KP, KD, mu],
        [outs[k] for k in names],
        ["theta", "dtheta", "Lambda", "rd", "p", "KP", "KD", "mu"],
        names,
    )
    return f
