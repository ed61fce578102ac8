"""Causal inversion by output redefinition (thesis Chapter 3): internal dynamics, the redefinition's
conditions, torque continuity and boundedness, exactness of the feedforward, the closed loop."""
import json
import subprocess
import sys

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from conftest import ROOT, random_arm
from flexlink.runtime.model.analysis import linear_state_space, rosenbrock_zeros
from flexlink.runtime.model.arm import Arm
from flexlink.runtime.control.inversion import IllConditionedWarning, internal_dynamics, redefine
from flexlink.runtime.scenario.parse import load_scenario
from flexlink.runtime.model.trajectories import PiecewiseAcceleration, PolynomialPath


def _linear(arm):
    return Arm(arm.links, 0.0, arm.hub_inertia, "linear")


def _ex(n):
    sc = load_scenario(ROOT / "scenarios" / f"ch3_ex{n}.toml")
    from flexlink.runtime.scenario.controllers import parse_redefinition_input
    spec = parse_redefinition_input(sc.input, sc.arm)
    inv = Arm(sc.arm.with_links(modes=spec["inversion_modes"]).links, 0.0, sc.arm.hub_inertia, "linear")
    dyn = internal_dynamics(*linear_state_space(inv))
    red = redefine(dyn, spec["path"], spec["path"].duration, spec["segments"], spec["h"], spec["c_fast"],
                   spec["c_slow"])
    return sc, spec, dyn, red


@pytest.mark.parametrize("modes", [1, 2, 3])
@pytest.mark.parametrize("damped", [False, True])
def test_internal_dynamics_eigenvalues_are_the_transmission_zeros(rng, modes, damped):
    for _ in range(3):
        arm = _linear(random_arm(rng, (modes,), gravity=0.0, damping=damped))
        A, B, C = linear_state_space(arm)
        dyn = internal_dynamics(A, B, C)
        z = rosenbrock_zeros(A, B, C)  # generalized eigenvalues of the system-matrix pencil
        assert z.size == dyn.eig.size == 2 * modes
        for w in dyn.eig:
            assert np.min(np.abs(z - w)) < 1e-7 * max(abs(w), 1.0)
        # (3-20): under the inverse torque y'' is the input and X_I does not see y, y'
        Tw = dyn.T
        Acl = Tw @ A @ dyn.Tinv - (Tw @ B) @ (dyn.CA2[None, :] @ dyn.Tinv) / dyn.CAB
        assert np.allclose(Acl[:2], np.eye(A.shape[0])[[1, 0]] * [[1], [0]], atol=1e-9 * np.abs(Acl).max())
        assert dyn.nu == int(np.sum(np.real(dyn.eig) >= -1e-9 * np.abs(dyn.eig)))


def test_purely_imaginary_zeros_count_as_unstable():
    sc, spec, dyn, red = _ex(1)
    imag = np.abs(np.real(dyn.eig)) < 1e-9 * np.abs(dyn.eig)
    assert imag.sum() == 2 and np.all(dyn.unstable[imag])
    assert dyn.nu == 3 and red.segments[0].m.size == 2 * (2 + 1) + 3


def _jump_bounds(red):
    """What rounding allows of |tau(t_k+) - tau(t_k-)| at each interior boundary.  The conditions make
    y~'' continuous there (segment k ends, segment k+1 starts on the path's acceleration) and x is
    carried over, so a jump is the two solves' residuals plus the evaluations' rounding: a backward-
    stable solve of R equations leaves a residual of ~R eps |Z| |c| in each row, evaluating sum c_j e^(m_j t)
    adds as much, so 4 R eps (|e^(m dt)| |c_k| + |c_k+1| + 2 |x| |CA2|) / |CAB|: it grows with the
    coefficients' cancellation, not with cond(Z) (the residual of a stable solve does not)."""
    eps, d, out = np.finfo(float).eps, red.dyn, []
    for k in range(1, len(red.segments)):
        a, b = red.segments[k - 1], red.segments[k]
        x = red.evaluate([b.t0], segment=k - 1)["x"][0]
        size = np.abs(np.exp(a.m * (a.t1 - a.t0))) @ np.abs(a.c) + np.abs(b.c).sum() + 2 * np.abs(x) @ np.abs(d.CA2)
        out.append(4 * a.m.size * eps * size / abs(d.CAB))
    return np.array(out)


