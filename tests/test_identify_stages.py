"""flexlink identify: the continuation's stages, the first noise weights and the fit's status.

The two-link record is bench/identify.py's speed record (scenarios/ch2_ex3.toml, two modes per link,
link 2's damping ratio 0.01, 3 s at 1 kHz, RK4 at 0.5 ms, multi-sine torques, theta and tip_w of both
links with noise), made here the same way.  On it the fits from the truth and from 30% off used to end
at different minima (EI_2 174.16 and 163.46, 15 standard errors apart) when the noise was estimated,
and on noise seed 102 the fit from the truth ended in a minimum whose cost was 21 noise units above
the truth's own.
"""

import copy
import math
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

import flexlink
from flexlink.runtime.identify.api import identify as _identify
from flexlink.runtime.identify.fit import (
    PREDICTED_DECREASE_TOL,
    _first_weights,
    _interval_disagreement,
    _status,
)
from flexlink.runtime.identify.problem import Experiment
from flexlink.runtime.scenario.parse import load_scenario, parse_arm, parse_scenario
from flexlink.runtime.scenario.sweep import apply_override, get_path

ROOT = Path(__file__).resolve().parents[1]
PATHS = ["arm.link.1.EI", "arm.link.2.EI", "arm.link.2.tip_mass", "arm.link.2.damping_ratio", "arm.link.2.tip_inertia"]
FACTORS = [1.3, 0.7, 1.3, 1.3, 0.7]
NOISE = {"theta_1": 1e-3, "theta_2": 1e-3, "tip_w_1": 1e-4, "tip_w_2": 2e-4}
needs_cc = pytest.mark.skipif(shutil.which(os.environ.get("CC", "gcc").split()[0]) is None, reason="no C compiler")


@pytest.fixture(scope="module")
def record():
    """``(raw, guess, t, tau, clean columns, rng after the torques)`` of bench/identify.py's record."""
    raw = copy.deepcopy(load_scenario(ROOT / "scenarios" / "ch2_ex3.toml").raw)
    raw["arm"]["link"][1]["damping_ratio"] = 0.01
    raw["simulation"]["dt"] = 5e-4
    arm = parse_arm(raw["arm"])
    t = np.arange(3001) / 1000.0
    rng = np.random.default_rng(1)
    tau = np.zeros((t.size, 2))
    for j, amp in enumerate([1.5, 0.5]):
        for f in rng.uniform(0.5, 25.0, 8):
            tau[:, j] += amp / 4 * np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi))
    res = flexlink.simulate(arm, {"type": "table", "t": t, "tau": tau}, t[-1], dt=5e-4, output_dt=1e-3, backend="c")
    tip = res.q @ arm.tip_matrix().T
    clean = {"theta_1": res.q[:, 0], "theta_2": res.q[:, 1], "tip_w_1": tip[:, 0], "tip_w_2": tip[:, 1]}
    guess = copy.deepcopy(raw)
    for p, f in zip(PATHS, FACTORS):
        guess = apply_override(guess, p, float(get_path(raw, p)) * f)
    return raw, guess, t, tau, clean, rng


def _data(record, seed=None):
    """The record with noise: seed None is bench/identify.py's own draw (the torques' generator, continued)."""
    _, _, t, tau, clean, rng = record
    rng = copy.deepcopy(rng) if seed is None else np.random.default_rng(seed)
    data = {"t": t, "tau_1": tau[:, 0], "tau_2": tau[:, 1]}
    for c, sd in NOISE.items():
        data[c] = clean[c] + sd * rng.standard_normal(t.size)
    return data


@needs_cc
@pytest.mark.slow
def test_fits_from_the_truth_and_from_30_percent_off_agree_with_the_noise_estimated(record):
    """The first weights of the estimated columns are the noise level of their second differences (not
    the columns' spread, which weighted the angles 140-280 times too lightly and sent the two starts'
    continuations into different minima): both fits end at the same point, to 0.1 standard errors."""
    raw, guess, *_ = record
    data = _data(record)
    a = _identify(parse_scenario(raw), data, PATHS, engine="c")
    b = _identify(parse_scenario(guess), data, PATHS, engine="c")
    assert a.status == b.status == "converged", (a.message, b.message)
    for p in PATHS:
        assert abs(a.estimates[p] - b.estimates[p]) < 0.1 * a.std_errors[p], (p, a.estimates[p], b.estimates[p])
    for c, sd in NOISE.items():  # 3001 samples: the estimate's relative sd is 1.3%; 5% is ~4 of them
        assert abs(a.noise_sd[c] / sd - 1) < 0.05


