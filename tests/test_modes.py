"""Mode shapes, root finding, modal integrals, natural frequencies."""
import numpy as np
import pytest

from flexlink.runtime.model.arm import Arm, Link
from flexlink.runtime.model.modes import (beam_fe_frequencies, characteristic_determinant, clamped_free_modes,
                           clamped_mass_modes, modal_integrals, user_modes)

EPS = np.finfo(float).eps


def test_clamped_free_roots():
    s = clamped_free_modes(1.0, 1.0, 1.0, 5)
    assert np.allclose(s.betas[:3], [1.87510, 4.69409, 7.85476], atol=5e-6)
    # and the classic equation 1 + cos cosh = 0 holds at full precision
    bl = s.betas
    assert np.allclose(1 + np.cos(bl) * np.cosh(bl), 0, atol=1e-9 * np.cosh(bl).max())


@pytest.mark.parametrize("mt,jt", [(0.0, 0.0), (2.0, 0.01), (7.0, 4.8e-2), (100.0, 0.0), (0.0, 1.0)])
def test_clamped_mass_boundary_conditions_and_fe(mt, jt):
    L, rho, EI, n = 0.7, 0.9, 12.0, 5
    s = clamped_mass_modes(L, rho, EI, n, mt, jt)
    b = s.betas
    x = np.array([0.0, L])
    phi, d1, d2, d3 = (s(x, k) for k in range(4))
    # phi(0) = phi'(0) = 0 exactly; evaluated, ~30 roundings (sigma, 1 - sigma, the scaled exponentials,
    # the four-term sum) of terms of size <= 2, times the normalisation 1 / raw(L), which the shape's
    # amplitude max|phi| bounds (2267 for the 100 kg tip): 64 eps max|phi| beta^k (measured: 5.5 and 2.9)
    amp = np.abs(s(np.linspace(0.0, L, 401), 0)).max(axis=1)
    assert np.all(np.abs(phi[:, 0]) <= 64 * EPS * amp) and np.all(np.abs(d1[:, 0]) <= 64 * EPS * amp * b)
    assert np.allclose(phi[:, 1], 1.0)
    scale = np.abs(d3).max()
    assert np.allclose(EI * d2[:, 1], jt * EI * b**4 / rho * d1[:, 1], atol=1e-8 * EI * scale)
    assert np.allclose(EI * d3[:, 1], -mt * EI * b**4 / rho * phi[:, 1], atol=1e-8 * EI * scale)
    # no skipped root: the analytic frequencies equal an independent FE model's, in order
    fe = beam_fe_frequencies(L, rho, EI, mt, jt, n_elements=120, count=n)
    assert np.allclose(b**2 * np.sqrt(EI / rho), fe, rtol=1e-5)


def test_characteristic_determinant_changes_sign_at_each_root():
    s = clamped_mass_modes(0.5, 0.78, 166.7, 4, 2.0, 0.01)
    bl = s.betas * 0.5
    f = lambda y: characteristic_determinant(y, 0.78, 0.5, 2.0, 0.01)
    assert np.all(np.sign(f(bl - 1e-6)) != np.sign(f(bl + 1e-6)))


def test_modal_integrals_accurate_to_1e_10():
    s = clamped_mass_modes(0.5, 0.78, 166.7, 4, 2.0, 0.01)
    a = modal_integrals(s, 0.78, 166.7)
    b = modal_integrals(s, 0.78, 166.7, panels=64, order=32)
    for name in ("a", "b", "Phi", "K"):
        x, y = getattr(a, name), getattr(b, name)
        assert np.abs(x - y).max() <= 1e-10 * np.abs(y).max(), name
    # orthogonality of eigenfunctions with the tip body (mass and inertia) in the inner product
    Mll = a.Phi + 2.0 * np.outer(a.phiL, a.phiL) + 0.01 * np.outer(a.dphiL, a.dphiL)
    off = Mll - np.diag(np.diag(Mll))
    assert np.abs(off).max() < 1e-9 * np.abs(Mll).max()
    assert np.abs(a.K - np.diag(np.diag(a.K))).max() < 1e-9 * np.abs(a.K).max()
    # K_jj / M_jj = omega_j^2
    assert np.allclose(np.diag(a.K) / np.diag(Mll), s.betas**4 * 166.7 / 0.78, rtol=1e-10)


