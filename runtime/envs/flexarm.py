"""Gymnasium environments on the compiled model: ``FlexArmEnv`` (one arm) and ``FlexArmVectorEnv``.

Both are built on one ``FlexArmTask`` (``flexlink.runtime.envs.task``: the plant, the substeps, the
bounds, the target draw, the reward, on batches of rows) and step through the same C call, so the
single environment is the vector environment's arithmetic at one row.  This module is the
Gymnasium side only: the spaces, ``reset``/``step``, autoreset, seeding and infos.

State ``x = [theta (r), lambda (sum modes), dtheta (r), dlambda]``: relative joint angles (rad), modal
amplitudes (m: each mode shape is 1 at its link's tip) and their rates.  See docs/gym.md.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..scenario.parse import ScenarioError
from .task import DEFAULT_WEIGHTS, OBSERVATIONS, TASKS, BatchStepper, FlexArmTask, action_array

__all__ = ["DEFAULT_WEIGHTS", "OBSERVATIONS", "TASKS", "FlexArmEnv", "FlexArmTask", "FlexArmVectorEnv"]


def _spaces(task: FlexArmTask):
    obs = spaces.Box(-task.obs_high, task.obs_high, dtype=np.float64)
    act = spaces.Box(-1.0, 1.0, shape=(task.r,), dtype=np.float64)
    return obs, act


class FlexArmEnv(gym.Env):
    """One flexible arm (``flexlink/FlexArm-v0``).

    ``scenario``: a scenario file (validated as on the command line) or a ``Scenario``;
    ``task``: ``"reach"``, ``"rest_to_rest"`` or ``"track"``; ``control_period`` s; ``episode_time``
    s (default the scenario's ``simulation.t_final``; truncation after ``ceil(episode_time /
    control_period)`` steps); ``torque_limit`` N m per joint (default the scenario's ``[optimize]
    torque_limit`` or ``[input] saturation``); ``observation``: ``"modes"`` or ``"tips"``;
    ``substeps`` (default the fewest with ``|s| h <= 2.5``); ``target``: ``"scenario"``, ``"random"`` or
    values; ``target_range`` rad; ``initial_noise`` rad; ``angle_limit`` rad, ``rate_limit`` rad/s,
    ``deflection_limit`` (fraction of the link length): the range; ``reward_weights``. See docs/gym.md.
    """

    # Gymnasium declares metadata an instance attribute of this type (a ClassVar would contradict it)
    # and gymnasium.make reads it from the class: a class-level dict, never mutated
    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 30}  # noqa: RUF012

    def __init__(self, scenario, task: str = "reach", control_period: float = 1e-3, render_mode=None, **options):
        self.task = FlexArmTask(scenario, task, control_period, **options)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ScenarioError(f"render_mode: must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self.observation_space, self.action_space = _spaces(self.task)
        self._stepper = BatchStepper(self.task, 1)
        self._target = np.zeros((1, self.task.stored_dim))
        self._steps = 0
        self._a = np.zeros((1, self.task.r))

    def _obs(self) -> np.ndarray:
        t = np.array([self._steps * self.task.control_period])
        return self.task.observe(self._stepper.X, self._target, t)[0]

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        x0, target = self.task.draw(self.np_random)
        self._stepper.X[0] = x0
        self._target[0] = target
        self._steps = 0
        return self._obs(), {"t": 0.0}

    def step(self, action) -> tuple[np.ndarray, float, bool, bool, dict]:
        tk = self.task
        self._a[0] = action_array(action, (tk.r,))
        self._stepper.step(self._a)
        self._steps += 1
        status = int(self._stepper.status[0])
        t = np.array([self._steps * tk.control_period])
        reward, terms = tk.reward(self._stepper.X, self._stepper.EE, np.clip(self._a, -1, 1), self._target, t)
        terminated = bool(status != 0 or tk.out_of_range(self._stepper.X)[0])
        truncated = bool(self._steps >= tk.max_steps and not terminated)
        info = {"t": float(t[0]), "status": status, **{k: float(v[0]) for k, v in terms.items()}}
        return self._obs(), float(reward[0]), terminated, truncated, info

    @property
    def state(self) -> np.ndarray:
        """The arm's state ``[q; qd]`` (a copy)."""
        return self._stepper.X[0].copy()

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        from .render import draw_arm

        return draw_arm(self.task, self._stepper.X[0], self._target[0], self._steps * self.task.control_period)


