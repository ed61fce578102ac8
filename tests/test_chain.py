"""SFLMB + natural orthogonal complement against the brute-force whole-chain Lagrangian."""
import numpy as np
import pytest
import sympy as sp

from flexlink.codegen.trig import is_zero
from conftest import brute, chain


def _no_damping(expr, model):
    return expr.subs({s: 0 for ls in model.links for s in (ls.cj, ls.beta)})


def test_symbolic_equality_r2_n11():
    m, b = chain((1, 1)), brute((1, 1))
    assert is_zero(m.M_D - b.M_D)
    assert is_zero(_no_damping(m.F_D, m) - b.F_D)
    assert is_zero(m.K_D - b.K_D)
    assert is_zero(m.B_D - b.B_D)


def test_brute_force_catches_a_tip_kinematics_bug(monkeypatch):
    """The oracle has its own kinematics: a plausible bug in the chain's tip offsets (the tip
    deflection entering with the wrong sign) is caught against the brute-force model."""
    import flexlink.codegen.chain as chain_mod
    from flexlink.codegen.chain import Topology, chain_model
    right = chain_mod.tip_offsets

    def wrong(ls, th, lam):
        return right(ls, th, [-x for x in lam])

    monkeypatch.setattr(chain_mod, "tip_offsets", wrong)
    m, b = chain_model(Topology((1, 1), True)), brute((1, 1))
    assert not is_zero(m.M_D - b.M_D)


def test_complement_annihilated_by_constraint_jacobian():
    """A_J T = 0: the constraints (2-42), differentiated, vanish along every column of T."""
    m = chain((2, 1))
    ls1, ls2 = m.links
    # constraint: [X0_2, Y0_2] - R(th_1) [L_1, phiL . lam_1] = 0 in the dependent coordinates Z
    Z = [c for blk in m.blocks for c in blk.q]
    from flexlink.codegen.chain import tip_offsets
    g = sp.Matrix([ls2.X0, ls2.Y0]) - tip_offsets(ls1, ls1.th, ls1.lam)
    g = g.col_join(sp.Matrix([ls1.X0, ls1.Y0]))  # the fixed base
    AJ = g.jacobian(Z)
    prod = AJ * m.T
    assert is_zero(prod)


def _lamb(expr_list, args):
    return [sp.lambdify(args, e, "numpy", cse=True) for e in expr_list]


@pytest.mark.parametrize("modes", [(2, 2), (2, 1, 0), (0, 3)])
def test_numeric_equality_random_states(modes, rng):
    m, b = chain(modes), brute(modes)
    args = [*m.ZD, *m.ZDd, *m.params]
    fm = _lamb([m.M_D, _no_damping(m.F_D, m), m.K_D], args)
    fb = _lamb([b.M_D, b.F_D, b.K_D], args)
    worst = 0.0
    for _ in range(50):
        z = rng.normal(size=2 * len(m.ZD))
        p = rng.uniform(0.1, 2.0, size=len(m.params))
        for f1, f2 in zip(fm, fb):
            x1, x2 = np.asarray(f1(*z, *p), float), np.asarray(f2(*z, *p), float)
            assert np.all(np.isfinite(x1)) and np.all(np.isfinite(x2))  # max() below skips a NaN
            err = np.abs(x1 - x2).max() / max(np.abs(x2).max(), 1e-300)
            worst = max(worst, err)
    assert worst < 1e-10, worst


def test_input_matrix_is_identity_in_relative_coordinates():
    for modes in [(2, 2), (2, 1, 0), (0, 3), (3,)]:
        m = chain(modes)
        r = len(modes)
        expected = sp.eye(r).col_join(sp.zeros(len(m.q) - r, r))
        assert m.B == expected
        # and K = blockdiag(0, K_LL)
        assert m.K[:r, :] == sp.zeros(r, len(m.q))
