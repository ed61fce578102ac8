"""The output-error problem of a fit: its records, its unknowns, its weighted residuals and their
exact Jacobian.

The unknowns ``phi`` are the fitted physical quantities (``log`` of the positive ones, so a relative
error is one number and the estimate stays positive) and, optionally, components of the records'
initial states (linear scale).  The residuals are the measured columns minus the simulated ones, each
divided by its noise standard deviation.  The Jacobian is the chain

    d y / d phi = (d y / d p) (d p / d phi)

``d y / d p`` exact (forward sensitivities of the RK4 samples, ``sensitivity.SensitivityModel``) along
the ``k`` columns of ``P = d p / d phi``; ``P`` by central differences of the map ``phi -> arm ->
parameter vector`` (mode shapes and modal integrals: smooth, and computed to ~1e-15 relative by
bounded root finding and Gauss quadrature).  With step ``d = eps^(1/3) ~ 6e-6`` (relative for the
log-scaled quantities) the truncation error is ``O(d^2) ~ 4e-11`` and the rounding error
``O(eps / d) ~ 4e-11`` relative to ``p`` (the root finder's 1e-15 adds ``1e-15 / d ~ 2e-10``), far below
anything the Gauss-Newton step or the covariance can resolve.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ..model.arm import Arm, mode_checks_skipped
from ..model.parameters import parameter_vector
from .sensitivity import SensitivityModel, fine_grid

__all__ = ["FD_STEP", "Experiment", "OutputErrorProblem", "Parameter", "phi_bounds"]

FD_STEP = np.finfo(float).eps ** (1 / 3)  # central differences of phi -> p (see the module's note)


@dataclass
class Experiment:
    """One record: sample times ``t`` (N,), applied torques ``tau`` (N, r), the measured ``columns``
    (name -> (N,) values), the initial state ``x0`` (2 nq,) at ``t[0]``, a ``name`` for messages."""

    t: np.ndarray
    tau: np.ndarray
    columns: dict[str, np.ndarray]
    x0: np.ndarray
    name: str = "data"


@dataclass
class Parameter:
    """A fitted quantity: ``path`` (its name), first ``guess``, ``log`` scale, optional bounds.

    ``state = (e, i)``: not a physical quantity but component ``i`` of experiment ``e``'s initial state
    (fitted in linear scale; ``build_arm`` never sees it)."""

    path: str
    guess: float
    log: bool = True
    lower: float | None = None
    upper: float | None = None
    state: tuple[int, int] | None = None


class OutputErrorProblem:
    """Residuals and Jacobian of the weighted output error over a set of experiments."""

    def __init__(
        self,
        build_arm: Callable[[Sequence[float] | np.ndarray], Arm],
        params: Sequence[Parameter],
        experiments: Sequence[Experiment],
        max_step: float,
        engine: str,
    ) -> None:
        self.build_arm, self.params, self.exps = build_arm, list(params), list(experiments)
        self.k = len(self.params)
        self.log = np.array([p.log for p in self.params])
        # the physical quantities (build_arm's arguments, in order) and the initial-state unknowns
        self.phys = [j for j, p in enumerate(self.params) if p.state is None]
        self.init = [(j, p.state) for j, p in enumerate(self.params) if p.state is not None]
        arm0 = build_arm(self.values(self.phi0())[self.phys])
        self.topology = (arm0.modes, bool(arm0.gravity), arm0.stiffening)
        self.sm = SensitivityModel(arm0, self.k, engine)
        self.grids = [fine_grid(e.t - e.t[0], e.tau, max_step) for e in self.exps]
        self.n_use = [e.t.size for e in self.exps]
        self.sd: dict[str, float] = {}
        self._cache: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._size: int | None = None
        self.failures: list[str] = []

    def phi0(self) -> np.ndarray:
        """The unknowns at the first guesses (log scale for the log-scaled quantities)."""
        return np.array([math.log(p.guess) if p.log else p.guess for p in self.params])

    def values(self, phi: np.ndarray) -> np.ndarray:
        """The quantities' own values at ``phi`` (``exp`` of the log-scaled ones)."""
        phi = np.asarray(phi, float)
        return np.where(self.log, np.exp(np.where(self.log, phi, 0.0)), phi)

    def pvec(self, phi: np.ndarray) -> np.ndarray:
        """The model's parameter vector of the arm built at ``phi`` (its topology must not change)."""
        with mode_checks_skipped():  # checked once, at the first guess (the __init__ above)
            arm = self.build_arm(self.values(phi)[self.phys])
        if (arm.modes, bool(arm.gravity), arm.stiffening) != self.topology:
            raise ValueError("the fitted parameters changed the model's topology")
        return parameter_vector(arm)

    def dp_dphi(self, phi: np.ndarray) -> np.ndarray:
        """``P = d p / d phi`` by central differences (step ``FD_STEP``; zero columns for initial states)."""
        cols = []
        p0 = None
        for j in range(self.k):
            if j not in self.phys:  # an initial state: the model's parameters do not depend on it
                p0 = self.pvec(phi) if p0 is None else p0
                cols.append(np.zeros_like(p0))
                continue
            d = FD_STEP * (1.0 if self.log[j] else max(abs(phi[j]), 1.0))
            e = np.zeros(self.k)
            e[j] = d
            cols.append((self.pvec(phi + e) - self.pvec(phi - e)) / (2 * d))
        return np.stack(cols, axis=1)

    def evaluate(self, phi: np.ndarray, full: bool = False) -> tuple:
        """``(r, J)`` (weighted) and, with ``full``, the model's columns per experiment."""
        phi = np.asarray(phi, float)
        if not full and self._cache is not None and np.array_equal(self._cache[0], phi):
            return self._cache[1], self._cache[2]
        try:
            return self._evaluate(phi, full)
        except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
            # a trial step outside what the model can be built or simulated at (a value out of range,
            # mode shapes that cannot be computed, a blow-up): a residual far above any reached so far,
            # so the trust region rejects the step and shrinks; at the start there is no way around it
            if full or self._size is None:
                raise
            self.failures.append(str(exc))
            return np.full(self._size, 1e10), np.zeros((self._size, self.k))

    def _evaluate(self, phi: np.ndarray, full: bool) -> tuple:
        with np.errstate(over="raise", invalid="raise"):
            vals = self.values(phi)
        if not np.all(np.isfinite(vals)):
            raise FloatingPointError("a parameter overflowed")
        p, P = self.pvec(phi), self.dp_dphi(phi)
        rs, Js, preds = [], [], []
        for ei, (e, (h, u, idx), n) in enumerate(zip(self.exps, self.grids, self.n_use)):
            m_end = idx[n - 1]
            S0 = np.zeros((self.sm.nx, self.k))
            x0 = np.array(e.x0, float)
            for j, (ej, i) in self.init:
                if ej == ei:
                    x0[i], S0[i, j] = phi[j], 1.0
            X, S = self.sm.simulate(x0, S0, h[:m_end], u[: m_end + 1], p, P)
            if not np.all(np.isfinite(X)):
                raise FloatingPointError(
                    f"{e.name}: the simulation became non-finite at the parameters "
                    f"{dict(zip([q.path for q in self.params], self.values(phi)))}"
                )
            cols = list(e.columns)
            Y, dY = self.sm.outputs(X[idx[:n]], S[idx[:n]], p, P, cols)
            preds.append({c: Y[:, i] for i, c in enumerate(cols)})
            for i, c in enumerate(cols):
                w = 1.0 / self.sd[c]
                rs.append(w * (Y[:, i] - e.columns[c][:n]))
                Js.append(w * dY[:, i, :])
        r, J = np.concatenate(rs), np.concatenate(Js)
        self._size = r.size
        self._cache = (phi.copy(), r, J)
        return (r, J, preds) if full else (r, J)

    def column_residuals(self, phi: np.ndarray) -> dict[str, np.ndarray]:
        """The unweighted residuals (model minus data) per column, all records' samples in turn."""
        _, _, preds = self.evaluate(phi, full=True)
        out: dict[str, list[np.ndarray]] = {}
        for e, pr, n in zip(self.exps, preds, self.n_use):
            for c in e.columns:
                out.setdefault(c, []).append(pr[c] - e.columns[c][:n])
        return {c: np.concatenate(v) for c, v in out.items()}


def phi_bounds(params: Sequence[Parameter]) -> tuple[np.ndarray, np.ndarray]:
    """The bounds of the unknowns in ``phi`` (log of the bounds of the log-scaled ones; +-inf when none)."""
    lo, hi = [], []
    for p in params:
        a = -np.inf if p.lower is None else (math.log(p.lower) if p.log else p.lower)
        b = np.inf if p.upper is None else (math.log(p.upper) if p.log else p.upper)
        lo.append(a)
        hi.append(b)
    return np.array(lo), np.array(hi)
