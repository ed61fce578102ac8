"""Integral-manifold controller: generated terms against the numeric formulas, the reductions to the
thesis's Chapters 4 and 5, the mass-matrix identities, the closed loop in C, IMC against RLC."""
import dataclasses
import json
import subprocess
import sys
import warnings

import numpy as np
import pytest

from conftest import ROOT, random_arm
from flexlink.codegen.generate import load_topology
from flexlink.runtime.model.arm import Arm
from flexlink.runtime.model.numeric import NumericModel
from flexlink.runtime.model.parameters import parameter_vector

MODELS = sorted((ROOT / "models").glob("*.toml"))


def _terms(model_name, arm, linear, KP, KD, mu):
    from flexlink.runtime.control.manifold import controller_terms
    from flexlink.runtime.backends.casadi_backend import casadi_functions
    f = controller_terms(casadi_functions(model_name), arm.r, arm.nq, linear=linear)
    p = parameter_vector(arm)

    def call(th, dth, rd):
        out = f(th, dth, np.zeros(arm.nq - arm.r), rd, p, KP, KD, mu)
        return {k: np.array(v) for k, v in zip(f.name_out(), out)}
    return call


CASES = [(m.stem, False) for m in MODELS] + [("r1_n2", True)]


@pytest.mark.parametrize("model_name,linear", CASES, ids=[f"{m}{'-linear' if l else ''}" for m, l in CASES])
def test_generated_terms_equal_the_numeric_formulas(model_name, linear, rng):
    """AD on the generated SX graph against numpy + finite differences of the manifold formulas (docs/derivation.md, section 10)
    (the literal d and h12, which the generated code simplifies with the identities 6-4)."""
    from flexlink.runtime.verify.imc_numpy import NumericIMC
    topo = load_topology(ROOT / "models" / f"{model_name}.toml")
    if sum(topo.modes) == 0:
        pytest.skip("rigid")
    worst = {}
    for _ in range(4):
        arm = random_arm(rng, topo.modes, gravity=9.81 if topo.gravity else 0.0, damping=True,
                         geometric_stiffening=any(topo.stiffening))
        if linear:
            arm = Arm(arm.links, 0.0, arm.hub_inertia, "linear")
        KP, KD, mu = rng.uniform(0.1, 1, arm.r), rng.uniform(0.5, 2, arm.r), float(rng.uniform(20, 200))
        gen, num = _terms(model_name, arm, linear, KP, KD, mu), NumericIMC(arm, KP, KD, mu)
        for _ in range(3):
            th, dth, rd = rng.normal(size=arm.r), rng.normal(size=arm.r), rng.normal(size=(arm.r, 5))
            g, n = gen(th, dth, rd), num.terms(th, dth, rd)
            for k, v in n.items():
                got = g[k].reshape(v.shape)
                worst[k] = max(worst.get(k, 0.0), np.abs(got - v).max() / max(np.abs(v).max(), 1e-12))
    assert max(worst.values()) < 1e-8, worst


def _ch4_arm():
    from flexlink.runtime.scenario.parse import load_scenario
    return load_scenario(ROOT / "scenarios" / "ch4_ex1_clamped_mass_lqr.toml").arm


