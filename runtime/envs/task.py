"""What the Gymnasium environments share, without Gymnasium: ``FlexArmTask`` and the batched C step.

``FlexArmTask`` is everything a scenario file and the arguments fix: the compiled plant, the
substeps, the bounds, the target draw, the reward.  Its methods work on batches of rows, so the
single environment (``flexlink.runtime.envs.flexarm.FlexArmEnv``) is the vector environment's
arithmetic at one row: the same C call (``BatchStepper``: ``rk4_hold_batch``, every row advanced by the
RK4 substeps of one control period with its torques held), the same numpy expressions.

State ``x = [theta (r), lambda (sum modes), dtheta (r), dlambda]``: relative joint angles (rad), modal
amplitudes (m: each mode shape is 1 at its link's tip) and their rates.  See docs/gym.md.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from ..backends.compiled import CompiledModel
from ..backends.threads import threads_for
from ..model.stability import RK4_MARGIN, fastest_linear_rate
from ..scenario.guards import load_checked, validate_input
from ..scenario.parse import Scenario, ScenarioError

__all__ = ["DEFAULT_WEIGHTS", "OBSERVATIONS", "TASKS", "BatchStepper", "FlexArmTask", "action_array"]

TASKS = ("reach", "rest_to_rest", "track")
OBSERVATIONS = ("modes", "tips")
# reward = -sum(weight * term); every term >= 0 (docs/gym.md gives their definitions)
DEFAULT_WEIGHTS = {
    "reach": {"distance": 1.0, "vibration": 100.0, "effort": 1e-3},
    "rest_to_rest": {"angle": 1.0, "rate": 0.1, "vibration": 100.0, "effort": 1e-3},
    "track": {"angle": 1.0, "rate": 0.1, "vibration": 100.0, "effort": 1e-3},
}


def _vector(where: str, value, r: int, positive: bool = False) -> np.ndarray:
    try:
        a = np.broadcast_to(np.asarray(value, dtype=float), (r,)).copy()
    except (ValueError, TypeError):
        raise ScenarioError(f"{where}: expected a number or {r} numbers, got {value!r}") from None
    if not np.all(np.isfinite(a)) or (positive and np.any(a <= 0)):
        raise ScenarioError(f"{where}: expected {'positive ' if positive else ''}finite values, got {a.tolist()}")
    return a


def _positive(where: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ScenarioError(f"{where}: expected a positive number, got {value!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise ScenarioError(f"{where}: expected a positive number, got {value!r}")
    return v


class FlexArmTask:
    """What the environments share: the plant, the integration, the bounds, the draw, the reward.

    Every method takes rows (one per environment); see ``FlexArmEnv`` for the arguments.
    """

    def __init__(
        self,
        scenario,
        task: str = "reach",
        control_period: float = 1e-3,
        episode_time: float | None = None,
        torque_limit=None,
        observation: str = "modes",
        substeps: int | None = None,
        target: Any = "scenario",
        target_range: float = 1.0,
        initial_noise: float = 0.0,
        angle_limit: float = 2 * math.pi,
        rate_limit: float = 1000.0,
        deflection_limit: float = 0.1,
        reward_weights: dict[str, float] | None = None,
    ):
        sc = scenario if isinstance(scenario, Scenario) else load_checked(scenario)
        if task not in TASKS:
            raise ScenarioError(f"task: must be one of {', '.join(TASKS)}, got {task!r}")
        if observation not in OBSERVATIONS:
            raise ScenarioError(f"observation: must be one of {', '.join(OBSERVATIONS)}, got {observation!r}")
        arm = sc.arm
        if arm.model != "nonlinear":
            raise ScenarioError(f"arm.model: the environment runs the compiled nonlinear model, got {arm.model!r}")
        self.scenario, self.arm, self.task, self.observation = sc, arm, task, observation
        self.r, self.nq = arm.r, arm.nq
        self.nx = 2 * self.nq
        self.control_period = _positive("control_period", control_period)
        self.episode_time = _positive("episode_time", sc.simulation.t_final if episode_time is None else episode_time)
        self.max_steps = max(1, math.ceil(self.episode_time / self.control_period - 1e-9))
        self.angle_limit = _positive("angle_limit", angle_limit)
        self.rate_limit = _positive("rate_limit", rate_limit)
        self.deflection_limit = _positive("deflection_limit", deflection_limit)
        self.target_range = _positive("target_range", target_range)
        self.initial_noise = 0.0 if initial_noise == 0 else _positive("initial_noise", initial_noise)

        # the step: RK4 substeps sized by the fastest mode, the same bound `simulate` checks up front
        q0 = np.zeros(self.nq) if sc.simulation.initial_q is None else np.asarray(sc.simulation.initial_q, float)
        self.fastest = fastest_linear_rate(arm, q0)
        need = max(1, math.ceil(self.control_period * self.fastest / RK4_MARGIN - 1e-12))
        if substeps is None:
            self.substeps = need
        else:
            if int(substeps) != substeps or int(substeps) < 1:
                raise ScenarioError(f"substeps: expected an integer >= 1, got {substeps!r}")
            self.substeps = int(substeps)
            if self.fastest * self.control_period / self.substeps > RK4_MARGIN:
                raise ScenarioError(
                    f"substeps: the arm's fastest mode has |s| = {self.fastest:.4g} rad/s, so RK4 needs a step "
                    f"below {RK4_MARGIN / self.fastest:.3g} s: at least {need} substeps of the control period "
                    f"{self.control_period:g} s (got {self.substeps})"
                )
        self.h = self.control_period / self.substeps

        self.limit = self._torque_limit(sc, torque_limit)
        self.cm = CompiledModel(arm)
        self.p = self.cm.p
        self.x_initial = np.concatenate(
            [q0, np.zeros(self.nq) if sc.simulation.initial_qd is None else np.asarray(sc.simulation.initial_qd, float)]
        )

        # geometry: tip deflections w = W q, link lengths, the first frequency of each flexible link
        self.W = arm.tip_matrix()
        modes = np.array(arm.modes)
        self._flex = np.flatnonzero(modes > 0)  # links with modes, and where their modes start
        self._starts = (np.cumsum(modes) - modes)[self._flex]
        self._phiL = self.W[:, self.r :].sum(axis=0)  # each modal column has one non-zero entry: its link's
        self.L = np.array([lk.length for lk in arm.links])
        self.omega1 = np.array([arm.link_frequencies(i)[0] if n else 1.0 for i, n in enumerate(arm.modes)])
        self.reach_radius = float(self.L.sum())
        self.weights = dict(DEFAULT_WEIGHTS[task])
        for k, v in (reward_weights or {}).items():
            if k not in self.weights:
                raise ScenarioError(f"reward_weights.{k}: unknown term (the {task} task has {', '.join(self.weights)})")
            self.weights[k] = 0.0 if v == 0 else _positive(f"reward_weights.{k}", v)

        # bounds of the state (leaving them ends the episode: the model's range)
        r = self.r
        link_of = (
            np.concatenate([np.full(n, i) for i, n in enumerate(arm.modes)]).astype(int)
            if sum(arm.modes)
            else np.zeros(0, int)
        )
        phiL = np.abs(self.W[link_of, r + np.arange(self.nq - r)]) if link_of.size else np.zeros(0)
        lam_max = self.deflection_limit * self.L[link_of] / np.maximum(phiL, 1e-3)
        self.state_high = np.concatenate(
            [np.full(r, self.angle_limit), lam_max, np.full(r, self.rate_limit), lam_max * self.fastest]
        )
        # tips: |w_i| = |sum_j phi_ij(L) lam_ij| <= sum_j |phi_ij(L)| lam_max_ij, so the tip bounds hold
        # whenever the state is inside its range
        self.w_max = np.zeros(r)
        if link_of.size:
            np.add.at(self.w_max, link_of, phiL * lam_max)

        self._setup_target(sc, target)
        if observation == "modes":
            state_hi = self.state_high
        else:
            state_hi = np.concatenate(
                [np.full(r, self.angle_limit), np.full(r, self.rate_limit), self.w_max, self.w_max * self.fastest]
            )
        self.obs_high = np.concatenate([state_hi, self.target_high])
        self.stored_dim = 0 if task == "track" else self.target_dim  # track's target is the path at t
        self.obs_dim = self.obs_high.size

    # ------------------------------------------------------------------ set-up
    def _torque_limit(self, sc, value) -> np.ndarray:
        r = self.r
        if value is not None:
            return _vector("torque_limit", value, r, positive=True)
        if isinstance(sc.raw.get("optimize"), dict) and "torque_limit" in sc.raw["optimize"]:
            return _vector("optimize.torque_limit", sc.raw["optimize"]["torque_limit"], r, positive=True)
        if sc.input.get("type") == "controller" and "saturation" in sc.input:
            return _vector("input.saturation", sc.input["saturation"], r, positive=True)
        raise ScenarioError(
            "torque_limit: the scenario has none ([optimize] torque_limit or [input] saturation); "
            "pass torque_limit= (N m per joint, > 0)"
        )

    def _scenario_path(self, sc):
        """The scenario's rest-to-rest joint path: ``[input.trajectory]`` or the rigid inverse dynamics'."""
        from ..model.paths import RestToRest

        inp = sc.input
        if inp.get("type") == "rigid_inverse_dynamics":
            return RestToRest(inp["initial"], inp["final"], inp["duration"], int(inp["path"][4:]))
        if inp.get("type") == "controller" and inp.get("controller") in ("imc", "rlc"):
            return validate_input(sc).path
        return None

    def _setup_target(self, sc, target):
        r = self.r
        self.path: Callable[..., np.ndarray] | None = None  # the track task's joint path
        self.fixed_target = None
        if self.task == "reach":
            self.target_dim = 2
            self.target_high = np.full(2, self.reach_radius)
            if not (isinstance(target, str) and target in ("scenario", "random")):
                t = _vector("target", target, 2)
                if np.linalg.norm(t) > self.reach_radius:
                    raise ScenarioError(f"target: {t.tolist()} is beyond the arm's reach ({self.reach_radius:g} m)")
                self.fixed_target = t
        elif self.task == "rest_to_rest":
            self.target_dim = r
            self.target_high = np.full(r, self.angle_limit)
            if isinstance(target, str) and target == "scenario":
                path = self._scenario_path(sc)
                if path is not None:
                    self.fixed_target = np.asarray(path.x1, float).copy()
                elif isinstance(sc.raw.get("optimize"), dict) and "final" in sc.raw["optimize"]:
                    self.fixed_target = _vector("optimize.final", sc.raw["optimize"]["final"], r)
            elif not (isinstance(target, str) and target == "random"):
                self.fixed_target = _vector("target", target, r)
            if self.fixed_target is not None and np.any(np.abs(self.fixed_target) > self.angle_limit):
                raise ScenarioError(f"target: {self.fixed_target.tolist()} beyond angle_limit {self.angle_limit:g} rad")
        else:
            self.path = self._scenario_path(sc)
            if self.path is None:
                raise ScenarioError(
                    "input: the track task follows the scenario's path: [input] "
                    "rigid_inverse_dynamics, or a controller (imc, rlc) with [input.trajectory]"
                )
            self.target_dim = 2 * r
            self.target_high = np.concatenate([np.full(r, self.angle_limit), np.full(r, self.rate_limit)])

    # ------------------------------------------------------------------ episodes
    def draw(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """``(x0 (nx,), target (target_dim,) or None for track)`` of a new episode from ``rng``."""
        x0 = self.x_initial.copy()
        if self.initial_noise:
            x0[: self.r] += rng.uniform(-self.initial_noise, self.initial_noise, self.r)
        if self.task == "track":
            return x0, np.zeros(0)
        if self.fixed_target is not None:
            return x0, self.fixed_target.copy()
        angles = rng.uniform(-self.target_range, self.target_range, self.r)
        if self.task == "rest_to_rest":
            return x0, angles
        q = np.zeros(self.nq)
        q[: self.r] = angles
        return x0, self.cm.shadow(q)[0]  # the rigid arm's end effector at those joint angles

    def reference(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Track: ``(theta_d, dtheta_d)`` (N, r) each at times ``t`` (N,)."""
        if self.path is None:
            raise RuntimeError(f"the {self.task!r} task has no reference path (only 'track' has one)")
        return self.path(t), self.path(t, 1)

    def observe(self, X: np.ndarray, target: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Observations (N, obs_dim) of states ``X`` (N, nx), targets (N, target_dim), times (N,)."""
        r, nq = self.r, self.nq
        if self.observation == "modes":
            parts = [X]
        else:
            q, qd = X[:, :nq], X[:, nq:]
            parts = [q[:, :r], qd[:, :r], self._deflection(q), self._deflection(qd)]
        if self.task == "track":
            parts.extend(self.reference(t))
        else:
            parts.append(target)
        return np.clip(np.concatenate(parts, axis=1), -self.obs_high, self.obs_high)

    def _deflection(self, q: np.ndarray) -> np.ndarray:
        """``W q`` (N, r): per link, the sum of its modes' ``phi_ij(L) lambda_ij`` in order (the same
        arithmetic for any number of rows, unlike a BLAS product)."""
        out = np.zeros((q.shape[0], self.r))
        if self._flex.size:
            out[:, self._flex] = np.add.reduceat(q[:, self.r :] * self._phiL, self._starts, axis=1)
        return out

    def out_of_range(self, X: np.ndarray) -> np.ndarray:
        """Rows (N,) outside the model's range: a link whose tip deflection exceeds its length (the rule
        `simulate` stops on; a non-finite state is the C call's status), or a state outside the
        observation's bounds."""
        tip = np.any(np.abs(self._deflection(X[:, : self.nq])) > self.L, axis=1)
        return tip | np.any(np.abs(X) > self.state_high, axis=1)

    def reward(
        self, X: np.ndarray, ee: np.ndarray, a: np.ndarray, target: np.ndarray, t: np.ndarray
    ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """``(reward (N,), terms)``: ``terms`` the unweighted terms (N,) each, reward = -sum weight * term."""
        r, nq = self.r, self.nq
        q, qd = X[:, :nq], X[:, nq:]
        w, wd = self._deflection(q), self._deflection(qd)
        terms = {}
        if self.task == "reach":
            d = ee[:, :2] - target
            terms["distance"] = (d[:, 0] ** 2 + d[:, 1] ** 2) / self.reach_radius**2
        else:
            thd_d: np.ndarray | float
            if self.task == "rest_to_rest":
                th_d, thd_d = target, 0.0
            else:
                th_d, thd_d = self.reference(t)
            terms["angle"] = np.sum((q[:, :r] - th_d) ** 2, axis=1)
            terms["rate"] = np.sum((qd[:, :r] - thd_d) ** 2, axis=1)
        terms["vibration"] = np.sum((w**2 + (wd / self.omega1) ** 2) / self.L**2, axis=1)
        terms["effort"] = np.sum(a * a, axis=1) / r
        reward = np.zeros(X.shape[0])
        for k, v in terms.items():
            reward -= self.weights[k] * v
        return reward, terms


def action_array(a: Any, shape: tuple[int, ...]) -> np.ndarray:
    """An action as a float array of exactly ``shape`` (else a ValueError naming both shapes)."""
    a = np.asarray(a, dtype=float)
    if a.shape != shape:
        raise ValueError(f"action: expected shape {shape}, got {a.shape}")
    return a


class BatchStepper:
    """The C call of one control period for ``n`` rows, its buffers and pointers made once."""

    def __init__(self, task: FlexArmTask, n: int):
        cm = task.cm
        self.n, self.task = n, task
        self.X = np.zeros((n, task.nx))
        self.U = np.zeros((n, task.r))
        self.EE = np.zeros((n, 4))
        self.status = np.zeros(n, dtype=np.intc)
        lib, ffi = cm.lib, cm.lib.ffi
        # the rows on the model's threads (bit-identical to one thread: runtime/backends/compiled.py)
        self.fn = lib.fn("rk4_hold_batch_threads")
        self._p = cm.p
        self.args = (
            n,
            lib.ptr(self.X),
            lib.ptr(self.U),
            lib.ptr(self._p),
            0,
            task.h,
            task.substeps,
            lib.ptr(self.EE),
            ffi.cast("int *", ffi.from_buffer(self.status)),
            min(n, threads_for(cm.threads, 4 * task.substeps * n)),
        )

    def step(self, a: np.ndarray) -> None:
        """Torques ``limit * clip(a, -1, 1)`` held over one control period for every row."""
        np.multiply(np.clip(a, -1.0, 1.0), self.task.limit, out=self.U)
        self.fn(*self.args)
