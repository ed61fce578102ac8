"""Geometric stiffening (foreshortening u_c = -1/2 int (w')^2) and prescribed joint motion."""
import functools

import numpy as np
import pytest
import sympy as sp

from flexlink.codegen.evaluate import lambdify_model
from conftest import random_arm
from flexlink.runtime.model.arm import Arm, Link
from flexlink.runtime.model.parameters import parameter_names, parameter_vector
from flexlink.runtime.model.numeric import NumericModel


@functools.lru_cache(maxsize=None)
def gs_chain(modes, stiff, gravity=True):
    from flexlink.codegen.chain import Topology, chain_model
    return chain_model(Topology(tuple(modes), gravity, tuple(stiff)))


@functools.lru_cache(maxsize=None)
def gs_brute(modes, stiff, gravity=True):
    from flexlink.codegen.brute_force import brute_force_chain
    from flexlink.codegen.chain import Topology
    return brute_force_chain(Topology(tuple(modes), gravity, tuple(stiff)))


def gs_arm(rng, modes, stiff, **kw):
    arm = random_arm(rng, modes, damping=True, **kw)
    return Arm([Link(**{**lk.__dict__, "geometric_stiffening": g}) for lk, g in zip(arm.links, stiff)],
               arm.gravity, arm.hub_inertia)


# kept small for CI: two stiffened links in a chain, and each of the mixed orders (the (2, 2) chain
# passes the same checks but costs ~80 s of sympy)
CASES = [((2,), (True,)), ((1, 1), (True, True)), ((2, 1), (False, True)), ((1, 2), (True, False))]


@pytest.mark.parametrize("modes,stiff", CASES)
def test_symbolic_equals_numeric_twin(modes, stiff, rng):
    """Generated-model matrices (sympy) against the hand-derived numeric twin at random states.

    Tolerance 1e-10 relative: both are exact formulas of the same model evaluated in double precision
    (the existing symbolic-vs-numeric check uses the same bound)."""
    m = gs_chain(modes, stiff)
    assert [s.name for s in m.params] == parameter_names(modes, stiff)
    f = lambdify_model(m)
    worst = 0.0
    for trial in range(4):
        arm = gs_arm(rng, modes, stiff)
        nm = NumericModel(arm)
        p = parameter_vector(arm)
        q, qd = rng.normal(size=(3, arm.nq)), rng.normal(size=(3, arm.nq))
        M, F = nm.terms(q, qd)
        assert np.all(np.isfinite(M)) and np.all(np.isfinite(F))  # max() below would skip a NaN
        for k in range(3):
            Ms = f["M"](q[k], qd[k], p)
            Fs = f["F"](q[k], qd[k], p).ravel()
            worst = max(worst, np.abs(M[k] - Ms).max() / np.abs(Ms).max(),
                        np.abs(F[k] - Fs).max() / np.abs(Fs).max())
    assert worst < 1e-10, worst


@pytest.mark.parametrize("modes,stiff", CASES[:2])  # mixed chains: the twin test above
def test_noc_equals_brute_force(modes, stiff, rng):
    """SFLMB + NOC against the whole-chain Lagrangian in Z_D, both with stiffening, at random states
    (numerically; 1e-10 relative, as above)."""
    m, b = gs_chain(modes, stiff), gs_brute(modes, stiff)
    args = [*m.ZD, *m.ZDd, *m.params]
    fM = sp.lambdify(args, m.M_D - b.M_D, "numpy")
    fMs = sp.lambdify(args, m.M_D, "numpy")
    fF = sp.lambdify(args, m.F_D - b.F_D - _damping(m), "numpy")
    fFs = sp.lambdify(args, b.F_D, "numpy")
    for trial in range(5):
        arm = gs_arm(rng, modes, stiff)
        x = [*rng.normal(size=2 * len(m.ZD)), *parameter_vector(arm)]
        assert np.abs(fM(*x)).max() < 1e-10 * np.abs(fMs(*x)).max()
        assert np.abs(fF(*x)).max() < 1e-10 * np.abs(fFs(*x)).max()


