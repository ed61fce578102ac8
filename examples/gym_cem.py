"""A linear policy for rest_to_rest on the ch2 Ex3 arm, improved by the cross-entropy method in numpy.

    python examples/gym_cem.py [--iterations 30] [--population 32] [--episode-time 1.0]

Prints the progress, then one JSON line: the returns, residual vibrations and final joint-angle errors
of the three policies, and the gains.

The policy is linear state feedback on the error to the target, ``a = clip(K f)``, with the features
``f = [theta - theta*, dtheta / 100, lambda / 0.01, dlambda / 100]`` (rad, rad/s, m, m/s; the scales
make K's entries of similar effect).  The cross-entropy method: each iteration draws ``population``
gain matrices from a Gaussian (mean K, per-entry deviation sigma; the mean itself is the first), runs
them for one episode and refits K and sigma to the best quarter.  The whole population runs at once as
the rows of ONE ``FlexArmVectorEnv`` (every row its own gains, all stepped in one C call per step), so
an iteration is one episode.  (A plain random search along return differences diverges here: the
light hubs make the joint rates ring under any jerky torque, and a gradient step overshoots.)
Starts from K = 0, the zero-torque policy, and prints the return against it and against the rigid
arm's inverse-dynamics quintic (open loop, the scenario's own input), with the residual vibration
(the last 20 % of the episode) of each.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from flexlink.runtime.envs import FlexArmVectorEnv

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = str(ROOT / "scenarios" / "ch2_ex3.toml")
KW = dict(task="rest_to_rest", control_period=1e-3, episode_time=1.0, torque_limit=[40.0, 20.0])


def features(obs: np.ndarray, r: int, nq: int) -> np.ndarray:
    """Rows of ``[theta - theta*, dtheta / 100, lambda / 0.01, dlambda / 100]`` from observations ("modes")."""
    q, qd, target = obs[:, :nq], obs[:, nq:2 * nq], obs[:, 2 * nq:2 * nq + r]
    return np.concatenate([q[:, :r] - target, qd[:, :r] / 100.0, q[:, r:] / 0.01, qd[:, r:] / 100.0], axis=1)


def rollout(venv: FlexArmVectorEnv, gains: np.ndarray, seed: int = 0, open_loop=None):
    """Returns (num_envs,), residual vibration (mean of the vibration term over the last 20 %) and the
    final joint-angle error (largest over the joints, rad) of one episode of each row's policy
    ``gains[i]`` (r x features); ``open_loop`` (steps, r) actions instead."""
    tk = venv.task
    obs, _ = venv.reset(seed=seed)
    n = venv.num_envs
    ret, vib = np.zeros(n), np.zeros(n)
    alive = np.ones(n, bool)
    tail = int(0.8 * tk.max_steps)
    for k in range(tk.max_steps):
        if open_loop is not None:
            a = np.broadcast_to(open_loop[k], (n, tk.r))
        else:
            a = np.clip(np.einsum("nij,nj->ni", gains, features(obs, tk.r, tk.nq)), -1.0, 1.0)
        obs, rew, term, trunc, info = venv.step(a)
        ret += np.where(alive, rew, 0.0)
        if k >= tail:
            vib += np.where(alive, info["vibration"], 0.0) / (tk.max_steps - tail)
        ret[alive & term] -= 1e3  # left the model's range: penalised, and its episode is over
        alive &= ~(term | trunc)
    err = np.abs(obs[:, :tk.r] - obs[:, 2 * tk.nq:2 * tk.nq + tk.r]).max(axis=1)
    return ret, vib, err


def quintic_actions(venv: FlexArmVectorEnv) -> np.ndarray:
    """The scenario's rigid inverse-dynamics quintic as actions held over each control period (the
    torque at its midpoint), divided by the torque limit."""
    from flexlink.runtime.model.paths import RestToRest
    tk = venv.task
    inp = tk.scenario.input
    path = RestToRest(inp["initial"], inp["final"], inp["duration"], int(inp["path"][4:]))
    t = (np.arange(tk.max_steps) + 0.5) * tk.control_period
    tau = tk.cm.rigid_inverse_dynamics(path(t), path(t, 1), path(t, 2))
    return tau / tk.limit


def search(iterations: int = 30, population: int = 32, sigma: float = 0.05, seed: int = 0,
           verbose: bool = True):
    """The cross-entropy method from K = 0; returns ``(K, history)``, history the return of the mean
    gains K at each iteration (the population's first row: the mean, run unperturbed)."""
    rng = np.random.default_rng(seed)
    venv = FlexArmVectorEnv(SCENARIO, num_envs=population, **KW)
    tk = venv.task
    nf = 2 * tk.nq
    elites = max(2, population // 4)
    K, sd = np.zeros((tk.r, nf)), np.full((tk.r, nf), sigma)
    history = []
    for it in range(iterations):
        pop = K + sd * rng.standard_normal((population, tk.r, nf))
        pop[0] = K
        ret, _, _ = rollout(venv, pop)
        history.append(float(ret[0]))
        if verbose:
            print(f"iteration {it + 1:3d}: return of K {ret[0]:10.2f}, best of the population {ret.max():10.2f}",
                  flush=True)
        best = pop[np.argsort(-ret)[:elites]]
        K, sd = best.mean(axis=0), best.std(axis=0) + 0.01 * sigma  # a floor keeps it searching
    return K, history


def main():
    global KW
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--iterations", type=int, default=30)
    ap.add_argument("--population", type=int, default=32)
    ap.add_argument("--episode-time", type=float, default=KW["episode_time"])
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    KW = dict(KW, episode_time=args.episode_time)
    one = FlexArmVectorEnv(SCENARIO, num_envs=1, **KW)
    tk = one.task
    zero, zero_vib, zero_err = rollout(one, np.zeros((1, tk.r, 2 * tk.nq)))
    quint, quint_vib, quint_err = rollout(one, None, open_loop=quintic_actions(one))
    K, history = search(args.iterations, args.population, seed=args.seed)
    ret, vib, err = rollout(one, K[None])
    print(f"\nover {KW['episode_time']} s: return (higher is better), residual vibration (last 20 %), "
          "final joint-angle error (rad)")
    print(f"  zero torque                      {zero[0]:10.2f}   {zero_vib[0]:.3e}   {zero_err[0]:.3e}")
    print(f"  rigid inverse-dynamics quintic   {quint[0]:10.2f}   {quint_vib[0]:.3e}   {quint_err[0]:.3e}")
    print(f"  linear policy, cross-entropy     {ret[0]:10.2f}   {vib[0]:.3e}   {err[0]:.3e}")
    print(json.dumps({
        "episode_time": KW["episode_time"], "iterations": args.iterations, "population": args.population,
        "return": {"zero": float(zero[0]), "quintic": float(quint[0]), "policy": float(ret[0])},
        "residual_vibration": {"zero": float(zero_vib[0]), "quintic": float(quint_vib[0]), "policy": float(vib[0])},
        "final_angle_error": {"zero": float(zero_err[0]), "quintic": float(quint_err[0]), "policy": float(err[0])},
        "history": history, "gains": K.tolist()}))


if __name__ == "__main__":
    main()
