"""One rule for "the model left its range" (flexlink.runtime.model.stability.RANGE_RULE): a non-finite state or
a tip deflection larger than its link, at any output sample, on every integrator and backend, fails the
run with one line (exit 1) and writes nothing; the numeric path fails like the C path."""
import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT
from flexlink.runtime.app.errors import RunError
from flexlink.runtime.scenario.run import run_scenario
from flexlink.runtime.scenario.parse import load_scenario
from flexlink.runtime.model.numeric import INDEFINITE, ModelRangeError, NumericModel
from flexlink.runtime.model.stability import range_violation


def _ocr(tmp_path, integrator):
    """ch2 Ex3 with the literal OCR EI (100x softer): its payload swings the links far beyond their length."""
    text = (ROOT / "scenarios" / "ch2_ex3_ocr_ei.toml").read_text()
    p = tmp_path / f"ocr_{integrator}.toml"
    # it passes the rule at t = 0.093 s; 0.12 s of the 0.5 s run keeps the test short
    text = text.replace('integrator = "rk4"', f'integrator = "{integrator}"').replace("t_final = 0.5", "t_final = 0.12")
    assert "t_final = 0.12" in text
    p.write_text(text)
    return p


@pytest.mark.parametrize("backend", ["c", "numeric"])
def test_adaptive_run_past_the_range_fails_in_one_line_and_writes_nothing(tmp_path, backend):
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, "-m", "flexlink", "simulate", str(_ocr(tmp_path, "adaptive")), "--out",
                        str(out), "--backend", backend], capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert p.returncode == 1, p.stderr
    lines = p.stderr.strip().splitlines()
    assert "left its range" in lines[-1] and "tip deflection" in lines[-1], p.stderr
    assert "Traceback" not in p.stderr and not out.exists()


def test_range_violation_finds_the_first_bad_sample():
    sc = load_scenario(ROOT / "scenarios" / "ch2_ex3.toml")
    arm = sc.arm
    q = np.zeros((5, arm.nq))
    assert range_violation(arm, q) is None
    L2 = arm.links[1].length
    lam2 = arm.r + arm.links[0].modes  # link 2's first modal coordinate (phi(L) = 1)
    q[3, lam2] = 1.01 * L2
    q[4, 0] = np.nan
    k, why = range_violation(arm, q, np.arange(5) * 0.1)
    assert k == 3 and "link 2" in why and "t = 0.3 s" in why
    q[3, lam2] = 0.99 * L2  # within the length: inside the rule (a note, not a failure)
    k, why = range_violation(arm, q)
    assert k == 4 and "non-finite" in why


def test_numeric_path_refuses_an_indefinite_mass_matrix_like_the_c_path(monkeypatch, tmp_path):
    """An indefinite M on the numeric path is the project's blow-up error with the C path's wording,
    the time and the step hint, not numpy's LinAlgError."""
    sc = load_scenario(ROOT / "scenarios" / "ch2_ex3.toml")
    nm = NumericModel(sc.arm)
    M, F = nm.terms(np.zeros(nm.nq), np.zeros(nm.nq))
    bad = M.copy()
    bad[0, 0, 0] = -1.0
    with pytest.raises(ModelRangeError, match="indefinite"):
        monkeypatch.setattr(NumericModel, "terms", lambda self, q, qd: (bad, F))
        nm.forward_dynamics(np.zeros(nm.nq), np.zeros(nm.nq), np.zeros(sc.arm.r))
    monkeypatch.undo()
    calls, original = {"n": 0}, NumericModel.terms

    def flaky(self, q, qd):  # indefinite from the 40th evaluation on
        calls["n"] += 1
        M_, F_ = original(self, q, qd)
        if calls["n"] >= 40:
            M_ = M_.copy()
            M_[..., 0, 0] = -1.0
        return M_, F_
    monkeypatch.setattr(NumericModel, "terms", flaky)
    with pytest.raises(RunError) as info:
        run_scenario(sc, "numeric", say=lambda m: None)
    msg = str(info.value)
    assert msg.startswith("the integration blew up at t = ") and INDEFINITE in msg
    assert "\n" not in msg
