"""The chain: SFLMB blocks + holonomic constraints + natural orthogonal complement (docs/derivation.md, sections 4 and 5).

``Z = [q_1; ...; q_r]`` stacks the links' SFLMB coordinates ``q_i = [X0_i, Y0_i, th_i, lam_i]``
(link 1's base is fixed at the origin); the constraints (2-42) put the base of link ``i+1`` at the
tip of link ``i``.  The independent coordinates are ``Z_D = [th_1, lam_1, th_2, lam_2, ...]`` with
ABSOLUTE angles; ``Z' = T(Z_D) Z_D'`` with ``T = dZ/dZ_D``, the natural orthogonal complement of
the constraint Jacobian (``A_J T = 0``).  The equations (2-54) follow by projection:

    M^ = T' M_FM T,   F^ = T' (M_FM T' Z_D' + C_FM T Z_D' + G_FM),   K^ = T' K_FM T,   B^ = T' B

and in relative joint angles ``q = [theta; Lambda]`` (``Z_D = P q``, ``P`` constant):
``M = P' M^ P``, ``F = P' F^``, ``K = blockdiag(0, K_LL)``, ``B = P' B^ = [I; 0]``.

Damping (joint viscous ``cj_i`` on the relative rates, Rayleigh ``beta_i K_i`` on the modal rates)
is a generalized force written in ``q`` and carried into ``Z_D`` by the same virtual work.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import sympy as sp

from .sflmb import SFLMB, rotation, sflmb
from .symbols import LinkSymbols, link_symbols, parameter_layout
from .topology import Topology  # re-exported: the sympy-free name of a model
from .trig import reduce_trig

__all__ = ["ChainModel", "Topology", "chain_model", "tip_offsets"]


@dataclass
class ChainModel:
    topology: Topology
    links: list[LinkSymbols]
    blocks: list[SFLMB]
    ZD: list[sp.Symbol]  # independent coordinates, absolute angles
    ZDd: list[sp.Symbol]
    T: sp.Matrix  # natural orthogonal complement dZ/dZ_D
    M_D: sp.Matrix  # (2-54) in Z_D
    F_D: sp.Matrix  # Coriolis + centrifugal + gravity + damping, in Z_D
    K_D: sp.Matrix
    B_D: sp.Matrix
    P: sp.Matrix  # Z_D = P q
    q: list[sp.Symbol]  # relative coordinates [theta_rel; Lambda]
    qd: list[sp.Symbol]
    M: sp.Matrix  # relative-coordinate form (6-1), functions of Z_D (see abs_angles)
    F: sp.Matrix
    K: sp.Matrix
    B: sp.Matrix
    abs_angles: list[sp.Expr]  # theta_abs_i as functions of q
    params: list[sp.Symbol] = field(default_factory=list)

    @property
    def nq(self) -> int:
        return len(self.ZD)

    def C_D(self) -> sp.Matrix:
        """The projected Coriolis matrix ``C^ = T' (M_FM T' + C_FM T)`` (2-53), on demand."""
        Td = _time_derivative(self.T, self.ZD, self.ZDd)
        C = sp.zeros(self.nq, self.nq)
        off = 0
        vz = self.T * sp.Matrix(self.ZDd)
        for blk in self.blocks:
            nb = len(blk.q)
            Ti = self.T[off : off + nb, :]
            Tdi = Td[off : off + nb, :]
            sub = dict(zip(blk.qd, vz[off : off + nb, 0]))
            Ci = blk.C.subs(sub)
            C += Ti.T * (blk.M * Tdi + Ci * Ti)
            off += nb
        return reduce_trig(C)


def _time_derivative(expr, coords, rates):
    return sum((expr.diff(c) * r for c, r in zip(coords, rates)), sp.zeros(*expr.shape))


def tip_offsets(ls: LinkSymbols, th, lam) -> sp.Matrix:
    """Position of link ``ls``'s tip relative to its base: ``R(th) [L, sum phiL_j lam_j]`` (2-42).

    With geometric stiffening the axial coordinate carries the foreshortening ``u_c(L)``."""
    delta = sum((ls.phiL[j] * lam[j] for j in range(ls.n)), sp.Integer(0))
    axial = ls.L
    if ls.gs:
        lv = sp.Matrix(lam)
        axial = axial - (lv.T * ls.PsiL * lv)[0, 0] / 2
    return rotation(th) * sp.Matrix([axial, delta])


def chain_model(topology: Topology, say: Callable[[str], None] | None = None) -> ChainModel:
    """Assemble the chain by constraints and the natural orthogonal complement (docs/derivation.md, sections 4 and 5).

    ``say(message)`` gets one line per stage of the derivation (nothing when None)."""
    say = say or (lambda msg: None)
    links = [link_symbols(i + 1, n, gs) for i, (n, gs) in enumerate(zip(topology.modes, topology.stiffening))]
    blocks = []
    for ls in links:
        say(f"SFLMB of link {ls.i} ({ls.n} modes)")
        blocks.append(sflmb(ls, gravity=topology.gravity))

    ZD, ZDd = [], []
    for ls in links:
        ZD += [ls.th, *ls.lam]
        ZDd += [ls.dth, *ls.dlam]

    # Z(Z_D): bases at the previous tips
    say("constraints and natural orthogonal complement")
    Zexpr = []
    base = sp.Matrix([0, 0])
    for ls in links:
        Zexpr += [base[0], base[1], ls.th, *ls.lam]
        base = base + tip_offsets(ls, ls.th, ls.lam)
    Zexpr = sp.Matrix(Zexpr)
    T = Zexpr.jacobian(ZD)
    zd = sp.Matrix(ZDd)
    vz = T * zd  # Z'
    # velocity-dependent part of Z'': T' Z_D'
    Tdot_zd = vz.jacobian(ZD) * zd

    n_D = len(ZD)
    M_D = sp.zeros(n_D, n_D)
    F_D = sp.zeros(n_D, 1)
    K_D = sp.zeros(n_D, n_D)
    off = 0
    for blk in blocks:
        say(f"projecting link {blk.link.i}")
        nb = len(blk.q)
        Ti = T[off : off + nb, :]
        sub = dict(zip(blk.qd, vz[off : off + nb, 0]))
        h = blk.C.subs(sub) * vz[off : off + nb, 0]  # C_SM q' with the constrained rates
        f = blk.M * Tdot_zd[off : off + nb, 0] + h + blk.G
        M_D += Ti.T * blk.M * Ti
        F_D += Ti.T * f
        K_D += Ti.T * blk.K * Ti
        off += nb

    # actuator forces by virtual work (2-37 ... 2-41): tau_i acts on the relative angle of joint i
    # dW_i = (tau_i - tau_{i+1}) d th_i - tau_{i+1} sum_j phi'_ij(L) d lam_ij,  dW_r = tau_r d th_r
    B_D = sp.zeros(len(ZD), topology.r)
    off = 0
    for i, ls in enumerate(links):
        B_D[off, i] = 1
        if i + 1 < topology.r:
            B_D[off, i + 1] = -1
            for j in range(ls.n):
                B_D[off + 1 + j, i + 1] = -ls.dphiL[j]
        off += 1 + ls.n
    # damping: joint viscous on relative rates, Rayleigh on modal rates
    rel_rates = B_D.T * zd
    damp_q_joint = sp.Matrix([ls.cj * rel_rates[i] for i, ls in enumerate(links)])
    F_D += B_D * damp_q_joint
    off = 0
    for ls in links:
        if ls.n:
            dl = sp.Matrix(ls.dlam)
            fl = ls.beta * ls.K * dl
            for j in range(ls.n):
                F_D[off + 1 + j] += fl[j]
        off += 1 + ls.n

    say("simplifying")
    M_D = reduce_trig(M_D)
    F_D = reduce_trig(F_D)
    K_D = K_D.applyfunc(sp.expand)

    # relative coordinates q = [theta_rel; Lambda], Z_D = P q
    th_rel = [sp.Symbol(f"q{i + 1}", real=True) for i in range(topology.r)]
    dth_rel = [sp.Symbol(f"dq{i + 1}", real=True) for i in range(topology.r)]
    lam_all = [l for ls in links for l in ls.lam]
    dlam_all = [l for ls in links for l in ls.dlam]
    q = th_rel + lam_all
    qd = dth_rel + dlam_all
    abs_angles = []
    acc = sp.Integer(0)
    for i, ls in enumerate(links):
        acc = acc + th_rel[i]
        abs_angles.append(acc)
        acc = acc + sum((ls.dphiL[j] * ls.lam[j] for j in range(ls.n)), sp.Integer(0))
    ZD_of_q = []
    for i, ls in enumerate(links):
        ZD_of_q += [abs_angles[i], *ls.lam]
    P = sp.Matrix(ZD_of_q).jacobian(q)
    M = (P.T * M_D * P).applyfunc(sp.expand)
    F = (P.T * F_D).applyfunc(sp.expand)
    K = (P.T * K_D * P).applyfunc(sp.expand)
    B = (P.T * B_D).applyfunc(sp.expand)
    model = ChainModel(
        topology,
        links,
        blocks,
        ZD,
        ZDd,
        T,
        M_D,
        F_D,
        K_D,
        B_D,
        P,
        q,
        qd,
        M,
        F,
        K,
        B,
        abs_angles,
        parameter_layout(links),
    )
    return model


def relative_substitution(model: ChainModel) -> dict:
    """``{th_i: theta_abs_i(q), dth_i: ...}`` to express Z_D-functions in relative coordinates."""
    sub = {}
    rates = model.P * sp.Matrix(model.qd)
    idx = 0
    for i, ls in enumerate(model.links):
        sub[ls.th] = model.abs_angles[i]
        sub[ls.dth] = rates[idx]
        idx += 1 + ls.n
    return sub
