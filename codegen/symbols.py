"""Symbols of the symbolic model: per-link physical parameters, modal integrals and coordinates.

A generated model depends only on the topology (links, modes per link, gravity); every physical
value below is a runtime parameter.  ``parameter_layout`` fixes the order of the parameter vector
that generated code and the numeric path share.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import sympy as sp

__all__ = ["LinkSymbols", "link_symbols", "parameter_layout"]


@dataclass
class LinkSymbols:
    """Parameters of link ``i`` with ``n`` modes.

    ``m, S, I, a_j, b_j, Phi_jk`` are the integrals of the link's own ``rho`` (docs/derivation.md, section 2);
    ``mt, Jt`` its tip body; ``Ih`` the hub/rotor at its base; ``K_jk`` its modal stiffness;
    ``phiL_j, dphiL_j`` the shapes' tip values and slopes; ``cj`` the joint viscous damping and
    ``beta`` the Rayleigh factor ``2 zeta / omega_1`` of its modal damping ``beta K lam'``.
    """

    i: int
    n: int
    L: sp.Symbol
    m: sp.Symbol
    S: sp.Symbol
    I: sp.Symbol
    a: list[sp.Symbol]
    b: list[sp.Symbol]
    Phi: sp.Matrix
    K: sp.Matrix
    phiL: list[sp.Symbol]
    dphiL: list[sp.Symbol]
    mt: sp.Symbol
    Jt: sp.Symbol
    Ih: sp.Symbol
    cj: sp.Symbol
    beta: sp.Symbol
    # coordinates of the link as a body on a moving base, and their rates
    X0: sp.Symbol = None
    Y0: sp.Symbol = None
    th: sp.Symbol = None
    lam: list[sp.Symbol] = field(default_factory=list)
    dX0: sp.Symbol = None
    dY0: sp.Symbol = None
    dth: sp.Symbol = None
    dlam: list[sp.Symbol] = field(default_factory=list)
    # geometric stiffening (docs/derivation.md, section 8): the foreshortening u_c(x) = -1/2 lam' psi(x) lam,
    # psi_jk(x) = int_0^x phi_j' phi_k' dxi, enters through Dg = int rho psi dx, Eg = int rho x psi dx
    # and PsiL = psi(L) (tip body and the next link's base); None when the link has no stiffening
    gs: bool = False
    Dg: sp.Matrix = None
    Eg: sp.Matrix = None
    PsiL: sp.Matrix = None

    @property
    def q(self) -> list[sp.Symbol]:
        return [self.X0, self.Y0, self.th, *self.lam]

    @property
    def qd(self) -> list[sp.Symbol]:
        return [self.dX0, self.dY0, self.dth, *self.dlam]

    def parameters(self) -> list[sp.Symbol]:
        """This link's slice of the parameter vector, in layout order."""
        out = [self.L, self.m, self.S, self.I, *self.a, *self.b]
        n = self.n
        out += [self.Phi[j, k] for j in range(n) for k in range(j, n)]
        out += [self.K[j, k] for j in range(n) for k in range(j, n)]
        out += [*self.phiL, *self.dphiL, self.mt, self.Jt, self.Ih, self.cj, self.beta]
        if self.gs:
            for Mx in (self.Dg, self.Eg, self.PsiL):
                out += [Mx[j, k] for j in range(n) for k in range(j, n)]
        return out


def _sym_matrix(name: str, n: int) -> sp.Matrix:
    M = sp.zeros(n, n)
    for j in range(n):
        for k in range(j, n):
            s = sp.Symbol(f"{name}_{j + 1}{k + 1}", real=True)
            M[j, k] = M[k, j] = s
    return M


def link_symbols(i: int, n: int, gs: bool = False) -> LinkSymbols:
    """Symbols of link ``i`` (1-based) with ``n`` modes; names carry the link index.

    ``gs``: the link carries geometric stiffening (only meaningful with ``n > 0``)."""
    if n < 0:
        raise ValueError("modes must be >= 0")
    R = {"real": True}
    p = f"{i}"
    s = LinkSymbols(
        i=i,
        n=n,
        L=sp.Symbol(f"L{p}", positive=True),
        m=sp.Symbol(f"m{p}", positive=True),
        S=sp.Symbol(f"S{p}", positive=True),
        I=sp.Symbol(f"I{p}", positive=True),
        a=[sp.Symbol(f"a{p}_{j + 1}", **R) for j in range(n)],
        b=[sp.Symbol(f"b{p}_{j + 1}", **R) for j in range(n)],
        Phi=_sym_matrix(f"Phi{p}", n),
        K=_sym_matrix(f"K{p}", n),
        phiL=[sp.Symbol(f"phiL{p}_{j + 1}", **R) for j in range(n)],
        dphiL=[sp.Symbol(f"dphiL{p}_{j + 1}", **R) for j in range(n)],
        mt=sp.Symbol(f"mt{p}", nonnegative=True),
        Jt=sp.Symbol(f"Jt{p}", nonnegative=True),
        Ih=sp.Symbol(f"Ih{p}", nonnegative=True),
        cj=sp.Symbol(f"cj{p}", nonnegative=True),
        beta=sp.Symbol(f"beta{p}", nonnegative=True),
    )
    s.X0, s.Y0, s.th = (sp.Symbol(f"{c}{p}", **R) for c in ("X0_", "Y0_", "th"))
    s.dX0, s.dY0, s.dth = (sp.Symbol(f"{c}{p}", **R) for c in ("dX0_", "dY0_", "dth"))
    s.lam = [sp.Symbol(f"lam{p}_{j + 1}", **R) for j in range(n)]
    s.dlam = [sp.Symbol(f"dlam{p}_{j + 1}", **R) for j in range(n)]
    if gs and n:
        s.gs = True
        s.Dg, s.Eg, s.PsiL = (_sym_matrix(f"{c}{p}", n) for c in ("Dg", "Eg", "PsiL"))
    return s


GRAVITY = sp.Symbol("g", real=True)


def parameter_layout(links: list[LinkSymbols]) -> list[sp.Symbol]:
    """The full parameter vector: every link's slice in order, then gravity ``g``."""
    out: list[sp.Symbol] = []
    for ls in links:
        out += ls.parameters()
    return out + [GRAVITY]