def test_reduces_to_chapter_4_for_the_linear_single_link(rng):
    """(4-36), (4-38), (4-21), (4-22), (4-42) written out for the linear single link."""
    arm = _ch4_arm()
    nm = NumericModel(arm)
    M, K = nm.mass_matrix(np.zeros(arm.nq))[0], nm.Kq[1:, 1:]
    Mtt, MLt, MLL = M[0, 0], M[1:, 0], M[1:, 1:]
    W = nm.W()[0, 1:]
    KP, KD, mu = 0.25, 1.0, 1411.0
    gen = _terms("r1_n2", arm, True, [KP], [KD], mu)
    for _ in range(5):
        th, dth, rd = rng.normal(size=1), rng.normal(size=1), rng.normal(size=(1, 5))
        e, de = th[0] - rd[0, 0], dth[0] - rd[0, 1]
        dde = -KD * de - KP * e                      # on the rigid manifold
        d3e = -KD * dde - KP * de
        a = rd[0, 2] - KD * de - KP * e
        a1 = rd[0, 3] - KD * dde - KP * de           # (4-38)'s bracket
        a2 = rd[0, 4] - KD * d3e - KP * dde
        h10 = -mu * np.linalg.solve(K, MLt * a)       # (4-36)
        h10d = -mu * np.linalg.solve(K, MLt * a1)     # (4-38)
        h10dd = -mu * np.linalg.solve(K, MLt * a2)
        V = -(W @ h10dd + KD * W @ h10d + KP * W @ h10)   # (4-22)
        tau0 = Mtt * a                               # (4-19)
        tau2 = Mtt * V + MLt @ h10dd                 # (4-21)
        h12 = -mu * np.linalg.solve(K, MLL @ h10dd + MLt * V)  # (4-42)
        g = gen(th, dth, rd)
        for name, ref in (("h10", h10), ("h10d", h10d), ("h10dd", h10dd), ("V", V), ("tau0", tau0),
                          ("tau2", tau2), ("h12", h12)):
            assert np.allclose(g[name].ravel(), np.ravel(ref), rtol=1e-10, atol=1e-12 * np.abs(ref).max()), name
        assert np.abs(g["d"]).max() == 0.0 and np.abs(g["Ft2"]).max() == 0.0


def test_rigid_chain_with_flexible_end_link_chapter_5_structure(rng):
    """Rigid shoulder + flexible end link: M_tL and M_LL do not depend on Lambda, so (M)_2 has only a
    theta-theta block (the thesis's Chapter 5 model drops even that: its M is Lambda-free, d = 0,
    tau2 = (M_tt)_0 V + (M_tL)_0 h10'' + (F_t)_2 / 2). Check the block structure, and that the
    generated d and tau2 equal the literal (6-21c) evaluated from the generated J_0 and (M)_2."""
    arm = random_arm(rng, (0, 2), gravity=0.0, damping=True)
    r = 2
    gen = _terms("r2_n0-2", arm, False, [0.36, 0.36], [1.2, 1.2], 873.0)
    nm = NumericModel(arm)
    KLL = nm.Kq[r:, r:]
    for _ in range(5):
        th, dth, rd = rng.normal(size=2), rng.normal(size=2), rng.normal(size=(2, 5))
        g = gen(th, dth, rd)
        M2, J0 = g["M2"], g["J0"]
        assert np.abs(M2[:, r:]).max() == 0.0 and np.abs(M2[r:, :]).max() == 0.0
        assert np.abs(M2[:r, :r]).max() > 0.0
        J2 = -J0 @ M2 @ J0
        JtL0, JLL0 = J0[:r, r:], J0[r:, r:]
        G = JtL0 @ np.linalg.inv(JLL0)
        M0, F0 = nm.terms(np.r_[th, 0, 0], np.r_[dth, 0, 0])
        tau0, Ft0, FL0, h10 = g["tau0"].ravel(), F0[0, :r], F0[0, r:], g["h10"].ravel()
        d = ((J2[:r, :r] - G @ J2[:r, r:].T) @ (tau0 - Ft0) / 2
             - (J2[:r, r:] - G @ J2[r:, r:]) @ (FL0 + KLL @ h10 / 873.0) / 2)
        assert np.allclose(g["d"].ravel(), d, rtol=1e-7, atol=1e-9 * np.abs(tau0).max())
        expect = g["Mtt0"] @ (g["V"] - g["d"]) + g["MtL0"] @ g["h10dd"] + g["Ft2"] / 2
        assert np.allclose(g["tau2"], expect, rtol=1e-12, atol=1e-12 * np.abs(expect).max())


