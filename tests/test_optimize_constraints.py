"""``flexlink optimize``: gravity, ``initial`` != 0 and ``end_effector_path_tolerance``, each checked on
the replay through the plant so that the test fails if the planner ignored it.

CI cost: one flexible link with one mode (models r1_n1 and r1_n1_g, nx = 4), 8 intervals, about 40
RK4 sub-steps each: every solve is well under a second of ipopt; the replays and the baseline
dominate (a few seconds per plan).  Plus the Radau transcription on tests/test_optimize.py's
two-link problem (about 3 s of ipopt CPU, 19 iterations, against about 30 s for its RK4 shooting)."""
import tomllib

import numpy as np
import pytest

from conftest import ROOT  # noqa: F401  (puts the repository on sys.path)
from flexlink.runtime.scenario.parse import parse_scenario

LINK = """
[arm]
gravity = {g}
hub_inertia = 1e-3
[[arm.link]]
length = 0.5
mass_per_length = 0.78
EI = 5.0
modes = 1
tip_mass = 0.1
tip_inertia = 1e-4
[optimize]
objective = "effort"
initial = [{initial}]
final = [0.4]
duration = 0.6
intervals = 8
torque_limit = [5.0]
{extra}
"""


def _run(tmp_path_factory, name, **kw):
    from flexlink.runtime.scenario.optimize import run_optimize
    text = LINK.format(**{"g": 0.0, "initial": 0.0, "extra": "", **kw})
    sc = parse_scenario(tomllib.loads(text), name)
    out = tmp_path_factory.mktemp(name)
    return out, run_optimize(sc, out, show_progress=False)


@pytest.fixture(scope="module")
def gravity_run(tmp_path_factory):
    return _run(tmp_path_factory, "gravity", g=9.81, initial=-0.3)


@pytest.fixture(scope="module")
def free_run(tmp_path_factory):
    return _run(tmp_path_factory, "free")


def test_gravity_and_initial_pose(gravity_run):
    out, s = gravity_run
    assert s["success"], s["status"]
    rep = tomllib.loads((out / "replay.toml").read_text())
    # the replay starts at `initial` (with the link's static sag under gravity: a nonzero modal
    # coordinate), not at 0: a planner that ignored `initial` would start the replay at 0
    q0 = rep["simulation"]["initial_q"]
    assert q0[0] == pytest.approx(-0.3, abs=1e-12)
    assert abs(q0[1]) > 1e-4, q0
    # the plant, under gravity, ends at `final` and stays there: with gravity ignored by the plan the
    # last torque would be 0 and the link would fall away from 0.4 rad during the coast
    for kind in ("rk4", "adaptive"):
        assert s["replay"][kind]["final_abs_error"] < 1e-3, (kind, s["replay"][kind])
    assert s["rigid_quintic"]["residual_vibration"] >= 20 * s["residual_vibration"], s
    # the last torque is the holding torque; against the rigid link's g (rho L^2 / 2 + m_tip L) cos(theta):
    # 5 %, because the static sag w (|w| / L ~ 3 % here) moves the masses' lever arms by about
    # |w| sin(theta) / (L cos(theta)) ~ 1.3 %
    tau = np.loadtxt(out / "torques.csv", delimiter=",", skiprows=1)
    rigid = 9.81 * (0.78 * 0.5 ** 2 / 2 + 0.1 * 0.5) * np.cos(0.4)
    assert tau[-1, 1] == pytest.approx(s["holding_torque"][0], abs=1e-6)
    assert tau[-1, 1] == pytest.approx(rigid, rel=0.05)


def test_end_effector_path_tolerance_holds_on_the_replay(tmp_path_factory, free_run):
    _, free = free_run
    assert free["success"], free["status"]
    d0 = free["max_ee_deviation"]  # the unconstrained plan's largest end-effector deviation
    tol = 0.75 * d0                # so the unconstrained plan violates the tolerance by a third
    _, s = _run(tmp_path_factory, "ee", extra=f"end_effector_path_tolerance = {tol!r}")
    assert s["success"], s["status"]
    # constrained at every RK4 sub-step of the plan; the replay samples between them (RK4 at half the
    # sub-step): 1 % relative, the sampling error of a peak, (omega h)^2 / 8 at h omega <= 0.25
    assert s["max_ee_deviation"] <= tol * 1.01, (s["max_ee_deviation"], tol)
    assert s["max_ee_deviation"] > 0.9 * tol  # the bound is active, not met by accident
    for kind in ("rk4", "adaptive"):
        assert s["replay"][kind]["final_abs_error"] < 1e-3, (kind, s["replay"][kind])


def test_radau_collocation_plan_is_followed_and_keeps_its_bounds(tmp_path_factory):
    """The Radau transcription on the shooting tests' problem (tests/test_optimize.py: two links, one
    mode each, active deflection and torque-rate bounds): judged by the same replay."""
    import sys
    sys.path.insert(0, str(ROOT / "tests"))
    from test_optimize import EFFORT
    from flexlink.runtime.scenario.optimize import run_optimize
    text = EFFORT.replace('compile = "none"', 'compile = "none"\ntranscription = "radau"')
    out = tmp_path_factory.mktemp("radau")
    s = run_optimize(parse_scenario(tomllib.loads(text), "radau"), out, show_progress=False)
    assert s["success"], s["status"]
    assert s["transcription"] == "radau" and s["elements_per_interval"] >= 1
    for kind in ("rk4", "adaptive"):
        assert s["replay"][kind]["final_abs_error"] < 1e-3, (kind, s["replay"][kind])
    assert s["rigid_quintic"]["residual_vibration"] >= 20 * s["residual_vibration"], s
    spec = tomllib.loads(text)["optimize"]
    assert np.all(np.array(s["max_abs_torque"]) <= np.array(spec["torque_limit"]) * (1 + 1e-6))
    assert np.all(np.array(s["max_abs_torque_rate"]) <= np.array(spec["torque_rate_limit"]) * (1 + 1e-6))
    # deflection: constrained at the collocation points only; the widest gap between two of them is
    # 0.31 of an element (degree 5), 4.1 ms at the 0.8 s / 60 elements used, which for the first
    # joints-free mode (21.7 Hz, 136 rad/s) is 0.56 rad: a peak between points can exceed the sampled
    # one by (0.56)^2 / 8 = 4 % (measured: 0.2 %)
    lim = np.array(spec["deflection_limit"])
    assert s["elements_per_interval"] == 6  # the element size the 4 % assumes
    assert np.all(np.array(s["max_tip_deflection"]) <= lim * 1.04), s["max_tip_deflection"]
    assert np.all(np.array(s["max_tip_deflection_adaptive"]) <= lim * 1.04)


def test_explicit_substeps_beyond_rk4_stability_are_refused():
    """``substeps`` set by hand is held to the step bound every other RK4 run is held to
    (``stability.RK4_MARGIN`` of the fastest linearised mode), before any NLP is built."""
    from flexlink.runtime.scenario.optimize import parse_optimize
    from flexlink.runtime.plan import plan_motion
    from flexlink.runtime.scenario.parse import ScenarioError
    sc = parse_scenario(tomllib.loads(LINK.format(g=0.0, initial=0.0, extra="substeps = 1")), "t")
    spec = parse_optimize(sc.raw["optimize"], sc.arm)
    with pytest.raises(ScenarioError, match=r"optimize\.substeps: 1 sub-steps per interval give h \|s\|"):
        plan_motion(sc.arm, spec, show_progress=False)