@pytest.mark.parametrize("example", [1, 2, 3])
def test_torque_continuous_and_bounded(example):
    sc, spec, dyn, red = _ex(example)
    t = np.linspace(0, red.t_final, 20001)
    tau = red.evaluate(t)["tau"]
    assert np.all(np.isfinite(tau))
    # continuous to rounding (these bounds are 1e-12..1e-9 N m, against torque peaks of 0.7..7.5 N m)
    assert np.all(red.torque_jumps() <= _jump_bounds(red))
    # bounded: the internal state stays of the order of the motion, while the plain causal inverse
    # (no redefinition) integrates an unstable or undamped internal dynamics and runs away
    XI = red.evaluate(t)["x"][:, 1:dyn.n + 1]
    assert np.abs(XI).max() < 0.2 * sc.arm.links[0].length
    path = spec["path"]
    sol = solve_ivp(lambda s, x: dyn.AI @ x + dyn.BI * float(np.ravel(path(s, 2))[0]), (0, red.t_final),
                    np.zeros(2 * dyn.n), rtol=1e-8, atol=1e-12, max_step=red.t_final / 200)
    naive = np.abs(sol.y[:dyn.n]).max()
    assert naive > 1e3 * np.abs(XI).max()


@pytest.mark.parametrize("example", [1, 2, 3])
def test_redefinition_meets_its_conditions(example):
    sc, spec, dyn, red = _ex(example)
    path = spec["path"]
    for k, s in enumerate(red.segments):
        for t_end in (s.t0, s.t1):
            piece = int(np.clip(np.searchsorted(getattr(path, "breaks"), 0.5 * (s.t0 + s.t1), side="right") - 1,
                                0, len(path.breaks) - 2))
            for d in range(red.h + 1):
                got = float(np.exp(s.m * (t_end - s.t0)) @ (s.c * s.m**d))
                want = float(np.ravel(path(t_end, d + 2, piece=piece))[0])
                assert abs(got - want) < 1e-7 * max(1.0, abs(want)), (k, d)
        # unstable modes: no complementary part, so xi_u at the segment start is the carried value
        ev = red.evaluate([s.t0], segment=k)
        assert np.allclose(ev["xi"][0][dyn.unstable], s.xi0[dyn.unstable], atol=1e-9)


def test_feedforward_alone_reproduces_the_redefined_output():
    """x' = A x + B tau_d(t) from rest: y = C x equals the redefined y~ (and x equals x_d)."""
    for example in (1, 2):
        sc, spec, dyn, red = _ex(example)
        A, B, C = dyn.A, dyn.B, dyn.C
        x = np.zeros(A.shape[0])
        worst = 0.0
        for k, s in enumerate(red.segments):  # restart at every segment boundary (kinks in tau')
            f = lambda t, x, k=k: A @ x + B[:, 0] * red.evaluate([t], segment=k)["tau"][0]
            te = np.linspace(s.t0, s.t1, 41)
            sol = solve_ivp(f, (s.t0, s.t1), x, method="DOP853", rtol=1e-13, atol=1e-15, t_eval=te)
            ev = red.evaluate(te, segment=k)
            worst = max(worst, np.abs(C[0] @ sol.y - ev["y"]).max())
            assert np.abs(sol.y.T - ev["x"]).max() < 1e-7
            x = sol.y[:, -1]
        assert worst < 1e-8, worst


def test_remark_3_3_matches_velocity_and_displacement_at_segment_ends():
    sc, spec, dyn, _ = _ex(2)
    path = spec["path"]
    red = redefine(dyn, path, 4.0, 8, 2, 1e-4, 1.0, match_velocity=True)
    for k, s in enumerate(red.segments):
        ev = red.evaluate([s.t1], segment=k)
        assert abs(ev["yd"][0] - float(np.ravel(path(s.t1, 1))[0])) < 1e-8
        assert abs(ev["y"][0] - float(np.ravel(path(s.t1))[0])) < 1e-8
    # the plain redefinition of the same case misses the displacement at the segment ends
    plain = redefine(dyn, path, 4.0, 8, 2, 1e-4, 1.0)
    t = np.linspace(0, 4, 2001)
    err_plain = np.abs(plain.evaluate(t)["y"] - path(t)[:, 0]).max()
    err_matched = np.abs(red.evaluate(t)["y"] - path(t)[:, 0]).max()
    assert err_matched < 0.1 * err_plain


