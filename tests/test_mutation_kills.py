"""Tests written to kill survivors of the tool-driven mutation run (tests/mutation/run_tool.py; the
table in tests/MUTATION.md names the mutant each one kills).  Each checks behaviour against an
expectation of its own (an analytic value, a quadrature, the plant equation), not the code restated."""
import numpy as np
import pytest
import sympy as sp
from scipy.integrate import quad

from conftest import ROOT


# ------------------------------------------------------------------------------------ codegen.sflmb

def test_lagrange_bias_of_a_variable_length_pendulum():
    """T = m/2 (r'^2 + r^2 th'^2): d/dt(dT/dq') - dT/dq at zero acceleration is, by hand,
    [-m r th'^2, 2 m r r' th'] (centrifugal and Coriolis)."""
    from flexlink.codegen.sflmb import lagrange_bias
    m, r, th, dr, dth = sp.symbols("m r th dr dth")
    T = m / 2 * (dr**2 + r**2 * dth**2)
    h = lagrange_bias(T, [r, th], [dr, dth])
    assert sp.simplify(h - sp.Matrix([-m * r * dth**2, 2 * m * r * dr * dth])) == sp.zeros(2, 1)


# ------------------------------------------------------------------------------------- model.modes

def test_slewing_defaults_are_the_bare_pinned_link():
    """With no hub inertia and the default (no) tip body, the slewing link is the pinned-free beam,
    whose roots solve tan(bL) = tanh(bL) (3.9266, 7.0686, 10.2102).  Both root finders are Brent's
    to ~1e-14, so 1e-10 relative is loose only for rounding in the determinant."""
    from scipy.optimize import brentq
    from flexlink.runtime.model.modes import slewing_modes
    L = 0.7
    sh = slewing_modes(L, 1.3, 2.1, 3, hub_inertia=0.0)
    exact = [brentq(lambda x: np.tan(x) - np.tanh(x), (k + 1) * np.pi - 0.5, (k + 1) * np.pi + 1.2, xtol=1e-14)
             for k in range(3)]
    assert np.allclose(sh.betas * L, exact, rtol=1e-10, atol=0)


def test_root_finder_failure_names_the_last_scan_top():
    """A frequency equation without roots: the scan doubles its top MAX_ROOT_DOUBLINGS times and the
    message names the last top it scanned (start x 2^MAX_ROOT_DOUBLINGS)."""
    from flexlink.runtime.model import mode_families as modes
    top = 3.0 * 2.0 ** modes.MAX_ROOT_DOUBLINGS
    with pytest.raises(ValueError, match=rf"only 0 of 1 clamped-mass eigenvalues found below bL = {top:.4g} "):
        modes._find_roots(lambda Y: np.ones_like(Y), 1, start_top=3.0)


def test_finite_element_cross_check_failure_names_both_first_frequencies(monkeypatch):
    """When the analytic roots and the finite-element check disagree, the message quotes the FIRST
    frequency of each (the FE model is replaced by one 10% off, with distinct later entries)."""
    from flexlink.runtime.model import mode_families as modes  # where the families look the FE check up
    L, rho, EI = 0.5, 0.78, 166.7
    good = modes.clamped_mass_modes(L, rho, EI, 3, 2.0, 0.01)
    analytic = good.betas**2 * np.sqrt(EI / rho)
    fake = 1.1 * analytic * np.array([1.0, 2.0, 3.0])
    # the clamped family's check: the frequencies and their rounding bounds (numpy's, no scipy import),
    # asked for at EI = 1 (they scale as sqrt(EI)) and kept per link geometry: a cache emptied here
    monkeypatch.setattr(modes, "_ROOTS_CACHE", {})
    monkeypatch.setattr(
        modes, "_clamped_fe_frequencies", lambda L_, rho_, EI_, *a, **k: (fake * np.sqrt(EI_ / EI), np.zeros(3))
    )
    with pytest.raises(ValueError, match=rf"\({analytic[0]:.6g} vs {fake[0]:.6g} rad/s first\)"):
        modes.clamped_mass_modes(L, rho, EI, 3, 2.0, 0.01)


