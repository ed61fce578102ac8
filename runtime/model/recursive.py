"""The recursive (articulated-body) forward dynamics of the flexible chain, on the numeric path.

The same model as ``NumericModel`` (the same one-link SFLMB terms ``M_i, C_i q_i' + G_i`` and the same
tip kinematics), solved for the accelerations without forming the chain's mass matrix: one forward
pass for the velocities and the link terms, one backward pass of articulated inertias (2 x 2, at each
joint's pin) and bias forces, one forward pass of accelerations.  O(r) in the number of links, each
link costing O((1 + n_i)^3).  docs/recursive.md derives it; ``templates/c/aba_chain.c`` is the same
recursion in C (the ``"recursive"`` assembly).

Per link ``i`` with coordinates ``w_i = [b_i; x_i]``, ``b_i`` its base (the pin, in the plane) and
``x_i = [th_i; lam_i]`` (its absolute angle and modal amplitudes):

    M_i w_i'' + h_i = [lam_i; Q_i] - E_i' lam_{i+1},    E_i = [I_2, J_i],
    b_{i+1}'' = E_i w_i'' + a_i,

``lam_i`` the pin force on link ``i``'s base, ``Q_i`` the known generalized forces on ``x_i`` (joint
torques, joint and modal damping, stiffness), ``J_i`` the tip Jacobian and ``a_i = J_i' x_i'``.  With
``lam_{i+1} = A_{i+1} b_{i+1}'' + beta_{i+1}`` (the outboard chain as an articulated 2 x 2 inertia)
the link's equations reduce to ``N_i w_i'' = c_i + [lam_i; 0]`` with ``N_i = M_i + E_i' A_{i+1} E_i``,
``c_i = [0; Q_i] - h_i - E_i' (A_{i+1} a_i + beta_{i+1})``, and eliminating ``x_i''`` gives
``A_i = N_bb - N_bx N_xx^-1 N_xb``, ``beta_i = N_bx N_xx^-1 c_x - c_b``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .numeric import INDEFINITE, ModelRangeError, NumericModel

__all__ = ["recursive_forward_dynamics", "recursive_inverse_dynamics"]


def _tip(ld, th, lam, dth, dlam):
    """Tip Jacobian ``J`` (N, 2, 1+n) in ``[th, lam]`` and ``a = J' [th', lam']`` (N, 2) of one link.

    The tip sits at ``R(th) [ax, delta]`` from the base, ``delta = phiL . lam`` and ``ax = L`` (with
    stiffening ``L - lam' PsiL lam / 2``); the same kinematics as ``NumericModel._complement``."""
    N, n = th.shape[0], ld.n
    c, s = np.cos(th), np.sin(th)
    delta, ddelta = lam @ ld.phiL, dlam @ ld.phiL
    ax = NumericModel._axial(ld, lam) * np.ones(N)
    axd = NumericModel._axial_rate(ld, lam, dlam) * np.ones(N)
    ux, uy = c * ax - s * delta, s * ax + c * delta  # the tip offset
    # d(ax)/d lam = -PsiL lam (stiffening), d(delta)/d lam = phiL
    dax = -(lam @ ld.PsiL) if ld.gs else np.zeros((N, n))
    J = np.empty((N, 2, 1 + n))
    J[:, 0, 0], J[:, 1, 0] = -uy, ux
    J[:, 0, 1:] = c[:, None] * dax - s[:, None] * ld.phiL
    J[:, 1, 1:] = s[:, None] * dax + c[:, None] * ld.phiL
    # a = d/dt(J) x': the offset's second derivative with x'' = 0
    axdd = -np.einsum("nj,jk,nk->n", dlam, ld.PsiL, dlam) if ld.gs else np.zeros(N)
    w2 = dth**2
    a = np.empty((N, 2))
    a[:, 0] = -w2 * ux - 2 * dth * (c * ddelta + s * axd) + c * axdd
    a[:, 1] = -w2 * uy - 2 * dth * (s * ddelta - c * axd) + s * axdd
    return J, a


def recursive_forward_dynamics(nm: NumericModel, q, qd, tau) -> np.ndarray:
    """``q''`` (N, nq) of the arm of ``nm`` for rows of ``q, qd`` (N, nq) and ``tau`` (N, r), by the
    articulated-body recursion (module docstring); the same answer as ``nm.forward_dynamics``.

    Raises ``ModelRangeError`` where a link's articulated block ``N_xx`` is not positive definite,
    which happens exactly where the chain's mass matrix is not (the recursion is a block
    factorization of it)."""
    if nm.linear:
        raise ValueError("the recursive forward dynamics is the nonlinear model's")
    q, qd, tau = np.atleast_2d(q), np.atleast_2d(qd), np.atleast_2d(tau)
    N, r = q.shape[0], nm.r
    z, zd = nm.to_ZD(q), nm.to_ZD(qd)
    th, lam = nm._split(z)
    dth, dlam = nm._split(zd)
    links = nm.links
    # known generalized forces on each link's [th, lam]: the torque of joint i turns link i against
    # the tangent at link i-1's tip (relative angle theta_i = th_i - th_{i-1} - dphiL_{i-1} . lam_{i-1}),
    # so do the joint damping cj_i theta_i' (theta_i' = qd[:, i]); the modal stiffness and damping
    Q = []
    for i, ld in enumerate(links):
        Qi = np.zeros((N, 1 + ld.n))
        if ld.n:
            Qi[:, 1:] = -(lam[i] @ ld.K) - ld.beta * (dlam[i] @ ld.K)
        Q.append(Qi)
    for i, ld in enumerate(links):
        t = tau[:, i] - ld.cj * qd[:, i]
        Q[i][:, 0] += t
        if i:
            Q[i - 1][:, 0] -= t
            Q[i - 1][:, 1:] -= t[:, None] * links[i - 1].dphiL
    # forward: each link's M_i, h_i (+ G_i), tip Jacobian and velocity-part acceleration
    terms: list[tuple[Any, Any, Any, Any]] = []  # M_i, h_i + G_i, and (but for the last link) J_i, a_i
    for i, ld in enumerate(links):
        Mi, hi, Gi = nm._link_terms(i, th[i], lam[i], dth[i], dlam[i])
        Ji, ai = _tip(ld, th[i], lam[i], dth[i], dlam[i]) if i + 1 < r else (None, None)
        terms.append((Mi, hi + Gi, Ji, ai))
    # backward: articulated inertia A (N, 2, 2) and bias beta (N, 2) at each base
    A, beta = np.zeros((N, 2, 2)), np.zeros((N, 2))
    solved: list[Any] = [None] * r
    for i in range(r - 1, -1, -1):
        Mi, hi, Ji, ai = terms[i]
        Nbb, Nbx, Nxx = Mi[:, :2, :2].copy(), Mi[:, :2, 2:].copy(), Mi[:, 2:, 2:].copy()
        cb, cx = -hi[:, :2].copy(), Q[i] - hi[:, 2:]
        if Ji is not None:  # the outboard chain, seen at this link's tip
            AJ = A @ Ji
            w = np.einsum("nij,nj->ni", A, ai) + beta
            Nbb += A
            Nbx += AJ
            Nxx += np.einsum("nki,nkj->nij", Ji, AJ)
            cb -= w
            cx -= np.einsum("nki,nk->ni", Ji, w)
        try:
            Lc = np.linalg.cholesky(Nxx)
        except np.linalg.LinAlgError:
            raise ModelRangeError(INDEFINITE) from None
        rhs = np.concatenate([np.swapaxes(Nbx, 1, 2), cx[:, :, None]], axis=2)  # [N_xb, c_x]
        Y = np.linalg.solve(np.swapaxes(Lc, 1, 2), np.linalg.solve(Lc, rhs))  # N_xx^-1 [N_xb, c_x]
        solved[i] = Y
        A = Nbb - Nbx @ Y[:, :, :2]
        beta = np.einsum("nij,nj->ni", Nbx, Y[:, :, 2]) - cb
    # forward: accelerations, the first base fixed
    bdd = np.zeros((N, 2))
    zdd = np.empty_like(z)
    for i, ld in enumerate(links):
        Y = solved[i]
        xdd = Y[:, :, 2] - np.einsum("nij,nj->ni", Y[:, :, :2], bdd)
        zdd[:, nm.zd_th[i]] = xdd[:, 0]
        zdd[:, nm.zd_lam[i]] = xdd[:, 1:]
        if i + 1 < r:
            Ji, ai = terms[i][2], terms[i][3]
            bdd = bdd + np.einsum("nij,nj->ni", Ji, xdd) + ai
    # relative coordinates: theta_i'' = th_i'' - th_{i-1}'' - dphiL_{i-1} . lam_{i-1}''
    qdd = np.empty_like(q)
    for i, ld in enumerate(links):
        qdd[:, i] = zdd[:, nm.zd_th[i]]
        if i:
            qdd[:, i] -= zdd[:, nm.zd_th[i - 1]] + zdd[:, nm.zd_lam[i - 1]] @ links[i - 1].dphiL
        qdd[:, nm.q_lam[i]] = zdd[:, nm.zd_lam[i]]
    return qdd


def recursive_inverse_dynamics(nm: NumericModel, q, qd, qdd) -> np.ndarray:
    """``M(q) q'' + F(q, q')`` (N, nq) for rows of ``q, qd, qdd`` (N, nq), by the recursive Newton-Euler
    sweeps over the links (docs/recursive.md): the generalized forces the motion needs, in the relative
    coordinates (velocity terms, gravity and damping in ``F``; the stiffness ``K q`` left out, as in
    ``nm.terms``).  For a motion of the arm, ``B u = M q'' + F + K q``: the first r entries plus the
    stiffness give the joint torques, the modal entries what the modes' own equations need.

    O(r): a forward pass of the link terms and of the pins' accelerations (all known, no solve), a
    backward pass of the pin forces ``f_i = (M_i w_i'' + h_i)_b + f_{i+1}`` and the generalized forces on
    each link's ``[th_i, lam_i]``, ``(M_i w_i'' + h_i)_x + J_i' f_{i+1}``, then the map to the relative
    coordinates (``P'``, the same map as ``nm.terms``) and the damping, which acts on them."""
    if nm.linear:
        raise ValueError("the recursive inverse dynamics is the nonlinear model's")
    q, qd, qdd = np.atleast_2d(q), np.atleast_2d(qd), np.atleast_2d(qdd)
    N, r = q.shape[0], nm.r
    z, zd, zdd = nm.to_ZD(q), nm.to_ZD(qd), nm.to_ZD(qdd)  # z = P q: the rates and accelerations too
    th, lam = nm._split(z)
    dth, dlam = nm._split(zd)
    ddth, ddlam = nm._split(zdd)
    links = nm.links
    # forward: the link terms and each link's w_i'' = [b_i''; th_i''; lam_i''] from the base's b_i''
    g, Js = [], []
    bdd = np.zeros((N, 2))
    for i, ld in enumerate(links):
        Mi, hi, Gi = nm._link_terms(i, th[i], lam[i], dth[i], dlam[i])
        xdd = np.concatenate([ddth[i][:, None], ddlam[i]], axis=1)
        w = np.concatenate([bdd, xdd], axis=1)
        g.append(np.einsum("nij,nj->ni", Mi, w) + hi + Gi)
        if i + 1 < r:
            Ji, ai = _tip(ld, th[i], lam[i], dth[i], dlam[i])
            Js.append(Ji)
            bdd = bdd + np.einsum("nij,nj->ni", Ji, xdd) + ai
    # backward: the pin forces and the generalized forces on each link's [th_i, lam_i] (absolute)
    Qz = np.empty_like(z)
    f = np.zeros((N, 2))
    for i in range(r - 1, -1, -1):
        Qx = g[i][:, 2:].copy()
        if i + 1 < r:
            Qx += np.einsum("nki,nk->ni", Js[i], f)
        f = g[i][:, :2] + f
        Qz[:, nm.zd_th[i]] = Qx[:, 0]
        Qz[:, nm.zd_lam[i]] = Qx[:, 1:]
    # relative coordinates: forces map with P' (F = F^ P); the damping acts on the relative rates
    out = Qz @ nm.P
    for i, ld in enumerate(links):
        out[:, i] += ld.cj * qd[:, i]
        if ld.n and ld.beta:
            out[:, nm.q_lam[i]] += ld.beta * qd[:, nm.q_lam[i]] @ ld.K
    return out
