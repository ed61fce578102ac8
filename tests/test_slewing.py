"""The slewing mode family (the thesis's own shapes) and the thesis cases that depend on it:
boundary conditions, frequencies against a pinned-hub FE beam, the distal-load frequencies,
ch3 Ex1/Ex2 zeros and closed-loop roots, ch4 Table 4-1 with the thesis's pole sets, the per-mode
observer placement, ch6 Table 6-2 with the LQR at R = 100 I."""
import warnings

import numpy as np
import pytest

from conftest import ROOT
from flexlink.runtime.model.analysis import frequencies, linear_state_space, transmission_zeros
from flexlink.runtime.model.arm import Arm, Link
from flexlink.runtime.control.inversion import closed_loop_matrix
from flexlink.runtime.model.modes import beam_fe_frequencies, clamped_mass_modes, modal_integrals, slewing_modes
from flexlink.runtime.scenario.parse import ScenarioError, load_scenario, parse_scenario

CASES = [  # (L, rho, EI, I_h, m_t, J_t)
    (0.7, 0.9, 12.0, 0.01, 2.0, 0.01),
    (1.005, 2.032, 47.25, 1.8e-3, 6.79, 4.742e-2),   # thesis ch3 Ex1
    (1.0, 2.0, 45.0, 1.8e-3, 4.0, 4.8e-2),           # thesis ch4
    (0.5, 0.2, 1.0, 0.0, 0.0, 0.0),                  # pinned-free, no hub
    (0.5, 0.78, 166.7, 5.0, 0.0, 1.0),               # heavy hub, tip inertia only
]


def _rel_match(ours, ref):
    """Relative distance of each reference value to the nearest of ours."""
    ours = np.asarray(ours, complex)
    return np.array([np.min(np.abs(ours - r)) / abs(r) for r in ref])


@pytest.mark.parametrize("L,rho,EI,Ih,mt,Jt", CASES)
def test_slewing_boundary_conditions_and_beam_equation(L, rho, EI, Ih, mt, Jt):
    n = 5
    s = slewing_modes(L, rho, EI, n, Ih, mt, Jt)
    w2 = s.betas**4 * EI / rho
    x = np.array([0.0, 0.37 * L, L])
    phi, d1, d2, d3, d4 = (s(x, k) for k in range(5))
    scale = np.abs(d3).max()
    # clamped frame: phi(0) = phi'(0) = 0, phi(L) = 1
    assert np.allclose(phi[:, 0], 0, atol=1e-12) and np.allclose(d1[:, 0], 0, atol=1e-10 * np.abs(d1).max())
    assert np.allclose(phi[:, 2], 1.0)
    # y = phi + x y'(0); the hub condition EI y''(0) + I_h w^2 y'(0) = 0 gives y'(0) (when I_h > 0)
    if Ih > 0:
        dy0 = -EI * d2[:, 0] / (Ih * w2)
    else:
        assert np.allclose(d2[:, 0], 0, atol=1e-9 * scale)  # a free pin carries no moment
        dy0 = (EI * d4[:, 1] / (rho * w2) - phi[:, 1]) / x[1]  # from the beam equation inside
    y = phi + np.outer(dy0, x)
    dy = d1 + dy0[:, None]
    # beam equation EI y'''' = rho w^2 y inside the span, and the tip body's moment and shear
    assert np.allclose(EI * d4[:, 1], rho * w2 * y[:, 1], rtol=1e-8, atol=1e-9 * EI * np.abs(d4).max())
    assert np.allclose(EI * d2[:, 2], Jt * w2 * dy[:, 2], atol=1e-8 * EI * scale)
    assert np.allclose(EI * d3[:, 2], -mt * w2 * y[:, 2], atol=1e-8 * EI * scale)