def _damping(m):
    """The damping part of the chain's F_D (the brute force has none): F_D at zero K-free rates."""
    zd = sp.Matrix(m.ZDd)
    rel = m.B_D.T * zd
    out = m.B_D * sp.Matrix([ls.cj * rel[i] for i, ls in enumerate(m.links)])
    off = 0
    for ls in m.links:
        if ls.n:
            fl = ls.beta * ls.K * sp.Matrix(ls.dlam)
            for j in range(ls.n):
                out[off + 1 + j] += fl[j]
        off += 1 + ls.n
    return out


# ------------------------------------------------------------------ stiffening off: nothing changes

def test_stiffening_off_leaves_the_model_unchanged(rng):
    """With the flag off the topology key, the parameter vector and the matrices are the old ones: the
    numeric path against the committed generated C of r2_n2-2 (emitted before stiffening existed),
    1e-12 relative (both double-precision evaluations of the same formulas; observed ~1e-15)."""
    from flexlink.codegen.chain import Topology
    from flexlink.runtime.backends.compiled import CompiledModel
    assert Topology((2, 2)).name == Topology((2, 2), False, (False, False)).name == "r2_n2-2"
    assert Topology((2, 0), False, (True, True)).name == "r2_n2-0_gs"
    assert Topology((2, 2), False, (False, True)).name == "r2_n2-2_gs01"
    arm = random_arm(rng, (2, 2), gravity=0.0, damping=True)
    off = Arm([Link(**{**lk.__dict__, "geometric_stiffening": False}) for lk in arm.links], 0.0, arm.hub_inertia)
    assert np.array_equal(parameter_vector(arm), parameter_vector(off))
    cm = CompiledModel(off)
    assert cm.lib.topology.name == "r2_n2-2"
    nm = NumericModel(off)
    q, qd = rng.normal(size=(6, off.nq)), rng.normal(size=(6, off.nq))
    for a, b in zip(nm.terms(q, qd), cm.terms(q, qd)):
        assert np.abs(a - b).max() <= 1e-12 * np.abs(b).max()
    for a, b in zip(nm.end_effector(q, qd), cm.end_effector(q, qd)):
        assert np.abs(a - b).max() <= 1e-12 * np.abs(b).max()
    assert np.abs(nm.energy(q, qd) - cm.energy(q, qd)).max() <= 1e-12 * np.abs(cm.energy(q, qd)).max()


def test_stiffening_integrals_by_double_quadrature():
    """Dg, Eg (single integrals after exchanging the order) against the nested double integral."""
    from flexlink.runtime.model.modes import clamped_free_modes, stiffening_integrals
    L, rho = 2.0, 1.7
    sh = clamped_free_modes(L, rho, 3.0, 3)
    Dg, Eg, PsiL = stiffening_integrals(sh, rho)
    x = np.linspace(0, L, 4001)
    d = sh(x, 1)
    psi = np.array([[np.concatenate([[0], np.cumsum((d[j, 1:] * d[k, 1:] + d[j, :-1] * d[k, :-1]) / 2 * np.diff(x))])
                     for k in range(3)] for j in range(3)])
    trap = lambda f: np.sum((f[..., 1:] + f[..., :-1]) / 2 * np.diff(x), axis=-1)
    # trapezoid on 4000 panels: O(h^2) ~ 1e-6 relative for these shapes
    assert np.allclose(PsiL, psi[..., -1], rtol=1e-5, atol=1e-6)
    assert np.allclose(Dg, rho * trap(psi), rtol=1e-5, atol=1e-6)
    assert np.allclose(Eg, rho * trap(psi * x), rtol=1e-5, atol=1e-6)


# ------------------------------------------------------------------ spin-up beam

SPIN = dict(length=10.0, mass_per_length=1.2, EI=14000.0, modes=3, mode_family="clamped-free")


def _spin_arm(gs):
    return Arm([Link(**SPIN, geometric_stiffening=gs)])


