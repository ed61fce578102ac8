"""Geometric stiffening (foreshortening u_c = -1/2 int (w')^2) and prescribed joint motion."""
import functools

import numpy as np
import pytest
import sympy as sp

from codegen.evaluate import lambdify_model
from conftest import random_arm
from runtime.arm import Arm, Link, parameter_names
from runtime.numeric import NumericModel


@functools.lru_cache(maxsize=None)
def gs_chain(modes, stiff, gravity=True):
    from codegen.chain import Topology, chain_model
    return chain_model(Topology(tuple(modes), gravity, tuple(stiff)))


@functools.lru_cache(maxsize=None)
def gs_brute(modes, stiff, gravity=True):
    from codegen.brute_force import brute_force_chain
    from codegen.chain import Topology
    return brute_force_chain(Topology(tuple(modes), gravity, tuple(stiff)))


def gs_arm(rng, modes, stiff, **kw):
    arm = random_arm(rng, modes, damping=True, **kw)
    return Arm([Link(**{**lk.__dict__, "geometric_stiffening": g}) for lk, g in zip(arm.links, stiff)],
               arm.gravity, arm.hub_inertia)


CASES = [((2,), (True,)), ((2, 2), (True, True)), ((2, 1), (False, True)), ((1, 2), (True, False))]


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
        p = arm.parameter_vector()
        q, qd = rng.normal(size=(3, arm.nq)), rng.normal(size=(3, arm.nq))
        M, F = nm.terms(q, qd)
        for k in range(3):
            Ms = f["M"](q[k], qd[k], p)
            Fs = f["F"](q[k], qd[k], p).ravel()
            worst = max(worst, np.abs(M[k] - Ms).max() / np.abs(Ms).max(),
                        np.abs(F[k] - Fs).max() / np.abs(Fs).max())
    assert worst < 1e-10, worst


@pytest.mark.parametrize("modes,stiff", CASES[:3])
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
        x = [*rng.normal(size=2 * len(m.ZD)), *arm.parameter_vector()]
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
