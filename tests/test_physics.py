"""Physical properties of the model: SPD mass matrix, skew symmetry, energy, rigid limit, linearization."""
import numpy as np
import pytest
import sympy as sp

from conftest import chain, random_arm
from flexlink.runtime.model.analysis import linear_state_space
from flexlink.runtime.model.arm import Arm, Link
from flexlink.runtime.model.numeric import NumericModel
from flexlink.runtime.sim.simulate import rigid_inverse_dynamics_torque, run_open_loop


@pytest.mark.parametrize("modes", [(2, 2), (2, 1, 0), (0, 3), (1, 1, 1, 1)])
def test_mass_matrix_symmetric_positive_definite(modes, rng):
    arm = random_arm(rng, modes)
    nm = NumericModel(arm)
    q = rng.normal(size=(200, arm.nq)) * np.r_[np.full(arm.r, 3.0), np.full(arm.nq - arm.r, 0.05)]
    M = nm.mass_matrix(q)
    assert np.abs(M - np.swapaxes(M, 1, 2)).max() < 1e-13 * np.abs(M).max()
    assert np.linalg.eigvalsh(M).min() > 0


@pytest.mark.parametrize("modes", [(1, 1), (2, 1, 0)])
def test_mdot_minus_2c_is_skew(modes, rng):
    m = chain(modes, True)
    C = m.C_D()
    Mdot = sum((m.M_D.diff(z) * zd for z, zd in zip(m.ZD, m.ZDd)), sp.zeros(*m.M_D.shape))
    args = [*m.ZD, *m.ZDd, *m.params]
    f = sp.lambdify(args, [Mdot - 2 * C, C * sp.Matrix(m.ZDd)], "numpy", cse=True)
    # C Z_D' is the velocity part of F (gravity and damping off)
    sub = {s: 0 for ls in m.links for s in (ls.cj, ls.beta)}
    sub[sp.Symbol("g", real=True)] = 0
    fF = sp.lambdify(args, m.F_D.subs(sub), "numpy", cse=True)
    for _ in range(20):
        z = rng.normal(size=2 * len(m.ZD))
        p = rng.uniform(0.1, 2.0, size=len(m.params))
        S, Cv = (np.asarray(x, float) for x in f(*z, *p))
        assert np.abs(S + S.T).max() < 1e-12 * max(1.0, np.abs(S).max())
        assert np.allclose(Cv.ravel(), np.asarray(fF(*z, *p[:-1], 0.0), float).ravel(), rtol=1e-12, atol=1e-12)


def _soft_arm(modes, gravity):
    links = [Link(0.5, 0.2, 1.0, n, tip_mass=0.5, tip_inertia=1e-3, hub_inertia=0.02) for n in modes]
    links[-1].tip_mass = 0.1
    return Arm(links, gravity=gravity, hub_inertia=0.1)


@pytest.mark.parametrize("modes,gravity", [((1, 1), 0.0), ((2, 1, 0), 9.81)])
def test_energy_conserved_without_torque_or_damping(modes, gravity, rng):
    arm = _soft_arm(modes, gravity)
    nm = NumericModel(arm)
    q0 = np.r_[rng.normal(size=arm.r), 0.01 * rng.normal(size=arm.nq - arm.r)]
    qd0 = np.r_[rng.normal(size=arm.r), 0.1 * rng.normal(size=arm.nq - arm.r)]
    zero = lambda t: np.zeros((np.size(t), arm.r))
    res = run_open_loop(nm, zero, 2.0, q0, qd0, method="adaptive", rtol=1e-12, atol=1e-13, output_dt=0.01)
    E = res.energy
    scale = np.abs(E).max()
    assert np.abs(E - E[0]).max() / scale < 1e-8
    # non-vacuous: the motion did exchange kinetic and potential/strain energy
    T = 0.5 * np.einsum("ni,nij,nj->n", res.qd, nm.mass_matrix(res.q), res.qd)
    assert T.max() - T.min() > 1e-3 * scale


