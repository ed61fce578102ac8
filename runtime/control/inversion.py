"""Causal end-effector inversion by output redefinition, for the linear single link (thesis Chapter 3).

The plant ``x' = A x + B tau``, ``y = C x`` (tip arc displacement) has relative degree two.  The
inverse torque (3-14) is ``tau = (y'' - C A^2 x) / (C A B)``; under it the state transforms to
``w = T x = [y, y', X_I]`` with internal dynamics ``X_I' = A_I X_I + B_I y''`` (3-16 ... 3-21),
``X_I = [lam; lam']``, whose eigenvalues are the transmission zeros.  In modal coordinates
``xi = G^-1 X_I`` each mode obeys ``xi_i' = a_i xi_i + b_i y''``.

On each of ``v`` segments the desired acceleration is replaced by ``R = 2 (h + 1) + nu`` stable
exponentials ``sum_j c_j exp(m_j tau)`` (local time ``tau``).  The ``c_j`` solve one linear system:
acceleration and derivatives up to order ``h`` equal the desired ones at both segment ends (3-37a),
and every unstable mode (``Re a_u >= 0``; purely imaginary ones included) has no complementary part,
so ``xi_u`` is the bounded particular solution, continuous with the previous segment (3-33, 3-34).
Everything then follows in closed form: the stable modes by exact convolution (causal), ``y~, y~'``
by exact integration, ``x = T^-1 w`` and the torque (3-14).  Options: match the velocity and the
displacement at segment ends (Remark 3.3), bring ``X_I`` to rest at ``t_f`` (Remark 3.4).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..model.analysis import canonical_order

__all__ = [
    "IllConditionedWarning",
    "InternalDynamics",
    "Redefinition",
    "closed_loop_matrix",
    "internal_dynamics",
    "redefine",
]


class IllConditionedWarning(UserWarning):
    pass


@dataclass
class InternalDynamics:
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    CAB: float
    CA2: np.ndarray
    T: np.ndarray  # w = T x
    Tinv: np.ndarray
    AI: np.ndarray
    BI: np.ndarray
    eig: np.ndarray  # eigenvalues of A_I (the transmission zeros)
    G: np.ndarray  # eigenvectors (columns)
    b: np.ndarray  # G^-1 B_I
    unstable: np.ndarray  # mask: Re >= 0 (purely imaginary counted unstable)

    @property
    def n(self) -> int:
        return self.AI.shape[0] // 2

    @property
    def nu(self) -> int:
        return int(self.unstable.sum())


def internal_dynamics(A, B, C, imaginary_tol: float = 1e-9) -> InternalDynamics:
    """``A_I, B_I`` (3-19 ... 3-21) of a relative-degree-two single-link model and their modal split."""
    A, B, C = np.asarray(A, float), np.asarray(B, float).reshape(-1, 1), np.asarray(C, float).reshape(1, -1)
    nx = A.shape[0]
    nq = nx // 2
    n = nq - 1
    CB = float((C @ B)[0, 0])
    CAB = float((C @ A @ B)[0, 0])
    if abs(CB) > 1e-12 * np.abs(C).max() * np.abs(B).max() or CAB == 0.0:
        raise ValueError(f"the output must have relative degree two (CB = {CB:g}, CAB = {CAB:g})")
    Cq = C[0, :nq]
    if np.any(C[0, nq:] != 0.0):
        raise ValueError("the output must be a function of the positions only (y = D q)")
    T = np.zeros((nx, nx))
    T[0, :nq] = Cq
    T[1, nq:] = Cq
    T[2 : 2 + n, 1:nq] = np.eye(n)
    T[2 + n :, nq + 1 :] = np.eye(n)
    Tinv = np.linalg.inv(T)
    CA2 = C @ A @ A
    Aw = T @ A @ Tinv
    Bw = T @ B
    Acl = Aw - Bw @ (CA2 @ Tinv) / CAB
    Bcl = Bw / CAB
    coupling = np.abs(Acl[2:, :2]).max() / max(np.abs(Acl[2:, 2:]).max(), 1e-300)
    if coupling > 1e-9:
        raise ValueError("the internal dynamics depend on y, y' (not the linear single link)")
    AI, BI = Acl[2:, 2:], Bcl[2:, 0]
    ev, G = np.linalg.eig(AI)
    order = canonical_order(ev)
    ev, G = ev[order], G[:, order]
    b = np.linalg.solve(G, BI.astype(complex))
    unstable = np.real(ev) >= -imaginary_tol * np.abs(ev)
    return InternalDynamics(A, B, C, CAB, CA2[0], T, Tinv, AI, BI, ev, G, b, unstable)


def closed_loop_matrix(A, B, kp: float, kd: float) -> np.ndarray:
    """``A - B K_x`` of the joint PD ``tau = kp (theta_d - theta) + kd (theta_d' - theta')`` (App. 3.III)."""
    nq = A.shape[0] // 2
    K = np.zeros((1, A.shape[0]))
    K[0, 0], K[0, nq] = kp, kd
    return A - B @ K


# ------------------------------------------------------------------------------------- redefinition


def _phi1(m, tau):
    """int_0^tau exp(m s) ds (m = 0 allowed)."""
    m = np.asarray(m, float)
    small = np.abs(m * tau) < 1e-8
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(small, tau * (1 + m * tau / 2), np.expm1(m * tau) / np.where(m == 0, 1, m))
    return out


def _phi2(m, tau):
    """int_0^tau int_0^s exp(m u) du ds."""
    m = np.asarray(m, float)
    small = np.abs(m * tau) < 1e-5
    with np.errstate(divide="ignore", invalid="ignore"):
        mm = np.where(m == 0, 1, m)
        big = (np.expm1(m * tau) - m * tau) / mm**2
    return np.where(small, tau**2 / 2 * (1 + m * tau / 3), big)


def _conv(m, a, tau):
    """int_0^tau exp(a (tau - s)) exp(m s) ds = (e^{m tau} - e^{a tau}) / (m - a), complex a."""
    m = np.asarray(m, float)
    d = m - a
    close = np.abs(d * tau) < 1e-8
    with np.errstate(divide="ignore", invalid="ignore"):
        out = (np.exp(m * tau) - np.exp(a * tau)) / np.where(close, 1, d)
    return np.where(close, tau * np.exp(a * tau), out)


@dataclass
class Segment:
    t0: float
    t1: float
    m: np.ndarray  # exponents
    c: np.ndarray  # coefficients
    xi0: np.ndarray  # modal internal state at t0 (complex)
    y0: float  # y~(t0), y~'(t0)
    v0: float
    cond: float


@dataclass
class Redefinition:
    """The redefined output on every segment, evaluable at any time in ``[0, t_f]``."""

    dyn: InternalDynamics
    segments: list[Segment]
    h: int
    t_final: float
    options: dict = field(default_factory=dict)

    def _locate(self, t):
        starts = np.array([s.t0 for s in self.segments])
        return np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(self.segments) - 1)

    def evaluate(self, t, segment: int | None = None):
        """``dict`` of ``y, yd, ydd, x (N, nx), tau`` at times ``t`` (clipped to ``[0, t_f]``)."""
        t = np.clip(np.atleast_1d(np.asarray(t, float)), 0.0, self.t_final)
        idx = np.full(t.shape, segment) if segment is not None else self._locate(t)
        d = self.dyn
        nx = d.A.shape[0]
        out = {
            "y": np.empty(t.size),
            "yd": np.empty(t.size),
            "ydd": np.empty(t.size),
            "x": np.empty((t.size, nx)),
            "xi": np.empty((t.size, d.eig.size), complex),
        }
        for k in np.unique(idx):
            s = self.segments[k]
            sel = idx == k
            tau = (t[sel] - s.t0)[:, None]
            E = np.exp(s.m[None, :] * tau)
            out["ydd"][sel] = E @ s.c
            out["yd"][sel] = s.v0 + _phi1(s.m[None, :], tau) @ s.c
            out["y"][sel] = s.y0 + s.v0 * tau[:, 0] + _phi2(s.m[None, :], tau) @ s.c
            xi = np.empty((tau.shape[0], d.eig.size), complex)
            for i, a in enumerate(d.eig):
                if d.unstable[i]:
                    xi[:, i] = (E / (s.m - a)[None, :]) @ (s.c * d.b[i])  # particular solution only
                else:
                    xi[:, i] = np.exp(a * tau[:, 0]) * s.xi0[i] + _conv(s.m[None, :], a, tau) @ (s.c * d.b[i])
            out["xi"][sel] = xi
        XI = np.real(out["xi"] @ d.G.T)
        w = np.column_stack([out["y"], out["yd"], XI])
        out["x"] = w @ d.Tinv.T
        out["tau"] = (out["ydd"] - out["x"] @ d.CA2) / d.CAB
        return out

    def torque_jumps(self) -> np.ndarray:
        """``|tau(t_k+) - tau(t_k-)|`` at every interior segment boundary."""
        jumps = []
        for k in range(1, len(self.segments)):
            tk = self.segments[k].t0
            left = self.evaluate([tk], segment=k - 1)["tau"][0]
            right = self.evaluate([tk], segment=k)["tau"][0]
            jumps.append(abs(right - left))
        return np.array(jumps)


def redefine(
    dyn: InternalDynamics,
    path,
    t_final: float,
    segments: int = 8,
    h: int = 2,
    c_fast: float = 1e-4,
    c_slow: float = 1.0,
    match_velocity: bool = False,
    rest_at_end: bool = False,
    cond_warn: float = 1e12,
) -> Redefinition:
    """Piece-wise redefinition of ``path``'s acceleration on ``segments`` equal segments of ``[0, t_f]``.

    ``path(t, k, piece)`` gives the ``k``-th derivative of the desired output (``flexlink.runtime.trajectories``).
    """
    if segments < 1 or h < 0:
        raise ValueError("segments must be >= 1 and h >= 0")
    if not (0 < c_fast < c_slow <= 1.0):
        raise ValueError(f"need 0 < c_fast < c_slow <= 1 (decays), got c_fast = {c_fast}, c_slow = {c_slow}")
    bounds = np.linspace(0.0, t_final, segments + 1)
    breaks = getattr(path, "breaks", [0.0, t_final])
    for b in breaks[1:-1]:
        if b < t_final and np.min(np.abs(bounds - b)) > 1e-9 * t_final:
            warnings.warn(
                f"the desired acceleration has a break at t = {b:g} s inside a segment; the "
                "redefinition matches only the segment ends",
                stacklevel=2,
            )
    unstable_idx = np.flatnonzero(dyn.unstable)
    # one real equation per real unstable eigenvalue, two (Re, Im) per conjugate pair
    rows_u = [i for i in unstable_idx if abs(dyn.eig[i].imag) <= 1e-12 * abs(dyn.eig[i]) or dyn.eig[i].imag > 0]
    nu = dyn.nu
    xi = np.zeros(dyn.eig.size, complex)
    y0 = float(np.ravel(path(0.0, 0))[0])
    v0 = float(np.ravel(path(0.0, 1))[0])
    segs = []
    worst = 0.0
    for k in range(segments):
        t0, t1 = bounds[k], bounds[k + 1]
        dt = t1 - t0
        last = k == segments - 1
        piece = _piece_of(breaks, 0.5 * (t0 + t1))
        R = 2 * (h + 1) + nu + (2 if match_velocity else 0) + (dyn.eig.size if (rest_at_end and last) else 0)
        mf, ms = np.log(c_fast) / dt, np.log(c_slow) / dt
        m = mf + (ms - mf) * np.arange(R) / max(R - 1, 1)
        Z_rows: list[Any] = []  # the conditions' rows and right-hand sides
        b_rows: list[Any] = []
        E1 = np.exp(m * dt)
        for d in range(h + 1):
            Z_rows.append(m**d)
            b_rows.append(float(np.ravel(path(t0, d + 2, piece=piece))[0]))
            Z_rows.append(m**d * E1)
            b_rows.append(float(np.ravel(path(t1, d + 2, piece=piece))[0]))
        for i in rows_u:
            row = dyn.b[i] / (m - dyn.eig[i])
            target = xi[i]
            Z_rows.append(row.real)
            b_rows.append(target.real)
            if abs(dyn.eig[i].imag) > 1e-12 * abs(dyn.eig[i]):
                Z_rows.append(row.imag)
                b_rows.append(target.imag)
        if match_velocity:
            Z_rows.append(_phi1(m, dt))
            b_rows.append(float(np.ravel(path(t1, 1, piece=piece))[0]) - v0)
            Z_rows.append(_phi2(m, dt))
            b_rows.append(float(np.ravel(path(t1, 0, piece=piece))[0]) - y0 - v0 * dt)
        if rest_at_end and last:
            for e in range(dyn.eig.size):
                a = dyn.eig[e]
                if dyn.unstable[e]:
                    row, target = dyn.b[e] * E1 / (m - a), 0.0
                else:
                    row, target = dyn.b[e] * _conv(m, a, dt), -np.exp(a * dt) * xi[e]
                if abs(a.imag) <= 1e-12 * abs(a):
                    Z_rows.append(row.real)
                    b_rows.append(np.real(target))
                elif a.imag > 0:
                    Z_rows.append(row.real)
                    b_rows.append(np.real(target))
                    Z_rows.append(row.imag)
                    b_rows.append(np.imag(target))
        Z = np.array(Z_rows, float)
        rhs = np.array(b_rows, float)
        if Z.shape[0] != Z.shape[1]:
            raise ValueError(f"segment {k + 1}: {Z.shape[0]} conditions for {Z.shape[1]} exponentials")
        scale = np.abs(Z).max(axis=1, keepdims=True)
        Zs = Z / scale
        cond = float(np.linalg.cond(Zs))
        worst = max(worst, cond)
        c = np.linalg.solve(Zs, rhs / scale[:, 0])
        seg = Segment(t0, t1, m, c, xi.copy(), y0, v0, cond)
        segs.append(seg)
        # the state at the segment end is the next segment's start
        tmp = Redefinition(dyn, [seg], h, t1)
        end = tmp.evaluate([t1], segment=0)
        xi = end["xi"][0]
        y0, v0 = float(end["y"][0]), float(end["yd"][0])
    if worst > cond_warn:
        warnings.warn(
            f"output redefinition: the coefficient system is ill-conditioned (condition number "
            f"{worst:.3g} > {cond_warn:g}); use more segments or change c_fast/c_slow",
            IllConditionedWarning,
            stacklevel=2,
        )
    return Redefinition(
        dyn,
        segs,
        h,
        t_final,
        {
            "segments": segments,
            "c_fast": c_fast,
            "c_slow": c_slow,
            "match_velocity": match_velocity,
            "rest_at_end": rest_at_end,
            "condition_max": worst,
        },
    )


def _piece_of(breaks, t):
    return int(np.clip(np.searchsorted(breaks, t, side="right") - 1, 0, max(len(breaks) - 2, 0)))
