"""flexlink.gym: the Gymnasium environments on the compiled model (ch2 Ex3 arm, r = 2, two modes a link)."""
from pathlib import Path

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")
pytest.importorskip("cffi")

from flexlink.runtime.backends.build import compiler  # noqa: E402

if compiler() is None:
    pytest.skip("no C compiler: the environments run the compiled model", allow_module_level=True)

import flexlink.gym  # noqa: E402,F401  (registers flexlink/FlexArm-v0)
from flexlink.gym import FlexArmEnv, FlexArmVectorEnv  # noqa: E402
from flexlink.runtime.scenario.parse import ScenarioError  # noqa: E402
from flexlink.runtime.model.stability import RK4_MARGIN  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CH2 = str(ROOT / "scenarios" / "ch2_ex3.toml")
LIMIT = [20.0, 10.0]  # N m: ch2 Ex3 has no torque limit of its own


@pytest.mark.slow  # the first test of the module loads the compiled library (several seconds)
@pytest.mark.parametrize("task, observation", [("reach", "modes"), ("rest_to_rest", "tips"), ("track", "modes")])
def test_check_env_passes(task, observation):
    from gymnasium.utils.env_checker import check_env
    env = gym.make("flexlink/FlexArm-v0", scenario=CH2, task=task, torque_limit=LIMIT, observation=observation)
    check_env(env.unwrapped)
    obs, _ = env.reset(seed=3)
    assert env.observation_space.contains(obs)


def test_step_is_rk4_with_held_torque_and_the_fastest_modes_substeps():
    """One env step = ``substeps`` RK4 steps of x' = f(x, u) with u = limit * action held, computed here
    from the compiled state derivative.  Both sides do the same IEEE operations in the same order
    (no contraction: gcc -O2 without -ffp-contract=fast on a target without FMA by default, and numpy's
    elementwise ops), so they agree exactly in practice; the bound 1e-12 (relative to the state's
    size, ~1) allows a few roundings a step (~1e-16 each) grown over 30 steps by at most
    (1 + |s| h)^k with |s| h <= 2.5 per substep on the fastest mode only, and stays far below any
    wrong-stage or wrong-substep difference (~1e-6 here)."""
    env = FlexArmEnv(CH2, task="rest_to_rest", torque_limit=LIMIT, rate_limit=1e3)
    tk = env.task
    # the fewest substeps with |s| h within RK4's margin, the bound simulate checks up front
    assert tk.fastest * tk.h <= RK4_MARGIN < tk.fastest * tk.control_period / (tk.substeps - 1 or 1e-300)
    assert tk.substeps == 2  # ch2 Ex3: |s| = 2929 rad/s, 1 ms / 2.5 * 2929 = 1.17 -> 2
    env.reset(seed=0)
    cm = tk.cm
    x = env.state
    rng = np.random.default_rng(5)
    for _ in range(30):
        a = rng.uniform(-1, 1, 2)
        u = np.asarray(LIMIT) * a
        for _ in range(tk.substeps):
            h = tk.h
            k1 = cm.state_derivative(x, u)
            k2 = cm.state_derivative(x + h / 2 * k1, u)
            k3 = cm.state_derivative(x + h / 2 * k2, u)
            k4 = cm.state_derivative(x + h * k3, u)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        obs, _, term, trunc, _ = env.step(a)
        assert not (term or trunc)
        assert np.max(np.abs(env.state - x)) <= 1e-12 * max(1.0, np.max(np.abs(x)))
        assert np.array_equal(obs[:12], env.state)  # observation "modes": the state, then the target
    assert np.abs(x[:2]).max() > 1e-3  # the arm did move


def test_too_few_substeps_are_refused_with_the_bound():
    with pytest.raises(ScenarioError, match=r"substeps: .* at least 2 substeps"):
        FlexArmEnv(CH2, torque_limit=LIMIT, substeps=1)


def test_torque_limit_is_needed_and_checked():
    with pytest.raises(ScenarioError, match="torque_limit: the scenario has none"):
        FlexArmEnv(CH2)
    with pytest.raises(ScenarioError, match="torque_limit: expected positive"):
        FlexArmEnv(CH2, torque_limit=[1.0, -1.0])
    with pytest.raises(ScenarioError, match="task: must be one of"):
        FlexArmEnv(CH2, task="fly", torque_limit=LIMIT)
    with pytest.raises(ScenarioError, match="reward_weights.speed: unknown term"):
        FlexArmEnv(CH2, torque_limit=LIMIT, reward_weights={"speed": 1.0})
    with pytest.raises(ScenarioError, match="reward_weights.effort: expected a positive number"):
        FlexArmEnv(CH2, torque_limit=LIMIT, reward_weights={"effort": -1.0})
    with pytest.raises(ScenarioError, match="initial_noise: expected a positive number"):
        FlexArmEnv(CH2, torque_limit=LIMIT, initial_noise="a lot")


