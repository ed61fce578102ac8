"""The numeric path: SFLMB matrices evaluated numerically, assembled with a numeric NOC.

An independent, vectorized numpy implementation of the model (hand-derived closed forms of one
link on a moving base, then ``M^ = sum_i T_i' M_i T_i`` with the natural orthogonal
complement ``T`` evaluated at each state).  Every function takes a batch of states with shape
``(N, nq)`` (or a single ``(nq,)`` state) and loops only over the links.

It is the reference the symbolic/generated model is checked against and the benchmark baseline.
Closed forms of one link (``w = lam . phi``, integrals include the tip mass):

    M[0:2,0:2] = m I,   M[0:2,th] = R [-wbar, S],   M[0:2,lam_j] = a_j R [0, 1]
    M[th,th] = I + lam' Phi lam + Jt + Ih,   M[th,lam] = b + Jt phi'(L),   M[lam,lam] = Phi + Jt phi'(L) phi'(L)'
    C q' = [R [-S th'^2 - 2 th' wbar', -wbar th'^2],  2 th' lam' Phi lam',  -th'^2 Phi lam]
    G = g [0, m, S cos th - wbar sin th, a cos th]

With geometric stiffening (the foreshortening terms; ``A = Dg + mt PsiL``, ``B = Eg + mt L PsiL``,
``Ua = -lam' A lam / 2``, ``Ub = -lam' B lam / 2``, ``Ua' = -lam' A lam'``; hand-derived from
``T += P0' . d/dt(R e1 Ua) + th'^2 Ub`` and ``V += g sin(th) Ua``):

    M[0:2,th] += R [0, Ua],   M[0:2,lam] += R [1, 0] (-A lam)',   M[th,th] += 2 Ub
    C q' += [R [-th'^2 Ua - lam'' A lam', 2 th' Ua'],  -2 th' lam' B lam',  th'^2 B lam]
    G += g [0, 0, cos th Ua, -sin th A lam]

and the next link's base moves with the tip's foreshortening ``u_c(L) = -lam' PsiL lam / 2``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from .arm import Arm

__all__ = ["INDEFINITE", "ModelRangeError", "NumericModel", "numeric_model", "rayleigh_factors", "rigid_end_effector"]

# what the C runtime says of the same failure (runtime/backends/compiled.py, status 2)
INDEFINITE = "the mass matrix became indefinite: the state left the range the model resolves"


class ModelRangeError(FloatingPointError):
    """The state left the range the model resolves (``what``); the integrator that met it sets
    ``t_fail``, and the run reports it like the C path's blow-ups (``stability.blowup_message``)."""

    def __init__(self, what: str, t_fail: float | None = None):
        super().__init__(what)
        self.what, self.t_fail = what, t_fail


@dataclass
class _LinkData:
    n: int
    L: float
    m: float
    S: float
    I: float
    a: np.ndarray
    b: np.ndarray
    Phi: np.ndarray
    K: np.ndarray
    phiL: np.ndarray
    dphiL: np.ndarray
    Jt: float
    Ih: float
    cj: float
    beta: float
    gs: bool = False
    # (n, n), set where gs (the geometric-stiffening terms); empty and never read otherwise
    A: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))  # Dg + mt PsiL (axial: moving base, gravity)
    Bc: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))  # Eg + mt L PsiL (centrifugal)
    PsiL: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))


def rigid_end_effector(lengths: Sequence[float] | np.ndarray, angles: ArrayLike) -> np.ndarray:
    """End effector (N, 2) of a rigid planar chain with link ``lengths`` at relative joint ``angles`` (N, r)."""
    psi = np.cumsum(np.atleast_2d(angles), axis=1)
    L = np.asarray(lengths, float)
    return np.stack([np.cos(psi) @ L, np.sin(psi) @ L], axis=1)