def test_user_polynomial_shapes():
    s = user_modes(0.8, ["(x/L)**2", "(x/L)**3"])
    mi = modal_integrals(s, 1.5, 3.0)
    L = 0.8
    assert np.allclose(mi.a, [1.5 * L / 3, 1.5 * L / 4])
    assert np.allclose(mi.K[0, 0], 3.0 * 4 / L**3)
    assert np.allclose(mi.dphiL, [2 / L, 3 / L])
    with pytest.raises(ValueError, match="not clamped"):
        user_modes(1.0, ["x/L"])


def test_distal_tip_load():
    links = [Link(0.5, 0.2, 1.0, 1, tip_mass=1.0, mode_tip_load="distal"),
             Link(0.5, 0.2, 1.0, 1, tip_mass=0.1, tip_inertia=5e-4, hub_inertia=0.1)]
    arm = Arm(links, hub_inertia=0.1)
    m, J = arm.boundary_tip_load(0)
    assert np.isclose(m, 1.0 + 0.1 + 0.1)
    assert np.isclose(J, 0.1 + 0.2 * 0.5**3 / 3 + 0.1 * 0.25 + 5e-4)
    assert arm.boundary_tip_load(1) == (0.1, 5e-4)
    own = Arm([Link(0.5, 0.2, 1.0, 1, tip_mass=1.0), links[1]], hub_inertia=0.1)
    assert arm.shapes(0).betas[0] < own.shapes(0).betas[0]


def test_appendix_2_vi_free_hub_frequencies():
    """Link 2 of the ch2 arm on a free hub: assumed modes vs a converged FE reference (5 modes)."""
    from flexlink.runtime.model.analysis import frequencies
    ref = beam_fe_frequencies(0.5, 0.78, 166.7, 2.0, 0.01, n_elements=200, count=5, hub_inertia=1.2e-4)
    arm = Arm([Link(0.5, 0.78, 166.7, 8, tip_mass=2.0, tip_inertia=0.01)], hub_inertia=1.2e-4)
    got = 2 * np.pi * np.array(frequencies(arm)["free_hz"][:5])
    assert np.allclose(got, ref, rtol=2e-3)
    # with only two modes the second frequency is already off by more (Ritz upper bounds)
    arm2 = Arm([Link(0.5, 0.78, 166.7, 2, tip_mass=2.0, tip_inertia=0.01)], hub_inertia=1.2e-4)
    got2 = 2 * np.pi * np.array(frequencies(arm2)["free_hz"])
    assert np.all(got2 >= ref[:2] * (1 - 1e-9))


def test_clamped_mass_roots_are_kept_per_geometry_not_per_EI(monkeypatch):
    """The clamped-mass roots and their FE check hold no EI: arms that differ only in EI (a sweep's or
    identify's) find them once, and they are the numbers a fresh computation gives, bit for bit; the
    check still refuses at any EI what it refuses at one (its frequencies scale as sqrt(EI))."""
    from flexlink.runtime.model import mode_families as mf

    monkeypatch.setattr(mf, "_ROOTS_CACHE", {})
    calls = []
    real = mf._find_roots
    monkeypatch.setattr(mf, "_find_roots", lambda *a, **k: calls.append(1) or real(*a, **k))
    first = mf.clamped_mass_modes(0.5, 0.78, 166.7, 3, 2.0, 0.01)
    for EI in (100.0, 200.0, 3.3e3):
        again = mf.clamped_mass_modes(0.5, 0.78, EI, 3, 2.0, 0.01)
        assert np.array_equal(again.betas, first.betas)
    assert len(calls) == 1
    monkeypatch.setattr(mf, "_ROOTS_CACHE", {})
    fresh = mf.clamped_mass_modes(0.5, 0.78, 3.3e3, 3, 2.0, 0.01)
    assert np.array_equal(fresh.betas, first.betas) and len(calls) == 2
    # the check's verdict at other EIs equals a direct FE evaluation's at that EI
    for EI in (1e-2, 166.7, 1e6):
        fe, _ = mf._clamped_fe_frequencies(0.5, 0.78, EI, 2.0, 0.01, n_elements=40, count=3)
        analytic = first.betas**2 * np.sqrt(EI / 0.78)
        assert np.allclose(analytic, fe, rtol=1e-3)
