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

``free_part`` cuts a record to its free vibration, ``compare_modes`` sets the ERA of such parts beside
a (fitted) model's modes, and ``nyquist_warning`` says when a record is sampled too slowly for the
model's fastest mode.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..model.arm import Arm
from ..model.limits import InputError
from .problem import Experiment

__all__ = ["ModalEstimate", "compare_modes", "era", "free_part", "model_modes", "nyquist_warning", "realisation_order"]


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


def realisation_order(order: int | None, arm: Arm) -> int:
    """The realisation's order: ``order`` (a whole number >= 2), by default two per flexible mode of
    ``arm`` and two per joint."""
    if order is None:
        return 2 * sum(arm.modes) + 2 * arm.r
    if int(order) != order or order < 2:
        raise InputError(f"--modal-order: must be a whole number >= 2, got {order}")
    return int(order)


def free_part(e: Experiment, order: int) -> tuple[str, np.ndarray, float, list[str]]:
    """``(name, samples (n, m), dt, columns)`` of a record after its last nonzero torque (the torque is
    linear between samples: the vibration is free from the sample after it), uniformly sampled."""
    nz = np.flatnonzero(np.any(e.tau != 0, axis=1))
    start = int(nz[-1]) + 1 if nz.size else 0
    t = e.t[start:]
    cols = sorted(e.columns)
    need = 3 * order + 3
    if t.size < need:
        raise InputError(
            f"--modal {e.name}: {t.size} samples after the last nonzero torque, need >= {need} "
            f"(three per state of the order-{order} realisation)"
        )
    dt = np.diff(t)
    if np.max(np.abs(dt / dt.mean() - 1)) > 1e-6:
        raise InputError(f"--modal {e.name}: the free part must be sampled uniformly (t steps differ)")
    return e.name, np.stack([e.columns[c][start:] for c in cols], axis=1), float(dt.mean()), cols


def compare_modes(
    parts: Sequence[tuple[str, np.ndarray, float, list[str]]], noise_sd: dict[str, float], arm: Arm, order: int
) -> dict:
    """ERA of the free-vibration ``parts`` (each column over its noise level: ``noise_sd``'s when the
    column was fitted, else its own spread) beside ``arm``'s modes, as a JSON-ready dict."""
    dts = {round(dt, 12) for _, _, dt, _ in parts}
    colsets = {tuple(c) for _, _, _, c in parts}
    if len(dts) > 1 or len(colsets) > 1:
        raise InputError("--modal: all free-vibration records need the same sample interval and columns")
    cols = list(colsets.pop())
    scale = np.array(
        [
            noise_sd.get(c) or float(np.std(np.concatenate([y[:, i] for _, y, _, _ in parts]))) or 1.0
            for i, c in enumerate(cols)
        ]
    )
    try:
        est = era([y / scale for _, y, _, _ in parts], parts[0][2], order)
    except ValueError as exc:
        raise InputError(f"--modal: {exc}") from None
    mod = model_modes(arm)
    return {
        "method": "eigensystem realisation algorithm",
        "records": [n for n, _, _, _ in parts],
        "columns": cols,
        "order": est.order,
        "hankel_rows": est.rows,
        "singular_values": est.singular_values,
        "era": {"frequencies_hz": est.frequencies_hz, "damping_ratios": est.damping_ratios},
        "model": {"frequencies_hz": mod.frequencies_hz, "damping_ratios": mod.damping_ratios},
    }


def nyquist_warning(arm: Arm, exps: Sequence[Experiment]) -> str | None:
    """A warning when a record's sample rate is below twice the (fitted) model's fastest free mode:
    that mode's frequency is then aliased in the samples and the intervals can be far too narrow
    (bench/IDENTIFY.md: a two-link record at 1 kHz with a 529 Hz mode against the same at 2 kHz)."""
    f = model_modes(arm).frequencies_hz
    if not f:
        return None
    slow = [e.name for e in exps if 1.0 / float(np.max(np.diff(e.t))) < 2 * f[-1]]
    if not slow:
        return None
    return (
        f"the model's fastest mode ({f[-1]:.4g} Hz) is above the Nyquist frequency of {', '.join(slow)} "
        f"(half its sample rate): the fit sees it aliased and its intervals can be too narrow; sample at "
        f"{2 * f[-1]:.4g} Hz or more, or use fewer modes if that mode does not matter"
    )