def test_stiff_arm_follows_the_rigid_arm():
    arm = _soft_arm((1, 1), 0.0).with_links(EI=1e6)
    nm = NumericModel(arm)
    final, T = np.array([0.8, -0.6]), 0.6
    tau, path = rigid_inverse_dynamics_torque(arm, [0, 0], final, T, 5)
    res = run_open_loop(nm, tau, T, method="rk4", dt=1e-4, output_dt=1e-3)
    rigid = path(res.t)
    assert np.abs(res.q[:, :2] - rigid).max() < 1e-4
    assert np.abs(nm.chord_angles(res.q) - rigid).max() < 1e-4
    # the same torques on the soft arm (EI = 1) do NOT follow: the check has teeth
    soft = NumericModel(_soft_arm((1, 1), 0.0))
    res_soft = run_open_loop(soft, tau, T, method="rk4", dt=1e-3, output_dt=1e-3)
    assert np.abs(res_soft.q[:, :2] - path(res_soft.t)).max() > 1e-2


@pytest.mark.parametrize("n", [1, 2, 3])
def test_linear_single_link_is_the_linearization(n, rng):
    arm = Arm([Link(1.0, 2.0, 45.0, n, tip_mass=4.0, tip_inertia=4.8e-2, joint_damping=0.3,
                    damping_ratio=0.02)], hub_inertia=1.8e-3)
    nm = NumericModel(arm)
    nq = arm.nq
    x0 = np.zeros(2 * nq)
    x0[0] = rng.normal()  # any hub angle: the horizontal link is rotation invariant

    def f(x, u=0.0):
        return np.r_[x[nq:], nm.forward_dynamics(x[:nq], x[nq:], [u])[0]]

    h = 1e-6
    J = np.stack([(f(x0 + h * e) - f(x0 - h * e)) / (2 * h) for e in np.eye(2 * nq)], axis=1)
    Bn = (f(x0, h) - f(x0, -h)) / (2 * h)
    A, B, C = linear_state_space(arm)
    assert np.allclose(J, A, rtol=1e-6, atol=1e-6 * np.abs(A).max())
    assert np.allclose(Bn, B[:, 0], rtol=1e-6, atol=1e-9)
    # and away from rest the nonlinear model differs (theta'^2 Phi lam terms)
    x1 = x0.copy()
    x1[nq] = 3.0
    x1[1] = 0.05
    lin = Arm(arm.links, 0.0, arm.hub_inertia, "linear")
    assert not np.allclose(f(x1), A @ x1, rtol=1e-3)
    assert np.allclose(NumericModel(lin).forward_dynamics(x1[:nq], x1[nq:], [0.0])[0], (A @ x1)[nq:])


def test_outputs_consistent(rng):
    """End-effector velocity is the time derivative of its position; tips chain; shadow is rigid FK."""
    arm = random_arm(rng, (2, 1, 0))
    nm = NumericModel(arm)
    q, qd = rng.normal(size=arm.nq) * 0.3, rng.normal(size=arm.nq)
    h = 1e-6
    pp, _ = nm.end_effector(q + h * qd, qd)
    pm, _ = nm.end_effector(q - h * qd, qd)
    pos, vel = nm.end_effector(q, qd)
    assert np.allclose(vel[0], (pp - pm)[0] / (2 * h), rtol=1e-7, atol=1e-9)
    assert np.allclose(nm.tips(q)[0, -1], pos[0])
    rigid = q.copy()
    rigid[arm.r:] = 0.0
    assert np.allclose(nm.shadow(q)[0], nm.end_effector(rigid, qd)[0][0])
    assert np.allclose(nm.chord_angles(rigid)[0], rigid[:arm.r])


def test_tip_velocities_are_the_time_derivative_of_the_tips(rng):
    """Numeric tip velocities against a central difference of the tip positions along (q, qd)."""
    from conftest import random_arm
    from flexlink.runtime.model.numeric import NumericModel
    arm = random_arm(rng, (2, 1, 0), gravity=0.0)
    nm = NumericModel(arm)
    q, qd = rng.normal(size=arm.nq) * 0.3, rng.normal(size=arm.nq)
    h = 1e-6
    fd = (nm.tips(q + h * qd) - nm.tips(q - h * qd)) / (2 * h)
    assert np.allclose(nm.tip_velocities(q, qd), fd, rtol=1e-7, atol=1e-8)
    assert np.allclose(nm.tip_velocities(q, qd)[0, -1], nm.end_effector(q, qd)[1][0], rtol=1e-13, atol=1e-14)