@pytest.mark.parametrize("modes", [(2,), (1, 1), (2, 2), (0, 3, 1)])
def test_mass_matrix_identities_6_4(rng, modes):
    arm = random_arm(rng, modes, gravity=0.0)
    r = arm.r
    inv = np.linalg.inv
    for _ in range(5):
        M = NumericModel(arm).mass_matrix(rng.normal(size=arm.nq) * np.r_[np.ones(r), 0.02 * np.ones(arm.nq - r)])[0]
        J = inv(M)
        Mtt, MtL, MLL = M[:r, :r], M[:r, r:], M[r:, r:]
        Jtt, JtL, JLL = J[:r, :r], J[:r, r:], J[r:, r:]
        close = lambda a, b: np.allclose(a, b, rtol=1e-9, atol=1e-9 * np.abs(b).max())  # noqa: E731
        assert close(inv(Mtt), Jtt - JtL @ inv(JLL) @ JtL.T)        # (6-4a)
        assert close(inv(Mtt) @ MtL, -JtL @ inv(JLL))               # (6-4b)
        assert close(inv(MLL), JLL - JtL.T @ inv(Jtt) @ JtL)        # (6-4c)
        assert close(inv(MLL) @ MtL.T, -JtL.T @ inv(Jtt))           # (6-4d)
        assert close(inv(Jtt), Mtt - MtL @ inv(MLL) @ MtL.T)        # (6-4e)
        assert close(inv(JLL), MLL - MtL.T @ inv(Mtt) @ MtL)        # (6-4f)


def _ch4_setup(kind="imc", t_final=0.05):
    from flexlink.runtime.scenario.controllers import parse_controller_input
    from flexlink.runtime.scenario.parse import load_scenario
    sc = load_scenario(ROOT / "scenarios" / "ch4_ex1_clamped_mass_lqr.toml")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        spec = parse_controller_input(sc.input, sc.arm)
    spec.kind = kind
    sc.simulation.t_final = t_final
    return sc, spec


@pytest.mark.parametrize("kind", ["imc", "rlc"])
def test_generated_c_loop_equals_the_numeric_path_loop(kind):
    """The CasADi-generated C closed loop against a numpy RK4 loop over NumericModel + NumericIMC."""
    from flexlink.runtime.control.imc import design, run_controller
    from flexlink.runtime.verify.imc_numpy import numeric_closed_loop
    sc, spec = _ch4_setup(kind, t_final=0.02)
    run = run_controller(sc.arm, spec, sc.simulation, "r1_n2", "c", say=lambda m: None)
    des = design(sc.arm, spec)
    f = numeric_closed_loop(sc.arm, spec, des)
    dt, X, t = sc.simulation.dt, np.zeros(run.q.shape[1] * 2 + run.zhat.shape[1]), 0.0
    for _ in range(int(round(0.02 / dt))):
        k1 = f(t, X); k2 = f(t + dt / 2, X + dt / 2 * k1); k3 = f(t + dt / 2, X + dt / 2 * k2)
        k4 = f(t + dt, X + dt * k3)
        X, t = X + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4), t + dt
    Xc = np.concatenate([run.q[-1], run.qd[-1], run.zhat[-1]])
    scale = np.abs(np.concatenate([run.q, run.qd, run.zhat], axis=1)).max(axis=0)
    assert np.all(np.abs(Xc - X) <= 1e-6 * np.maximum(scale, 1e-12)), np.abs(Xc - X) / scale


def _rk4_twin(f, X, dt, steps):
    t = 0.0
    for _ in range(steps):
        k1 = f(t, X); k2 = f(t + dt / 2, X + dt / 2 * k1); k3 = f(t + dt / 2, X + dt / 2 * k2)
        k4 = f(t + dt, X + dt * k3)
        X, t = X + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4), t + dt
    return X


def test_scheduled_two_link_loop_equals_the_numpy_twin():
    """ch6's two-link arm with the fast gains scheduled over the elbow (14 points), the elbow
    started between two schedule points: the generated C loop and the numpy twin (its own
    interpolation, plant and law) agree, so the C loop looks its gains up at the right angle."""
    from flexlink.runtime.scenario.controllers import parse_controller_input
    from flexlink.runtime.scenario.parse import load_scenario
    from flexlink.runtime.control.imc import design, run_controller
    from flexlink.runtime.verify.imc_numpy import numeric_closed_loop
    sc = load_scenario(ROOT / "scenarios" / "ch6_tf3.toml")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        spec = parse_controller_input(sc.input, sc.arm)
    assert spec.schedule_points > 2
    des = design(sc.arm, spec)
    q0 = np.zeros(sc.arm.nq)
    q0[spec.schedule_joint] = 0.5 * (des.grid[5] + des.grid[6])
    sc.simulation.initial_q, sc.simulation.t_final = q0, 0.02
    run = run_controller(sc.arm, spec, sc.simulation, "r2_n1-1", "c", say=lambda m: None)
    nx = 2 * sc.arm.nq + run.zhat.shape[1]
    X0 = np.zeros(nx)
    X0[:sc.arm.nq] = q0
    X = _rk4_twin(numeric_closed_loop(sc.arm, spec, des), X0, sc.simulation.dt, int(round(0.02 / sc.simulation.dt)))
    Xc = np.concatenate([run.q[-1], run.qd[-1], run.zhat[-1]])
    scale = np.abs(np.concatenate([run.q, run.qd, run.zhat], axis=1)).max(axis=0)
    assert np.all(np.abs(Xc - X) <= 1e-6 * np.maximum(scale, 1e-12)), np.abs(Xc - X) / scale


