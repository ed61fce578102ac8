"""The design of the integral-manifold controller (IMC) and the rigid-link controller (RLC): ``mu`` and
``eps`` over the operating range, the boundary-layer matrices ``A_z, B_z`` at the schedule's operating
points, ``K_c`` by LQR or pole placement and ``K_o`` by pole placement (scipy's Yang-Tits, or one pole
pair per mode) at each, with Hurwitz checks (numpy/scipy, no CasADi).  The closed loop that runs
these gains is ``flexlink.runtime.control.imc``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from scipy.linalg import solve_continuous_are
from scipy.signal import place_poles

from ..model.trajectories import PolynomialPath
from .errors import DesignError

if TYPE_CHECKING:
    from ..model.arm import Arm

__all__ = ["PLANT_FACTOR_KEYS", "ControllerSpec", "Design", "design", "modal_observer_gain", "plant_arm"]

# [input.plant_factors]: the simulated arm's value = factor x the scenario's (the controller is designed
# and runs on the scenario's arm), per link
PLANT_FACTOR_KEYS = ("EI", "mass_per_length", "tip_mass", "tip_inertia", "hub_inertia")


@dataclass
class ControllerSpec:
    kind: str  # "imc" | "rlc"
    path: PolynomialPath
    KP: np.ndarray
    KD: np.ndarray
    fast_design: str = "lqr"
    q_weight: float = 1.0
    r_weight: float = 1.0
    poles: np.ndarray | None = None
    observer_poles: np.ndarray | None = None
    observer_factor: float = 2.0
    observer_placement: str = "yt"  # "yt": scipy place_poles (Yang-Tits); "modal": one pole pair per mode
    schedule_joint: int = 1  # 0-based
    schedule_range: tuple = (0.0, 0.0)
    schedule_points: int = 1
    actuators: list[int] = field(default_factory=list)  # 0-based
    saturation: np.ndarray | None = None
    noise: np.ndarray | None = None  # std of theta (r), theta' (r), Lambda (nL) measurements
    noise_seed: int = 0
    plant_factors: dict[str, np.ndarray] = field(default_factory=dict)  # model error, see plant_arm
    sample_time: float | None = None  # sampled-data controller (runtime/control/sampled.py); None: continuous
    delay_samples: int = 0  # 0 | 1 samples of computation delay (sampled-data only)
    resolution: np.ndarray | None = None  # quantisation step of each measurement (0: none; sampled-data only)


def plant_arm(arm: Arm, spec: ControllerSpec) -> Arm:
    """The arm that is simulated: ``arm`` with ``[input.plant_factors]`` applied (``arm`` itself when there
    are none).  The controller (design, manifold terms) always uses ``arm``: a model error."""
    if not spec.plant_factors:
        return arm
    from dataclasses import replace

    from ..model.arm import Arm

    links = [
        replace(lk, **{k: getattr(lk, k) * float(f[i]) for k, f in spec.plant_factors.items()})
        for i, lk in enumerate(arm.links)
    ]
    return Arm(links, gravity=arm.gravity, hub_inertia=arm.hub_inertia, model=arm.model)


# ------------------------------------------------------------------------------------------ design


@dataclass
class Design:
    mu: float
    eps: float
    grid: np.ndarray  # schedule points of the scheduled joint (relative angle)
    Kc: np.ndarray  # (points, r, 2 nL)
    Ko: np.ndarray  # (points, 2 nL, nL)
    controller_poles: list[np.ndarray]
    observer_poles: list[np.ndarray]


def _operating_q(arm, spec, value):
    q = np.zeros(arm.nq)
    q[spec.schedule_joint] = value
    return q


def design(arm, spec: ControllerSpec) -> Design:
    """``mu`` and the scheduled fast gains; raises if any operating point is not stabilized."""
    from ..model.numeric import NumericModel

    nm = NumericModel(arm)
    r, nq = arm.r, arm.nq
    nL = nq - r
    KLL = nm.Kq[r:, r:]
    lo, hi = spec.schedule_range
    grid = np.linspace(lo, hi, spec.schedule_points) if spec.schedule_points > 1 else np.array([lo])
    fine = np.linspace(lo, hi, max(4 * spec.schedule_points, 2)) if hi > lo else grid
    mus = []
    for v in fine:
        J = np.linalg.inv(nm.mass_matrix(_operating_q(arm, spec, v))[0])
        mus.append(np.min(np.real(np.linalg.eigvals(J[r:, r:] @ KLL))))
    mu = float(min(mus))
    if mu <= 0:
        raise DesignError("arm: (J_LL)_0 K_LL has a non-positive eigenvalue; no singular-perturbation form")
    Kc_t, Ko_t, cps, ops = [], [], [], []
    Cz = np.hstack([np.eye(nL), np.zeros((nL, nL))])
    for v in grid:
        J = np.linalg.inv(nm.mass_matrix(_operating_q(arm, spec, v))[0])
        Az = np.block([[np.zeros((nL, nL)), np.eye(nL)], [-J[r:, r:] @ KLL / mu, np.zeros((nL, nL))]])
        Bz = np.vstack([np.zeros((nL, r)), J[:r, r:].T])[:, spec.actuators]
        if spec.fast_design == "lqr":
            Q = spec.q_weight * np.eye(2 * nL)
            R = spec.r_weight * np.eye(len(spec.actuators))
            P = solve_continuous_are(Az, Bz, Q, R)
            K = np.linalg.solve(R, Bz.T @ P)
        else:
            if spec.poles is None:
                raise DesignError("input.fast.design = 'poles' needs the fast subsystem's poles")
            K = place_poles(Az, Bz, spec.poles, method="YT").gain_matrix
        cl = np.linalg.eigvals(Az - Bz @ K)
        if np.max(cl.real) >= 0:
            raise DesignError(
                f"input.fast: the fast loop is not Hurwitz at joint {spec.schedule_joint + 1} = {v:.4g} rad "
                f"(eigenvalues {np.round(cl, 4).tolist()})"
            )
        obs = spec.observer_poles if spec.observer_poles is not None else spec.observer_factor * cl
        if spec.observer_placement == "modal":
            Ko = modal_observer_gain(J[r:, r:] @ KLL / mu, obs)
        else:
            Ko = place_poles(Az.T, Cz.T, _distinct(obs), method="YT").gain_matrix.T
        ol = np.linalg.eigvals(Az - Ko @ Cz)
        if np.max(ol.real) >= 0:
            raise DesignError(
                f"input.fast: the observer is not Hurwitz at joint {spec.schedule_joint + 1} = {v:.4g} rad"
            )
        Kfull = np.zeros((r, 2 * nL))
        Kfull[spec.actuators] = K
        Kc_t.append(Kfull)
        Ko_t.append(Ko)
        cps.append(cl)
        ops.append(ol)
    return Design(mu, 1.0 / np.sqrt(mu), grid, np.array(Kc_t), np.array(Ko_t), cps, ops)


def _pole_pairs(poles):
    """Split ``2 n`` poles into ``n`` pairs (conjugate pairs, then the real poles two by two in order of
    magnitude), sorted by the pair's mean magnitude."""
    p = np.asarray(poles, complex)
    used, pairs = np.zeros(p.size, bool), []
    tol = 1e-9 * max(np.abs(p).max(), 1.0)
    for i in np.argsort(np.abs(p)):
        if used[i] or abs(p[i].imag) <= tol:
            continue
        j = [k for k in range(p.size) if not used[k] and k != i and abs(p[k] - np.conj(p[i])) <= 1e-6 * abs(p[i])]
        if not j:
            raise DesignError(f"input.fast.observer_poles: {p[i]} has no complex-conjugate partner")
        used[[i, j[0]]] = True
        pairs.append((p[i], p[j[0]]))
    reals = sorted((p[k].real for k in range(p.size) if not used[k]), key=abs)
    pairs += [(complex(a), complex(b)) for a, b in zip(reals[0::2], reals[1::2])]
    return sorted(pairs, key=lambda ab: abs(ab[0]) + abs(ab[1]))