@pytest.mark.parametrize("L,rho,EI,Ih,mt,Jt", CASES)
def test_slewing_frequencies_equal_a_pinned_hub_fe_beam(L, rho, EI, Ih, mt, Jt):
    """FE with the root pinned and its rotation carrying I_h (independent of the analytic shapes).

    Cubic Hermite elements: eigenvalues converge from above as h^4, so the FE error must fall by
    about 16x per halving of the mesh (we ask > 10x, down to the FE's own round-off near 1e-8) and stay
    positive; a sign error in any boundary condition would leave an O(1) gap instead.
    """
    n = 5
    an = slewing_modes(L, rho, EI, n, Ih, mt, Jt).betas ** 2 * np.sqrt(EI / rho)
    err = [beam_fe_frequencies(L, rho, EI, mt, Jt, n_elements=ne, count=n, hub_inertia=Ih) / an - 1
           for ne in (10, 20, 40)]
    assert np.all(err[0] > -1e-9) and np.all(err[1] > -1e-9)
    assert np.all(err[1] < err[0] / 10) and np.all(err[2] < np.maximum(err[1] / 10, 1e-8))
    assert np.all(err[2] < 1e-4)


def test_slewing_with_a_very_heavy_hub_is_clamped_mass():
    s = slewing_modes(0.7, 0.9, 12.0, 4, 1e9, 2.0, 0.01, check=False)
    c = clamped_mass_modes(0.7, 0.9, 12.0, 4, 2.0, 0.01)
    assert np.allclose(s.betas, c.betas, rtol=1e-7)
    x = np.linspace(0, 0.7, 9)
    assert np.allclose(s(x), c(x), atol=1e-6)


def test_slewing_many_modes_bounded_search_and_modal_integrals():
    """12 modes: found inside the fixed bracket (slewing_modes checks them against FE, in order), the
    high roots approach the asymptotic spacing pi / L, modal integrals converged."""
    from flexlink.runtime.model.modes import slewing_root_bracket
    s = slewing_modes(1.0, 1.5, 47.0, 12, 1.8e-3, 7.0, 4.8e-2)
    assert np.all(np.diff(s.betas) > 0) and s.betas[-1] * 1.0 < slewing_root_bracket(12)
    assert abs(np.diff(s.betas)[-1] / np.pi - 1) < 0.01
    a = modal_integrals(s, 1.5, 47.0)
    b = modal_integrals(s, 1.5, 47.0, panels=48, order=32)
    for name in ("a", "b", "Phi", "K"):
        x, y = getattr(a, name), getattr(b, name)
        assert np.abs(x - y).max() <= 1e-9 * np.abs(y).max(), name


def test_slewing_frequencies_are_the_arms_joint_free_frequencies():
    """Single link: the assumed-mode model on slewing shapes has exactly the pinned link's frequencies
    (the shapes plus the rigid rotation span the exact eigenfunctions); the free-hub ratio of the two
    ch4 modes is the thesis's 2.66 (its fast poles -0.1 +- 1.00i, -0.1 +- 2.66i; 3 digits printed)."""
    sc = load_scenario(ROOT / "scenarios" / "ch4_ex1.toml")
    f = frequencies(sc.arm)
    assert np.allclose(f["links_hz"][0], f["free_hz"], rtol=1e-9)
    assert abs(f["free_hz"][1] / f["free_hz"][0] / 2.66 - 1) < 0.5 * 0.01 / 2.66 + 1e-12


def test_distal_load_link_frequencies_de_luca_siciliano():
    """De Luca & Siciliano's link 1 clamped with the whole distal load: 0.480 / 1.797 Hz (3 digits)."""
    links = [Link(0.5, 0.2, 1.0, 2, mode_tip_load="distal", tip_mass=1.0),
             Link(0.5, 0.2, 1.0, 2, tip_mass=0.1, tip_inertia=0.0005, hub_inertia=0.1)]
    arm = Arm(links, 0.0, 0.1)
    hz = frequencies(arm)["links_hz"][0]
    assert np.all(np.abs(np.array(hz) / [0.480, 1.797] - 1) < 0.005), hz
    # and FE of the clamped link carrying that load agrees (the problem the modes solve)
    mt, jt = arm.boundary_tip_load(0)
    fe = beam_fe_frequencies(0.5, 0.2, 1.0, mt, jt, n_elements=60, count=2) / (2 * np.pi)
    assert np.allclose(hz, fe, rtol=1e-6)