def test_gain_schedule_interpolates_the_design_at_each_angle():
    """At a schedule point the interpolated gains ARE the LQR of the boundary layer at that angle
    (solved here afresh from the numeric mass matrix, with the design's mu); between points they are
    the linear blend of the two neighbours.  A reversed or shifted table fails both."""
    import casadi as ca
    from scipy.linalg import solve_continuous_are
    from flexlink.runtime.scenario.controllers import parse_controller_input
    from flexlink.runtime.scenario.parse import load_scenario
    from flexlink.runtime.control.imc import _interp, design
    sc = load_scenario(ROOT / "scenarios" / "ch6_tf3.toml")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        spec = parse_controller_input(sc.input, sc.arm)
    assert spec.fast_design == "lqr" and spec.schedule_points > 2
    des = design(sc.arm, spec)
    x = ca.SX.sym("x")
    Kc = ca.Function("Kc", [x], [_interp(ca, x, des.grid, des.Kc.reshape(des.grid.size, -1))])
    nm, r, nq = NumericModel(sc.arm), sc.arm.r, sc.arm.nq
    nL = nq - r
    KLL = nm.Kq[r:, r:]
    for k in (0, 4, len(des.grid) - 1):
        q = np.zeros(nq)
        q[spec.schedule_joint] = des.grid[k]
        J = np.linalg.inv(nm.mass_matrix(q)[0])
        Az = np.block([[np.zeros((nL, nL)), np.eye(nL)], [-J[r:, r:] @ KLL / des.mu, np.zeros((nL, nL))]])
        Bz = np.vstack([np.zeros((nL, r)), J[:r, r:].T])[:, spec.actuators]
        R = spec.r_weight * np.eye(len(spec.actuators))
        P = solve_continuous_are(Az, Bz, spec.q_weight * np.eye(2 * nL), R)
        K = np.zeros((r, 2 * nL))
        K[spec.actuators] = np.linalg.solve(R, Bz.T @ P)
        assert np.allclose(np.array(Kc(float(des.grid[k]))).ravel(), K.ravel(), rtol=1e-8, atol=1e-12)
    mid = 0.3 * des.grid[2] + 0.7 * des.grid[3]
    blend = 0.3 * des.Kc[2] + 0.7 * des.Kc[3]
    assert np.allclose(np.array(Kc(mid)).ravel(), blend.ravel(), rtol=1e-12, atol=1e-14)


def test_compiled_loop_equals_casadi_interpreter():
    from flexlink.runtime.control.imc import run_controller
    sc, spec = _ch4_setup("imc", t_final=0.05)
    a = run_controller(sc.arm, spec, sc.simulation, "r1_n2", "c", say=lambda m: None)
    b = run_controller(sc.arm, spec, sc.simulation, "r1_n2", "numeric", say=lambda m: None)
    assert np.abs(a.q - b.q).max() < 1e-12 * np.abs(b.q).max() + 1e-15
    assert np.abs(a.zhat - b.zhat).max() < 1e-9 * np.abs(b.zhat).max()


def _cli(path, out):
    return subprocess.run([sys.executable, "-m", "flexlink", "simulate", str(path), "--out", str(out)],
                          capture_output=True, text=True, cwd=ROOT)


