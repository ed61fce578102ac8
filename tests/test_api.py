"""The Python API: validated simulate(), the result object, rhs() for solve_ivp, linearize(), with_link()."""
import numpy as np
import pytest

from conftest import ROOT

import flexlink
from flexlink.runtime.model.arm import Arm, Link


def two_link(**kw):
    return Arm([Link(0.5, 0.78, 166.7, 2, tip_mass=0.01, tip_inertia=1.2e-4),
                Link(0.5, 0.78, 166.7, 2, tip_mass=2.0, tip_inertia=0.01)], hub_inertia=1.2e-4, **kw)


def test_simulate_validates_like_the_scenario_file():
    arm = two_link()
    with pytest.raises(flexlink.ScenarioError, match=r"^input\.path: must be 'quintic' or 'polyN'"):
        flexlink.simulate(arm, {"type": "rigid_inverse_dynamics", "path": "quintic2", "final": [0.1, 0.0]})
    with pytest.raises(flexlink.ScenarioError, match=r"^input\.stop: missing"):
        flexlink.simulate(arm, {"type": "bang_bang", "amplitude": [1, 1], "switch": [0.1, 0.1]})
    with pytest.raises(flexlink.ScenarioError, match=r"^simulation\.dt: must be > 0"):
        flexlink.simulate(arm, None, dt=-1.0)
    with pytest.raises(flexlink.ScenarioError, match=r"^simulation\.initial_q: needs 6 values"):
        flexlink.simulate(arm, None, initial_q=[0.0])


def test_simulate_is_the_scenario_run():
    """The same arm and input from Python (numpy values) and from the TOML file give the same run."""
    from flexlink.runtime.scenario.run import run_scenario
    from flexlink.runtime.scenario.parse import load_scenario
    sc = load_scenario(ROOT / "scenarios" / "ch2_ex3.toml")
    ref = run_scenario(sc, "c", say=lambda m: None).result
    s = sc.simulation
    res = flexlink.simulate(sc.arm, {"type": "rigid_inverse_dynamics", "path": "quintic",
                                     "final": np.array([0.785, -0.785]), "duration": np.float64(0.5)},
                            t_final=s.t_final, dt=s.dt, output_dt=s.output_dt, backend="c")
    assert res.status == "ok"
    for name in ("t", "q", "qd", "tau", "ee", "ee_v", "energy"):
        np.testing.assert_array_equal(getattr(res, name), getattr(ref, name))  # one code path: bit-identical


def test_result_object():
    from flexlink.runtime.scenario.output import timeseries_header
    arm = two_link()
    res = flexlink.simulate(arm, {"type": "bang_bang", "amplitude": [0.5, 0.1], "switch": [0.05, 0.05],
                                  "stop": [0.1, 0.1]}, t_final=0.2, dt=5e-4, output_dt=1e-2, backend="numeric")
    n = 21
    assert res.t.shape == (n,) and res.q.shape == (n, 6) and res.qd.shape == (n, 6)
    assert res.tau.shape == (n, 2) and res.ee.shape == (n, 2) and res.x.shape == (n, 12)
    np.testing.assert_array_equal(res.tau[res.t < 0.05 - 1e-12], [[0.5, 0.1]] * int(np.sum(res.t < 0.05 - 1e-12)))
    pd = pytest.importorskip("pandas")
    df = res.to_dataframe()
    assert isinstance(df, pd.DataFrame) and df.shape == (n, len(timeseries_header(arm.modes)) + 2)
    assert list(df.columns) == timeseries_header(arm.modes) + ["tau_1", "tau_2"]
    np.testing.assert_array_equal(df["lam_2_1"].to_numpy(), res.q[:, 4])
    import matplotlib
    matplotlib.use("Agg")
    fig = res.plot()
    assert len(fig.axes) == 4