def test_spin_up_against_fe_bounded():
    """Omega = 6 rad/s, the first 10 s (ramp and peak): with stiffening, against the FE model.

    Tolerances are the issue's: peak within 3 %, the whole v(t) within 5 % of the peak.  The FE mesh
    (16 elements, dt = 5 ms) is within 0.1 % of 32 elements at the peak (reports/spin_up.md)."""
    pytest.importorskip("exudyn")
    from flexlink.runtime.verify.fe_prescribed import simulate_fe_prescribed
    from flexlink.runtime.sim.prescribed import SpinUp, run_prescribed, tip_deflections
    arm = _spin_arm(True)
    spec = {"joint": 1, "profile": "spin_up", "omega": 6.0, "ramp_time": 15.0}
    pr = run_prescribed(NumericModel(arm), arm, spec, 10.0, method="adaptive", output_dt=0.05)
    assert not pr.diverged
    v = tip_deflections(arm, pr.result.q)[:, 0]
    fe = simulate_fe_prescribed(arm, SpinUp(6.0, 15.0), 10.0, 0.005, 16, pr.result.t)
    vfe = fe["deflection"][:, 0]
    # the FE hub follows the profile (its samples every 5 ms, linearly interpolated: <= theta'' dt^2 / 8)
    assert np.allclose(fe["hub"], SpinUp(6.0, 15.0)(pr.result.t), rtol=0, atol=1e-5)
    peak, peak_fe = np.abs(v).max(), np.abs(vfe).max()
    assert 0.5 < peak_fe < 0.65  # the literature's ~0.57 m
    assert abs(peak - peak_fe) <= 0.03 * peak_fe
    assert np.abs(v - vfe).max() <= 0.05 * peak_fe


def test_spin_up_without_stiffening_diverges_cleanly(tmp_path):
    """Omega = 10 rad/s without stiffening: the run stops, says so, and writes no NaN."""
    from flexlink.runtime.scenario.output import write_prescribed_run
    from flexlink.runtime.sim.prescribed import prescribed_summary, run_prescribed
    arm = _spin_arm(False)
    spec = {"joint": 1, "profile": "spin_up", "omega": 10.0, "ramp_time": 15.0}
    pr = run_prescribed(NumericModel(arm), arm, spec, 20.0, method="adaptive", output_dt=0.05)
    assert pr.diverged and 0 < pr.t_diverged < 15.0
    assert "diverged" in pr.message
    s = prescribed_summary(pr, arm)
    assert s["status"] == "diverged"
    write_prescribed_run(tmp_path, pr, arm, s)
    data = np.loadtxt(tmp_path / "timeseries.csv", delimiter=",", skiprows=1)
    assert np.all(np.isfinite(data)) and data[-1, 0] < pr.t_diverged


def test_prescribed_motion_follows_profile_and_integrators_agree():
    """The driven joint follows theta(t) exactly; RK4 and DOP853 agree; a table profile sampled from
    the spin-up reproduces it (C2 spline, 0.1 s samples: interpolation error ~1e-5 rad)."""
    from flexlink.runtime.sim.prescribed import SpinUp, run_prescribed
    arm = _spin_arm(True)
    nm = NumericModel(arm)
    spec = {"joint": 1, "profile": "spin_up", "omega": 6.0, "ramp_time": 15.0}
    a = run_prescribed(nm, arm, spec, 2.0, method="rk4", dt=2e-3, output_dt=0.1)
    b = run_prescribed(nm, arm, spec, 2.0, method="adaptive", output_dt=0.1)
    assert np.array_equal(a.result.q[:, 0], SpinUp(6.0, 15.0)(a.result.t))
    # RK4 at dt = 2 ms against DOP853 at rtol 1e-8: both converged far below the deflection (~0.1 m)
    assert np.abs(a.result.q - b.result.q).max() < 1e-6
    assert np.abs(a.result.tau - b.result.tau).max() < 1e-4 * np.abs(b.result.tau).max()
    ts = np.arange(0.0, 16.0, 0.1)
    tab = {"joint": 1, "profile": "table", "t": ts, "angle": SpinUp(6.0, 15.0)(ts)}
    c = run_prescribed(nm, arm, {**tab}, 2.0, method="adaptive", output_dt=0.1)
    assert np.abs(c.result.q[:, 0] - b.result.q[:, 0]).max() < 1e-4
    assert np.abs(c.result.q[:, 1:] - b.result.q[:, 1:]).max() < 1e-3 * np.abs(b.result.q[:, 1:]).max() + 1e-6


