"""The integral-manifold controller terms evaluated numerically — the twin of
``flexlink.codegen.manifold``: the numeric path's ``M, F`` (numpy), ``eps``-derivatives by differences in the
manifold coordinate and total time derivatives of ``h10`` by differences along the exact rigid-manifold
error flow, both Richardson-extrapolated. Used by the tests and as the controller of the numeric-path
closed loop (the benchmark baseline)."""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from ..model.numeric import NumericModel

__all__ = ["NumericIMC"]


class NumericIMC:
    def __init__(self, arm, KP, KD, mu: float):
        self.nm = NumericModel(arm)
        self.r, self.nq = arm.r, arm.nq
        self.nL = self.nq - self.r
        self.KP = np.broadcast_to(np.asarray(KP, float), (self.r,)).copy()
        self.KD = np.broadcast_to(np.asarray(KD, float), (self.r,)).copy()
        self.mu = float(mu)
        # exp(A_i s) of each joint's error flow, per (joint, s): the flow is evaluated at the same ten
        # offsets s at every state (h10_derivatives' stencil), so each matrix exponential is computed once
        # per instance instead of ten times per right-hand side (it was 90% of a closed-loop step)
        self._flow_exp: dict[tuple[int, float], np.ndarray] = {}
        self.KLL = self.nm.Kq[self.r :, self.r :]
        self.W = self.nm.W()[:, self.r :]

    # ------------------------------------------------------------------ model pieces
    def MF(self, th, dth, lam, dlam):
        M, F = self.nm.terms(np.concatenate([th, lam]), np.concatenate([dth, dlam]))
        return M[0], F[0]

    def H(self, th, dth, rd2, rd1, rd0):
        """h10 as a function of the slow state and the desired trajectory (6-27)."""
        r = self.r
        a = rd2 - self.KD * (dth - rd1) - self.KP * (th - rd0)
        M0, F0 = self.MF(th, dth, np.zeros(self.nL), np.zeros(self.nL))
        return -self.mu * np.linalg.solve(self.KLL, M0[:r, r:].T @ a + F0[r:]), a

    def _flow(self, th, dth, rd, s):
        """Slow state and desired trajectory at ``t + s`` on the rigid-manifold error flow (exact)."""
        e0, de0 = th - rd[:, 0], dth - rd[:, 1]
        e, de = np.empty(self.r), np.empty(self.r)
        for i in range(self.r):
            E = self._flow_exp.get((i, s))
            if E is None:
                E = self._flow_exp[(i, s)] = expm(np.array([[0.0, 1.0], [-self.KP[i], -self.KD[i]]]) * s)
            e[i], de[i] = E @ [e0[i], de0[i]]
        # the desired trajectory's Taylor polynomial: exact for every derivative this flow needs
        fac = [1, 1, 2, 6, 24]
        rds = [sum(rd[:, k + j] * s**j / fac[j] for j in range(5 - k)) for k in range(3)]
        return rds[0] + e, rds[1] + de, rds

    def h10_derivatives(self, th, dth, rd, step=1e-2):
        """``h10, h10', h10''``: 5-point central differences along the flow, Richardson over step, step/2."""

        def at(s):
            t_, dt_, rds = self._flow(th, dth, rd, s)
            return self.H(t_, dt_, rds[2], rds[1], rds[0])[0]

        def diffs(hs):
            f = {k: at(k * hs) for k in (-2, -1, 0, 1, 2)}
            d1 = (f[-2] - 8 * f[-1] + 8 * f[1] - f[2]) / (12 * hs)
            d2 = (-f[-2] + 16 * f[-1] - 30 * f[0] + 16 * f[1] - f[2]) / (12 * hs**2)
            return f[0], d1, d2

        h0, a1, a2 = diffs(step)
        _, b1, b2 = diffs(step / 2)
        return h0, (16 * b1 - a1) / 15, (16 * b2 - a2) / 15

    def eps2_half(self, th, dth, h10, h10d, scale=2e-2):
        """``(M)_2 / 2`` and ``(F)_2 / 2``: the coefficient of ``s`` in ``g(Lambda = s h10, Lambda' = s h10')``
        (``s = eps^2``), by central differences and two Richardson steps (errors O(s^6))."""
        s = scale / max(np.abs(h10).max(), np.abs(h10d).max(), 1e-12)

        def D(s):
            Mp, Fp = self.MF(th, dth, s * h10, s * h10d)
            Mm, Fm = self.MF(th, dth, -s * h10, -s * h10d)
            return (Mp - Mm) / (2 * s), (Fp - Fm) / (2 * s)

        A, B, C = D(s), D(s / 2), D(s / 4)
        out = []
        for k in range(2):
            r1, r2 = (4 * B[k] - A[k]) / 3, (4 * C[k] - B[k]) / 3
            out.append((16 * r2 - r1) / 15)
        return out

    # ------------------------------------------------------------------ the law
    def terms(self, th, dth, rd) -> dict[str, np.ndarray]:
        r, mu = self.r, self.mu
        th, dth, rd = np.asarray(th, float), np.asarray(dth, float), np.asarray(rd, float)
        h10, h10d, h10dd = self.h10_derivatives(th, dth, rd)
        _, a = self.H(th, dth, rd[:, 2], rd[:, 1], rd[:, 0])
        M0, F0 = self.MF(th, dth, np.zeros(self.nL), np.zeros(self.nL))
        M2h, F2h = self.eps2_half(th, dth, h10, h10d)
        Mtt0, MtL0 = M0[:r, :r], M0[:r, r:]
        Ft0, FL0 = F0[:r], F0[r:]
        J0 = np.linalg.inv(M0)
        J2 = -J0 @ (2 * M2h) @ J0
        JtL0, JLL0 = J0[:r, r:], J0[r:, r:]
        Jtt2, JtL2, JLL2 = J2[:r, :r], J2[:r, r:], J2[r:, r:]
        KLL, W = self.KLL, self.W
        tau0 = Mtt0 @ a + Ft0
        V = -(W @ h10dd + self.KD * (W @ h10d) + self.KP * (W @ h10))
        G = JtL0 @ np.linalg.inv(JLL0)
        d = (Jtt2 - G @ JtL2.T) @ (tau0 - Ft0) / 2 - (JtL2 - G @ JLL2) @ (FL0 + KLL @ h10 / mu) / 2
        Ft2h, FL2h = F2h[:r], F2h[r:]
        tau2 = Mtt0 @ (V - d) + MtL0 @ h10dd + Ft2h
        rhs = (
            JtL0.T @ tau2
            + JtL2.T @ tau0 / 2
            - JtL2.T @ Ft0 / 2
            - JtL0.T @ Ft2h
            - JLL2 @ FL0 / 2
            - JLL0 @ FL2h
            - JLL2 @ KLL @ h10 / (2 * mu)
            - h10dd
        )
        h12 = mu * np.linalg.solve(KLL, np.linalg.solve(JLL0, rhs))
        nL = self.nL
        Az = np.block([[np.zeros((nL, nL)), np.eye(nL)], [-JLL0 @ KLL / mu, np.zeros((nL, nL))]])
        Bz = np.vstack([np.zeros((nL, r)), JtL0.T])
        return {
            "tau0": tau0,
            "tau2": tau2,
            "h10": h10,
            "h10d": h10d,
            "h10dd": h10dd,
            "h12": h12,
            "V": V,
            "d": d,
            "Ft2": 2 * Ft2h,
            "r_manifold": th + (W @ h10) / mu,
            "Az": Az,
            "Bz": Bz,
        }