def test_remark_3_4_brings_the_internal_dynamics_to_rest():
    sc, spec, dyn, _ = _ex(2)
    plain = redefine(dyn, spec["path"], 4.0, 8, 2, 1e-4, 1.0)
    red = redefine(dyn, spec["path"], 4.0, 8, 2, 1e-4, 1.0, rest_at_end=True)
    residual = np.abs(plain.evaluate([4.0])["x"][0, [1, 2, 4, 5]]).max()
    assert residual > 1e-5
    # at rest to its own rounding (see _end_rounding_bound), which is far below the plain residual
    x_bound, _ = _end_rounding_bound(dyn, red)
    assert np.all(np.abs(red.evaluate([4.0])["x"][0, [1, 2, 4, 5]]) <= x_bound)
    assert x_bound.max() < 1e-3 * residual
    # Both remarks at once need 13 exponentials in the last segment, and their coefficients solve a
    # system of condition number ~4e13 (the user is warned). The end state is then not exact to a
    # fixed bound but to the rounding of its own evaluation: the solve is backward stable, so every
    # condition row (the end state among them) holds to a few eps times sum_j |row_j| |c_j|, and the
    # end state is that row evaluated once more in floating point. The bound is that sum, per mode,
    # through |G| to the physical coordinates, times eps and a factor 2 R (R terms summed twice: the
    # solve's residual and the evaluation), computed here from the solution itself.
    with pytest.warns(IllConditionedWarning, match="condition number"):
        both = redefine(dyn, spec["path"], 4.0, 8, 2, 1e-4, 1.0, match_velocity=True, rest_at_end=True)
    end = both.evaluate([4.0])
    x_bound, yd_bound = _end_rounding_bound(dyn, both)
    assert np.all(np.abs(end["x"][0, [1, 2, 4, 5]]) <= x_bound)
    assert abs(end["yd"][0] - spec["path"](4.0, 1)[0]) <= yd_bound
    # With both remarks the rounding bound (2e-5 here) is only ~10x below the plain residual: the
    # exponential basis (13 rates equally spaced, coefficients ~3e9 that cancel) is at the edge of
    # double precision, which the condition-number warning tells the user. What it still certifies:
    assert x_bound.max() < 0.2 * residual


def _end_rounding_bound(dyn, red):
    """Componentwise rounding bound of ``X_I(t_f)`` (the internal state ``lam, lam'``) and of
    ``y'(t_f)`` for a redefinition whose last segment brings ``X_I`` to rest (Remark 3.4)."""
    from flexlink.runtime.control.inversion import _conv, _phi1
    s = red.segments[-1]
    dt, R, eps = s.t1 - s.t0, s.m.size, np.finfo(float).eps
    mag = np.empty(dyn.eig.size)
    for i, a in enumerate(dyn.eig):
        if dyn.unstable[i]:
            mag[i] = np.abs(dyn.b[i] * np.exp(s.m * dt) / (s.m - a)) @ np.abs(s.c)
        else:
            mag[i] = np.abs(dyn.b[i] * _conv(s.m, a, dt)) @ np.abs(s.c) + abs(np.exp(a * dt) * s.xi0[i])
    factor = 2 * R * eps
    x_bound = factor * (np.abs(dyn.G) @ mag)
    yd_bound = factor * (abs(s.v0) + np.abs(_phi1(s.m, dt)) @ np.abs(s.c))
    return x_bound, yd_bound


def test_ill_conditioned_system_warns_with_condition_number():
    sc, spec, dyn, _ = _ex(2)
    with pytest.warns(IllConditionedWarning, match="condition number"):
        redefine(dyn, spec["path"], 4.0, 8, 6, 1e-4, 1.0)


def test_piecewise_acceleration_is_exact_and_rest_to_rest():
    pa = PiecewiseAcceleration([0, 1, 3, 4], [[0, 0, 3, -2], [1, 0, -1.5, 0.5], [-1, 0, 3, -2]])
    t = np.linspace(0, 4, 40001)
    a = pa(t, 2)[:, 0]
    v_num = np.concatenate([[0], np.cumsum((a[1:] + a[:-1]) / 2 * np.diff(t))])
    assert np.abs(v_num - pa(t, 1)[:, 0]).max() < 1e-7
    assert abs(pa.final_velocity) < 1e-12 and pa(5.0)[0] == pa(4.0)[0]
    p13 = PolynomialPath(1.57, 5.5, 13)
    for d in range(1, 7):
        assert abs(p13(0.0, d)[0]) < 1e-12 and abs(p13(5.5, d)[0]) < 1e-9