def test_reset_is_reproducible_and_rewards_are_the_documented_sum():
    env = FlexArmEnv(CH2, task="reach", torque_limit=LIMIT, episode_time=0.02)
    runs = []
    for seed in (7, 7, 8):
        obs, _ = env.reset(seed=seed)
        rows = [obs]
        rng = np.random.default_rng(0)
        for _ in range(20):
            obs, reward, term, trunc, info = env.step(rng.uniform(-1, 1, 2))
            w = env.task.weights
            assert reward == pytest.approx(-sum(w[k] * info[k] for k in w), rel=1e-14, abs=1e-300)
            rows.append(obs)
        assert trunc and not term  # 20 steps of 1 ms: the episode's length
        runs.append(np.array(rows))
    assert np.array_equal(runs[0], runs[1])
    assert not np.array_equal(runs[0][0, -2:], runs[2][0, -2:])  # another seed, another target
    # the target is the rigid arm's end effector at joint angles within target_range: within reach
    assert np.linalg.norm(runs[0][0, -2:]) <= 1.0


def test_initial_noise_and_seed_lists():
    env = FlexArmEnv(CH2, task="rest_to_rest", torque_limit=LIMIT, initial_noise=0.1)
    a, b = env.reset(seed=4)[0], env.reset(seed=5)[0]
    assert np.all(np.abs(a[:2]) <= 0.1) and np.abs(a[:2]).max() > 0 and not np.array_equal(a[:2], b[:2])
    assert np.all(a[2:12] == 0)  # modes and rates start at rest (the scenario's initial state)
    venv = FlexArmVectorEnv(CH2, num_envs=2, task="rest_to_rest", torque_limit=LIMIT, initial_noise=0.1)
    obs, _ = venv.reset(seed=np.array([5, 4]))
    assert np.array_equal(obs[0], b) and np.array_equal(obs[1], a)


def test_rest_to_rest_takes_the_scenarios_final_angles():
    env = FlexArmEnv(CH2, task="rest_to_rest", torque_limit=LIMIT)
    obs, _ = env.reset(seed=1)
    assert np.array_equal(obs[-2:], [0.785, -0.785])
    env = FlexArmEnv(CH2, task="rest_to_rest", torque_limit=LIMIT, target="random", target_range=0.5)
    obs, _ = env.reset(seed=1)
    assert np.all(np.abs(obs[-2:]) <= 0.5) and not np.array_equal(obs[-2:], [0.785, -0.785])


def test_leaving_the_range_terminates_and_keeps_the_observation_in_its_space():
    env = FlexArmEnv(CH2, task="reach", torque_limit=[200.0, 100.0], rate_limit=2.0)
    env.reset(seed=0)
    for _ in range(200):
        obs, _, term, trunc, _ = env.step(np.ones(2))
        assert env.observation_space.contains(obs)
        if term:
            break
    assert term and not trunc
    assert np.abs(env.state[6:8]).max() > 2.0  # the joint rate left its bound


def test_a_tip_deflection_beyond_the_link_terminates_whatever_the_bounds():
    env = FlexArmEnv(CH2, task="reach", torque_limit=LIMIT, deflection_limit=10.0)  # bounds of 5 m a mode
    env.reset(seed=0)
    assert not env.step(np.zeros(2))[2]
    env._stepper.X[0, 2:4] = [0.3, 0.25]  # link 1's tip at 0.55 m from its base tangent (L = 0.5 m)
    obs, _, term, trunc, info = env.step(np.zeros(2))
    assert info["status"] == 0  # the integration itself went through: the tip rule ended it
    assert term and not trunc and env.observation_space.contains(obs)


def test_a_failed_row_keeps_its_state():
    """rk4_hold_batch: a row whose mass matrix fails (absurd torques) keeps its starting state and says so."""
    env = FlexArmEnv(CH2, task="reach", torque_limit=LIMIT)
    x, status, ee = env.task.cm.rk4_hold(np.zeros((2, 12)), [[1.0, 0.5], [1e12, 1e12]], 5e-4, 2, end_effector=True)
    assert status.tolist()[0] == 0 and status[1] in (1, 2)
    assert np.all(x[1] == 0.0) and np.abs(x[0]).max() > 0
    assert np.allclose(ee[1], [1.0, 0.0, 0.0, 0.0], rtol=0, atol=1e-15)  # stretched out along +x, at rest


def _single_with_autoreset(envs, seed, actions):
    """N single envs stepped as Gymnasium's NEXT_STEP autoreset steps them (SyncVectorEnv's rule)."""
    obs = [e.reset(seed=seed + i)[0] for i, e in enumerate(envs)]
    done = [False] * len(envs)
    out = [np.array(obs)]
    for a in actions:
        row = []
        for i, e in enumerate(envs):
            if done[i]:
                o, _ = e.reset()
                r, te, tr, info = 0.0, False, False, {}
            else:
                o, r, te, tr, info = e.step(a[i])
            done[i] = te or tr
            row.append((o, r, te, tr, info))
        out.append(row)
    return out