def test_rigid_link_integrals_are_the_moments_of_the_mass():
    """m, S, I of a uniform link are int rho x^k dx, k = 0, 1, 2, over [0, L]; a and b are
    int rho phi and int rho x phi.  Against scipy's quad at L = 0.7 (not 1, where L^2 = L^3 would
    hide a wrong power); 1e-12 relative: both integrate smooth functions to ~1e-15."""
    from flexlink.runtime.model.modes import clamped_mass_modes, modal_integrals
    L, rho, EI = 0.7, 1.9, 3.0
    sh = clamped_mass_modes(L, rho, EI, 2, 0.3, 0.002)
    mi = modal_integrals(sh, rho, EI)
    for k, got in enumerate((mi.m, mi.S, mi.I)):
        want = quad(lambda x: rho * x**k, 0, L, epsabs=0, epsrel=1e-13)[0]
        assert abs(got - want) <= 1e-12 * want, (k, got, want)
    for j in range(2):
        a = quad(lambda x: rho * sh(np.array([x]), 0)[j, 0], 0, L, epsabs=0, epsrel=1e-13)[0]
        b = quad(lambda x: rho * x * sh(np.array([x]), 0)[j, 0], 0, L, epsabs=0, epsrel=1e-13)[0]
        assert abs(mi.a[j] - a) <= 1e-12 * abs(a) and abs(mi.b[j] - b) <= 1e-12 * abs(b), j


# ---------------------------------------------------------------------------------- sim.simulate

def test_numeric_rk4_reports_progress_and_is_fourth_order():
    """integrate('rk4') on y' = -y: progress is reported 20 times, increasing, ending at 1 (the CLI's
    progress line and Ctrl-C rely on it), and the error at t = 1 is RK4's: it drops 16x when the step
    halves (between 14x and 18x: the next term of the error is O(h^5))."""
    from flexlink.runtime.sim.simulate import integrate
    errs = []
    for dt in (0.01, 0.005):  # 100 and 200 steps: a report every 5 and 10 steps
        seen = []
        Y, steps = integrate(lambda t, y: -y, np.array([1.0]), 1.0, np.array([0.0, 0.5, 1.0]), "rk4", dt=dt,
                             on_progress=seen.append)
        assert steps == round(1.0 / dt) and len(seen) == 20 and seen[-1] == pytest.approx(1.0)
        assert all(b > a for a, b in zip(seen, seen[1:]))
        errs.append(abs(Y[-1, 0] - np.exp(-1.0)))
    assert 14 < errs[0] / errs[1] < 18, errs


def test_output_times_are_the_sampling_grid_and_the_final_time():
    from flexlink.runtime.sim.simulate import output_times
    assert np.allclose(output_times(1.0, 1e-3, 0.01), np.linspace(0.0, 1.0, 101), rtol=0, atol=1e-15)
    assert np.allclose(output_times(0.25, 1e-3, 0.1), [0.0, 0.1, 0.2, 0.25], rtol=0, atol=1e-15)
    assert np.allclose(output_times(0.5, 0.25, None), [0.0, 0.25, 0.5], rtol=0, atol=1e-15)  # dt when no output_dt


@pytest.fixture(scope="module")
def ch2_ex3_run():
    """A 50 ms numeric-path run of the Chapter 2 Example 3 arm (two links, two modes each)."""
    from flexlink.runtime.scenario.parse import load_scenario
    from flexlink.runtime.model.numeric import NumericModel
    from flexlink.runtime.sim.simulate import open_loop_input, run_open_loop
    sc = load_scenario(ROOT / "scenarios" / "ch2_ex3.toml")
    assert sc.arm.modes == (2, 2)
    tau, breaks = open_loop_input(sc.input, sc.arm)
    return run_open_loop(NumericModel(sc.arm), tau, 0.05, method="rk4", dt=1e-3, breakpoints=breaks)