@pytest.mark.parametrize("example,thesis", [(1, None), (3, None)])
def test_closed_loop_final_error_on_the_linear_plant(example, thesis, tmp_path):
    p = subprocess.run([sys.executable, "-m", "flexlink", "simulate", str(ROOT / "scenarios" / f"ch3_ex{example}.toml"),
                        "--out", str(tmp_path)], capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 0, p.stderr
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["final_abs_error"] < 1e-4
    assert all(re < 0 for re, _ in s["closed_loop_eigenvalues"])
    assert s["torque_jump_max"] <= _jump_bounds(_ex(example)[3]).max()  # the same redefinition's rounding
    assert (tmp_path / "tracking.csv").is_file() and (tmp_path / "tracking.png").is_file()
    for key in ("zeros", "closed_loop_eigenvalues", "final_abs_error", "torque_jump_max",
                "redefinition_error_index", "max_abs_error", "nmse", "max_abs_torque"):
        assert key in s


@pytest.mark.parametrize("field,value,needle", [
    ("kind", '"poly8"', "input.trajectory.kind"),
    ("c_fast", "2.0", "input.redefinition.c_fast"),
    ("segments", "0", "input.redefinition.segments"),
])
def test_bad_redefinition_input_names_the_field(tmp_path, field, value, needle):
    text = (ROOT / "scenarios" / "ch3_ex1.toml").read_text()
    import re
    text = re.sub(rf"^{field} = .*$", f"{field} = {value}", text, count=1, flags=re.M)
    f = tmp_path / "bad.toml"
    f.write_text(text)
    p = subprocess.run([sys.executable, "-m", "flexlink", "simulate", str(f), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 2 and needle in p.stderr and "Traceback" not in p.stderr, p.stderr


def test_stick_slip_hub_holds_below_and_slides_above_the_dry_friction():
    from flexlink.runtime.control.friction import StickSlipPlant
    M = np.array([[2.0, 0.3], [0.3, 0.5]])
    D = np.zeros((2, 2))
    K = np.diag([0.0, 50.0])
    plant = StickSlipPlant(M, D, K, T_a=0.45)
    q, qd = np.zeros(2), np.zeros(2)
    for _ in range(200):
        q, qd, tf = plant.step(q, qd, 0.40, 1e-3)
    assert q[0] == 0.0 and plant.stuck and abs(tf) <= 0.45
    # the holding friction balances the applied torque: it points against it (at rest, lam = 0, it is
    # exactly -tau; a flipped sign would still pass the magnitude check above)
    assert tf == pytest.approx(-0.40, abs=1e-12)
    # breakaway: friction of magnitude T_a against the motion, so the first step's hub acceleration
    # is the at-rest solution of M qdd = [tau - T_a, 0] (RK4 over one 1e-4 s step from rest: q = a dt^2 / 2)
    q, qd = np.zeros(2), np.zeros(2)
    plant = StickSlipPlant(M, D, K, T_a=0.45)
    plant.stuck = True
    dt = 1e-4
    q1, qd1, tf = plant.step(q, qd, 0.60, dt)
    a0 = np.linalg.solve(M, [0.60 - 0.45, 0.0])[0]
    assert tf == -0.45 and not plant.stuck
    assert 2 * q1[0] / dt**2 == pytest.approx(a0, rel=1e-3)
    for _ in range(200):
        q1, qd1, tf = plant.step(q1, qd1, 0.60, 1e-3)
    assert q1[0] > 1e-3 and not plant.stuck and tf == -0.45


def test_pulse_width_control_removes_the_error_the_pd_leaves_against_friction(tmp_path):
    """Section 3.8: with a stick-slip hub the joint PD stalls short of the target; PWC pulses bring the
    hub error below the tolerance."""
    out = {}
    for name in ("ch3_ex4", "ch3_ex4_pd"):
        p = subprocess.run([sys.executable, "-m", "flexlink", "simulate", str(ROOT / "scenarios" / f"{name}.toml"),
                            "--out", str(tmp_path / name)], capture_output=True, text=True, cwd=ROOT)
        assert p.returncode == 0, p.stderr
        out[name] = json.loads((tmp_path / name / "summary.json").read_text())
    pd_err, pwc_err = abs(out["ch3_ex4_pd"]["final_hub_error"]), abs(out["ch3_ex4"]["final_hub_error"])
    assert pd_err > 1e-4                      # stuck: kp * e is below the friction
    assert pwc_err < 1e-4 and pwc_err < 0.2 * pd_err
    assert len(out["ch3_ex4"]["pwc_pulses"]) >= 2 and out["ch3_ex4_pd"]["pwc_pulses"] == []
