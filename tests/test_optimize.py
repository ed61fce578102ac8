"""``flexlink optimize``: rest-to-rest plans that the plant actually follows (replayed through the C
loop and an adaptive integrator), bounds that hold on the replay, minimum time against the rigid
quintic, one-line errors.

CI cost: the solves run on a light two-link arm with one mode per link (model r2_n1-1), whose
fastest joints-free mode (32 Hz) keeps the RK4 sub-steps few (650 for the 0.8 s move): the effort
solve takes about 30 s of CPU (interpreted oracle), the minimum-time solve about 210 s (marked
slow); the ch2 Example 3 arm and the more flexible arm of
scenarios/optimize_flexible.toml are in bench/optimize.py (bench/OPTIMIZE.md).  The C oracle path is exercised
by the bench; here the oracle is interpreted, which needs no compile time."""
import json
import tomllib

import numpy as np
import pytest

from conftest import ROOT  # noqa: F401  (puts the repository on sys.path)
from flexlink.runtime.app.cli import main
from flexlink.runtime.scenario.parse import parse_scenario

ARM = """
[arm]
gravity = 0.0
hub_inertia = 1.2e-4
[[arm.link]]
length = 0.5
mass_per_length = 0.78
EI = 5.0
modes = 1
tip_mass = 0.01
tip_inertia = 1.2e-4
[[arm.link]]
length = 0.5
mass_per_length = 0.78
EI = 5.0
modes = 1
tip_mass = 0.2
tip_inertia = 1e-3
"""

# the unconstrained plan of this move peaks at 0.052 m (link 1 tip) and 31.5 N m/s (joint 1):
# the bounds below are active
EFFORT = ARM + """
[optimize]
objective = "effort"
final = [0.785, -0.785]
duration = 0.8
intervals = 10
torque_limit = [5.0, 2.0]
torque_rate_limit = [30.0, 15.0]
deflection_limit = [0.045, 0.03]
compile = "none"
"""

TIME = ARM + """
[optimize]
objective = "time"
final = [0.785, -0.785]
duration = 0.8
max_duration = 0.8
min_duration = 0.2
intervals = 10
torque_limit = [5.0, 2.0]
compile = "none"
"""


def _scenario(text, name="t"):
    return parse_scenario(tomllib.loads(text), name)


@pytest.fixture(scope="module")
def effort_run(tmp_path_factory):
    from flexlink.runtime.scenario.optimize import run_optimize
    out = tmp_path_factory.mktemp("effort")
    return out, run_optimize(_scenario(EFFORT, "effort"), out, show_progress=False)


@pytest.fixture(scope="module")
def time_run(tmp_path_factory):
    from flexlink.runtime.scenario.optimize import run_optimize
    out = tmp_path_factory.mktemp("time")
    return out, run_optimize(_scenario(TIME, "time"), out, show_progress=False)


def test_effort_plan_is_followed_by_the_plant(effort_run):
    out, s = effort_run
    assert s["success"], s["status"]
    # the target within 1e-3 rad over the whole coasting window, in both replays (RK4 at half the
    # planner's sub-step, and the adaptive Dormand-Prince in C with rtol 1e-9)
    for kind in ("rk4", "adaptive"):
        assert s["replay"][kind]["final_abs_error"] < 1e-3, (kind, s["replay"][kind])
    # residual vibration at least 20x below the rigid inverse-dynamics quintic of the same duration
    assert s["rigid_quintic"]["duration"] == pytest.approx(s["duration"])
    assert s["rigid_quintic"]["residual_vibration"] >= 20 * s["residual_vibration"], s
    for name in ("torques.csv", "replay.toml", "summary.json", "plot.png"):
        assert (out / name).is_file()


def test_bounds_hold_on_the_replay(effort_run):
    out, s = effort_run
    spec = tomllib.loads(EFFORT)["optimize"]
    # the torque is linear between knots, so its peak and slope on the replay are the knots' (exact);
    # 1e-6 relative: ipopt's bound_relax_factor (1e-8) and the interior-point tolerance
    assert np.all(np.array(s["max_abs_torque"]) <= np.array(spec["torque_limit"]) * (1 + 1e-6))
    assert np.all(np.array(s["max_abs_torque_rate"]) <= np.array(spec["torque_rate_limit"]) * (1 + 1e-6))
    # deflection: constrained at every sub-step of the plan; the replays sample between them and
    # integrate more finely, so this checks the bound on the plant, between the constrained points
    # (1e-3 relative: the planner's RK4 error at h |lambda| = 0.25 over the move, see the module)
    lim = np.array(spec["deflection_limit"])
    assert np.all(np.array(s["max_tip_deflection"]) <= lim * (1 + 1e-3)), s["max_tip_deflection"]
    assert np.all(np.array(s["max_tip_deflection_adaptive"]) <= lim * (1 + 1e-3))


def test_torques_csv_is_the_replayed_input(effort_run):
    out, s = effort_run
    data = np.loadtxt(out / "torques.csv", delimiter=",", skiprows=1)
    rep = tomllib.loads((out / "replay.toml").read_text())
    assert rep["input"]["type"] == "table"
    np.testing.assert_array_equal(np.asarray(rep["input"]["t"]), data[:, 0])
    np.testing.assert_array_equal(np.asarray(rep["input"]["tau"]), data[:, 1:])
    assert rep["simulation"]["t_final"] == pytest.approx(s["duration"] + s["coast_time"])
    # rest-to-rest: the last torque is the holding torque (0 with gravity off)
    assert np.all(np.abs(data[-1, 1:]) < 1e-6)