class FlexArmVectorEnv(VectorEnv):
    """``num_envs`` arms stepped together: ONE C call advances them all by a control period.

    The arguments are ``FlexArmEnv``'s.  Autoreset follows Gymnasium's default ``NEXT_STEP`` mode: the
    step after an episode ended resets that environment (its action is ignored; reward 0,
    terminated and truncated False).  ``reset(seed=s)`` seeds environment ``i`` with ``s + i``.
    Infos are arrays (with Gymnasium's ``_name`` masks).
    """

    # Gymnasium declares metadata an instance attribute of this type (a ClassVar would contradict it)
    # and gymnasium.make reads it from the class: a class-level dict, never mutated
    metadata: dict[str, Any] = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}  # noqa: RUF012

    def __init__(self, scenario, num_envs: int = 1, task: str = "reach", control_period: float = 1e-3, **options):
        if int(num_envs) != num_envs or int(num_envs) < 1:
            raise ScenarioError(f"num_envs: expected an integer >= 1, got {num_envs!r}")
        self.num_envs = int(num_envs)
        self.task = FlexArmTask(scenario, task, control_period, **options)
        self.single_observation_space, self.single_action_space = _spaces(self.task)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None
        n = self.num_envs
        self._stepper = BatchStepper(self.task, n)
        self._target = np.zeros((n, self.task.stored_dim))
        self._steps = np.zeros(n, dtype=np.int64)
        self._rngs: list[np.random.Generator | None] = [None] * n  # per row, made on first use
        self._autoreset = np.zeros(n, dtype=bool)

    def _reset_rows(self, rows: Iterable[int] | np.ndarray) -> None:
        for i in rows:
            rng = self._rngs[i]
            if rng is None:
                rng = self._rngs[i] = seeding.np_random(None)[0]
            x0, target = self.task.draw(rng)
            self._stepper.X[i] = x0
            self._target[i] = target
            self._steps[i] = 0

    def reset(self, *, seed=None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        n = self.num_envs
        if seed is not None:
            seeds = (
                [int(v) for v in seed]
                if isinstance(seed, (list, tuple, np.ndarray))
                else [int(seed) + i for i in range(n)]
            )
            if len(seeds) != n:
                raise ValueError(f"seed: expected {n} seeds, got {len(seeds)}")
            self._rngs = [seeding.np_random(s)[0] for s in seeds]
            self._np_random, self._np_random_seed = seeding.np_random(seeds[0])
        self._reset_rows(range(n))
        self._autoreset[:] = False
        t = self._steps * self.task.control_period
        info = {"t": t.astype(float), "_t": np.ones(n, bool)}
        return self.task.observe(self._stepper.X, self._target, t), info

    def step(self, actions) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        tk, n = self.task, self.num_envs
        a = action_array(actions, (n, tk.r))
        resetting = self._autoreset.copy()
        self._stepper.step(a)  # every row in the one call; the rows being reset are overwritten below
        self._steps += 1
        t = self._steps * tk.control_period
        reward, terms = tk.reward(self._stepper.X, self._stepper.EE, np.clip(a, -1, 1), self._target, t)
        status = self._stepper.status.astype(np.int64)
        terminated = (status != 0) | tk.out_of_range(self._stepper.X)
        truncated = (self._steps >= tk.max_steps) & ~terminated
        if resetting.any():
            rows = np.flatnonzero(resetting)
            self._reset_rows(rows)
            reward[rows] = 0.0
            terminated[rows] = truncated[rows] = False
            status[rows] = 0
            for v in terms.values():
                v[rows] = 0.0
            t = self._steps * tk.control_period
        self._autoreset = terminated | truncated
        obs = tk.observe(self._stepper.X, self._target, t)
        ones = np.ones(n, bool)
        info = {"t": t.astype(float), "_t": ones, "status": status, "_status": ones}
        for k, v in terms.items():
            info[k], info["_" + k] = v, ones
        return obs, reward, terminated, truncated, info
