"""Whole open-loop runs on several threads (``CompiledModel.simulate_batch``, the C runtime's
``simulate_batch_threads``): each row is ``simulate`` of that row alone -- its own arm's parameters,
rigid counterpart and initial state -- so rows are compared bit for bit (no tolerance), on 1 and 2
threads, with a row that blows up (its status set, the others untouched)."""

from dataclasses import replace

import numpy as np
import pytest

from flexlink.runtime.backends.compiled import CompiledModel, SimulationError
from flexlink.runtime.model.arm import Arm
from flexlink.runtime.model.parameters import parameter_vector
from flexlink.runtime.sim.simulate import output_times

# thesis ch2 Example 3's input: the rigid counterpart's torques along rest-to-rest quintics
SPEC = {"type": "rigid_inverse_dynamics", "path": "quintic", "initial": np.zeros(2),
        "final": np.array([0.785, -0.785]), "duration": np.array([0.3, 0.3])}


def _arm(ei=166.7, tip=2.0):
    from flexlink.runtime.model.arm import Link

    links = [Link(length=0.5, mass_per_length=0.78, EI=166.7, modes=2, tip_mass=0.01, tip_inertia=1.2e-4),
             Link(length=0.5, mass_per_length=0.78, EI=ei, modes=2, tip_mass=tip, tip_inertia=0.01)]
    return Arm(links, gravity=0.0, hub_inertia=1.2e-4)


def _rows(rng, n):
    arms = [_arm(166.7 * (1 + 0.2 * rng.uniform(-1, 1)), 2.0 * (1 + 0.2 * rng.uniform(-1, 1))) for _ in range(n)]
    x0 = np.zeros((n, 12))  # q = [2 joint angles, 2 + 2 modal coordinates], then q'
    x0[:, 2:6] = 1e-4 * rng.normal(size=(n, 4))
    x0[:, 6:8] = 0.1 * rng.normal(size=(n, 2))
    return arms, x0


@pytest.mark.parametrize("method, dt, t_final", [("rk4", 8e-4, 0.35), ("adaptive", 8e-4, 0.35)])
def test_every_row_is_simulate_of_that_row_alone(method, dt, t_final):
    rng = np.random.default_rng(28)
    arms, x0 = _rows(rng, 7)  # not a multiple of the chunk (4 x threads) on 1 or 2 threads
    # one row that blows up: rk4, its second link 100 times stiffer (a mode 10 times faster, beyond
    # RK4's stability limit at this step: the mass matrix goes indefinite within a few steps);
    # adaptive, modal rates of 1e5 /s (the step size underflows)
    if method == "rk4":
        arms[3] = _arm(ei=1.667e4, tip=2.0)
    else:
        x0[3, 8:12] = 1e5
    t_out = output_times(t_final, dt, 4e-3)
    P = np.array([parameter_vector(a) for a in arms])
    PR = np.array([parameter_vector(a.rigid_counterpart()) for a in arms])
    want = []
    for a, x in zip(arms, x0):
        try:
            want.append(CompiledModel(a).simulate(SPEC, t_final, t_out, x, method, dt, breakpoints=[0.3]))
        except SimulationError:
            want.append(None)
    assert [w is None for w in want] == [k == 3 for k in range(7)]
    base = CompiledModel(_arm())
    for threads in (1, 2):
        fractions = []
        X, U, steps, status = base.simulate_batch(SPEC, t_final, t_out, x0, P, method, dt, breakpoints=[0.3],
                                                  p_rigid=PR, threads=threads, on_progress=fractions.append)
        assert X.shape == (7, t_out.size, 12) and U.shape == (7, t_out.size, 2)
        assert fractions[-1] == 1.0 and fractions == sorted(fractions)
        for k, w in enumerate(want):
            if w is None:
                assert status[k] == (2 if method == "rk4" else 3)
                continue
            assert status[k] == 0
            assert np.array_equal(X[k], w[0]) and np.array_equal(U[k], w[1]) and steps[k] == w[2]
    # the rows differ (the parameters and initial states reached the runs)
    assert len({X[k, -1, 0] for k in range(7) if k != 3}) == 6


def test_shared_input_and_parameters_and_bad_shapes():
    """One [input] table and this arm's parameters for every row (x0 rows only): the Monte-Carlo of
    initial states on one arm; wrong shapes are refused before any run."""
    arm = _arm()
    cm = CompiledModel(arm, threads=2)
    t_out = output_times(0.2, 1e-3, None)
    x0 = np.zeros((3, 12))
    x0[:, 6] = [0.0, 0.1, -0.2]
    X, U, steps, status = cm.simulate_batch(SPEC, 0.2, t_out, x0, dt=1e-3)
    for k in range(3):
        Xk, Uk, sk = cm.simulate(SPEC, 0.2, t_out, x0[k], dt=1e-3)
        assert np.array_equal(X[k], Xk) and np.array_equal(U[k], Uk) and steps[k] == sk and status[k] == 0
    with pytest.raises(ValueError, match="x0"):
        cm.simulate_batch(SPEC, 0.2, t_out, np.zeros((3, 11)))
    with pytest.raises(ValueError, match="p: 2 rows, but 3 runs"):
        cm.simulate_batch(SPEC, 0.2, t_out, x0, np.zeros((2, cm.lib.np)))
    with pytest.raises(ValueError, match="one row per run"):
        cm.simulate_batch(SPEC, 0.2, t_out, np.zeros(12))