@pytest.mark.slow  # about 30 s: ipopt from the shortest admissible quintic (the minimum-time valley is flat)
def test_minimum_time_beats_the_shortest_admissible_quintic(time_run):
    out, s = time_run
    assert s["success"], s["status"]
    # the comparison: the shortest rigid quintic whose torques stay within the same limit
    from flexlink.runtime.plan import quintic_min_duration
    arm = _scenario(TIME).arm
    lim = np.array([5.0, 2.0])
    tq = quintic_min_duration(arm, np.zeros(2), np.array([0.785, -0.785]), lim)
    assert s["quintic_min_duration"] == pytest.approx(tq)
    # the quintic at tq does touch the limit (so tq is the shortest, not just an admissible one)
    assert s["duration"] < tq
    assert np.all(np.array(s["max_abs_torque"]) <= lim * (1 + 1e-6))
    for kind in ("rk4", "adaptive"):
        assert s["replay"][kind]["final_abs_error"] < 1e-3, (kind, s["replay"][kind])


def test_quintic_min_duration_scales_as_sqrt_of_the_torque():
    from flexlink.runtime.plan import quintic_min_duration
    arm = _scenario(TIME).arm
    t1 = quintic_min_duration(arm, np.zeros(2), np.array([0.785, -0.785]), np.array([5.0, 2.0]))
    t4 = quintic_min_duration(arm, np.zeros(2), np.array([0.785, -0.785]), np.array([20.0, 8.0]))
    assert t4 == pytest.approx(t1 / 2, rel=1e-9)  # gravity off: tau ~ 1/T^2 exactly


@pytest.mark.parametrize("edit, field", [
    (('objective = "effort"', 'objective = "fast"'), "optimize.objective"),
    (("final = [0.785, -0.785]", "final = [1.0]"), "optimize.final"),
    (("intervals = 10", "intervals = 1"), "optimize.intervals"),
    (("torque_limit = [5.0, 2.0]", "torque_limit = [5.0, -1.0]"), "optimize.torque_limit[2]"),
    (("duration = 0.8", 'duration = "long"'), "optimize.duration"),
    (("intervals = 10", "intervals = 10\nspeed = 2"), "optimize.speed"),
    (("deflection_limit = [0.045, 0.03]", "deflection_limit = [0.0, 0.03]"), "optimize.deflection_limit[1]"),
    (('compile = "none"', 'compile = "fast"'), "optimize.compile"),
])
def test_bad_fields_name_the_field(tmp_path, capsys, edit, field):
    text = EFFORT.replace(*edit)
    f = tmp_path / "s.toml"
    f.write_text(text)
    assert main(["optimize", str(f), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and field in err[0], err


def test_missing_section(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text(ARM)
    assert main(["optimize", str(f), "--out", str(tmp_path / "o")]) == 2
    assert "optimize" in capsys.readouterr().err


def test_failed_solve_exits_1_with_the_status_and_the_best_iterate(tmp_path, capsys):
    # 0.05 N m cannot make this move in 0.3 s: ipopt stops (iteration cap or infeasibility), the
    # command says so in one line and still writes the last iterate
    text = EFFORT.replace("duration = 0.8", "duration = 0.3").replace("torque_limit = [5.0, 2.0]",
                                                                      "torque_limit = [0.05, 0.05]") \
        .replace("intervals = 10", "intervals = 4\nmax_iter = 5")
    f = tmp_path / "s.toml"
    f.write_text(text)
    out = tmp_path / "o"
    assert main(["optimize", str(f), "--out", str(out), "--quiet"]) == 1
    captured = capsys.readouterr()
    last = captured.err.strip().splitlines()[-1]
    assert last.startswith("flexlink: optimize: ipopt: ") and "best iterate" in last, last
    summary = json.loads((out / "summary.json").read_text())
    assert summary["success"] is False
    assert (out / "torques.csv").is_file()


@pytest.mark.slow  # about 5 s: reads the replay's geometry and writes the page
def test_plan_geometry_for_the_viewer(effort_run, tmp_path):
    """optimize writes geometry.json: the replayed plan's arm (its last point the generated C end
    effector of the replay), the rigid quintic's arm beside it, and the plots; `flexlink view` draws it."""
    import json

    from flexlink.runtime.view.viewer import load_run, write_view
    out, _ = effort_run
    geo = json.loads((out / "geometry.json").read_text())
    C = np.asarray(geo["centreline"])
    assert C.shape[1:] == (2, 24, 2)
    # both sums over 2 links of 0.5 m; the CSE'd C expression and numpy round differently: 64 eps x 1 m
    assert geo["ee_mismatch_max"] <= 64 * np.finfo(float).eps
    (cmp,) = geo["compare"]
    Q = np.asarray(cmp["centreline"])
    assert cmp["label"] == "rigid quintic" and Q.shape == C.shape
    # both moves start from rest at the same angles: the same arm at t = 0 (to the file's 1e-10 m rounding)
    assert np.abs(Q[0] - C[0]).max() <= 1e-10
    assert np.abs(Q[len(Q) // 4] - C[len(C) // 4]).max() > 1e-3  # and differ during the move
    titles = [s["title"] for s in load_run(out)["series"]]
    assert titles == ["joint torques (plan)", "tip deflections"]
    page = write_view(out, tmp_path / "plan.html").read_text()
    assert '"label":"rigid quintic"' in page