def test_imc_beats_rlc_on_chapter_4_example_1(tmp_path):
    text = (ROOT / "scenarios" / "ch4_ex1_clamped_mass_lqr.toml").read_text()
    res = {}
    for kind in ("imc", "rlc"):
        f = tmp_path / f"{kind}.toml"
        f.write_text(text.replace('controller = "imc"', f'controller = "{kind}"'))
        p = _cli(f, tmp_path / kind)
        assert p.returncode == 0, p.stderr
        res[kind] = json.loads((tmp_path / kind / "summary.json").read_text())
    imc, rlc = res["imc"]["max_abs_error"][0], res["rlc"]["max_abs_error"][0]
    assert rlc > 5 * imc
    assert 2.68e-4 / 3 < imc < 3 * 2.68e-4          # thesis Table 4-1, IMC
    for key in ("max_abs_error", "nmse", "max_dadp", "max_abs_torque", "epsilon"):
        assert key in res["imc"]
    assert (tmp_path / "imc" / "tracking.csv").is_file() and (tmp_path / "imc" / "tracking.png").is_file()


def test_step_too_large_for_the_fast_poles_is_refused(tmp_path):
    text = (ROOT / "scenarios" / "ch4_ex1_clamped_mass_lqr.toml").read_text().replace("dt = 2e-5", "dt = 1e-3")
    f = tmp_path / "big_dt.toml"
    f.write_text(text)
    p = _cli(f, tmp_path / "o")
    assert p.returncode == 2 and "simulation.dt" in p.stderr and "rad/s" in p.stderr, p.stderr


@pytest.mark.parametrize("old,new,needle", [
    ("schedule_joint = 2", "schedule_joint = 5", "input.fast.schedule_joint"),
    ('design = "lqr"', 'design = "magic"', "input.fast.design"),
    ("kp = [0.16, 0.16]", "kp = [0.16]", "input.gains.kp"),
])
def test_bad_controller_input_names_the_field(tmp_path, old, new, needle):
    text = (ROOT / "scenarios" / "ch6_tf3.toml").read_text().replace(old, new, 1)
    f = tmp_path / "bad.toml"
    f.write_text(text)
    p = _cli(f, tmp_path / "o")
    assert p.returncode == 2 and needle in p.stderr and "Traceback" not in p.stderr, p.stderr


def test_measurement_noise_and_saturation_options():
    """Noise on theta, theta', Lambda (held per step, seeded) perturbs the loop reproducibly; a
    saturation bounds the torque."""
    from flexlink.runtime.control.imc import run_controller
    sc, spec = _ch4_setup("imc", t_final=0.5)
    clean = run_controller(sc.arm, spec, sc.simulation, "r1_n2", "c", say=lambda m: None)
    spec.noise, spec.noise_seed = np.array([1e-4, 1e-3, 1e-5, 1e-5]), 3
    a = run_controller(sc.arm, spec, sc.simulation, "r1_n2", "c", say=lambda m: None)
    b = run_controller(sc.arm, spec, sc.simulation, "r1_n2", "c", say=lambda m: None)
    assert np.array_equal(a.q, b.q) and np.abs(a.q - clean.q).max() > 0
    assert np.all(np.isfinite(a.q))
    spec.noise, spec.saturation = None, np.array([0.5 * np.abs(clean.tau).max()])
    s = run_controller(sc.arm, spec, sc.simulation, "r1_n2", "c", say=lambda m: None)
    assert np.abs(s.tau).max() <= spec.saturation[0] + 1e-12
    # ... and the PLANT received the clipped torque (the recorded tau is the same clip expression,
    # so check physics instead): for one link in the horizontal plane theta is cyclic, so the hub
    # momentum p = (M q')_theta changes by exactly the integral of the hub torque; with |tau| <= S
    # every sampled interval has |dp| <= S dt.  The unsaturated run must violate it (the check can fail).
    from flexlink.runtime.model.numeric import NumericModel
    nm = NumericModel(sc.arm)

    def momentum_excess(run):
        p = np.einsum("nj,nj->n", nm.mass_matrix(run.q)[:, 0, :], run.qd)
        return np.max(np.abs(np.diff(p)) - spec.saturation[0] * np.diff(run.t))

    tol = 1e-6 * spec.saturation[0] * (s.t[1] - s.t[0])  # RK4 at this step integrates p to ~1e-9 relative
    assert momentum_excess(s) <= tol
    assert momentum_excess(clean) > 100 * tol
