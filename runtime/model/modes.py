"""The modal integrals of one link, from its assumed-mode shapes.

A flexible link of length ``L``, mass per length ``rho`` and rigidity ``EI`` is clamped at its base
(``w(0) = w'(0) = 0``).  Its deflection is ``w(x, t) = sum_j lam_j(t) phi_j(x)``.  The symbolic model
depends on the shapes only through the modal integrals computed here, so a family is just a way to
produce ``phi, phi', phi''`` on ``[0, L]``; the families and their root finding are in
``flexlink.runtime.model.mode_families`` (re-exported here, the import path the callers use).

Families
--------
``clamped-mass``  eigenfunctions of the cantilever carrying a tip mass and a tip rotary inertia
                  (default; with a zero tip load this is the clamped-free family);
``clamped-free``  the classic cantilever eigenfunctions, ``1 + cos(bL) cosh(bL) = 0``;
``slewing``      eigenfunctions of the link pinned at a hub of rotary inertia ``I_h`` with the tip
                  load, written relative to the hub tangent, ``phi = y - x y'(0)`` (the thesis's);
``user``          shape expressions in ``x`` and ``L`` (e.g. ``"(x/L)**2"``), differentiated by sympy.

Every shape is normalized to ``phi(L) = 1`` (when ``phi(L) != 0``).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from .mode_families import (
    ModeShapes,
    beam_fe_frequencies,
    characteristic_determinant,
    clamped_free_modes,
    clamped_mass_modes,
    slewing_determinant,
    slewing_modes,
    slewing_root_bracket,
    user_modes,
)

__all__ = [
    "ModalIntegrals",
    "ModeShapes",
    "beam_fe_frequencies",
    "characteristic_determinant",
    "clamped_free_modes",
    "clamped_mass_modes",
    "modal_integrals",
    "slewing_determinant",
    "slewing_modes",
    "slewing_root_bracket",
    "stiffening_integrals",
    "user_modes",
]


@dataclass
class ModalIntegrals:
    """Modal integrals of one link with its own tip body.

    ``m, S, I, a, b, Phi`` are the LINK's integrals of ``rho`` only; the tip mass enters the energies
    separately (``mt``) and the tip rotary inertia through ``Jt``.  ``K`` is ``int EI phi'' phi''``.
    """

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

    @property
    def n(self) -> int:
        return int(self.a.size)


@functools.lru_cache(maxsize=8)
def _legendre(order: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes and weights on [-1, 1] (numpy's, computed once per order: read-only)."""
    xg, wg = np.polynomial.legendre.leggauss(order)
    xg.flags.writeable = False
    wg.flags.writeable = False
    return xg, wg


def _gauss_nodes(L: float, panels: int, order: int):
    xg, wg = _legendre(order)
    edges = np.linspace(0.0, L, panels + 1)
    h = np.diff(edges)
    x = (edges[:-1, None] + 0.5 * h[:, None] * (xg[None, :] + 1.0)).ravel()
    w = (0.5 * h[:, None] * wg[None, :]).ravel()
    return x, w


def modal_integrals(shapes: ModeShapes, rho: float, EI: float, panels: int = 16, order: int = 24) -> ModalIntegrals:
    """Modal integrals of one uniform link by composite Gauss-Legendre.

    For the analytic families 16 panels x 24 points integrate to machine precision (the integrands
    are entire functions of moderate degree); ``tests/test_modes.py`` checks it against panel doubling.
    """
    L = shapes.L
    x, w = _gauss_nodes(L, panels, order)
    phi = shapes(x, 0)
    dd = shapes(x, 2)
    rw = rho * w
    Phi = (phi * rw) @ phi.T
    K = EI * (dd * w) @ dd.T
    return ModalIntegrals(
        L=L,
        m=rho * L,
        S=rho * L**2 / 2.0,
        I=rho * L**3 / 3.0,
        a=phi @ rw,
        b=phi @ (rw * x),
        Phi=0.5 * (Phi + Phi.T),
        K=0.5 * (K + K.T),
        phiL=shapes(np.array([L]), 0)[:, 0],
        dphiL=shapes(np.array([L]), 1)[:, 0],
    )


def stiffening_integrals(
    shapes: ModeShapes, rho: float, panels: int = 16, order: int = 24
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Geometric-stiffening integrals ``(Dg, Eg, PsiL)`` of one uniform link (the foreshortening terms).

    With ``psi_jk(x) = int_0^x phi_j' phi_k' dxi`` (the foreshortening is ``u_c = -lam' psi lam / 2``):

        PsiL = psi(L),   Dg = int_0^L rho psi dx,   Eg = int_0^L rho x psi dx.

    Exchanging the order of integration turns the double integrals into single ones over ``xi``
    with the outboard mass and first moment as weights (``rho`` uniform):

        Dg_jk = int_0^L phi_j' phi_k' rho (L - xi) dxi,   Eg_jk = int_0^L phi_j' phi_k' rho (L^2 - xi^2)/2 dxi.
    """
    L = shapes.L
    x, w = _gauss_nodes(L, panels, order)
    d = shapes(x, 1)
    sym = lambda A: 0.5 * (A + A.T)
    PsiL = sym((d * w) @ d.T)
    Dg = sym((d * (w * rho * (L - x))) @ d.T)
    Eg = sym((d * (w * rho * (L * L - x * x) / 2.0)) @ d.T)
    return Dg, Eg, PsiL
