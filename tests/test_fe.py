"""The nonlinear FE model (Exudyn) against analytic beam results and against the assumed-mode plant."""
import json
import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT

exudyn = pytest.importorskip("exudyn")

from flexlink.runtime.model.arm import Arm, Link  # noqa: E402
from flexlink.runtime.verify.fe import cantilever_frequencies, cantilever_static_tip, simulate_fe  # noqa: E402
from flexlink.runtime.model.numeric import NumericModel  # noqa: E402


def test_fe_cantilever_frequency_matches_clamped_mass_analytic():
    lk = Link(0.5, 0.78, 166.7, 3, tip_mass=2.0, tip_inertia=0.01)
    analytic = Arm([lk], 0.0, 0.0).link_frequencies(0)
    fe = cantilever_frequencies(lk, 16, 3)
    assert abs(fe[0] / analytic[0] - 1) < 1e-3
    assert abs(fe[1] / analytic[1] - 1) < 5e-3


def test_fe_static_tip_deflection_matches_beam_theory():
    lk = Link(0.5, 0.78, 166.7, 2)
    P = 0.1
    d = cantilever_static_tip(lk, 16, P)
    assert abs(d / (P * lk.length**3 / (3 * lk.EI)) - 1) < 1e-3


def test_stiff_fe_arm_follows_the_rigid_path():
    """EI x 1e4: the FE arm under the rigid inverse-dynamics torques tracks the rigid joint path, so the
    mass distribution, torque signs and angle conventions agree with the plant's."""
    from flexlink.runtime.verify.fe import FESection
    from flexlink.runtime.model.paths import RestToRest
    from flexlink.runtime.scenario.parse import load_scenario
    from flexlink.runtime.sim.simulate import open_loop_input
    sc = load_scenario(ROOT / "scenarios" / "ch2_ex3.toml")
    arm = sc.arm.with_links(EI=166.7e4)
    tau, _ = open_loop_input(sc.input, arm)
    t = np.linspace(0, 0.5, 51)
    # 1e4 times stiffer: Newton stalls on the default thin section (EA / EI = 12 / (0.03 L)^2) at the
    # residual tolerance; a section 0.1 L high is still slender (shear, rotary inertia ~1e-3)
    r = simulate_fe(arm, lambda s: tau(s)[0], 0.5, 1e-3, 2, t, section=FESection(slenderness=0.1))
    path = RestToRest(sc.input["initial"], sc.input["final"], sc.input["duration"], 5)
    assert np.abs(r["theta"] - path(t)).max() < 1e-3


def test_ch2_ex3_model_and_fe_agree_to_the_thesis_order():
    """Thesis section 2.5: max differences 0.0054 / 0.0308 rad, 6.3e-4 m (10-element ANSYS)."""
    from flexlink.runtime.scenario.parse import load_scenario
    from flexlink.runtime.scenario.run import fe_model_runner
    sc = load_scenario(ROOT / "scenarios" / "ch2_ex3.toml")
    t = np.arange(0, 0.5 + 1e-9, 4e-3)
    model, tau = fe_model_runner(sc, say=lambda m: None)(t)
    fe = simulate_fe(sc.arm, lambda s: tau(s)[0], 0.5, 4e-4, 8, t)
    dtheta = np.abs(model.q[:, :2] - fe["theta"]).max(axis=0)
    dee = np.linalg.norm(model.ee - fe["ee"], axis=1).max()
    assert np.all(dtheta < [0.0054 * 2, 0.0308 * 2]) and dee < 6.3e-4 * 2
    assert np.abs(fe["deflection"]).max() > 1e-3  # the links do bend


def test_missing_extra_is_a_one_line_message(tmp_path):
    code = ("import sys; sys.modules['exudyn'] = None; sys.path.insert(0, %r)\n"
            "from flexlink.runtime.app.cli import main\n"
            "sys.exit(main(['verify-fe', %r, '--out', %r]))" % (str(ROOT), str(ROOT / "scenarios" / "ch2_ex3.toml"),
                                                               str(tmp_path)))
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert p.returncode == 2, p.stderr
    assert "pip install 'flexlink[fe]'" in p.stderr and "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1