class NumericModel:
    """Dynamics of an ``Arm`` in relative coordinates ``q = [theta; Lambda]`` (and in ``Z_D``)."""

    def __init__(self, arm: Arm):
        self.arm = arm
        self.r = arm.r
        self.modes = arm.modes
        self.nq = arm.nq
        self.g = float(arm.gravity)
        self.linear = arm.model == "linear"
        self.links: list[_LinkData] = []
        for i, lk in enumerate(arm.links):
            mi = arm.integrals(i)
            mt, L = lk.tip_mass, lk.length
            self.links.append(
                _LinkData(
                    n=mi.n,
                    L=L,
                    m=mi.m + mt,
                    S=mi.S + mt * L,
                    I=mi.I + mt * L * L,
                    a=mi.a + mt * mi.phiL,
                    b=mi.b + mt * L * mi.phiL,
                    Phi=mi.Phi + mt * np.outer(mi.phiL, mi.phiL),
                    K=mi.K,
                    phiL=mi.phiL,
                    dphiL=mi.dphiL,
                    Jt=lk.tip_inertia,
                    Ih=arm.hub(i),
                    cj=lk.joint_damping,
                    beta=0.0,
                )
            )
            gsi = arm.gs_integrals(i) if hasattr(arm, "gs_integrals") else None
            if gsi is not None:
                Dg, Eg, PsiL = gsi
                ld = self.links[-1]
                ld.gs, ld.PsiL = True, PsiL
                ld.A, ld.Bc = Dg + mt * PsiL, Eg + mt * L * PsiL
        # index bookkeeping: Z_D = [th_1, lam_1, th_2, lam_2, ...]; q = [theta_rel (r); Lambda]
        self.zd_th = []
        self.zd_lam = []
        off = 0
        for ld in self.links:
            self.zd_th.append(off)
            self.zd_lam.append(np.arange(off + 1, off + 1 + ld.n))
            off += 1 + ld.n
        self.q_lam = []
        off = self.r
        for ld in self.links:
            self.q_lam.append(np.arange(off, off + ld.n))
            off += ld.n
        self.P = self._relative_map()
        self.Pinv = np.linalg.inv(self.P)
        self.Kq = self.P.T @ self._K_D() @ self.P
        self.B = np.vstack([np.eye(self.r), np.zeros((self.nq - self.r, self.r))])
        self.damped = any(ld.cj for ld in self.links)  # the mass matrix below needs no damping
        for ld, beta in zip(self.links, self._rayleigh_factors()):
            ld.beta = beta
        self.damped = any(ld.cj or (ld.n and ld.beta) for ld in self.links)

    def _rayleigh_factors(self) -> list[float]:
        """``beta_i = 2 zeta_i / omega_1`` (3-9), the Rayleigh factor of each link's modal damping.

        ``omega_1`` is the arm's first flexible frequency with the joints free, ``eig((J_LL)_0 K_LL)``
        at the stretched-out configuration (the mass matrix does not depend on the damping, so it is
        computed here, where the matrices are).  With it, thesis Chapter 3 Example 2's zeros come out
        within 1% (77.3, -71.7, -1.34 +- 52.3i against 77.58, -72.17, -1.31 +- 52.20i); with the
        clamped link's first frequency instead, they are 104, -53, -12.6 +- 50.8i.
        """
        zetas = [lk.damping_ratio if lk.modes else 0.0 for lk in self.arm.links]
        if not any(zetas):
            return [0.0] * self.r
        L = np.arange(self.r, self.nq)
        J = np.linalg.inv(self.mass_matrix(np.zeros(self.nq))[0])
        w2 = np.sort(np.real(np.linalg.eigvals(J[np.ix_(L, L)] @ self.Kq[np.ix_(L, L)])))
        omega1 = float(np.sqrt(abs(w2[0])))
        return [2.0 * z / omega1 for z in zetas]

    # ------------------------------------------------------------------ coordinates
    def _relative_map(self) -> np.ndarray:
        """Constant ``P`` with ``Z_D = P q``."""
        P = np.zeros((self.nq, self.nq))
        for i, ld in enumerate(self.links):
            zi = self.zd_th[i]
            P[zi, : i + 1] = 1.0
            for k in range(i):
                P[zi, self.q_lam[k]] = self.links[k].dphiL
            P[self.zd_lam[i], self.q_lam[i]] = 1.0
        return P

    def _K_D(self):
        K = np.zeros((self.nq, self.nq))
        for i, ld in enumerate(self.links):
            K[np.ix_(self.zd_lam[i], self.zd_lam[i])] = ld.K
        return K

    def to_ZD(self, q: np.ndarray) -> np.ndarray:
        return q @ self.P.T

    # ------------------------------------------------------------------ one link
    def _link_terms(self, i, th, lam, dth, dlam):
        """M_i (N, 3+n, 3+n), C_i q_i' (N, 3+n), G_i (N, 3+n) of link ``i``."""
        ld = self.links[i]
        N, n = th.shape[0], ld.n
        c, s = np.cos(th), np.sin(th)
        wb = lam @ ld.a
        wbd = dlam @ ld.a
        Plam = lam @ ld.Phi
        M = np.zeros((N, 3 + n, 3 + n))
        M[:, 0, 0] = M[:, 1, 1] = ld.m
        M[:, 0, 2] = M[:, 2, 0] = -ld.S * s - wb * c
        M[:, 1, 2] = M[:, 2, 1] = ld.S * c - wb * s
        M[:, 0, 3:] = M[:, 3:, 0] = -s[:, None] * ld.a
        M[:, 1, 3:] = M[:, 3:, 1] = c[:, None] * ld.a
        M[:, 2, 2] = ld.I + np.einsum("nj,nj->n", Plam, lam) + ld.Jt + ld.Ih
        M[:, 2, 3:] = M[:, 3:, 2] = ld.b + ld.Jt * ld.dphiL
        M[:, 3:, 3:] = ld.Phi + ld.Jt * np.outer(ld.dphiL, ld.dphiL)
        if self.linear:
            # the linear single link keeps M at lam = 0 and drops the velocity terms
            M[:, 2, 2] = ld.I + ld.Jt + ld.Ih
            h = np.zeros((N, 3 + n))
        else:
            h = np.empty((N, 3 + n))
            u = -ld.S * dth**2 - 2.0 * dth * wbd
            v = -wb * dth**2
            h[:, 0] = c * u - s * v
            h[:, 1] = s * u + c * v
            h[:, 2] = 2.0 * dth * np.einsum("nj,nj->n", Plam, dlam)
            h[:, 3:] = -(dth**2)[:, None] * Plam
        G = np.zeros((N, 3 + n))
        if self.g:
            G[:, 1] = self.g * ld.m
            G[:, 2] = self.g * (ld.S * c - wb * s)
            G[:, 3:] = self.g * c[:, None] * ld.a
        if ld.gs:
            self._gs_terms(ld, c, s, lam, dth, dlam, M, h, G)
        return M, h, G

    def _gs_terms(self, ld, c, s, lam, dth, dlam, M, h, G):
        """Geometric-stiffening additions to one link's ``M, C q', G`` (module docstring)."""
        Al, Bl = lam @ ld.A, lam @ ld.Bc
        Ua = -0.5 * np.einsum("nj,nj->n", Al, lam)
        Ub = -0.5 * np.einsum("nj,nj->n", Bl, lam)
        Uad = -np.einsum("nj,nj->n", Al, dlam)
        M[:, 0, 2] += -s * Ua
        M[:, 2, 0] += -s * Ua
        M[:, 1, 2] += c * Ua
        M[:, 2, 1] += c * Ua
        M[:, 0, 3:] += -c[:, None] * Al
        M[:, 3:, 0] += -c[:, None] * Al
        M[:, 1, 3:] += -s[:, None] * Al
        M[:, 3:, 1] += -s[:, None] * Al
        M[:, 2, 2] += 2.0 * Ub
        ax = -(dth**2) * Ua - np.einsum("nj,jk,nk->n", dlam, ld.A, dlam)
        tr = 2.0 * dth * Uad
        h[:, 0] += c * ax - s * tr
        h[:, 1] += s * ax + c * tr
        h[:, 2] += -2.0 * dth * np.einsum("nj,nj->n", Bl, dlam)
        h[:, 3:] += (dth**2)[:, None] * Bl
        if self.g:
            G[:, 2] += self.g * c * Ua
            G[:, 3:] += -self.g * s[:, None] * Al

    # ------------------------------------------------------------------ chain
    def _split(self, ZD):
        th = [ZD[:, self.zd_th[i]] for i in range(self.r)]
        lam = [ZD[:, self.zd_lam[i]] for i in range(self.r)]
        return th, lam

    def _complement(self, ZD, ZDd):
        """Per link: T_i (N, 3+n_i, nq) and the velocity part of its base acceleration (N, 2)."""
        N = ZD.shape[0]
        th, lam = self._split(ZD)
        dth, dlam = self._split(ZDd)
        Ts, biases = [], []
        base_cols = np.zeros((N, 2, self.nq))
        bias = np.zeros((N, 2))
        for i, ld in enumerate(self.links):
            Ti = np.zeros((N, 3 + ld.n, self.nq))
            Ti[:, 0:2, :] = base_cols
            Ti[:, 2, self.zd_th[i]] = 1.0
            Ti[:, 3 + np.arange(ld.n), self.zd_lam[i]] = 1.0
            Ts.append(Ti)
            biases.append(bias.copy())
            # the next base: + R(th_i) [L_i, delta_i]
            c, s = np.cos(th[i]), np.sin(th[i])
            delta = lam[i] @ ld.phiL
            ddelta = dlam[i] @ ld.phiL
            axial = self._axial(ld, lam[i])
            ux, uy = c * axial - s * delta, s * axial + c * delta
            base_cols = base_cols.copy()
            base_cols[:, 0, self.zd_th[i]] += -uy
            base_cols[:, 1, self.zd_th[i]] += ux
            base_cols[:, 0, self.zd_lam[i]] += -s[:, None] * ld.phiL
            base_cols[:, 1, self.zd_lam[i]] += c[:, None] * ld.phiL
            w2 = dth[i] ** 2
            bias = bias + np.stack([-w2 * ux - 2 * dth[i] * ddelta * c, -w2 * uy - 2 * dth[i] * ddelta * s], axis=1)
            if ld.gs:
                # foreshortening of the tip: d u_c(L)/d lam = -PsiL lam, its rate and curvature terms
                Pl = lam[i] @ ld.PsiL
                base_cols[:, 0, self.zd_lam[i]] += -c[:, None] * Pl
                base_cols[:, 1, self.zd_lam[i]] += -s[:, None] * Pl
                ud = -np.einsum("nj,nj->n", Pl, dlam[i])
                udd = -np.einsum("nj,jk,nk->n", dlam[i], ld.PsiL, dlam[i])
                bias = bias + np.stack([c * udd - 2 * dth[i] * ud * s, s * udd + 2 * dth[i] * ud * c], axis=1)
        return Ts, biases

    @staticmethod
    def _axial(ld, lam):
        """Axial coordinate of the tip in the link frame: ``L`` (+ ``u_c(L)`` with stiffening)."""
        if not ld.gs:
            return ld.L
        return ld.L - 0.5 * np.einsum("nj,jk,nk->n", lam, ld.PsiL, lam)

    @staticmethod
    def _axial_rate(ld, lam, dlam):
        if not ld.gs:
            return 0.0
        return -np.einsum("nj,jk,nk->n", lam, ld.PsiL, dlam)

    def terms_ZD(self, ZD: ArrayLike, ZDd: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """``M^ (N,nq,nq)``, ``F^ (N,nq)`` (velocity terms, gravity, damping) of (2-54) in Z_D."""
        ZD, ZDd = np.atleast_2d(ZD), np.atleast_2d(ZDd)
        N = ZD.shape[0]
        th, lam = self._split(ZD)
        dth, dlam = self._split(ZDd)
        Ts, biases = self._complement(ZD, ZDd)
        Mhat = np.zeros((N, self.nq, self.nq))
        Fhat = np.zeros((N, self.nq))
        for i in range(self.r):
            Mi, hi, Gi = self._link_terms(i, th[i], lam[i], dth[i], dlam[i])
            Ti = Ts[i]
            MT = Mi @ Ti
            Mhat += np.einsum("nki,nkj->nij", Ti, MT)
            f = hi + Gi + np.einsum("nij,nj->ni", Mi[:, :, 0:2], biases[i])
            Fhat += np.einsum("nki,nk->ni", Ti, f)
        if self.damped:
            Fhat += self._damping_ZD(ZDd)
        return Mhat, Fhat

    def _damping_ZD(self, ZDd):
        qd = ZDd @ self.Pinv.T
        fq = np.zeros_like(qd)
        for i, ld in enumerate(self.links):
            fq[:, i] = ld.cj * qd[:, i]
            if ld.n and ld.beta:
                fq[:, self.q_lam[i]] = ld.beta * qd[:, self.q_lam[i]] @ ld.K
        return fq @ self.Pinv  # P^-T f_q, row-vector form

    # ------------------------------------------------------------------ relative coordinates
    def terms(self, q: ArrayLike, qd: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """``M (N,nq,nq)``, ``F (N,nq)`` in relative coordinates: ``M q'' + F + K q = [tau; 0]``."""
        q, qd = np.atleast_2d(q), np.atleast_2d(qd)
        Mh, Fh = self.terms_ZD(self.to_ZD(q), self.to_ZD(qd))
        M = np.einsum("ki,nkl,lj->nij", self.P, Mh, self.P)
        F = Fh @ self.P
        return M, F

    def mass_matrix(self, q: ArrayLike) -> np.ndarray:
        return self.terms(q, np.zeros_like(np.atleast_2d(q)))[0]

    def forward_dynamics(self, q: ArrayLike, qd: ArrayLike, tau: ArrayLike) -> np.ndarray:
        """``q''`` for a batch of states and torques (N, r)."""
        q, qd, tau = np.atleast_2d(q), np.atleast_2d(qd), np.atleast_2d(tau)
        M, F = self.terms(q, qd)
        rhs = tau @ self.B.T - F - q @ self.Kq.T
        try:  # the same test as the C path's Cholesky: a mass matrix that is not positive definite
            np.linalg.cholesky(M)
        except np.linalg.LinAlgError:
            raise ModelRangeError(INDEFINITE) from None
        return np.linalg.solve(M, rhs[..., None])[..., 0]

    def inverse_dynamics(self, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike) -> np.ndarray:
        """Joint torques for a rigid arm (n_i = 0): ``tau = M q'' + F``."""
        if sum(self.modes):
            raise ValueError("inverse_dynamics is the rigid counterpart's; this arm has modes")
        M, F = self.terms(q, qd)
        return np.einsum("nij,nj->ni", M, np.atleast_2d(qdd)) + F

    # ------------------------------------------------------------------ outputs
    def energy(self, q: ArrayLike, qd: ArrayLike) -> np.ndarray:
        """``T + V`` (kinetic, strain and gravity) per state."""
        q, qd = np.atleast_2d(q), np.atleast_2d(qd)
        M = self.mass_matrix(q)
        T = 0.5 * np.einsum("ni,nij,nj->n", qd, M, qd)
        V = 0.5 * np.einsum("ni,ij,nj->n", q, self.Kq, q)
        if self.g:
            ZD = self.to_ZD(q)
            th, lam = self._split(ZD)
            y0 = np.zeros(q.shape[0])
            for i, ld in enumerate(self.links):
                c, s = np.cos(th[i]), np.sin(th[i])
                wb = lam[i] @ ld.a
                V += self.g * (ld.m * y0 + ld.S * s + wb * c)
                if ld.gs:
                    V += self.g * s * (-0.5 * np.einsum("nj,jk,nk->n", lam[i], ld.A, lam[i]))
                y0 = y0 + s * self._axial(ld, lam[i]) + c * (lam[i] @ ld.phiL)
        return T + V

    def tips(self, q: ArrayLike) -> np.ndarray:
        """Tip positions of every link, (N, r, 2)."""
        ZD = self.to_ZD(np.atleast_2d(q))
        th, lam = self._split(ZD)
        out = np.zeros((ZD.shape[0], self.r, 2))
        base = np.zeros((ZD.shape[0], 2))
        for i, ld in enumerate(self.links):
            c, s = np.cos(th[i]), np.sin(th[i])
            d = lam[i] @ ld.phiL
            ax = self._axial(ld, lam[i])
            base = base + np.stack([c * ax - s * d, s * ax + c * d], axis=1)
            out[:, i] = base
        return out

    def tip_velocities(self, q: ArrayLike, qd: ArrayLike) -> np.ndarray:
        """Tip velocities of every link, (N, r, 2)."""
        q, qd = np.atleast_2d(q), np.atleast_2d(qd)
        ZD, ZDd = self.to_ZD(q), self.to_ZD(qd)
        th, lam = self._split(ZD)
        dth, dlam = self._split(ZDd)
        out = np.zeros((q.shape[0], self.r, 2))
        vel = np.zeros((q.shape[0], 2))
        for i, ld in enumerate(self.links):
            c, s = np.cos(th[i]), np.sin(th[i])
            d, dd = lam[i] @ ld.phiL, dlam[i] @ ld.phiL
            ax, axd = self._axial(ld, lam[i]), self._axial_rate(ld, lam[i], dlam[i])
            ux, uy = c * ax - s * d, s * ax + c * d
            vel = vel + np.stack([-uy * dth[i] - s * dd + c * axd, ux * dth[i] + c * dd + s * axd], axis=1)
            out[:, i] = vel
        return out

    def end_effector(self, q: ArrayLike, qd: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """End-effector position and velocity, (N, 2) each."""
        q, qd = np.atleast_2d(q), np.atleast_2d(qd)
        ZD, ZDd = self.to_ZD(q), self.to_ZD(qd)
        th, lam = self._split(ZD)
        dth, dlam = self._split(ZDd)
        pos = np.zeros((q.shape[0], 2))
        vel = np.zeros((q.shape[0], 2))
        for i, ld in enumerate(self.links):
            c, s = np.cos(th[i]), np.sin(th[i])
            d, dd = lam[i] @ ld.phiL, dlam[i] @ ld.phiL
            ax, axd = self._axial(ld, lam[i]), self._axial_rate(ld, lam[i], dlam[i])
            ux, uy = c * ax - s * d, s * ax + c * d
            pos += np.stack([ux, uy], axis=1)
            vel += np.stack([-uy * dth[i] - s * dd + c * axd, ux * dth[i] + c * dd + s * axd], axis=1)
        return pos, vel

    def shadow(self, q: ArrayLike) -> np.ndarray:
        """End-effector of the rigid arm with the same lengths and relative joint angles."""
        return rigid_end_effector([ld.L for ld in self.links], np.atleast_2d(q)[:, : self.r])

    def chord_angles(self, q: ArrayLike) -> np.ndarray:
        """``r = theta + W Lambda`` (5-14 ... 5-17, 6-16): (N, r)."""
        q = np.atleast_2d(q)
        return q[:, : self.r] + q @ self.W().T

    def W(self) -> np.ndarray:
        """The constant matrix of ``r = theta + W Lambda`` as an (r, nq) map of the full ``q``."""
        W = np.zeros((self.r, self.nq))
        for i, ld in enumerate(self.links):
            W[i, self.q_lam[i]] += ld.phiL / ld.L
            if i > 0:
                p = self.links[i - 1]
                W[i, self.q_lam[i - 1]] += p.dphiL - p.phiL / p.L
        return W


def numeric_model(arm: Arm) -> NumericModel:
    """The ``NumericModel`` of ``arm``, built on first use and kept on the arm: every step of one run
    (step-size guard, parameter vector, input torques, drawing) shares it.  An ``Arm`` does not
    change once built (its mode shapes and modal integrals are computed on construction; variants are
    new arms: ``with_link``, ``rigid_counterpart``), so the model cannot go stale; treat it as
    read-only (``NumericModel(arm)`` builds a private one)."""
    nm = arm.__dict__.get("_numeric_model")
    if nm is None:
        nm = NumericModel(arm)
        arm.__dict__["_numeric_model"] = nm
    return nm


def rayleigh_factors(arm: Arm) -> list[float]:
    """The Rayleigh factor ``beta_i`` of each link of ``arm`` (0 for undamped or rigid links)."""
    return [ld.beta for ld in numeric_model(arm).links]