def test_prescribed_input_errors_name_the_field():
    from flexlink.runtime.scenario.parse import ScenarioError, parse_scenario
    base = {"arm": {"link": [{"length": 1.0, "mass_per_length": 1.0, "EI": 1.0}]}}
    for inp, field in [({"type": "prescribed_motion", "profile": "spin"}, "input.profile"),
                       ({"type": "prescribed_motion", "profile": "spin_up", "omega": 1.0}, "input.ramp_time"),
                       ({"type": "prescribed_motion", "joint": 2, "profile": "spin_up"}, "input.joint"),
                       ({"type": "prescribed_motion", "profile": "table", "t": [0, 1], "angle": [0]}, "input.angle")]:
        with pytest.raises(ScenarioError, match=field):
            parse_scenario({**base, "input": inp})
    with pytest.raises(ScenarioError, match="geometric_stiffening"):
        parse_scenario({"arm": {"link": [{"length": 1.0, "mass_per_length": 1.0, "EI": 1.0,
                                          "geometric_stiffening": "yes"}]}})


# ------------------------------------------------------------------ gravity pre-stress

def test_gravity_prestress_frequencies_against_fe():
    """A hanging link's first frequency rises and an upright one's falls (stiffening on; off, both stay
    at the clamped value); against the FE model (exact beams, linearized at the static state) within 1 %."""
    pytest.importorskip("exudyn")
    from flexlink.runtime.verify.fe_prescribed import cantilever_frequencies_gravity
    from flexlink.runtime.sim.prescribed import held_joint_frequencies
    w = {}
    for gs in (False, True):
        arm = Arm([Link(**SPIN, geometric_stiffening=gs)], gravity=9.81)
        nm = NumericModel(arm)
        for name, ang in (("hanging", -np.pi / 2), ("upright", np.pi / 2)):
            w[gs, name] = held_joint_frequencies(nm, [ang])[0][0]
    w0 = _spin_arm(False).link_frequencies(0)[0]
    assert abs(w[False, "hanging"] - w0) < 1e-9 * w0 and abs(w[False, "upright"] - w0) < 1e-9 * w0
    assert w[True, "hanging"] > 1.03 * w0 and w[True, "upright"] < 0.97 * w0
    lk = Link(**SPIN)
    for name, ang in (("hanging", -np.pi / 2), ("upright", np.pi / 2)):
        fe = cantilever_frequencies_gravity(lk, 9.81, ang, 16, 1)[0]
        assert abs(w[True, name] - fe) <= 0.01 * fe, (name, w[True, name], fe)


# ------------------------------------------------------------------ generated C and CasADi with stiffening

def test_generated_c_and_casadi_with_stiffening(rng):
    """The ``_gs`` topology is derived, emitted and compiled like every model; C and CasADi SX agree with
    the numeric twin (1e-12 relative: double-precision evaluations of one formula), tips included (the
    foreshortening of the tip is in the output functions too)."""
    from flexlink.runtime.backends.casadi_backend import casadi_functions
    from flexlink.runtime.backends.compiled import CompiledModel
    arm = Arm([Link(**SPIN, tip_mass=0.4, geometric_stiffening=True)])
    cm = CompiledModel(arm, say=lambda m: None)  # models/r1_n3_gs.toml, committed in generated/
    assert cm.lib.topology.name == "r1_n3_gs"
    nm = NumericModel(arm)
    q, qd = rng.normal(size=(4, arm.nq)), rng.normal(size=(4, arm.nq))
    for a, b in zip(nm.terms(q, qd), cm.terms(q, qd)):
        assert np.abs(a - b).max() <= 1e-12 * np.abs(a).max()
    assert np.abs(nm.tips(q) - cm.tips(q)).max() <= 1e-12 * np.abs(nm.tips(q)).max()
    assert np.abs(nm.energy(q, qd) - cm.energy(q, qd)).max() <= 1e-12 * np.abs(nm.energy(q, qd)).max()
    f = casadi_functions("r1_n3_gs")["mass_matrix"]
    Mc = np.array(f(q[0], qd[0], parameter_vector(arm)))
    assert np.abs(Mc - nm.mass_matrix(q[0])[0]).max() <= 1e-12 * np.abs(Mc).max()


