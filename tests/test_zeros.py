"""Transmission zeros of the linear single link (thesis Chapter 3 cases)."""
import numpy as np

from flexlink.runtime.model.analysis import linear_state_space, rosenbrock_zeros, transmission_zeros
from flexlink.runtime.scenario.parse import load_scenario
from conftest import ROOT


def _match(z, ref):
    """Relative distance of each reference zero to the nearest computed one."""
    return [min(abs(w - r) for w in z) / abs(r) for r in ref]


def test_ch3_ex2_zeros_within_one_percent():
    sc = load_scenario(ROOT / "scenarios" / "ch3_ex2_clamped_mass.toml")
    z = transmission_zeros(sc.arm)
    ref = [77.58, -72.17, -1.31 + 52.20j, -1.31 - 52.20j]
    assert len(z) == 4
    assert max(_match(z, ref)) < 0.01, z


def test_zeros_are_transfer_function_zeros(rng):
    """Independent check: the transfer function C (sI - A)^-1 B vanishes at each zero."""
    sc = load_scenario(ROOT / "scenarios" / "ch3_ex2_clamped_mass.toml")
    A, B, C = linear_state_space(sc.arm)
    for w in rosenbrock_zeros(A, B, C):
        G = (C @ np.linalg.solve(w * np.eye(A.shape[0]) - A, B))[0, 0]
        G_ref = (C @ np.linalg.solve((w + 5.0) * np.eye(A.shape[0]) - A, B))[0, 0]
        assert abs(G) < 1e-8 * abs(G_ref)


def test_undamped_zeros_symmetric():
    sc = load_scenario(ROOT / "scenarios" / "ch3_ex2_clamped_mass.toml")
    undamped = type(sc.arm)([l.__class__(**{**l.__dict__, "damping_ratio": 0.0}) for l in sc.arm.links],
                            0.0, sc.arm.hub_inertia, "linear")
    z = transmission_zeros(undamped)
    assert np.allclose(np.sort_complex(z), np.sort_complex(-z), atol=1e-6)
