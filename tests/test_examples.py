"""Every script in examples/ runs from outside the checkout and does what it says."""
import json
import os
import subprocess
import sys

import pytest

from conftest import ROOT

EXAMPLES = ROOT / "examples"


def run_example(name, tmp_path, *args):
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")
    p = subprocess.run([sys.executable, str(EXAMPLES / name), *map(str, args)], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stdout + p.stderr
    return json.loads(p.stdout[p.stdout.index("{"):])


def test_every_example_has_a_test():
    tested = {"own_arm.py", "lqr_solve_ivp.py", "casadi_opti.py", "gym_cem.py"}
    assert {p.name for p in EXAMPLES.glob("*.py")} == tested


def test_own_arm(tmp_path):
    out = run_example("own_arm.py", tmp_path, tmp_path / "out")
    assert out["EI"] == pytest.approx(70e9 * 0.03 * 0.008**3 / 12, rel=1e-12)
    assert out["mass_per_length"] == pytest.approx(2700 * 0.03 * 0.008, rel=1e-12)
    # a heavier payload lowers the locked arm's first frequency
    assert out["locked_hz_1kg_payload"][0] < out["locked_hz"][0]
    assert out["status"] == "ok" and out["final_shoulder_angle"] > 0.1
    assert 0 < max(out["max_tip_deflection"]) < 0.06   # bent, within 10% of the link length
    assert (tmp_path / "out" / "own_arm.csv").stat().st_size > 0 and (tmp_path / "out" / "own_arm.png").is_file()


def test_lqr_solve_ivp(tmp_path):
    pytest.importorskip("control")
    out = run_example("lqr_solve_ivp.py", tmp_path)
    assert out["success"] and out["slowest_pole_real"] < 0
    # 0.6 / 0.4 rad moves; the slowest pole (-2.35 1/s) leaves ~1e-3 of them after 3 s: 1% is the bar
    assert max(out["final_angle_error"]) < 6e-3
    assert out["final_max_deflection"] < 1e-4       # at rest: no residual bending (m)


def test_casadi_opti(tmp_path):
    out = run_example("casadi_opti.py", tmp_path)
    assert out["status"] == "Solve_Succeeded"
    # the replay (DOP853, rtol 1e-10) differs from the optimizer's RK4 model (h = 1 ms, omega h <= 0.25)
    # only by the RK4 error: the arm arrives within 1e-4 rad / 1e-4 m of rest at the target
    assert out["replay_final_angle_error"] < 1e-4
    assert out["replay_final_deflection"] < 1e-4
    assert out["replay_final_rates"] < 0.02


@pytest.mark.slow  # a fresh process: imports, the compiled model, the arm's fastest mode (~10-25 s here)
def test_gym_cem(tmp_path):
    """A few iterations of the cross-entropy method on short episodes: the search starts at K = 0 (the
    zero-torque policy, the history's first return) and the gains it ends with do better than that."""
    pytest.importorskip("gymnasium")
    out = run_example("gym_cem.py", tmp_path, "--iterations", 4, "--population", 16, "--episode-time", 0.3)
    assert out["history"][0] == out["return"]["zero"]
    assert out["return"]["policy"] > out["return"]["zero"]
    assert out["final_angle_error"]["zero"] == pytest.approx(0.785, rel=1e-12)  # zero torque: never moves
