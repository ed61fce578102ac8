"""Which channels the measurement noise of the closed loop enters: theta (r), theta' (r) and Lambda
(the modal coordinates), each on its own; a zero standard deviation is no noise at all."""
import warnings

import numpy as np

from conftest import ROOT


def _setup():
    from flexlink.runtime.scenario.controllers import parse_controller_input
    from flexlink.runtime.scenario.parse import load_scenario
    sc = load_scenario(ROOT / "scenarios" / "ch4_ex1_clamped_mass_lqr.toml")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        spec = parse_controller_input(sc.input, sc.arm)
    spec.kind = "imc"
    sc.simulation.t_final = 0.1
    return sc, spec


def test_each_measured_channel_takes_its_own_noise():
    from flexlink.runtime.control.imc import run_controller
    sc, spec = _setup()
    arm = sc.arm
    n = 2 * arm.r + (arm.nq - arm.r)  # theta, theta', Lambda
    assert n == 4  # the one-link arm with two modes of Chapter 4
    clean = run_controller(arm, spec, sc.simulation, "r1_n2", "c", say=lambda m: None)
    spec.noise, spec.noise_seed = np.zeros(n), 5
    zero = run_controller(arm, spec, sc.simulation, "r1_n2", "c", say=lambda m: None)
    assert np.array_equal(zero.q, clean.q) and np.array_equal(zero.tau, clean.tau)
    for k, std in enumerate([1e-4, 1e-3, 1e-5, 1e-5]):
        spec.noise = np.zeros(n)
        spec.noise[k] = std
        run = run_controller(arm, spec, sc.simulation, "r1_n2", "c", say=lambda m: None)
        # every channel reaches the loop: the torque, hence the arm, moves away from the clean run
        assert np.abs(run.tau - clean.tau).max() > 0, k
        assert np.abs(run.q - clean.q).max() > 0, k