def test_gravity_swing_agrees_with_the_plant():
    """Unactuated ch2 arm released in gravity (-Y): the FE and the assumed-mode plant fall together,
    which checks the gravity sign and the mass distribution of both."""
    from flexlink.runtime.sim.simulate import run_open_loop
    from flexlink.runtime.scenario.parse import load_scenario
    sc = load_scenario(ROOT / "scenarios" / "ch2_ex3.toml")
    arm = type(sc.arm)(sc.arm.links, 9.81, sc.arm.hub_inertia)
    t = np.linspace(0, 0.3, 31)
    m = run_open_loop(NumericModel(arm), lambda s: np.zeros((np.size(s), 2)), 0.3, method="rk4", dt=4e-4,
                      output_dt=0.01)
    fe = simulate_fe(arm, lambda s: np.zeros(2), 0.3, 5e-4, 4, t)
    assert m.ee[-1, 1] < -0.3                     # it did fall
    assert np.linalg.norm(m.ee - fe["ee"], axis=1).max() < 1e-4


def test_verify_refines_until_both_checks_pass(tmp_path):
    """verify() doubles the mesh until the joint angles AND the end effector stop changing; the
    summary's ``converged`` is that same test, read off its own convergence table."""
    pytest.importorskip("exudyn")
    import dataclasses
    from flexlink.runtime.scenario.run import fe_model_runner
    from flexlink.runtime.scenario.parse import load_scenario
    from flexlink.runtime.verify.verify_fe import verify
    sc = load_scenario(ROOT / "scenarios" / "ch2_ex3.toml")
    sc.simulation = dataclasses.replace(sc.simulation, t_final=0.05, output_dt=5e-3)
    runner = fe_model_runner(sc, say=lambda m: None)
    loose = verify(sc, tmp_path / "loose", runner, tol=1.0, max_elements=8, say=lambda m: None)
    assert loose["converged"] and len(loose["convergence"]) == 2      # one doubling suffices
    tight = verify(sc, tmp_path / "tight", runner, tol=1e-12, max_elements=4, say=lambda m: None)
    table = tight["convergence"]
    assert not tight["converged"] and [r["elements"] for r in table] == [2, 4]   # stopped at the cap
    # the rule itself: angles within tolerance but the end effector not is NOT converged
    from flexlink.runtime.verify.verify_fe import _converged
    assert not _converged([{}, {"change_theta": 1e-4, "change_ee": 1e-2}], 1e-3, 1.0)
    assert not _converged([{}, {"change_theta": 1e-2, "change_ee": 1e-4}], 1e-3, 1.0)
    assert _converged([{}, {"change_theta": 1e-4, "change_ee": 1e-4}], 1e-3, 1.0)
    assert not _converged([{}], 1e-3, 1.0)                              # one run proves nothing
    for s in (loose, tight):
        last = s["convergence"][-1]
        assert s["converged"] == (last["max_change_theta"] < s["tolerance"]["theta_rad"]
                                  and last["max_change_ee"] < s["tolerance"]["ee_m"])
        assert (tmp_path / "loose" / "comparison.csv").is_file()


def test_quadratic_element_matches_beam_theory_with_few_elements():
    """The 3-node element (element="quadratic") is exact in the static tip deflection up to the shear
    flexibility the thin section keeps (k G A / (3 EI / L^2) ~ 1e-3 here: the same 1e-3 bound as the
    2-node test at 16 elements) already at 2 elements, and its frequencies match the clamped-mass
    analytic ones at 4 elements to the 2-node element's 16-element bounds."""
    lk = Link(0.5, 0.78, 166.7, 3, tip_mass=2.0, tip_inertia=0.01)
    analytic = Arm([lk], 0.0, 0.0).link_frequencies(0)
    fe = cantilever_frequencies(lk, 4, 3, element="quadratic")
    assert abs(fe[0] / analytic[0] - 1) < 1e-3
    assert abs(fe[1] / analytic[1] - 1) < 5e-3
    P = 0.1
    d = cantilever_static_tip(Link(0.5, 0.78, 166.7, 2), 2, P, element="quadratic")
    assert abs(d / (P * 0.5**3 / (3 * 166.7)) - 1) < 1e-3
    # the 2-node element at 2 elements is 6 % short (its one-point bending): the two kinds differ
    d_lin = cantilever_static_tip(Link(0.5, 0.78, 166.7, 2), 2, P, element="linear")
    assert abs(d_lin / (P * 0.5**3 / (3 * 166.7)) - 1) > 0.03


