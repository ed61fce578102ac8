"""A segmented first stage of a fit (``fit(..., segments=K)``): every record cut into ``K`` equal
segments, each simulated from an initial state of its own (all ``2 nq`` components free), the
physical quantities fitted jointly over all segments.

No simulated trajectory is longer than one segment, so a first guess whose frequencies are off
cannot slip cycles over the record, while all segments together carry nearly the whole record's
information about the physical quantities (unlike one short prefix, whose own noise-driven minimum
can lie in another basin of the whole record's cost).  The segments are not joined (no continuity
constraints): each segment's initial state is simply more unknowns.  The result is only a start: the
final estimates, intervals and status come from the whole-record fit that follows.

Cost: a segment's sensitivity run integrates the physical quantities' columns and its OWN initial
state's ``2 nq`` columns only (the other segments' columns are identically zero and are not
integrated), so one evaluation costs ``(1 + n_phys + 2 nq) / (1 + k)`` of a whole-record evaluation
with ``k`` unknowns, per simulated sample.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np

from ..model.limits import InputError
from .problem import OutputErrorProblem
from .sensitivity import SensitivityModel, fine_grid

__all__ = ["MIN_SAMPLES_PER_UNKNOWN", "SegmentProblem", "check_segment_length", "check_segments", "segment_start"]

# a segment must have at least this many samples per unknown it adds to the problem (its physical
# quantities' share and its own initial state): fewer leave its initial state barely determined
MIN_SAMPLES_PER_UNKNOWN = 2


def check_segments(segments) -> int:
    """``segments`` as an int >= 0, else an ``InputError`` naming ``--segments``."""
    ok = isinstance(segments, (int, np.integer)) and not isinstance(segments, bool) and segments >= 0
    if not ok:
        raise InputError(f"--segments: must be a whole number >= 0 (0: no segmented stage), got {segments!r}")
    return int(segments)


def check_segment_length(K: int, n_samples: Sequence[int], n_phys: int, nx: int) -> None:
    """An ``InputError`` when the shortest record's segments hold fewer than ``MIN_SAMPLES_PER_UNKNOWN``
    samples per unknown of a segment (``n_phys`` fitted quantities and its ``nx`` initial states)."""
    need = MIN_SAMPLES_PER_UNKNOWN * (n_phys + nx)
    shortest = min(n_samples) // K if K else need
    if shortest < need:
        raise InputError(
            f"--segments: {K} segments leave {shortest} samples in each of the shortest record's, fewer "
            f"than {need} ({MIN_SAMPLES_PER_UNKNOWN} x the {n_phys + nx} unknowns of a segment: "
            f"{n_phys} fitted quantities, {nx} initial states; at most {min(n_samples) // need} segments)"
        )


class SegmentProblem:
    """Weighted residuals and Jacobian of the segments of ``base``'s records.

    The unknowns: ``base``'s physical quantities (their ``phi``, same scale), then each segment's
    initial state (``nx`` values, linear).  ``base`` supplies the parameter vector and its
    derivative (``pvec``, ``dp_dphi``) and the weights ``sd``; its initial-state unknowns, if any,
    are not used (every segment's whole initial state is free)."""

    def __init__(self, base: OutputErrorProblem, K: int, max_step: float, engine: str) -> None:
        self.base = base
        self.phys = list(base.phys)
        self.n_phys = len(self.phys)
        self.nx = base.sm.nx
        self.sm = SensitivityModel(base.build_arm(base.values(base.phi0())[self.phys]), self.n_phys + self.nx, engine)
        self.segs: list[tuple[int, int, int]] = []  # (record, first sample, one past the last)
        self.grids = []
        for ei, e in enumerate(base.exps):
            edges = np.linspace(0, e.t.size, K + 1).round().astype(int)
            for a, b in itertools.pairwise(edges):
                self.segs.append((ei, int(a), int(b)))
                self.grids.append(fine_grid(e.t[a:b] - e.t[a], e.tau[a:b], max_step))
        self.k = self.n_phys + self.nx * len(self.segs)
        self._size: int | None = None
        self._cache: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self.failures: list[str] = []

    def start(self, phi: np.ndarray) -> np.ndarray:
        """The unknowns at ``phi`` (``base``'s): its physical part, and each segment's initial state
        simulated from its record's start at ``phi``, the joint angles replaced by the measured ones
        where measured (a first guess's phase error grows along the record; the angles are seen)."""
        phys = np.asarray(phi, float)[self.phys]
        p = self.base.pvec(phi)
        P = np.zeros((p.size, self.base.sm.k))
        states = []
        for ei, e in enumerate(self.base.exps):
            h, u, idx = self.base.grids[ei]
            x0 = np.array(e.x0, float)
            for j, (ej, i) in self.base.init:
                if ej == ei:
                    x0[i] = phi[j]
            X, _ = self.base.sm.simulate(x0, np.zeros((self.nx, self.base.sm.k)), h, u, p, P)
            for ej, a, _b in self.segs:
                if ej != ei:
                    continue
                x = np.array(X[idx[a]], float) if np.all(np.isfinite(X[idx[a]])) else np.array(x0)
                for i in range(self.sm.r):
                    c = e.columns.get(f"theta_{i + 1}")
                    if c is not None:
                        x[i] = c[a]
                states.append(x)
        return np.concatenate([phys, *states])

    def evaluate(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(r, J)`` at ``z`` (physical part, then the segments' initial states)."""
        z = np.asarray(z, float)
        if self._cache is not None and np.array_equal(self._cache[0], z):
            return self._cache[1], self._cache[2]
        try:
            return self._evaluate(z)
        except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
            if self._size is None:
                raise
            self.failures.append(str(exc))  # as OutputErrorProblem.evaluate: the step is rejected
            return np.full(self._size, 1e10), np.zeros((self._size, self.k))

    def full_phi(self, z: np.ndarray, phi: np.ndarray) -> np.ndarray:
        """``base``'s unknowns from ``z``: its physical part, and a record's initial-state unknowns
        from its first segment's fitted initial state (the rest of ``phi`` unchanged)."""
        out = np.array(phi, float)
        out[self.phys] = z[: self.n_phys]
        first = {}
        for s, (ei, a, _b) in enumerate(self.segs):
            if a == 0:
                first[ei] = z[self.n_phys + s * self.nx : self.n_phys + (s + 1) * self.nx]
        for j, (ej, i) in self.base.init:
            out[j] = first[ej][i]
        return out

    def _evaluate(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        base, m, nx = self.base, self.n_phys, self.nx
        phi = base.phi0()
        phi[self.phys] = z[:m]
        with np.errstate(over="raise", invalid="raise"):
            vals = base.values(phi)
        if not np.all(np.isfinite(vals)):
            raise FloatingPointError("a parameter overflowed")
        p = base.pvec(phi)
        P = np.zeros((p.size, m + nx))
        P[:, :m] = base.dp_dphi(phi)[:, self.phys]
        S0 = np.zeros((nx, m + nx))
        S0[:, m:] = np.eye(nx)
        fs, Js, rest = [], [], 0.0
        for s, ((ei, a, b), (h, u, idx)) in enumerate(zip(self.segs, self.grids)):
            e = base.exps[ei]
            x0 = z[m + s * nx : m + (s + 1) * nx]
            X, S = self.sm.simulate(x0, S0, h, u, p, P)
            if not np.all(np.isfinite(X)):
                raise FloatingPointError(f"{e.name}: a segment's simulation became non-finite")
            cols = list(e.columns)
            Y, dY = self.sm.outputs(X[idx], S[idx], p, P, cols)
            w = np.array([1.0 / base.sd[c] for c in cols])
            rs = (w * (Y - np.stack([e.columns[c][a:b] for c in cols], axis=1))).T.ravel()
            B = (w[None, :, None] * dY).transpose(1, 0, 2).reshape(rs.size, m + nx)
            # the segment's rows touch only the physical columns and its own state's: reduced by
            # their QR, r = Q f + r_perp, ||r + J dz||^2 = ||f + R dz||^2 + ||r_perp||^2 exactly
            Q, R = np.linalg.qr(B)
            f = Q.T @ rs
            rest += float(np.sum((rs - Q @ f) ** 2))
            fs.append(f)
            Jc = np.zeros((m + nx, self.k))
            Jc[:, :m] = R[:, :m]
            Jc[:, m + s * nx : m + (s + 1) * nx] = R[:, m:]
            Js.append(Jc)
        # the part of the residual no step can change: one more entry, zero row in J (the cost exact)
        r = np.concatenate([*fs, [math.sqrt(rest)]])
        J = np.concatenate([*Js, np.zeros((1, self.k))])
        self._size = r.size
        self._cache = (z.copy(), r, J)
        return r, J


def segment_start(
    base: OutputErrorProblem,
    phi: np.ndarray,
    bounds: tuple[np.ndarray, np.ndarray],
    K: int,
    max_step: float,
    engine: str,
    max_iter: int,
) -> tuple[np.ndarray, dict]:
    """The segmented fit from ``phi`` (``base``'s unknowns): ``(base's unknowns at its end, its
    line in stages)``.  Same minimiser and tolerances as ``fit``'s stages (``fit._solve``)."""
    from .fit import _solve

    sp = SegmentProblem(base, K, max_step, engine)
    z0 = sp.start(phi)
    lo = np.concatenate([bounds[0][sp.phys], np.full(sp.k - sp.n_phys, -np.inf)])
    hi = np.concatenate([bounds[1][sp.phys], np.full(sp.k - sp.n_phys, np.inf)])
    res = _solve(sp, z0, (lo, hi), max_iter)  # type: ignore[arg-type]
    stage = {
        "fraction": 1.0,
        "segments": K,
        "samples": int(sum(b - a for _e, a, b in sp.segs)),
        "evaluations": int(res.nfev),
        "status": int(res.status),
        "cost": float(res.cost),
    }
    if not math.isfinite(res.cost):
        stage["status"] = -1
    return sp.full_phi(res.x, phi), stage