def test_ch3_ex1_zeros_and_closed_loop_roots_are_the_thesis_values():
    """Table 3-1 on the slewing family: zeros within 0.5%, closed-loop roots within 1% (the thesis
    prints 4 significant digits; -573.2 / -3.445 differ from ours by less than that rounding + 0.1%)."""
    sc = load_scenario(ROOT / "scenarios" / "ch3_ex1.toml")
    ref = sc.raw["reference"]
    z = transmission_zeros(sc.arm)
    assert z.size == 4 and np.max(_rel_match(z, [complex(a, b) for a, b in ref["zeros"]])) < 0.005, z
    A, B, _ = linear_state_space(sc.arm)
    w = np.linalg.eigvals(closed_loop_matrix(A, B, 15.0, 30.0))
    assert w.size == 6 and np.max(_rel_match(w, [complex(a, b) for a, b in ref["closed_loop_eigenvalues"]])) < 0.01, w
    # the clamped-mass variant does not: its zeros are 3-4% off and its fast root is ~4x the thesis's
    cm = load_scenario(ROOT / "scenarios" / "ch3_ex1_clamped_mass.toml")
    assert np.max(_rel_match(transmission_zeros(cm.arm), [complex(a, b) for a, b in ref["zeros"]])) > 0.02


def test_ch3_ex2_fast_root_and_zeros_on_the_slewing_family():
    """ch3 Ex2 (Rayleigh damping): the fast closed-loop root is the thesis's -769.4 within 0.1%; the
    four zeros are the thesis's times one common factor (ratios within 0.2% of each other), that factor
    within 1.5% of 1 (a uniform scaling, as from a slightly different EI/rho, not a shape effect)."""
    sc = load_scenario(ROOT / "scenarios" / "ch3_ex2.toml")
    A, B, _ = linear_state_space(Arm(sc.arm.links, 0.0, sc.arm.hub_inertia, "linear"))
    w = np.linalg.eigvals(closed_loop_matrix(A, B, 15.0, 30.0))
    assert abs(np.min(w.real) / -769.4 - 1) < 1e-3, w
    z = transmission_zeros(sc.arm)
    ref = [complex(a, b) for a, b in sc.raw["reference"]["zeros"]]
    ratios = np.array([abs(min(z, key=lambda v: abs(v - r))) / abs(r) for r in ref])
    assert np.ptp(ratios) < 2e-3 and np.all(np.abs(ratios - 1) < 0.015), ratios


def _controller(name, kind, **spec_changes):
    from flexlink.runtime.scenario.controllers import parse_controller_input
    from flexlink.runtime.control.imc import controller_metrics, run_controller
    from flexlink.runtime.model.numeric import NumericModel
    sc = load_scenario(ROOT / "scenarios" / f"{name}.toml")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        spec = parse_controller_input(sc.input, sc.arm)
    spec.kind = kind
    for k, v in spec_changes.items():
        setattr(spec, k, v)
    r = run_controller(sc.arm, spec, sc.simulation, sc.arm.topology().name, "c",
                       say=lambda m: None)
    nm = NumericModel(sc.arm)
    ee, _ = nm.end_effector(r.q, r.qd)
    return sc, controller_metrics(r, sc.arm, ee)


@pytest.mark.parametrize("name", ["ch4_ex1", "ch4_ex2"])
def test_ch4_table_4_1_with_the_thesis_pole_sets(name):
    """Slewing modes + the thesis's fast and observer poles: IMC within 15%, RLC within 5% of Table
    4-1 (the thesis prints 2-3 digits; the IMC error is O(eps^3) and sensitive to the integrator and to
    the manifold's higher terms, the RLC error is the link's quasi-static deflection)."""
    for kind, tol in (("imc", 0.15), ("rlc", 0.05)):
        sc, m = _controller(name, kind)
        th = sc.raw["reference"][f"max_abs_error_{kind}"]
        assert abs(m["max_abs_error"][0] / th - 1) < tol, (kind, m["max_abs_error"], th)