def test_rhs_with_solve_ivp_conserves_energy_and_matches_the_project_integrator():
    from scipy.integrate import solve_ivp
    from flexlink.runtime.model.numeric import NumericModel
    arm = two_link()
    nm = NumericModel(arm)
    x0 = np.zeros(12)
    x0[2] = 0.01                      # link 1 bent by 1 cm, released
    fn = flexlink.rhs(arm, backend="numeric")
    np.testing.assert_array_equal(fn(0.0, x0, [0.3, -0.1])[6:], nm.forward_dynamics(x0[:6], x0[6:], [0.3, -0.1])[0])
    f = flexlink.rhs(arm, backend="c")
    assert f.backend == "c"
    # the generated C and the numpy path: the same closed forms, to rounding, then a solve with this
    # stiff arm's M (cond 8e5): two backward-stable solves of inputs equal to rounding differ by at most
    # 8 nq^1.5 eps cond_2(M) of the accelerations (~3 nq eps backward error each, sqrt(nq) for the max-norm)
    want = fn(0.0, x0, [0.3, -0.1])
    bound = 8 * 6**1.5 * np.finfo(float).eps * np.linalg.cond(nm.mass_matrix(x0[:6])[0]) * np.abs(want[6:]).max()
    np.testing.assert_array_equal(f(0.0, x0, [0.3, -0.1])[:6], want[:6])
    np.testing.assert_allclose(f(0.0, x0, [0.3, -0.1])[6:], want[6:], rtol=0, atol=bound)
    sol = solve_ivp(f, (0.0, 0.1), x0, method="DOP853", rtol=1e-10, atol=1e-12, args=(None,))
    assert sol.success
    xe = sol.y[:, -1]
    E = nm.energy(np.array([x0[:6], xe[:6]]), np.array([x0[6:], xe[6:]]))
    # undamped, no torque: energy is conserved to the integrator's tolerance (measured 2e-11 relative
    # with rtol 1e-10; 1e-9 leaves a margin and still catches any non-conservative term)
    assert abs(E[1] - E[0]) <= 1e-9 * E[0]
    res = flexlink.simulate(arm, None, t_final=0.1, integrator="adaptive", rtol=1e-10, atol=1e-12, dt=1e-3,
                            initial_q=x0[:6], backend="c")
    # two different adaptive integrators (DOP853 here, Dormand-Prince 5(4) in C) at rtol 1e-10 over
    # several periods of the fastest mode: measured 3e-8 of the state's scale apart; allow 1e-6
    np.testing.assert_allclose(res.x[-1], xe, rtol=0, atol=1e-6 * np.abs(xe).max())


def test_policy_hook_matches_rhs_with_a_policy():
    arm = two_link()
    # a joint PD; the derivative gain is small because the joints alone are light (high-frequency
    # modes): kd / (M^-1)_11^-1 must stay within RK4's stability region at dt
    K = np.array([[2.0, 0, 0, 0, 0, 0, 0.02, 0, 0, 0, 0, 0], [0, 2.0, 0, 0, 0, 0, 0, 0.02, 0, 0, 0, 0]])
    target = np.zeros(12)
    target[:2] = [0.2, -0.1]

    def policy(t, x):
        return -K @ (x - target)

    res = flexlink.simulate(arm, policy, t_final=0.05, dt=1e-3, backend="numeric")
    np.testing.assert_allclose(res.tau, -(res.x - target) @ K.T, rtol=0, atol=1e-12)
    f = flexlink.rhs(arm, backend="numeric")
    # one RK4 step by hand with the same policy reproduces the first step of the run
    h, x = 1e-3, np.zeros(12)
    k1 = f(0, x, policy); k2 = f(h / 2, x + h / 2 * k1, policy); k3 = f(h / 2, x + h / 2 * k2, policy)
    k4 = f(h, x + h * k3, policy)
    np.testing.assert_allclose(res.x[1], x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), rtol=0, atol=1e-15)


