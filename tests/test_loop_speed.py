"""The faster closed loop (LDL solves, theta_1 = 0 without gravity, hoisted parameter terms, gains by
interval lookup, the C driver) computes the same closed loop as the graph as first written; the FE
torque memo returns exactly the scenario's torque."""
import dataclasses
import warnings

import numpy as np
import pytest

from conftest import ROOT


def _ch6(t_final, q0, qd0):
    from flexlink.runtime.scenario.controllers import parse_controller_input
    from flexlink.runtime.scenario.parse import load_scenario
    sc = load_scenario(ROOT / "scenarios" / "ch6_tf3.toml")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        spec = parse_controller_input(sc.input, sc.arm)
    sim = dataclasses.replace(sc.simulation, t_final=t_final, initial_q=np.array(q0, float),
                              initial_qd=np.array(qd0, float))
    return sc.arm, spec, sim


def _first_graph_loop(arm, spec, sim):
    """The loop as first written: one SX right-hand side (general solves, the first joint angle kept,
    the hat sum over every schedule point, r_d inline), folded per output sample, CasADi's interpreter."""
    from loop_reference import first_closed_loop, rk4_chunk

    from flexlink.runtime.control.imc import design, design_vector, plant_arm
    from flexlink.runtime.model.parameters import parameter_vector
    des = design(arm, spec)
    rhs, nx = first_closed_loop(arm, spec, des, "r2_n1-1")
    k = int(round(sim.output_dt / sim.dt))
    chunk = rk4_chunk(rhs, nx, k, sim.dt, "first")
    p = np.concatenate([parameter_vector(arm), design_vector(des), parameter_vector(plant_arm(arm, spec))])
    n_noise = 2 * arm.r + arm.nq - arm.r
    rng = np.random.default_rng(spec.noise_seed)
    xt = np.zeros(nx + 1)
    xt[:arm.nq], xt[arm.nq:2 * arm.nq] = sim.initial_q, sim.initial_qd
    out = [xt]
    for _ in range(int(round(sim.t_final / sim.output_dt))):
        w = np.zeros((n_noise, k)) if spec.noise is None else spec.noise[:, None] * rng.standard_normal((n_noise, k))
        xt = np.array(chunk(xt, p, w)).ravel()
        out.append(xt)
    return np.array(out)


@pytest.mark.parametrize("case", ["sweep", "beyond_range_noisy"])
def test_c_driver_is_the_first_graph_reordered(case):
    """ch6's scheduled loop, started so that the elbow sweeps across schedule points (spacing 0.114
    rad) in 0.05 s, or from beyond the schedule's end (the gains held) with measurement noise.
    Tolerance 1e-10 of each state's largest value: both loops evaluate the same formulas, only the
    order of the floating-point operations differs (LDL instead of QR / cofactors, theta_1 = 0
    substituted, two-point instead of 14-point interpolation), ~1e-16 per operation amplified by the
    mass matrix's condition number (~1e3) over 500 steps; measured: ~1e-13."""
    from flexlink.runtime.control.imc import run_controller
    if case == "sweep":
        arm, spec, sim = _ch6(0.05, [0.0, 0.1, 0.0, 0.0], [1.0, 5.0, 0.0, 0.0])
    else:
        arm, spec, sim = _ch6(0.05, [0.0, 1.3, 0.001, 0.0], [0.0, -1.0, 0.0, 0.0])
        spec.noise = np.full(2 * arm.r + arm.nq - arm.r, 1e-4)
        spec.noise_seed = 3
    run = run_controller(arm, spec, sim, "r2_n1-1", "c", say=lambda m: None)
    new = np.column_stack([run.q, run.qd, run.zhat, run.t])
    old = _first_graph_loop(arm, spec, sim)
    sched = new[:, 1]
    if case == "sweep":
        grid = np.linspace(*spec.schedule_range, spec.schedule_points)
        assert np.sum((grid > sched.min()) & (grid < sched.max())) >= 2   # crosses two schedule points
    else:
        assert sched.min() > spec.schedule_range[1]
    scale = np.maximum(np.abs(old).max(axis=0), 1e-300)
    assert np.all(np.abs(new - old).max(axis=0) / scale < 1e-10)


def test_interpreted_backend_is_the_same_loop():
    """backend 'numeric' runs the same loop (MX fold, CasADi interpolant) through CasADi's interpreter."""
    from flexlink.runtime.control.imc import run_controller
    arm, spec, sim = _ch6(0.01, [0.0, 0.1, 0.0, 0.0], [1.0, 5.0, 0.0, 0.0])
    a = run_controller(arm, spec, sim, "r2_n1-1", "c", say=lambda m: None)
    b = run_controller(arm, spec, sim, "r2_n1-1", "numeric", say=lambda m: None)
    for x, y in ((a.q, b.q), (a.qd, b.qd), (a.zhat, b.zhat), (a.tau, b.tau)):
        assert np.abs(x - y).max() <= 1e-12 * max(np.abs(y).max(), 1e-300)  # same operations, reordered


def test_spd_solve_and_inverse():
    import casadi as ca
    from flexlink.runtime.control.loopgraph import spd_inverse, spd_solve
    rng = np.random.default_rng(1)
    G = rng.normal(size=(5, 5))
    A = G @ G.T + 5 * np.eye(5)
    B = rng.normal(size=(5, 2))
    S = ca.SX.sym("A", 5, 5)
    f = ca.Function("f", [S], [spd_solve(ca, S, ca.SX(B)), spd_inverse(ca, S)])
    x, inv = (np.array(v) for v in f(A))
    # LDL on SX against LAPACK's LU: two backward-stable solves, 8 n^1.5 eps cond_2(A) of the largest
    # entry (cond(A) = 3.3 here: 6.5e-14)
    bound = 8 * 5**1.5 * np.finfo(float).eps * np.linalg.cond(A)
    assert np.abs(x - np.linalg.solve(A, B)).max() <= bound * np.abs(x).max()
    assert np.abs(inv - np.linalg.inv(A)).max() <= bound * np.abs(inv).max()


def test_memo_torque_returns_the_torque_at_the_time_asked():
    """Exactly tau(t) at every time asked, on or off the t += dt sequence, one batch per block of
    times, and a switch at t = 0.3 falls on the side of the time asked."""
    from flexlink.runtime.verify.verify_fe import memo_torque
    calls = []

    def tau(t):
        t = np.atleast_1d(np.asarray(t, float))
        calls.append(t.size)
        return np.column_stack([np.sin(3 * t), np.where(t < 0.3, 1.0, -1.0)])

    dt = 1e-3
    f = memo_torque(tau, dt, 0.5, block=64)
    t, asked = 0.0, []
    for _ in range(400):  # the solver's own times: t += dt, each asked three times
        for _ in range(3):
            v = f(t)
        asked.append((t, v))
        t += dt
    assert len(calls) == int(np.ceil(400 / 64))          # one batch per 64 steps, not one call per load
    for t, v in asked:
        assert np.array_equal(v, tau(t)[0])                # bitwise the scenario's torque at that time
    below = 0.3 - 1e-12
    assert f(below)[1] == 1.0 and f(0.3)[1] == -1.0        # off the sequence: evaluated as asked