def numeric_closed_loop(arm, spec, des):
    """``rhs(X, t)`` of the same closed loop as ``flexlink.runtime.imc.build_closed_loop``, on the numeric path:
    the plant by ``NumericModel``, the law by ``NumericIMC`` (finite differences), numpy for the rest.
    The benchmark baseline, and an independent check of the generated loop."""
    nm = NumericModel(arm)
    r, nq = arm.r, arm.nq
    nL = nq - r
    imc = NumericIMC(arm, spec.KP, spec.KD, des.mu)
    eps2 = 1.0 / des.mu
    Cz = np.hstack([np.eye(nL), np.zeros((nL, nL))])
    grid = des.grid

    def interp(table, x):
        """Entry by entry with ``np.interp`` (held at the ends): written independently of the
        generated loop's hat-function form, so that the comparison tests the schedule too."""
        if grid.size == 1:
            return table[0]
        flat = table.reshape(grid.size, -1)
        return np.array([np.interp(x, grid, flat[:, k]) for k in range(flat.shape[1])]).reshape(table.shape[1:])

    def rd_at(t):
        return np.stack([spec.path(t, k) for k in range(5)], axis=-1).reshape(r, 5)

    def rhs(t, X):
        q, qd, zh = X[:nq], X[nq : 2 * nq], X[2 * nq :]
        T = imc.terms(q[:r], qd[:r], rd_at(t))
        if spec.kind == "imc":
            tau_s, h1 = T["tau0"] + eps2 * T["tau2"], T["h10"] + eps2 * T["h12"]
        else:
            tau_s, h1 = T["tau0"], T["h10"]
        y = q[r:] / eps2 - h1
        Kc, Ko = interp(des.Kc, q[spec.schedule_joint]), interp(des.Ko, q[spec.schedule_joint])
        Bz = T["Bz"].copy()
        Bz[:, [j for j in range(r) if j not in spec.actuators]] = 0.0
        tau = tau_s - Kc @ zh
        if spec.saturation is not None:
            tau = np.clip(tau, -spec.saturation, spec.saturation)
        zh_dot = ((T["Az"] - Bz @ Kc - Ko @ Cz) @ zh + Ko @ y) * np.sqrt(des.mu)
        qdd = nm.forward_dynamics(q, qd, tau)[0]
        return np.concatenate([qd, qdd, zh_dot])

    return rhs