def test_linearize_matches_casadi_automatic_differentiation():
    """Central differences on the numpy path against CasADi's exact Jacobian of the generated model,
    at a state away from equilibrium (bent, moving, torqued)."""
    import casadi as ca
    from flexlink.runtime.model.parameters import parameter_vector
    arm = two_link(gravity=0.0)
    rng = np.random.default_rng(3)
    q0 = np.concatenate([[0.4, -0.7], 0.01 * rng.standard_normal(4)])
    qd0 = np.concatenate([[0.5, -0.3], 0.05 * rng.standard_normal(4)])
    u0 = np.array([0.7, -0.2])
    A, B, C, D = flexlink.linearize(arm, q0, qd0, u0)
    fd = flexlink.casadi_functions("r2_n2-2")["state_derivative"]
    x, u = ca.SX.sym("x", 12), ca.SX.sym("u", 2)
    p = parameter_vector(arm)
    jac = ca.Function("jacobians", [x, u], [ca.jacobian(fd(x, u, p), x), ca.jacobian(fd(x, u, p), u)])
    Aad, Bad = (np.array(m) for m in jac(np.concatenate([q0, qd0]), u0))
    # fourth-order differences: measured 2e-9 of the largest entry for A (the second mode of the
    # heavily tip-loaded link 2 is the most nonlinear coordinate), 1e-12 for B; 1e-7 is a margin
    # that still catches any wrong sign, entry or scaling
    np.testing.assert_allclose(A, Aad, rtol=0, atol=1e-7 * np.abs(Aad).max())
    np.testing.assert_allclose(B, Bad, rtol=0, atol=1e-7 * np.abs(Bad).max())
    np.testing.assert_array_equal(C, np.eye(12))
    assert D.shape == (12, 2) and not D.any()


def test_linearize_linear_single_link_is_its_state_space():
    from flexlink.runtime.model.analysis import linear_state_space
    arm = Arm([Link(1.0, 0.5, 20.0, 3, tip_mass=0.2, damping_ratio=0.02, joint_damping=0.01)], model="linear")
    A, B, C, D = flexlink.linearize(arm, 0.0)
    A0, B0, _ = linear_state_space(arm)
    # the model is linear: the differences are exact up to rounding (eps / h ~ 1e-11 relative)
    np.testing.assert_allclose(A, A0, rtol=0, atol=1e-8 * np.abs(A0).max())
    np.testing.assert_allclose(B, B0, rtol=0, atol=1e-8 * np.abs(B0).max())


def test_linearize_three_links_under_gravity():
    """Any number of links: a three-link arm hanging straight down is an equilibrium with purely
    oscillatory linearization (undamped); standing straight up it has an unstable mode."""
    arm = Arm([Link(0.4, 0.5, 30.0, 1, tip_mass=0.1), Link(0.3, 0.5, 30.0, 0, tip_mass=0.1),
               Link(0.3, 0.4, 20.0, 2, tip_mass=0.05)], gravity=9.81)
    nq = arm.nq
    down = np.zeros(nq)
    down[0] = -np.pi / 2
    lm = flexlink.linearize(arm, down)
    assert lm.A.shape == (2 * nq, 2 * nq) and lm.B.shape == (2 * nq, 3)
    assert np.abs(lm.xdot0).max() < 1e-9            # f(x0, 0) = 0: an equilibrium
    w = np.linalg.eigvals(lm.A)
    assert np.abs(w.real).max() < 1e-5 * np.abs(w).max()   # conservative: roots on the imaginary axis
    up = down.copy()
    up[0] = np.pi / 2
    w_up = np.linalg.eigvals(flexlink.linearize(arm, up).A)
    assert w_up.real.max() > 1.0                    # the inverted pendulum falls (rad/s)
    assert lm.states[:4] == ["theta_1", "theta_2", "theta_3", "lam_1_1"] and lm.inputs == ["tau_1", "tau_2", "tau_3"]
    ee = flexlink.linearize(arm, down, output="ee")
    assert ee.C.shape == (2, 2 * nq) and ee.outputs == ["ee_x", "ee_y"]
    # hanging down, a small shoulder rotation moves the end effector along +x by the reach
    assert ee.C[0, 0] == pytest.approx(1.0, rel=1e-8)
    chord = flexlink.linearize(arm, down, output="chord")
    assert chord.C.shape == (3, 2 * nq)