def modal_observer_gain(Abar: np.ndarray, poles) -> np.ndarray:
    """Observer gain for ``A_z = [[0, I], [-Abar, 0]]``, ``C_z = [I, 0]`` placing one pole pair per mode.

    ``Abar = (J_LL)_0 K_LL / mu`` is a product of two symmetric positive-definite matrices, so
    ``Abar = V diag(w^2) V^-1`` with real ``V`` and ``w^2 > 0``.  In the modal coordinates ``eta = V^-1 z1``
    the error dynamics separate into ``s^2 + l1_k s + w_k^2 + l2_k`` per mode; the k-th slowest mode
    gets the k-th smallest pole pair ``(a, b)``: ``l1_k = -(a + b)``, ``l2_k = a b - w_k^2``.  With
    several measured outputs the poles alone do not fix the gain; this choice does (scipy's Yang-Tits
    placement, ``observer_placement = "yt"``, picks another gain for the same poles).
    """
    w2, V = np.linalg.eig(Abar)
    if np.max(np.abs(np.imag(w2))) > 1e-9 * np.max(np.abs(w2)) or np.min(np.real(w2)) <= 0:
        raise DesignError("arm: (J_LL)_0 K_LL has complex or non-positive eigenvalues; no modal observer")
    order = np.argsort(np.real(w2))
    w2, V = np.real(w2[order]), np.real(V[:, order])
    pairs = _pole_pairs(poles)
    n = w2.size
    if len(pairs) != n:
        raise DesignError(f"input.fast.observer_poles: need {n} pairs (conjugate or two real), got {len(pairs)}")
    l1 = np.array([-(a + b).real for a, b in pairs])
    l2 = np.array([(a * b).real for a, b in pairs]) - w2
    Vi = np.linalg.inv(V)
    return np.vstack([V @ np.diag(l1) @ Vi, V @ np.diag(l2) @ Vi])


def _distinct(poles):
    """place_poles needs each pole's multiplicity <= rank(B): nudge exact repeats apart (1e-6)."""
    out = np.array(poles, complex)
    for i in range(out.size):
        for j in range(i):
            if abs(out[i] - out[j]) < 1e-9 * max(abs(out[i]), 1):
                out[i] = out[i] * (1 + 1e-6)
    return out