def test_modal_observer_places_each_pole_pair_on_its_mode(rng):
    from flexlink.runtime.control.imc import modal_observer_gain
    for nL in (1, 2, 3):
        X = rng.normal(size=(nL, nL))
        Msym, Ksym = X @ X.T + nL * np.eye(nL), np.diag(rng.uniform(1, 10, nL))
        Abar = np.linalg.inv(Msym) @ Ksym
        poles = np.concatenate([[-0.2 * (k + 1) + 2j * (k + 1), -0.2 * (k + 1) - 2j * (k + 1)] for k in range(nL)])
        Ko = modal_observer_gain(Abar, poles)
        Az = np.block([[np.zeros((nL, nL)), np.eye(nL)], [-Abar, np.zeros((nL, nL))]])
        Cz = np.hstack([np.eye(nL), np.zeros((nL, nL))])
        got = np.linalg.eigvals(Az - Ko @ Cz)
        assert np.max(_rel_match(got, poles)) < 1e-9
    # ... and each pair on ITS mode, the slower pair on the slower mode: with uncoupled modes the
    # error dynamics of mode k are s^2 + l1_k s + (w_k^2 + l2_k), so l1_k = -(a_k + b_k)
    Ko = modal_observer_gain(np.diag([1.0, 9.0]), [-0.4 + 4j, -0.4 - 4j, -0.2 + 2j, -0.2 - 2j])
    assert np.allclose(np.diag(Ko[:2]), [0.4, 0.8]) and np.allclose(np.diag(Ko[2:]), [0.04 + 4 - 1, 0.16 + 16 - 9])


@pytest.mark.slow
def test_ch5_with_the_thesis_poles_within_a_factor_2_of_table_5_1():
    """ch5 on slewing modes with the thesis's poles and the per-mode observer: IMC and RLC max errors
    within a factor 2 of Table 5-1 (the thesis does not state its observer placement; the errors
    change about 2-3x with that choice)."""
    for kind in ("imc", "rlc"):
        sc, m = _controller("ch5", kind)
        ratio = np.array(m["max_abs_error"]) / sc.raw["reference"][kind]
        assert np.all((ratio > 0.5) & (ratio < 2.0)), (kind, ratio)


def test_bad_observer_placement_names_the_field():
    raw = load_scenario(ROOT / "scenarios" / "ch4_ex1.toml").raw
    raw["input"]["fast"]["observer_placement"] = "magic"
    sc = parse_scenario(raw)
    from flexlink.runtime.scenario.controllers import parse_controller_input
    with pytest.raises(ScenarioError, match="input.fast.observer_placement"):
        parse_controller_input(sc.input, sc.arm)


def _ch6_check(tf):
    """Table 6-2 with the true LQR (Q = I, R = 100 I), slewing modes with each link's own tip body:
    RLC max errors within 15%, IMC within 50% (the IMC's errors are O(eps^3) with eps = 0.11 here, so
    the manifold's neglected terms and the unstated details of the thesis's loop weigh much more in
    them than in the RLC's, which are the links' quasi-static deflections)."""
    for kind, tol in (("rlc", 0.15), ("imc", 0.50)):
        sc, m = _controller(f"ch6_tf{tf}", kind)
        ratio = np.array(m["max_abs_error"]) / sc.raw["reference"][kind][:2]
        assert np.all(np.abs(ratio - 1) < tol), (tf, kind, ratio)


def test_ch6_table_6_2_t_f_6():
    _ch6_check(6)


@pytest.mark.slow
@pytest.mark.parametrize("tf", [3, 4, 5])
def test_ch6_table_6_2_other_t_f(tf):
    _ch6_check(tf)
