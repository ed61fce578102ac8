"""Pulse-width control (PWC) against its own physics: on a rigid hub of inertia I with dry friction
T_a, a pulse tau_m sign(e) of width k sqrt(|e|), k = sqrt(2 T_a I / (tau_m (tau_m - T_a))), then the
slide to rest under friction alone, moves the hub by exactly |e| (accelerate at (tau_m - T_a) / I for
w, decelerate at T_a / I).  So one pulse lands on the target, in either direction, up to the pulse
ending on the integration grid."""
import numpy as np
import pytest

from flexlink.runtime.control.friction import FrictionSpec, StickSlipPlant, run_two_stage


@pytest.mark.parametrize("target", [0.01, -0.004])
def test_one_pulse_moves_a_rigid_hub_onto_the_target(target):
    I, Ta, tm, dt = 0.05, 0.2, 0.6, 1e-5
    plant = StickSlipPlant(np.array([[I]]), np.array([[0.0]]), np.array([[0.0]]), Ta)
    spec = FrictionSpec(dry_friction=Ta, pwc_torque=tm, pwc_tolerance=1e-9, pwc_max_pulses=1)
    Q, QD, TAU, pulses = run_two_stage(plant, lambda t, q, qd: 0.0, 0.0, 0.3, dt, target, spec, I,
                                       [0.0], [0.0], np.array([0.0, 0.3]))
    first, last = pulses[0], pulses[-1]
    assert first["error"] == target and first["width"] > 0
    assert last["width"] == 0.0 and plant.stuck and QD[-1, 0] == 0.0  # at rest, PWC done
    # the pulse ends on the step grid: its width is off by < dt, the distance by < 2 dt / w of |e|
    assert abs(Q[-1, 0] - target) <= 2 * dt / first["width"] * abs(target), (Q[-1, 0], target)
    assert np.sign(Q[-1, 0]) == np.sign(target)