@pytest.mark.parametrize("task", ["reach", "track"])
def test_vector_env_equals_single_envs_step_for_step(task):
    """The vector env's rows are the single env's arithmetic (the same C function per row, the same
    elementwise numpy), so they agree bit for bit in practice; 1e-12 (relative to values of order 1
    to 1e3) bounds any difference in numpy's reductions over a row (a few roundings of 1e-16 each).
    The episodes are short (8 steps) and the rate bound low so that both truncation and termination,
    and so autoreset, happen."""
    n, seed = 5, 11
    kw = dict(task=task, torque_limit=[60.0, 30.0], episode_time=0.008, rate_limit=3.0, target="random")
    venv = FlexArmVectorEnv(CH2, num_envs=n, **kw)
    envs = [FlexArmEnv(CH2, **kw) for _ in range(n)]
    rng = np.random.default_rng(2)
    # gentle actions in some envs (their episodes run to the truncation), strong ones in others (the
    # joint rates leave their bound: termination)
    actions = rng.uniform(-1, 1, (40, n, 2)) * np.array([0.01, 0.03, 0.3, 1.0, 1.5])[None, :, None]
    ref = _single_with_autoreset(envs, seed, actions)
    obs, _ = venv.reset(seed=seed)
    np.testing.assert_allclose(obs, ref[0], rtol=1e-12, atol=1e-12)
    ends = {"term": 0, "trunc": 0}
    for k, a in enumerate(actions):
        obs, rew, term, trunc, info = venv.step(a)
        for i in range(n):
            o, r, te, tr, inf = ref[k + 1][i]
            np.testing.assert_allclose(obs[i], o, rtol=1e-12, atol=1e-12)
            assert abs(rew[i] - r) <= 1e-12 * max(1.0, abs(r))
            assert (bool(term[i]), bool(trunc[i])) == (te, tr)
            for key, v in inf.items():
                assert abs(info[key][i] - v) <= 1e-12 * max(1.0, abs(v)), key
        ends["term"] += int(term.sum())
        ends["trunc"] += int(trunc.sum())
    assert ends["term"] > 0 and ends["trunc"] > 0


def test_make_vec_and_render():
    venv = gym.make_vec("flexlink/FlexArm-v0", num_envs=3, vectorization_mode="vector_entry_point",
                        scenario=CH2, torque_limit=LIMIT)
    obs, _ = venv.reset(seed=0)
    assert obs.shape == (3, venv.single_observation_space.shape[0]) and venv.observation_space.contains(obs)
    env = gym.make("flexlink/FlexArm-v0", scenario=CH2, torque_limit=LIMIT, render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    assert img.shape == (320, 320, 3) and img.dtype == np.uint8 and img.min() < 100 < img.max()


def test_tips_observation_and_the_track_target():
    """observation = "tips": [theta, dtheta, w(L), dw(L)] with w = W q (here lambda_i1 + lambda_i2: the
    shapes are 1 at the tip); the track target is the scenario's quintic (0 -> [0.785, -0.785] in 0.5 s)
    and its rate at the time after the step.  Tolerances: W q is a sum of two products, a few ulps of
    |lambda| (< 1e-2 m here): 1e-16 m absolute is generous and still 1e-14 of the values."""
    from flexlink.runtime.model.paths import RestToRest
    env = FlexArmEnv(CH2, task="track", observation="tips", torque_limit=LIMIT)
    env.reset(seed=0)
    path = RestToRest([0.0, 0.0], [0.785, -0.785], 0.5, 5)
    rng = np.random.default_rng(1)
    steps = 40
    for _ in range(steps):
        obs, *_ = env.step(rng.uniform(-0.3, 0.3, 2))
    x = env.state
    q, qd = x[:6], x[6:]
    assert np.array_equal(obs[:2], q[:2]) and np.array_equal(obs[2:4], qd[:2])
    np.testing.assert_allclose(obs[4:6], [q[2] + q[3], q[4] + q[5]], rtol=0, atol=1e-16)
    np.testing.assert_allclose(obs[6:8], [qd[2] + qd[3], qd[4] + qd[5]], rtol=0, atol=1e-14)
    t = steps * 1e-3
    np.testing.assert_allclose(obs[8:10], path(t), rtol=1e-15)
    np.testing.assert_allclose(obs[10:12], path(t, 1), rtol=1e-15)
    assert np.abs(q[2:]).max() > 1e-6  # the links did bend


def test_gymnasiums_vector_wrappers_see_the_episodes():
    """RecordEpisodeStatistics (a Gymnasium vector wrapper) reads our dones and autoreset: 5-step
    episodes are reported after the 5th step with their length and their returns (the sums of the rewards)."""
    venv = FlexArmVectorEnv(CH2, num_envs=3, torque_limit=LIMIT, episode_time=0.005)
    wrapped = gym.wrappers.vector.RecordEpisodeStatistics(venv)
    wrapped.reset(seed=0)
    total = np.zeros(3)
    for k in range(5):
        _, rew, _, trunc, info = wrapped.step(np.full((3, 2), 0.1))
        total += rew
        assert ("episode" in info) == (k == 4) and trunc.all() == (k == 4)
    assert info["episode"]["l"].tolist() == [5, 5, 5]
    # the wrapper sums the same float64 rewards in the same order: equal but for a rounding or two
    np.testing.assert_allclose(info["episode"]["r"], total, rtol=1e-14)