@needs_cc
@pytest.mark.slow
def test_a_fit_from_the_truth_never_ends_above_the_truths_cost(record):
    """Noise seed 102: the 1/8-record stage fitted the noise into directions that prefix hardly sees
    (tip mass +11%, link 2's damping ratio 0.019) and the continuation carried the estimate into a
    minimum 21 noise units above the truth's cost (EI_1 -2.8%, 33 standard errors).  Each stage now
    starts from the best of the first guess and the earlier stages' ends on its own prefix.

    The fit model reproduces the generator to ~5e-11 noise units per sample (the same RK4 at the same
    step), so the truth's cost is the noise's own ``0.5 sum (noise / sd)^2``, to ~1e-8 (12,004
    residuals); 1e-6 is the margin."""
    raw, _, _, _, clean, _ = record
    data = _data(record, seed=102)
    res = _identify(parse_scenario(raw), data, PATHS, noise=NOISE, engine="c")
    assert res.status == "converged", res.message
    n = data["t"].size
    cost_fit = 0.5 * sum(n * (res.residual_rms[c] / sd) ** 2 for c, sd in NOISE.items())
    cost_truth = 0.5 * sum(float(np.sum(((data[c] - clean[c]) / sd) ** 2)) for c, sd in NOISE.items())
    assert cost_fit <= cost_truth + 1e-6, (cost_fit, cost_truth, res.estimates)


def test_first_weights_are_the_noise_level_not_the_signal_spread():
    """A 20 Hz sine of amplitude 1 at 1 kHz plus noise 0.01: the second differences' level is the
    noise's (the sine adds (2 pi 20 / 1000)^4 / 2 of its variance, 1e-4 of the noise's).  3000
    samples: the estimate's relative standard deviation is sqrt(2 x 1.94 / 3000) / 2 = 1.8%; 8% is 4.4
    of them.  A given noise level is kept as given."""
    rng = np.random.default_rng(5)
    t = np.arange(3000) / 1000.0
    y = np.sin(2 * np.pi * 20 * t) + 0.01 * rng.standard_normal(t.size)
    e = Experiment(t, np.zeros((t.size, 1)), {"theta_1": y, "tip_w_1": y}, np.zeros(2))
    sd = _first_weights([e], {"tip_w_1": 0.5}, ["theta_1", "tip_w_1"])
    assert abs(sd["theta_1"] / 0.01 - 1) < 0.08
    assert sd["tip_w_1"] == 0.5


class _Res:
    def __init__(self, status):
        self.status, self.message = status, "`ftol` termination condition is satisfied."


def test_status_reflects_every_stage_and_the_predicted_decrease():
    """A stage that stopped at its limit is named although the last one converged; a last run that met
    scipy's test where one more Gauss-Newton step would still gain more than the tolerance is
    ``not_converged``; residuals orthogonal to the Jacobian are converged."""
    J = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]])
    at_min = np.array([0.0, 0.0, 3.0])  # J' r = 0
    stages = [{"fraction": 0.5, "status": 0}, {"fraction": 1.0, "status": 2}]
    status, message, notes = _status(_Res(2), stages, at_min, J, 1.0, 100)
    assert status == "converged"
    assert "stages at their evaluation limit: 1" in message
    assert len(notes) == 1 and "stage 1 (50.0% of the data)" in notes[0] and "100 evaluations" in notes[0]
    # predicted decrease 0.5 |J step|^2 = 0.5 (0.1^2) = 5e-3 > the tolerance (1e-3)
    off = np.array([0.1, 0.0, 3.0])
    assert 0.5 * 0.1**2 > PREDICTED_DECREASE_TOL
    status, _, notes = _status(_Res(2), stages[1:], off, J, 1.0, 100)
    assert status == "not_converged" and "not at a minimum" in notes[-1]
    assert _status(_Res(0), stages[1:], at_min, J, 1.0, 100)[0] == "max_iterations"
    assert _status(_Res(-1), stages[1:], at_min, J, 1.0, 100)[0] == "failed"


def test_wald_and_profile_disagreement_is_named():
    """A profile end 30% of the Wald width away from the Wald end is named; one 10% away is not; an
    end the profile could not find (inf) is named."""
    wald = {"a": [1.0, 2.0], "b": [10.0, 20.0], "c": [0.0, 1.0]}
    prof = {"a": [0.7, 2.0], "b": [9.0, 21.0], "c": [0.0, math.inf]}
    (w,) = _interval_disagreement(wald, prof)
    assert "a (Wald 1 .. 2, profile 0.7 .. 2)" in w and "c (" in w and "b (" not in w
    assert _interval_disagreement(wald, wald) == []
