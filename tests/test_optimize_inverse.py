"""``[optimize] dynamics = "inverse"``: Radau collocation of the implicit equations of motion (the
recursive path's Newton-Euler inverse dynamics, ``M q'' + F + K q = B tau``) instead of the state
derivative.  The same model, so the same optimum: the residual vanishes on the forward dynamics, and
the two transcriptions of tests/test_optimize.py's effort problem (bounds active) reach the same plan,
replayed with the same vibration.  RK4 shooting cannot use it: one line, exit 2, nothing written."""
import tomllib

import numpy as np
import pytest

from conftest import ROOT  # noqa: F401  (puts the repository on sys.path)
from flexlink.runtime.app.cli import main
from flexlink.runtime.scenario.parse import parse_scenario

from test_optimize import ARM
from test_optimize import EFFORT as FORWARD_EFFORT

# tests/test_optimize.py's effort problem (torque, rate and deflection bounds active), by Radau
EFFORT = FORWARD_EFFORT + 'transcription = "radau"\n'

# gravity, joint and modal damping and geometric stiffening: every term of F, and K q
LOADED = """
[arm]
gravity = 9.81
hub_inertia = 1.2e-4
[[arm.link]]
length = 0.5
mass_per_length = 0.78
EI = 166.7
modes = 1
tip_mass = 0.01
tip_inertia = 1.2e-4
joint_damping = 0.1
damping_ratio = 0.02
geometric_stiffening = true
[[arm.link]]
length = 0.5
mass_per_length = 0.78
EI = 166.7
modes = 2
tip_mass = 2.0
tip_inertia = 0.01
joint_damping = 0.05
damping_ratio = 0.01
geometric_stiffening = true
"""

ONE_LINK = """
[arm]
gravity = 9.81
hub_inertia = 1.2e-4
[[arm.link]]
length = 0.5
mass_per_length = 0.78
EI = 16.67
modes = 2
tip_mass = 0.5
tip_inertia = 1.2e-3
joint_damping = 0.02
damping_ratio = 0.01
"""


def _scenario(text, name="t"):
    return parse_scenario(tomllib.loads(text), name)


@pytest.mark.parametrize("arm_text", [ARM, LOADED, ONE_LINK], ids=["r2_n1-1", "r2_n1-2_g_gs", "r1_n2_g"])
def test_inverse_residual_vanishes_on_the_forward_dynamics(arm_text):
    """g(x, f(x, u), u) = 0: the recursive path's M q'' + F plus K q minus B u, at the default path's
    forward dynamics (for these arms the symbolic path's Cholesky solve, or the articulated-body
    recursion), for random states and torques."""
    import casadi as ca

    from flexlink.runtime.backends.casadi_backend import casadi_functions
    from flexlink.runtime.model.parameters import parameter_vector
    from flexlink.runtime.plan.analysis import model_name
    from flexlink.runtime.plan.solve import inverse_point_function

    arm = _scenario(arm_text).arm
    nq, r = arm.nq, arm.r
    p = ca.DM(parameter_vector(arm))
    fns = casadi_functions(model_name(arm))
    g = inverse_point_function(ca, arm, p)
    rng = np.random.default_rng(28)
    eps = np.finfo(float).eps
    for _ in range(5):
        # modal amplitudes of the size of these arms' sag (the stiffened model's M is indefinite
        # from about 1e-3 on the 2-mode link)
        q = np.concatenate([rng.uniform(-1.5, 1.5, r), rng.normal(0, 1e-4, nq - r)])
        qd = np.concatenate([rng.normal(0, 3, r), rng.normal(0, 0.5, nq - r)])
        u = rng.normal(0, 5, r)
        qdd = np.array(fns["forward_dynamics"](q, qd, u, p)).ravel()
        res = np.array(g(np.concatenate([q, qd]), qdd, u)).ravel()
        M = np.array(fns["mass_matrix"](q, qd, p))
        Kq = np.array(fns["stiffness"](q, qd, p)) @ q
        # the computed q'' is the exact one to cond(M) eps (relative), so M q'' carries an error of
        # cond(M) eps |M q''|; the sum's own rounding is a few eps of its largest term; factor nq for
        # the nq-term sums of both
        scale = max(np.abs(M @ qdd).max(), np.abs(Kq).max(), np.abs(u).max())
        tol = nq * np.linalg.cond(M) * eps * scale
        assert np.abs(res).max() <= tol, (np.abs(res).max(), tol)
        # and the residual is not trivially small: without K q it would be off by the strain force
        assert np.abs(Kq).max() > 1e3 * tol


@pytest.mark.parametrize("edit, field", [
    (('transcription = "radau"', 'transcription = "rk4"\ndynamics = "inverse"'), "optimize.dynamics"),
    (('transcription = "radau"', 'substeps = 20\ndynamics = "inverse"'), "optimize.substeps"),
    (('transcription = "radau"', 'dynamics = "implicit"'), "optimize.dynamics"),
    (('transcription = "radau"', "dynamics = 1"), "optimize.dynamics"),
])
def test_inverse_dynamics_needs_collocation(tmp_path, capsys, edit, field):
    f = tmp_path / "s.toml"
    f.write_text(EFFORT.replace(*edit))
    out = tmp_path / "o"
    assert main(["optimize", str(f), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and field in err[0], err
    assert not out.exists()


@pytest.mark.slow  # about 20 s: two Radau solves (interpreted) and their replays
def test_inverse_transcription_reaches_the_forward_optimum(tmp_path):
    from flexlink.runtime.scenario.optimize import run_optimize

    tol = 1e-8  # ipopt's tolerance (the default)
    runs = {}
    for dyn in ("forward", "inverse"):
        text = EFFORT.replace('transcription = "radau"', f'transcription = "radau"\ndynamics = "{dyn}"')
        out = tmp_path / dyn
        s = run_optimize(_scenario(text, dyn), out, show_progress=False)
        assert s["success"] and s["dynamics"] == dyn and s["transcription"] == "radau", s["status"]
        runs[dyn] = (s, np.loadtxt(out / "torques.csv", delimiter=",", skiprows=1))
    (sf, tf), (si, ti) = runs["forward"], runs["inverse"]
    # The two NLPs have the same variables, objective and feasible set (the inverse rows are M times
    # the forward ones), so the same KKT points; each solve stops within ipopt's scaled KKT error tol,
    # a distance of about kappa tol from the optimum, kappa the reduced KKT system's conditioning
    # (measured: 2.9 tol in the torques, 5e-10 relative in the effort).  Factor 100: kappa up to 100.
    bound = 100 * tol
    assert np.abs(tf[:, 1:] - ti[:, 1:]).max() / np.array([5.0, 2.0]).max() <= bound
    assert abs(sf["objective"] - si["objective"]) / sf["objective"] <= bound
    # the replays through the true plant: the residual vibration against what the move excites
    # unplanned (the rigid quintic's), the final error against the move
    quintic = sf["rigid_quintic"]["residual_vibration"]
    assert abs(sf["residual_vibration"] - si["residual_vibration"]) / quintic <= bound
    assert abs(sf["final_abs_error"] - si["final_abs_error"]) / 0.785 <= bound