def test_quadratic_element_converges_faster_on_the_moving_arm():
    """ch2 Ex3's first 0.1 s: the quadratic element at 4 elements per link is nearer its own 8-element
    answer than the linear element at 16 is to the same (the reference), in the joint angles."""
    from flexlink.runtime.scenario.parse import load_scenario
    from flexlink.runtime.sim.simulate import open_loop_input
    from flexlink.runtime.verify.verify_fe import memo_torque
    sc = load_scenario(ROOT / "scenarios" / "ch2_ex3.toml")
    tau, _ = open_loop_input(sc.input, sc.arm)
    t = np.linspace(0, 0.1, 11)

    def run(el, ne):
        return simulate_fe(sc.arm, memo_torque(tau, 2e-4, 0.1), 0.1, 2e-4, ne, t, element=el)["theta"]

    ref = run("quadratic", 8)
    assert np.abs(run("quadratic", 4) - ref).max() < np.abs(run("linear", 16) - ref).max()


def test_unknown_element_is_refused():
    with pytest.raises(ValueError, match="element"):
        cantilever_frequencies(Link(0.5, 0.78, 166.7, 2), 2, element="cubic")


def test_verify_fe_element_flag(tmp_path):
    """`--element` reaches the FE model (argparse refuses an unknown element), and a prescribed-motion
    comparison, which meshes with the linear element only, refuses the quadratic one in one line."""
    from flexlink.runtime.app.cli import main

    with pytest.raises(SystemExit) as e:
        main(["verify-fe", str(ROOT / "scenarios" / "ch2_ex3.toml"), "--out", str(tmp_path / "a"), "--element", "cubic"])
    assert e.value.code == 2
    code = main(["verify-fe", str(ROOT / "scenarios" / "spin_up.toml"), "--out", str(tmp_path / "b"),
                 "--element", "quadratic"])
    assert code == 2 and not (tmp_path / "b").exists()
    # without --element an open-loop comparison meshes with the quadratic element (the one that converges);
    # t_final 0.0205 s is off the 0.8 ms output grid, so the model's last row is t_final itself (the FE
    # once had one row less there: an internal error)
    short = tmp_path / "short.toml"
    short.write_text((ROOT / "scenarios" / "ch2_ex3.toml").read_text().replace("t_final = 0.5", "t_final = 0.0205"))
    assert main(["verify-fe", str(short), "--out", str(tmp_path / "c"), "--elements", "2"]) == 0
    assert json.loads((tmp_path / "c" / "summary.json").read_text())["fe_element"] == "quadratic"
    assert (tmp_path / "c" / "comparison.csv").read_text().splitlines()[-1].startswith("0.0205,")


@pytest.mark.slow
def test_euler_bernoulli_fe_section_has_the_models_frequency():
    """Why the stiffened model's hub angle drifts from the FE's on ch2 Ex3 (reports/gaps.md section 7):
    the FE's default section (height 0.03 L) adds rotary inertia, shear and axial compliance, which lower
    the arm's second mode at the final pose by 3e-3 relative; with those removed (x 0.01, x 100, x 100)
    the FE frequency is the Euler-Bernoulli model's. The bound 5e-4: the model's own change from 4 to 8
    modes in that mode is 5e-4 relative (mode truncation), and the FE's from 8 to 16 quadratic elements
    6e-5; the default section must be farther off than 4 times that bound."""
    from dataclasses import dataclass

    from flexlink.runtime.scenario.parse import load_scenario
    from flexlink.runtime.verify.fe import FESection, build_arm

    @dataclass(frozen=True)
    class EulerBernoulli(FESection):
        def parameters(self, L, rho, EI):
            p = super().parameters(L, rho, EI)
            p["crossSectionInertia"] *= 1e-2
            p["shearStiffness"] *= 1e2
            p["axialStiffness"] *= 1e2
            return p

    sc = load_scenario(ROOT / "scenarios" / "ch2_ex3.toml")
    pose = [0.785, -0.785]
    arm = sc.arm.with_links(modes=8, geometric_stiffening=True)
    nm = NumericModel(arm)
    q = np.zeros(nm.Kq.shape[0])
    q[:2] = pose
    w = np.sqrt(np.sort(np.abs(np.linalg.eigvals(np.linalg.solve(nm.mass_matrix(q)[0], nm.Kq)).real)))
    model = w[w > 1.0][:2]

    def fe(section):
        mb = build_arm(sc.arm, 8, pose, section=section, element="quadratic").mbs
        w2 = np.abs(np.array(mb.ComputeODE2Eigenvalues(ignoreAlgebraicEquations=False)[0], float))
        w = np.sqrt(np.sort(w2))
        return w[w > 1.0][:2]

    eb, default = fe(EulerBernoulli()), fe(FESection())
    assert np.all(np.abs(eb / model - 1) < 5e-4), (eb, model)
    assert abs(default[1] / model[1] - 1) > 4 * 5e-4, (default, model)
