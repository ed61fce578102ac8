"""Modal estimates from free-vibration records by the eigensystem realisation algorithm (ERA), and
the model's own modes to set beside them.

A free-vibration record (no torque after its first sample) of a linear(ised) system is
``y_n = C A^n x_0``: the block Hankel matrices ``H0 = [y_{i+j}]`` and ``H1 = [y_{i+j+1}]`` (``rows``
block rows, ``cols`` columns) factor as ``O X`` and ``O A X`` with the observability matrix ``O`` and
the state sequence ``X``.  With the truncated SVD ``H0 ~ U_n S_n V_n'`` (order ``n``) the realisation
``A_n = S_n^-1/2 U_n' H1 V_n S_n^-1/2`` is similar to ``A`` on its observed part; its eigenvalues
``z`` give the continuous ones ``s = log(z) / dt``, the frequency ``|s| / 2 pi`` and the damping ratio
``-Re(s) / |s|``.  Several records (or columns) are stacked as extra block rows / columns of the same
Hankel matrices.  The rigid motion of free joints (a constant rate) is a double eigenvalue at
``z = 1``: it takes two of the ``n`` states and is not reported (only the oscillatory pairs are).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..model.arm import Arm

__all__ = ["ModalEstimate", "era", "model_modes"]


@dataclass
class ModalEstimate:
    """Oscillatory modes, slowest first: ``frequencies_hz`` (undamped natural frequency ``|s| / 2 pi``)
    and ``damping_ratios``; ``singular_values`` of the Hankel matrix (the order's evidence), ``order``."""

    frequencies_hz: list[float]
    damping_ratios: list[float]
    singular_values: list[float] = field(default_factory=list)
    order: int = 0
    rows: int = 0


def _hankel(records: Sequence[np.ndarray], rows: int, shift: int) -> np.ndarray:
    """Block rows ``y_{i+shift} .. y_{i+shift+cols-1}`` (as columns), ``i < rows``, ``cols = N - rows``
    (so the shift-1 matrix still fits in the record), records side by side."""
    blocks = []
    for y in records:
        cols = y.shape[0] - rows
        blocks.append(np.vstack([y[i + shift : i + shift + cols].T for i in range(rows)]))
    return np.hstack(blocks)


def era(records: Sequence[np.ndarray], dt: float, order: int, rows: int | None = None) -> ModalEstimate:
    """ERA of free-vibration ``records`` (each ``(N, m)``: ``m`` measured columns at spacing ``dt``,
    scaled to comparable noise by the caller), realisation ``order`` (twice the number of modes
    wanted, plus two for a free joint's rigid motion), ``rows`` block rows (default: a third of the
    shortest record, the Hankel matrix then nearly square)."""
    recs = [np.atleast_2d(np.asarray(y, float).T).T for y in records]
    n_min = min(y.shape[0] for y in recs)
    rows = int(rows or max(order, n_min // 3))
    if rows * recs[0].shape[1] < order or n_min - rows - 1 < order:
        raise ValueError(f"ERA: records of {n_min} samples cannot carry a realisation of order {order}")
    H0, H1 = _hankel(recs, rows, 0), _hankel(recs, rows, 1)
    U, sv, Vt = np.linalg.svd(H0, full_matrices=False)
    n = int(order)
    Sh = 1.0 / np.sqrt(sv[:n])
    A = (Sh[:, None] * (U[:, :n].T @ H1 @ Vt[:n].T)) * Sh[None, :]
    z = np.linalg.eigvals(A)
    s = np.log(z.astype(complex)) / dt
    osc = s[s.imag > 0]
    osc = osc[np.argsort(np.abs(osc))]
    return ModalEstimate(
        [float(abs(x) / (2 * np.pi)) for x in osc],
        [float(-x.real / abs(x)) for x in osc],
        sv[: min(sv.size, 4 * n)].tolist(),
        n,
        rows,
    )


def model_modes(arm: Arm, q0=None) -> ModalEstimate:
    """The model's oscillatory modes about ``q0`` (default straight) at rest, no torque: the
    eigenvalues of the linearised state matrix ``[[0, I], [dq''/dq, dq''/dq']]``, its blocks by central
    differences of the forward dynamics (step ``eps^(1/3)`` per unit state: ~1e-10 relative)."""
    from ..model.numeric import NumericModel

    model = NumericModel(arm)
    nq = model.nq
    q = np.zeros(nq) if q0 is None else np.array(q0, float)
    qd = np.zeros(nq)
    tau = np.zeros((1, model.r))
    d = np.finfo(float).eps ** (1 / 3)
    Jq, Jd = np.empty((nq, nq)), np.empty((nq, nq))
    for j in range(nq):
        e = np.zeros(nq)
        e[j] = d
        Jq[:, j] = (model.forward_dynamics(q + e, qd, tau)[0] - model.forward_dynamics(q - e, qd, tau)[0]) / (2 * d)
        Jd[:, j] = (model.forward_dynamics(q, qd + e, tau)[0] - model.forward_dynamics(q, qd - e, tau)[0]) / (2 * d)
    A = np.block([[np.zeros((nq, nq)), np.eye(nq)], [Jq, Jd]])
    s = np.linalg.eigvals(A)
    osc = s[s.imag > 0]
    osc = osc[np.argsort(np.abs(osc))]
    return ModalEstimate([float(abs(x) / (2 * np.pi)) for x in osc], [float(-x.real / abs(x)) for x in osc])