def test_with_link():
    arm = two_link()
    heavier = arm.with_link(1, tip_mass=0.5, EI=100.0)
    assert heavier.links[1].tip_mass == 0.5 and heavier.links[1].EI == 100.0
    assert arm.links[1].tip_mass == 2.0 and heavier.links[0] == arm.links[0]
    assert heavier.hub_inertia == arm.hub_inertia and heavier.nq == arm.nq
    assert arm.with_link(0, modes=1).nq == 5
    with pytest.raises(ValueError, match="EI"):
        arm.with_link(0, EI=-1.0)
    with pytest.raises(TypeError, match="tip_mas"):
        arm.with_link(0, tip_mas=1.0)
    with pytest.raises(IndexError):
        arm.with_link(2, tip_mass=1.0)


@pytest.mark.slow  # ~6 s: imports every module of the API (dask, scipy.signal, ...)
def test_public_names_are_listed_once_and_typed():
    """``__all__`` is the literal list of _API's names (sorted by ruff) (a type checker reads the literal), each name
    resolves to its module's object, and the TYPE_CHECKING block imports each from the module _API
    names (so mypy sees the same object the lazy import returns)."""
    import ast
    import importlib

    assert sorted(flexlink.__all__) == sorted(["__version__", *flexlink._API])  # each once, none missing
    tree = ast.parse((ROOT / "flexlink" / "__init__.py").read_text())
    block = next(n for n in tree.body if isinstance(n, ast.If) and getattr(n.test, "id", "") == "TYPE_CHECKING")
    typed = {a.name: imp.module for imp in block.body if isinstance(imp, ast.ImportFrom) for a in imp.names}
    assert typed == {name: module for name, (module, _attr) in flexlink._API.items()}
    for name, (module, attr) in flexlink._API.items():
        assert getattr(flexlink, name) is getattr(importlib.import_module(module), attr)
    namespace: dict = {}
    exec("from flexlink import *", namespace)  # the star import resolves every listed name
    assert set(flexlink.__all__) <= set(namespace)


def test_renamed_progress_keywords_still_work_with_a_deprecation_warning():
    """``progress=`` was a message sink in compiled_model/load_model and a fraction callback in
    run_scenario/simulate_policy; the new names are ``say=`` and ``on_progress=`` (docs/api.md).  The old
    keyword reaches the same parameter (the fractions seen are the new keyword's), warns, and the two
    together are refused."""
    import warnings

    from flexlink.runtime.scenario.run import run_scenario
    from flexlink.runtime.scenario.parse import load_scenario

    arm = two_link()
    new, old = [], []
    flexlink.simulate_policy(arm, lambda t, x: np.zeros(2), 0.05, dt=1e-3, backend="numeric", on_progress=new.append)
    with pytest.warns(DeprecationWarning, match=r"simulate_policy\(\.\.\., progress=\.\.\.\) is deprecated.*on_progress="):
        flexlink.simulate_policy(arm, lambda t, x: np.zeros(2), 0.05, dt=1e-3, backend="numeric", progress=old.append)
    assert new and old == new and new[-1] == pytest.approx(1.0)
    with pytest.raises(TypeError, match=r"both progress= and on_progress="):
        flexlink.simulate_policy(arm, lambda t, x: None, 0.05, progress=print, on_progress=print)

    sc = load_scenario(ROOT / "scenarios" / "ch2_ex3.toml")
    with pytest.warns(DeprecationWarning, match=r"run_scenario\(\.\.\., progress=\.\.\.\)"):
        run_scenario(sc, "c", say=lambda m: None, progress=old.append)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the new names warn of nothing
        flexlink.compiled_model(sc.arm, say=lambda m: None)
        flexlink.load_model("r1_n2", say=lambda m: None)
    with pytest.warns(DeprecationWarning, match=r"compiled_model\(\.\.\., progress=\.\.\.\).*use say="):
        cm = flexlink.compiled_model(sc.arm, progress=lambda m: None)
    assert cm.nq == sc.arm.nq
    with pytest.warns(DeprecationWarning, match=r"load_model\(\.\.\., progress=\.\.\.\).*use say="):
        assert flexlink.load_model("r1_n2", progress=lambda m: None).nq == 3