def test_each_panel_of_the_run_figure_holds_what_its_title_says(ch2_ex3_run):
    """The run's PNG: the end-effector panel holds the end-effector path and the rigid shadow (the
    very data of the result), the torque panel the torques only."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    res = ch2_ex3_run
    fig = res.plot()
    panels = {a.get_title(): {ln.get_label(): ln for ln in a.lines} for a in fig.axes}
    path = panels["end-effector path"]
    assert set(path) == {"end effector", "rigid shadow"}
    assert np.array_equal(path["rigid shadow"].get_xydata(), res.shadow[:, :2])
    assert np.array_equal(path["end effector"].get_xydata(), res.ee[:, :2])
    assert set(panels["joint torques"]) == {f"tau_{k + 1}" for k in range(res.tau.shape[1])}
    plt.close(fig)


def test_run_columns_follow_the_documented_coordinate_order(ch2_ex3_run):
    """q = [theta_1 .. theta_r, lambda_11 .. lambda_1n1, .., lambda_r1 ..] (docs/coordinates.md), then
    the rates, the end effector, the rigid shadow, the energy and the torques."""
    lam = ["lam_1_1", "lam_1_2", "lam_2_1", "lam_2_2"]
    assert ch2_ex3_run.columns() == (["t", "theta_1", "theta_2", *lam, "dtheta_1", "dtheta_2",
                                      *["d" + x for x in lam], "ee_x", "ee_y", "ee_vx", "ee_vy",
                                      "shadow_x", "shadow_y", "energy", "tau_1", "tau_2"])


def test_numeric_adaptive_with_its_default_tolerances():
    """integrate('adaptive') with the default rtol 1e-8 / atol 1e-10 on y' = -y: DOP853's global
    error here stays below 10 rtol (measured ~1e-10); an unknown method name is refused."""
    from flexlink.runtime.sim.simulate import integrate
    Y, nfev = integrate(lambda t, y: -y, np.array([1.0]), 1.0, np.array([0.0, 1.0]), "adaptive")
    assert abs(Y[-1, 0] - np.exp(-1.0)) < 1e-7 and nfev > 0
    with pytest.raises(ValueError, match="integrator must be"):
        integrate(lambda t, y: -y, np.array([1.0]), 1.0, np.array([0.0, 1.0]), "euler")


# ----------------------------------------------------------------------- codegen.sflmb (stiffening)

def test_stiffened_link_stiffness_is_its_modal_stiffness(rng):
    """With geometric stiffening on, the strain energy is still lam' K lam / 2, so the model's
    stiffness matrix is [0, 0; 0, K] with K the modal stiffness int EI phi'' phi'' of the numeric
    twin (the twin test compares M and F only).  1e-12 relative: the same numbers, rounded once."""
    from flexlink.codegen.evaluate import lambdify_model
    from flexlink.runtime.model.numeric import NumericModel
    from flexlink.runtime.model.parameters import parameter_vector
    from test_stiffening import gs_arm, gs_chain
    m = gs_chain((2,), (True,))
    arm = gs_arm(rng, (2,), (True,))
    q, qd = rng.normal(size=arm.nq), rng.normal(size=arm.nq)
    K = lambdify_model(m, which=("K",))["K"](q, qd, parameter_vector(arm))
    want = NumericModel(arm)._K_D()
    assert np.all(np.diag(want)[1:] > 0) and np.all(want[0] == 0)  # elastic modes, a rigid joint
    assert np.abs(K - want).max() <= 1e-12 * np.abs(want).max(), (K, want)


# -------------------------------------------------------------------------------- control.inversion

@pytest.mark.parametrize("m", [-3.0, -0.2, 0.0, 1e-7, 0.5, 2.0])
@pytest.mark.parametrize("tau", [0.05, 0.7])
def test_redefinition_integrals_by_quadrature(m, tau):
    """phi1 = int_0^tau e^{ms} ds, phi2 = int_0^tau int_0^s e^{mu} du ds and the convolution
    int_0^tau e^{a(tau-s)} e^{ms} ds against adaptive quadrature at epsrel 1e-13.  Bound 1e-11
    relative: quad's 1e-13, plus the closed forms' rounding (phi2's expm1(x) - x cancels to
    ~2 eps / x relative, 5e-14 at the smallest x = m tau used here, 0.01) and the series branches'
    truncation ((m tau)^2 / 12 < 1e-14 here).  The convolution's near-resonant branch
    (|a - m| tau < 1e-8) is exact to |a - m| tau / 2 = 5e-11: its bound is 1e-9."""
    from flexlink.runtime.control.inversion import _conv, _phi1, _phi2
    p1 = quad(lambda s: np.exp(m * s), 0, tau, epsabs=0, epsrel=1e-13)[0]
    p2 = quad(lambda s: quad(lambda u: np.exp(m * u), 0, s, epsabs=0, epsrel=1e-13)[0], 0, tau,
              epsabs=0, epsrel=1e-13)[0]
    assert abs(float(_phi1(m, tau)) - p1) <= 1e-11 * abs(p1)
    assert abs(float(_phi2(m, tau)) - p2) <= 1e-11 * abs(p2)
    for a in (-1.0 + 4.0j, m + 1e-10, -2.5):
        re = quad(lambda s: (np.exp(a * (tau - s)) * np.exp(m * s)).real, 0, tau, epsabs=0, epsrel=1e-13)[0]
        im = quad(lambda s: (np.exp(a * (tau - s)) * np.exp(m * s)).imag, 0, tau, epsabs=0, epsrel=1e-13)[0]
        got = complex(np.asarray(_conv(m, a, tau)).item())
        assert abs(got - (re + 1j * im)) <= 1e-9 * abs(re + 1j * im), (a, got, re + 1j * im)


def _ch3_ex1_redefinition():
    from flexlink.runtime.scenario.controllers import parse_redefinition_input
    from flexlink.runtime.scenario.parse import load_scenario
    from flexlink.runtime.control.inversion import internal_dynamics, redefine
    from flexlink.runtime.model.analysis import linear_state_space
    from flexlink.runtime.model.arm import Arm
    sc = load_scenario(ROOT / "scenarios" / "ch3_ex1.toml")
    spec = parse_redefinition_input(sc.input, sc.arm)
    inv = Arm(sc.arm.with_links(modes=spec["inversion_modes"]).links, 0.0, sc.arm.hub_inertia, "linear")
    dyn = internal_dynamics(*linear_state_space(inv))
    return dyn, redefine(dyn, spec["path"], spec["path"].duration, spec["segments"], spec["h"],
                         spec["c_fast"], spec["c_slow"])


def test_a_well_conditioned_redefinition_does_not_warn():
    """The ill-conditioning warning is for ill-conditioned systems only (test_inversion checks that
    one warns): the thesis's Example 1, its condition number (4.3e9) below the threshold (1e12),
    stays quiet."""
    import warnings
    from flexlink.runtime.control.inversion import IllConditionedWarning
    with warnings.catch_warnings():
        warnings.simplefilter("error", IllConditionedWarning)
        _, red = _ch3_ex1_redefinition()
    assert 0 < red.options["condition_max"] < 1e12


def test_feedforward_torque_satisfies_the_plant_equation():
    """The feedforward of output redefinition is the input of the linear plant x' = A x + B tau
    along the redefined state x_d(t): check it with the plant equation, x_d' by central differences
    of x_d (step 1e-4 s: the O(h^2 x''') error is ~1e-8 of |x'|, the bound is 1e-6)."""
    dyn, red = _ch3_ex1_redefinition()
    h = 1e-4
    for k, s in enumerate(red.segments):
        t = np.linspace(s.t0 + 2 * h, s.t1 - 2 * h, 7)
        mid = red.evaluate(t, segment=k)
        xdot = (red.evaluate(t + h, segment=k)["x"] - red.evaluate(t - h, segment=k)["x"]) / (2 * h)
        rhs = mid["x"] @ dyn.A.T + np.outer(mid["tau"], dyn.B[:, 0])
        assert np.abs(xdot - rhs).max() <= 1e-6 * np.abs(rhs).max(), k
        assert np.abs(mid["tau"]).max() > 0


# --------------------------------------------------------------------------------- control.manifold

def test_integral_manifold_refuses_a_rigid_arm():
    """The integral manifold is an expansion in the flexible modes: without one there is none, and
    the controller says so instead of failing inside CasADi."""
    from flexlink.runtime.control.manifold import controller_terms
    with pytest.raises(ValueError, match="at least one flexible mode"):
        controller_terms({}, 2, 2)


# -------------------------------------------------------------------------------------- control.imc

def test_repeated_poles_are_nudged_apart_for_place_poles():
    """place_poles needs each pole's multiplicity <= rank(B): exact repeats are moved apart by a
    relative 1e-6 each, distinct poles are left alone."""
    from flexlink.runtime.control.imc_design import _distinct
    out = _distinct([-1.0, -1.0, -2.0, -1.0])
    assert out[0] == -1.0 and out[2] == -2.0
    assert len({complex(v) for v in out}) == 4
    assert np.allclose(out, [-1, -1, -2, -1], rtol=3e-6, atol=0)


def test_first_order_plant_diagnostic_runs_the_loop():
    """The plant_first_order diagnostic (M, F kept to first order in Lambda, Lambda') closes the same
    loop on the Chapter 4 one-link arm: measured identical to the full plant there to the last bit
    (bound 1e-9 of the motion); a wrong first-order plant would not be."""
    import warnings
    from flexlink.runtime.scenario.controllers import parse_controller_input
    from flexlink.runtime.scenario.parse import load_scenario
    from flexlink.runtime.control.imc import run_controller
    sc = load_scenario(ROOT / "scenarios" / "ch4_ex1_clamped_mass_lqr.toml")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        spec = parse_controller_input(sc.input, sc.arm)
    spec.kind = "imc"
    sc.simulation.t_final = 0.2
    full = run_controller(sc.arm, spec, sc.simulation, "r1_n2", "numeric", say=lambda m: None)
    fo = run_controller(sc.arm, spec, sc.simulation, "r1_n2", "numeric", say=lambda m: None,
                        plant_first_order=True)
    assert np.abs(full.q[:, 1:]).max() > 1e-3  # the modes were excited
    assert np.abs(fo.q - full.q).max() <= 1e-9 * np.abs(full.q).max()


# ---------------------------------------------------------------------------------- backends.build

def test_compiler_identity_in_the_cache_key_names_the_version():
    """The build cache key holds the compiler's identity so that another compiler (or version)
    builds its own entries: it must be the version line of `cc --version` (gcc and clang print a
    version number on it; their last line, a licence notice, is the same for every version)."""
    import re
    import shutil
    from flexlink.runtime.backends.build import _compiler_identity
    cc = "gcc" if shutil.which("gcc") else ("cc" if shutil.which("cc") else None)
    if cc is None:
        pytest.skip("no C compiler")
    ident = _compiler_identity(cc)
    assert re.search(r"\d+\.\d+", ident), ident


def test_c_that_does_not_compile_is_a_build_error_naming_the_module(tmp_path, monkeypatch):
    """A compile failure is the project's BuildError (one line, the module named), not a setuptools
    traceback; and nothing is left in the cache to be loaded later."""
    import shutil
    from flexlink.runtime.backends.build import BuildError, build_extension
    if shutil.which("gcc") is None and shutil.which("cc") is None:
        pytest.skip("no C compiler")
    monkeypatch.setenv("FLEXLINK_CACHE", str(tmp_path / "cache"))
    src = {"bad.h": "double bad(double x);\n", "bad.c": "double bad(double x) { return x +; }\n"}
    with pytest.raises(BuildError, match=r"building _flexlink_bad\w* failed"):
        build_extension("bad", src, "double bad(double x);", "bad.h")
    assert not list((tmp_path / "cache" / "build").glob("*.so"))


def test_environment_cflags_are_part_of_the_cache_key(tmp_path, monkeypatch):
    """distutils adds $CFLAGS to the compile line: a library built with CFLAGS=-DVAL=2 must not be
    loaded later by a process without it (found in review: the cached 2 came back)."""
    import shutil
    from flexlink.runtime.backends.build import build_extension
    if shutil.which("gcc") is None and shutil.which("cc") is None:
        pytest.skip("no C compiler")
    monkeypatch.setenv("FLEXLINK_CACHE", str(tmp_path / "cache"))
    src = {"probe.h": "double probe(void);\n",
           "probe.c": "#ifndef VAL\n#define VAL 1\n#endif\ndouble probe(void) { return VAL; }\n"}
    monkeypatch.setenv("CFLAGS", "-DVAL=2")
    assert build_extension("probe", src, "double probe(void);", "probe.h").lib.probe() == 2.0
    monkeypatch.delenv("CFLAGS")
    assert build_extension("probe", src, "double probe(void);", "probe.h").lib.probe() == 1.0
