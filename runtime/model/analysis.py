"""Linear analysis: natural frequencies of the arm, the linear single-link state space, zeros."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg import eig, eigh

from .arm import Arm
from .numeric import NumericModel

__all__ = ["frequencies", "linear_second_order", "linear_state_space", "rosenbrock_zeros", "transmission_zeros"]


def _lambda_index(model: NumericModel):
    return np.arange(model.r, model.nq)


def frequencies(arm: Arm, q0: ArrayLike | None = None) -> dict[str, list[Any]]:
    """Natural frequencies in Hz: each link alone, the arm with joints locked, joints free.

    ``links``: the eigenproblem each link's modes solve (``Arm.link_frequencies``: clamped with the
    tip load of its mode family's boundary conditions, or pinned at its hub for ``slewing``).

    ``locked``: ``eig(K_LL, M_LL)``; ``free``: ``eig((J_LL)_0 K_LL)``, ``J = M^-1``,
    both at configuration ``q0`` with ``Lambda = 0``.
    """
    model = NumericModel(arm)
    q = np.zeros(model.nq) if q0 is None else np.array(q0, dtype=float)
    q[model.r :] = 0.0
    M = model.mass_matrix(q)[0]
    L = _lambda_index(model)
    out = {"links_hz": [(arm.link_frequencies(i) / (2 * np.pi)).tolist() for i in range(arm.r)]}
    if L.size == 0:
        out["locked_hz"], out["free_hz"] = [], []
        return out
    KLL = model.Kq[np.ix_(L, L)]
    out["locked_hz"] = (np.sqrt(np.abs(eigh(KLL, M[np.ix_(L, L)], eigvals_only=True))) / (2 * np.pi)).tolist()
    JLL = np.linalg.inv(M)[np.ix_(L, L)]
    w2 = np.sort(np.real(np.linalg.eigvals(JLL @ KLL)))
    out["free_hz"] = (np.sqrt(np.abs(w2)) / (2 * np.pi)).tolist()
    return out


def linear_second_order(arm: Arm) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``M q'' + D q' + K q = b tau`` of the linear single link: ``M, D, K, b``."""
    if arm.r != 1:
        raise ValueError("the linear model is the single-link model (one link)")
    model = NumericModel(Arm(arm.links, 0.0, arm.hub_inertia, "linear"))
    z = np.zeros(model.nq)
    M = model.mass_matrix(z)[0]
    D = np.stack([model.terms(z, e)[1][0] for e in np.eye(model.nq)], axis=1)
    return M, D, model.Kq, model.B[:, 0]


def linear_state_space(arm: Arm, output: str = "arc") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``x' = A x + B tau``, ``y = C x`` of the linear single link (thesis 3-8 ... 3-10).

    ``x = [theta, lam, theta', lam']``; ``output = "arc"``: ``y = L theta + sum phi_j(L) lam_j``,
    ``"angle"``: ``y / L``.  Damping (hub viscous, Rayleigh) enters through ``F = D q'``.
    """
    M, D, K, b = linear_second_order(arm)
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ D]])
    B = np.concatenate([np.zeros(n), Minv @ b])[:, None]
    L = arm.links[0].length
    Cq = np.concatenate([[L], arm.integrals(0).phiL])
    if output == "angle":
        Cq = Cq / L
    C = np.concatenate([Cq, np.zeros(n)])[None, :]
    return A, B, C


def rosenbrock_zeros(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Finite invariant zeros: generalized eigenvalues of the system matrix pencil."""
    n = A.shape[0]
    S = np.block([[A, B], [C, np.zeros((1, 1))]])
    E = np.zeros_like(S)
    E[:n, :n] = np.eye(n)
    w = eig(S, E, right=False)
    w = w[np.isfinite(w)]
    w = w[np.abs(w) < 1e12]
    return w[canonical_order(w)]


def canonical_order(w: ArrayLike, descending: bool = True, real_tol: float = 1e-9) -> np.ndarray:
    """Indices that put roots in an order that does not depend on rounding: by real part (descending,
    or ascending with ``descending=False``), a conjugate pair as one entry at its members' mean real
    part, the member with positive imaginary part first; roots with ``|Im| <= real_tol |w|`` are real.
    (Sorting by the computed real part alone lets the two members of a pair, whose real parts differ
    in the last bits, trade places between CPUs.)"""
    w = np.asarray(w, complex).ravel()
    re, im = w.real.copy(), w.imag.copy()
    cplx = np.abs(im) > real_tol * np.abs(w)
    im[~cplx] = 0.0
    free = set(np.flatnonzero(cplx & (im < 0)).tolist())
    for i in np.flatnonzero(cplx & (im > 0)):
        if not free:
            break
        j = min(free, key=lambda k: abs(w[k] - np.conj(w[i])))
        free.discard(j)
        re[i] = re[j] = 0.5 * (w[i].real + w[j].real)
    return np.lexsort((-np.sign(im), np.abs(im), -re if descending else re))


def transmission_zeros(arm: Arm) -> np.ndarray:
    """Zeros of tip arc displacement / hub torque of the linear single link (Chapter 3)."""
    return rosenbrock_zeros(*linear_state_space(arm, "arc"))