def test_prescribed_reduced_equations_are_the_full_model(rng):
    """Joint 1 driven, joint 2 under its own bang-bang input, stiffening on both links, gravity: at the
    run's samples the full forward dynamics with tau = [tau_1 (the output column), tau_2 (the input)]
    gives back the profile's acceleration and the reduced equations' accelerations (an algebraic
    identity, up to two solves' rounding: 8 nq^1.5 eps cond(M) of the accelerations, cond(M) at each
    sample, 1e4..1e5 here)."""
    from flexlink.runtime.scenario.parse import parse_prescribed_input
    from flexlink.runtime.sim.prescribed import SpinUp, _reduced_rhs, run_prescribed
    arm = gs_arm(rng, (1, 2), (True, True))
    nm = NumericModel(arm)
    spec = parse_prescribed_input({"type": "prescribed_motion", "joint": 1, "profile": "spin_up", "omega": 3.0,
                                   "ramp_time": 1.0, "others": {"type": "bang_bang", "amplitude": [0.0, 0.3],
                                                                "switch": [0.4, 0.4], "stop": [0.8, 0.8]}}, arm)
    pr = run_prescribed(nm, arm, spec, 1.2, method="adaptive", output_dt=0.1)
    assert not pr.diverged
    from flexlink.runtime.sim.simulate import open_loop_input
    others, _ = open_loop_input(spec["others"], arm)
    free, _, accel = _reduced_rhs(nm, 1, SpinUp(3.0, 1.0), nm.Kq, others)
    res = pr.result
    for k, t in enumerate(res.t):
        y = np.concatenate([res.q[k, free], res.qd[k, free]])
        _, _, qdd, tau1 = accel(float(t), y)
        assert np.isclose(tau1, res.tau[k, 0], rtol=1e-12, atol=0)
        tau = np.array([tau1, others(float(t))[0, 1]])
        full = nm.forward_dynamics(res.q[k], res.qd[k], tau)[0]
        # backward errors ~3 nq eps per solve plus the inputs' rounding, through cond_2(M), in the max-norm
        bound = 8 * arm.nq**1.5 * np.finfo(float).eps * np.linalg.cond(nm.mass_matrix(res.q[k])[0]) * np.abs(qdd).max()
        assert np.abs(full - qdd).max() <= bound
        assert abs(full[0] - SpinUp(3.0, 1.0)(t, 2)) <= bound


def test_cli_prescribed_run_and_bad_input(tmp_path):
    """``flexlink simulate`` on a shortened spin-up: exit 0, ``tau_1`` and tip-deflection columns; a bad
    profile is one line naming the field, exit 2."""
    import json
    import subprocess
    import sys
    from conftest import ROOT
    text = (ROOT / "scenarios" / "spin_up.toml").read_text()
    text = text.replace("t_final = 20.0", "t_final = 1.0").replace('integrator = "rk4"', 'integrator = "adaptive"')
    sc = tmp_path / "short.toml"
    sc.write_text(text)
    env = {"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"}
    r = subprocess.run([sys.executable, "-m", "flexlink", "simulate", str(sc), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, env=env, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    head = (tmp_path / "o" / "timeseries.csv").read_text().splitlines()[0].split(",")
    assert head[-2:] == ["tau_1", "tip_deflection_1"]
    assert json.loads((tmp_path / "o" / "summary.json").read_text())["status"] == "ok"
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace('profile = "spin_up"', 'profile = "spin"'))
    r = subprocess.run([sys.executable, "-m", "flexlink", "simulate", str(bad), "--out", str(tmp_path / "b")],
                       capture_output=True, text=True, env=env, cwd=ROOT)
    assert r.returncode == 2 and "input.profile" in r.stderr and "Traceback" not in r.stderr
