"""The recursive forward dynamics (the articulated-body recursion, docs/recursive.md) against the dense
paths: the numpy recursion (runtime/model/recursive.py) and the C one (assembly "recursive",
templates/c/aba_chain.c) against the numeric path's M q'' = b solve, the symbolic full-chain model and
the scalable path.

Tolerances, from the arithmetic: the recursion and a dense solve compute the same q'' in a different
order, so they differ by rounding grown by the conditioning of M.

* Backward error (independent of the conditioning): the recursion's q'' must satisfy the reference's
  M q'' = b to ``16 nq eps (|M| |q''| + |b|)`` in the max-norm: a block factorization of a symmetric
  positive definite matrix without pivoting is backward stable with an error of a few nq eps, and the
  reference's own M and b differ from the kernels' by ~nq eps more (16 leaves a factor of ~4).
* Forward difference: ``test_scalable._solve_bound`` per state, 8 nq^1.5 eps cond_2(M) (two backward-
  stable solves of inputs that agree to rounding), and 1e-12 relative where that is smaller: for the
  well-conditioned arms (cond(M) < 1e3) the flat figure is the brief's agreement requirement.

A wrong term (a sign, a missing link's pin force, the torque on the wrong link) moves q'' by O(1)
relative and fails both by many orders of magnitude.
"""

from dataclasses import replace

import numpy as np
import pytest

from conftest import random_arm

EPS = np.finfo(float).eps
TOL = 1e-12


def _solve_bound(M):
    nq = M.shape[-1]
    return 8 * nq * np.sqrt(nq) * EPS * np.linalg.cond(M)


def _arm(rng, modes, gravity, stiffening):
    arm = random_arm(rng, modes, gravity=9.81 if gravity else 0.0, damping=True)
    if stiffening:
        from flexlink.runtime.model.arm import Arm

        arm = Arm([replace(lk, geometric_stiffening=lk.modes > 0) for lk in arm.links], gravity=arm.gravity,
                  hub_inertia=arm.hub_inertia)
    return arm


def _states(rng, arm, n, stiffening):
    q = rng.normal(size=(n, arm.nq))
    # modal amplitudes in m; the truncated stiffened M is definite only near 0 (test_scalable's scale)
    q[:, arm.r:] *= 1e-4 if stiffening else 1e-2
    return q, rng.normal(size=(n, arm.nq)), rng.normal(size=(n, arm.r))


def _check(got, M, b):
    """Per state: the backward error of ``got`` in ``M got = b`` and the forward difference from the
    dense solve; returns the largest relative forward difference (for the messages)."""
    nq = M.shape[-1]
    want = np.linalg.solve(M, b[..., None])[..., 0]
    res = np.abs(np.einsum("nij,nj->ni", M, got) - b).max(axis=1)
    scale = np.abs(M).sum(axis=2).max(axis=1) * np.abs(got).max(axis=1) + np.abs(b).max(axis=1)
    assert np.all(res <= 16 * nq * EPS * scale), (res / scale).max()
    rel = np.abs(got - want).max(axis=1) / np.abs(want).max(axis=1)
    assert np.all(rel <= np.maximum(TOL, _solve_bound(M))), rel.max()
    return rel.max()


TOPOLOGIES = [(0,), (3,), (1, 2), (3, 3), (2, 1, 0), (0, 1, 2, 3), (3, 0, 3, 1)]


@pytest.mark.parametrize("stiffening", [False, True], ids=["linear", "gs"])
@pytest.mark.parametrize("gravity", [False, True], ids=["g0", "g"])
@pytest.mark.parametrize("modes", TOPOLOGIES, ids=lambda m: "n" + "-".join(map(str, m)))
def test_numpy_recursion_equals_the_dense_solve(modes, gravity, stiffening, rng):
    """r = 1..4, 0..3 modes per link, gravity on/off, geometric stiffening, hubs, tip bodies, joint and
    modal damping: the numpy recursion against the numeric path's M q'' = B u - F - K q."""
    from flexlink.runtime.model.numeric import NumericModel
    from flexlink.runtime.model.recursive import recursive_forward_dynamics

    arm = _arm(rng, modes, gravity, stiffening)
    nm = NumericModel(arm)
    assert nm.damped
    q, qd, tau = _states(rng, arm, 40, stiffening)
    M, F = nm.terms(q, qd)
    b = tau @ nm.B.T - F - q @ nm.Kq.T
    _check(recursive_forward_dynamics(nm, q, qd, tau), M, b)


def test_numpy_recursion_fails_exactly_where_the_mass_matrix_is_indefinite(rng):
    """Stiffened links at large modal amplitudes: the truncated M loses definiteness; the recursion's
    blocks N_xx are Schur complements of M, so it stops at exactly those states."""
    from flexlink.runtime.model.numeric import ModelRangeError, NumericModel
    from flexlink.runtime.model.recursive import recursive_forward_dynamics

    arm = _arm(rng, (2, 3), True, True)
    nm = NumericModel(arm)
    q, qd, tau = _states(rng, arm, 60, True)
    q[:, arm.r:] *= 10  # 1 mm: about half the states leave the definite range
    definite = np.all(np.linalg.eigvalsh(nm.mass_matrix(q)) > 0, axis=1)
    assert 0 < definite.sum() < len(q)
    for k in range(len(q)):
        if definite[k]:
            recursive_forward_dynamics(nm, q[k], qd[k], tau[k])
        else:
            with pytest.raises(ModelRangeError):
                recursive_forward_dynamics(nm, q[k], qd[k], tau[k])


def _dense_rhs(lib, q, qd, u, p):
    """M and b = B u - F - K q of a compiled library (the symbolic or scalable path's own functions)."""
    n, nq, r = q.shape[0], lib.nq, lib.r

    def batch(fn, size):
        out = np.empty((n, size))
        lib.fn(f"{fn}_batch")(n, lib.ptr(q), lib.ptr(qd), lib.ptr(p), 0, lib.ptr(out))
        return out

    M = batch("mass_matrix", nq * nq).reshape(n, nq, nq)
    K = batch("stiffness", nq * nq).reshape(n, nq, nq)
    B = batch("input_matrix", nq * r).reshape(n, nq, r)
    b = np.einsum("nij,nj->ni", B, u) - batch("bias", nq) - np.einsum("nij,nj->ni", K, q)
    return M, b


def _fd(lib, q, qd, u, p):
    out = np.empty_like(q)
    failed = lib.fn("forward_dynamics_batch")(q.shape[0], lib.ptr(q), lib.ptr(qd), lib.ptr(u), lib.ptr(p), 0,
                                              lib.ptr(out))
    assert failed == 0
    return out


@pytest.mark.slow
@pytest.mark.parametrize("name", ["r1_n3_gs", "r2_n0-2", "r2_n1-1", "r2_n2-2", "r2_n1-2_g_gs"])
def test_c_recursion_equals_the_symbolic_path(name, rng):
    """The C recursion (assembly "recursive") against the symbolic full-chain model's M and b, and
    against the scalable path's dense solve; r2_n1-2_g_gs is derived on first use (seconds)."""
    from flexlink.runtime.backends.compiled import load_library
    from flexlink.runtime.model.parameters import parameter_vector

    rec, sym, noc = (load_library(name, assembly=a) for a in ("recursive", "symbolic", "noc"))
    assert (rec.assembly, rec.np, rec.nq) == ("recursive", sym.np, sym.nq)
    topo = rec.topology
    arm = _arm(rng, topo.modes, topo.gravity, any(topo.stiffening))
    p = np.ascontiguousarray(parameter_vector(arm))
    q, qd, u = (np.ascontiguousarray(a) for a in _states(rng, arm, 40, any(topo.stiffening)))
    got = _fd(rec, q, qd, u, p)
    _check(got, *_dense_rhs(sym, q, qd, u, p))
    dense = _fd(noc, q, qd, u, p)
    _check(got, *_dense_rhs(noc, q, qd, u, p))
    # the same library family, a different computation: the recursion really replaces the dense solve
    # (equal in every bit only if both ran the same arithmetic)
    assert not np.array_equal(got, dense)


@pytest.mark.slow
@pytest.mark.parametrize("modes, gravity, stiffening", [((3, 0, 2), True, False), ((0, 1, 2, 3), True, True),
                                                        ((2,) * 10, False, False)])
def test_c_recursion_equals_the_numeric_path_many_links(modes, gravity, stiffening, rng):
    """Three, four and ten links (with rotors, tip bodies, joint and modal damping): the C recursion
    against the numeric path's dense solve, and its state derivative (the one-state call)."""
    from flexlink.runtime.backends.compiled import CompiledModel
    from flexlink.runtime.model.numeric import NumericModel

    arm = _arm(rng, modes, gravity, stiffening)
    cm, nm = CompiledModel(arm, assembly="recursive"), NumericModel(arm)
    assert cm.assembly == "recursive"
    q, qd, tau = _states(rng, arm, 30, stiffening)
    M, F = nm.terms(q, qd)
    b = tau @ nm.B.T - F - q @ nm.Kq.T
    got = cm.forward_dynamics(q, qd, tau)
    _check(got, M, b)
    xdot = cm.state_derivative(np.concatenate([q[0], qd[0]]), tau[0])
    assert np.array_equal(xdot[arm.nq:], got[0]) and np.array_equal(xdot[:arm.nq], qd[0])


@pytest.mark.slow
def test_c_loop_runs_on_the_recursion(rng):
    """The simulation loop of a recursive-path model (RK4, three links, gravity, damping, a bang-bang
    input) follows the scalable path's trajectory to rounding."""
    from flexlink.runtime.backends.compiled import CompiledModel, SimulationError

    arm = random_arm(rng, (2, 2, 2), gravity=9.81, damping=True)
    rec, noc = CompiledModel(arm, assembly="recursive"), CompiledModel(arm, assembly="noc")
    spec = {"type": "bang_bang", "amplitude": [0.3, 0.2, 0.1], "switch": [0.05] * 3, "stop": [0.1] * 3}
    t = np.linspace(0.0, 0.1, 11)
    xs = [cm.simulate(spec, 0.1, t, method="rk4", dt=1e-4)[0] for cm in (rec, noc)]
    # RK4 at the same step on right-hand sides that differ by rounding (cond(M) eps ~ 1e-12 here):
    # the trajectories differ by that, carried over 1000 steps of a stable, damped arm
    assert np.abs(xs[0] - xs[1]).max() < 1e-9 * max(1.0, np.abs(xs[1]).max())
    assert not np.array_equal(xs[0], xs[1])


@pytest.mark.slow
def test_c_recursion_fails_exactly_where_the_mass_matrix_is_indefinite(rng):
    """Stiffened links at large modal amplitudes (as the numpy test): the C recursion reports the
    states whose M is not positive definite (status 2, the dense Cholesky's), and only those."""
    from flexlink.runtime.backends.compiled import load_library
    from flexlink.runtime.model.parameters import parameter_vector

    rec, sym = load_library("r2_n1-2_g_gs", assembly="recursive"), load_library("r2_n1-2_g_gs", assembly="symbolic")
    arm = _arm(rng, (1, 2), True, True)
    p = np.ascontiguousarray(parameter_vector(arm))
    q, qd, u = _states(rng, arm, 60, True)
    q[:, arm.r:] *= 10
    q, qd, u = (np.ascontiguousarray(a) for a in (q, qd, u))
    M, _ = _dense_rhs(sym, q, qd, u, p)
    definite = np.all(np.linalg.eigvalsh(M) > 0, axis=1)
    assert 0 < definite.sum() < len(q)
    out = np.empty(rec.nq)
    fd = rec.fn("forward_dynamics")
    for k in range(len(q)):
        status = fd(rec.ptr(q[k]), rec.ptr(qd[k]), rec.ptr(u[k]), rec.ptr(p), rec.ptr(out))
        assert status == (0 if definite[k] else 2), k


@pytest.mark.slow
@pytest.mark.parametrize("name", ["r2_n1-2_g_gs", "r3_n2-0-3_g"])
def test_casadi_recursion_equals_the_c_recursion(name, rng):
    """The recursive path's CasADi module: its forward dynamics and state derivative are the same
    recursion on SX, against the C recursion (the same operations: rounding only, 1e-12) and against
    the scalable path's CasADi dense solve (the solve's bound)."""
    from flexlink.runtime.backends.casadi_backend import casadi_functions
    from flexlink.runtime.backends.compiled import load_library
    from flexlink.runtime.model.parameters import parameter_vector

    rec = load_library(name, assembly="recursive")
    f, dense = casadi_functions(name, "recursive"), casadi_functions(name, "noc")
    topo = rec.topology
    arm = _arm(rng, topo.modes, topo.gravity, any(topo.stiffening))
    p = np.ascontiguousarray(parameter_vector(arm))
    q, qd, u = (np.ascontiguousarray(a) for a in _states(rng, arm, 8, any(topo.stiffening)))
    want = _fd(rec, q, qd, u, p)
    M, b = _dense_rhs(rec, q, qd, u, p)
    for k in range(len(q)):
        got = np.array(f["forward_dynamics"](q[k], qd[k], u[k], p)).ravel()
        assert np.abs(got - want[k]).max() <= TOL * np.abs(want[k]).max()
        xdot = np.array(f["state_derivative"](np.concatenate([q[k], qd[k]]), u[k], p)).ravel()
        assert np.array_equal(xdot[rec.nq:], got)
        other = np.array(dense["forward_dynamics"](q[k], qd[k], u[k], p)).ravel()
        assert np.abs(got - other).max() <= max(TOL, _solve_bound(M[k])) * np.abs(other).max()
    # the inverse dynamics (recursive Newton-Euler) on SX against the C one: the same operations
    from flexlink.runtime.model.numeric import NumericModel

    nm = NumericModel(arm)
    qdd = rng.normal(size=q.shape)
    scale = _id_scale(nm, q, qd, qdd)
    out = np.empty(rec.nq)
    for k in range(len(q)):
        got = np.array(f["inverse_dynamics"](q[k], qd[k], qdd[k], p)).ravel()
        rec.fn("inverse_dynamics")(rec.ptr(q[k]), rec.ptr(qd[k]), rec.ptr(np.ascontiguousarray(qdd[k])), rec.ptr(p),
                                   rec.ptr(out))
        _id_check(got[None], out[None], scale[k:k + 1], rec.nq)
    assert "inverse_dynamics" not in dense


# ------------------------------------------------------------------ the brute-force Lagrangian, r = 3, 4
# codegen/brute_force.py: the whole chain's Lagrangian written directly in the absolute coordinates
# Z_D = [th_1, lam_1, th_2, lam_2, ...] (its own kinematics, energy integration and Christoffel symbols;
# nothing shared with the one-link kernels the recursion runs on).  Its derivation costs seconds per
# topology, growing fast with the modes (3 links with 3, 1, 2 modes: 6 s quiet, 17 s at load 11; stiffened
# links with several modes: minutes), so three small topologies cover the brief: 3 links with 3, 0, 1
# modes; 4 links with 0, 1, 0, 1; 3 links whose first is stiffened (its foreshortening moves the two
# outboard links' bases, the recursion's tip Jacobian in the modes); all with gravity, hubs (rotors), tip
# bodies, joint and modal damping.  The numpy and C recursions against the symbolic, scalable and
# numeric paths (above) cover the larger topologies.
BRUTE = [((3, 0, 1), ()), ((0, 1, 0, 1), ()), ((1, 0, 0), (True, False, False))]


def _brute_functions(modes, stiff):
    """``M_D, F_D, K_D, B_D`` of the brute-force chain as numpy functions of ``(z, zd, p)``, ``p`` in
    the order of ``parameter_names`` (the compiled models' parameter vector)."""
    import sympy as sp

    from flexlink.codegen.brute_force import brute_force_chain
    from flexlink.codegen.chain import Topology
    from flexlink.runtime.model.parameters import parameter_names

    topo = Topology(tuple(modes), True, tuple(stiff))
    b = brute_force_chain(topo)
    exprs = (b.M_D, b.F_D, b.K_D, b.B_D)
    by_name = {s.name: s for e in exprs for s in e.free_symbols}
    names = parameter_names(topo.modes, topo.stiffening)
    params = [by_name.get(n, sp.Dummy(n)) for n in names]  # m1, cj_i, beta_i do not enter the energies
    fs = [sp.lambdify([*b.ZD, *b.ZDd, *params], e, "numpy", cse=True) for e in exprs]
    return names, lambda z, zd, p: [np.asarray(f(*z, *zd, *p), float) for f in fs]


@pytest.mark.slow
@pytest.mark.parametrize("modes, stiff", BRUTE, ids=lambda v: "-".join(map(str, v)) if v else "lin")
def test_c_recursion_equals_the_brute_force_lagrangian(modes, stiff, rng):
    """The C recursion's accelerations against the brute-force Lagrangian's
    ``M_D z'' = B_D (u - c_j theta') - F_D - K_D (z + beta zd)`` (the damping added here from its
    definition: joint damping a torque against the relative rate, modal damping stiffness-proportional,
    the brute force having none), mapped to the relative coordinates by this test's own map
    ``th_i = theta_i + th_{i-1} + phi'_{i-1}(L) . lam_{i-1}``.  Tolerances: ``_check`` (backward error
    16 nq eps, forward difference 8 nq^1.5 eps cond(M_D) or 1e-12): the brute force's M_D and b_D are
    the same quantities as the kernels' up to rounding of a few eps per entry, inside those factors."""
    from flexlink.runtime.backends.compiled import CompiledModel
    from flexlink.runtime.model.arm import Arm

    arm = random_arm(rng, modes, gravity=9.81, damping=True)
    if stiff:
        arm = Arm([replace(lk, geometric_stiffening=s) for lk, s in zip(arm.links, stiff)], gravity=arm.gravity,
                  hub_inertia=arm.hub_inertia)
    cm = CompiledModel(arm, assembly="recursive")
    assert cm.assembly == "recursive"
    names, brute_fn = _brute_functions(modes, stiff)
    p = cm.p
    par = dict(zip(names, p))
    r, nq = arm.r, arm.nq
    # q = [theta_1..theta_r, lam_1, ..., lam_r] -> z = [th_1, lam_1, th_2, lam_2, ...]: z = T q
    T = np.zeros((nq, nq))
    zo, lo, rows_th = 0, r, []
    for i, n in enumerate(modes):
        rows_th.append(zo)
        T[zo, : i + 1] = 1.0  # th_i = theta_1 + ... + theta_i + the slopes at the previous tips
        for k in range(i):
            for j in range(modes[k]):
                T[zo, r + sum(modes[:k]) + j] = par[f"dphiL{k + 1}_{j + 1}"]
        for j in range(n):
            T[zo + 1 + j, lo + j] = 1.0
        zo, lo = zo + 1 + n, lo + n
    beta = np.zeros(nq)
    for i, n in enumerate(modes):
        beta[rows_th[i] + 1 : rows_th[i] + 1 + n] = par[f"beta{i + 1}"]
    cj = np.array([par[f"cj{i + 1}"] for i in range(r)])
    assert np.all(cj > 0) and np.all(beta[beta != 0] > 0)  # the damping is really on
    q, qd, u = _states(rng, arm, 12, bool(stiff))
    got = cm.forward_dynamics(q, qd, u)
    Ms, bs, zdd = [], [], []
    for k in range(len(q)):
        z, zd = T @ q[k], T @ qd[k]
        M, F, K, B = brute_fn(z, zd, p)
        F, B = F.ravel(), B.reshape(nq, r)
        Ms.append(M)
        bs.append(B @ (u[k] - cj * qd[k, :r]) - F - K @ (z + beta * zd))
        zdd.append(T @ got[k])  # q'' -> z'' (T constant)
    _check(np.array(zdd), np.array(Ms), np.array(bs))


# ------------------------------------------------------------------ inverse dynamics (recursive Newton-Euler)
def _id_scale(nm, q, qd, qdd):
    """The rounding scale of ``M q'' + F`` per entry: ``|P|' (|M^| |z''| + |F^|)``, the magnitudes the
    sums pass through in the absolute coordinates (the relative-coordinate M = P' M^ P cancels: its
    entries can be far smaller than the products that form them)."""
    Mh, Fh = nm.terms_ZD(nm.to_ZD(q), nm.to_ZD(qd))
    return (np.einsum("nij,nj->ni", np.abs(Mh), np.abs(nm.to_ZD(qdd))) + np.abs(Fh)) @ np.abs(nm.P)


def _id_check(got, want, scale, nq):
    """Two evaluations of the same sums of products in a different order: each entry differs by at most
    a few nq eps of the magnitudes summed (16 nq eps: a factor of ~3 over the worst seen, 5.6 nq eps);
    and the brief's 1e-12 relative to the largest entry."""
    assert np.all(np.abs(got - want) <= 16 * nq * EPS * scale), (np.abs(got - want) / scale).max() / (nq * EPS)
    rel = np.abs(got - want).max(axis=1) / np.abs(want).max(axis=1)
    assert np.all(rel <= TOL), rel.max()


@pytest.mark.parametrize("stiffening", [False, True], ids=["linear", "gs"])
@pytest.mark.parametrize("modes", TOPOLOGIES, ids=lambda m: "n" + "-".join(map(str, m)))
def test_numpy_inverse_dynamics_equals_m_qdd_plus_f(modes, stiffening, rng):
    """r = 1..4, 0..3 modes per link, gravity, stiffening, hubs, tip bodies, joint and modal damping:
    the recursive Newton-Euler sweeps against the numeric path's assembled M(q) q'' + F(q, q'); and
    against the recursive forward dynamics: the forces of its accelerations are the applied ones."""
    from flexlink.runtime.model.numeric import NumericModel
    from flexlink.runtime.model.recursive import recursive_forward_dynamics, recursive_inverse_dynamics

    arm = _arm(rng, modes, True, stiffening)
    nm = NumericModel(arm)
    q, qd, tau = _states(rng, arm, 40, stiffening)
    qdd = rng.normal(size=q.shape)
    M, F = nm.terms(q, qd)
    got = recursive_inverse_dynamics(nm, q, qd, qdd)
    _id_check(got, np.einsum("nij,nj->ni", M, qdd) + F, _id_scale(nm, q, qd, qdd), arm.nq)
    # round trip: M q''(tau) + F = B tau - K q, to the forward solve's accuracy (cond(M) enters here)
    acc = recursive_forward_dynamics(nm, q, qd, tau)
    back = recursive_inverse_dynamics(nm, q, qd, acc)
    b = tau @ nm.B.T - q @ nm.Kq.T
    scale = np.abs(M).sum(axis=2).max(axis=1) * np.abs(acc).max(axis=1) + np.abs(b - F).max(axis=1) + np.abs(F).max(axis=1)
    assert np.all(np.abs(back - b).max(axis=1) <= 32 * arm.nq * EPS * scale)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["r1_n3_gs", "r2_n0-2", "r2_n1-1", "r2_n2-2", "r3_n2-0-3_g"])
def test_numpy_inverse_dynamics_equals_the_c_paths(name, rng):
    """Against the symbolic path's (where it is built: r <= 2) and the scalable path's compiled
    M(q) q'' + F(q, q') (their own mass_matrix and bias functions)."""
    from flexlink.runtime.backends.compiled import load_library
    from flexlink.runtime.model.numeric import NumericModel
    from flexlink.runtime.model.parameters import parameter_vector
    from flexlink.runtime.model.recursive import recursive_inverse_dynamics

    topo = load_library(name, assembly="noc").topology
    arm = _arm(rng, topo.modes, topo.gravity, any(topo.stiffening))
    nm = NumericModel(arm)
    p = np.ascontiguousarray(parameter_vector(arm))
    q, qd, _ = (np.ascontiguousarray(a) for a in _states(rng, arm, 40, any(topo.stiffening)))
    qdd = rng.normal(size=q.shape)
    got = recursive_inverse_dynamics(nm, q, qd, qdd)
    scale = _id_scale(nm, q, qd, qdd)
    for assembly in ("symbolic", "noc") if topo.r <= 2 else ("noc",):
        lib = load_library(name, assembly=assembly)
        n, nq = q.shape
        M, F = np.empty((n, nq * nq)), np.empty((n, nq))
        lib.fn("mass_matrix_batch")(n, lib.ptr(q), lib.ptr(qd), lib.ptr(p), 0, lib.ptr(M))
        lib.fn("bias_batch")(n, lib.ptr(q), lib.ptr(qd), lib.ptr(p), 0, lib.ptr(F))
        _id_check(got, np.einsum("nij,nj->ni", M.reshape(n, nq, nq), qdd) + F, scale, nq)


# ------------------------------------------------------------------ the automatic choice
@pytest.mark.parametrize("name, want", [
    ("r1_n1", "symbolic"), ("r1_n3", "symbolic"), ("r1_n3_gs", "symbolic"), ("r1_n8", "symbolic"),
    ("r2_n0-2", "symbolic"), ("r2_n1-1", "symbolic"), ("r2_n2-2", "symbolic"), ("r2_n1-3", "symbolic"),
    ("r2_n2-2_g", "symbolic"), ("r2_n3-3", "recursive"), ("r2_n2-3_g", "recursive"),
    ("r2_n1-1_gs", "recursive"), ("r2_n2-2_gs", "recursive"), ("r2_n1-2_g_gs01", "recursive"),
    ("r2_n3-3_gs", "recursive"), ("r3_n0-0-0", "recursive"), ("r3_n2-2-2", "recursive"),
])
def test_auto_assembly_is_a_function_of_the_topology(name, want, monkeypatch):
    """The rule measured in bench/recursive.py (`small`, bench/RESULTS.md): symbolic for one link and
    for two links without stiffening up to nq = 6; recursive for more modes, for stiffening, and from
    three links on.  A fixed function of the topology, so no output depends on the machine."""
    from flexlink.runtime.backends.library import choose_assembly

    monkeypatch.delenv("FLEXLINK_ASSEMBLY", raising=False)
    assert choose_assembly(name) == want
    assert choose_assembly(name, "noc") == "noc"


@pytest.mark.slow
def test_the_shipped_scenarios_keep_their_path():
    """Every shipped scenario's arm is on the path it had before the rule (all symbolic: one link, or
    two links without stiffening and nq <= 6), so their outputs and reports do not move."""
    import glob

    from flexlink.runtime.scenario.guards import load_checked
    from flexlink.runtime.backends.library import choose_assembly

    from conftest import ROOT

    paths = sorted(glob.glob(str(ROOT / "scenarios" / "*.toml")))
    assert len(paths) >= 20
    for path in paths:
        topo = load_checked(path).arm.topology()
        assert choose_assembly(topo, "auto") == "symbolic", (path, topo.name)


@pytest.mark.slow
@pytest.mark.parametrize("modes, gravity, stiffening", [((3,), True, True), ((1, 2), True, False),
                                                        ((2, 0, 3, 1), True, True)])
def test_c_inverse_dynamics_equals_the_numpy_one(modes, gravity, stiffening, rng):
    """The recursive path's C inverse dynamics (templates/c/aba_chain.c, flx_rnea) against the numpy
    sweeps and the numeric path's M q'' + F (the same bound as above), and against the C recursion's
    forward dynamics (the forces of its accelerations are the applied B u - K q)."""
    from flexlink.runtime.backends.compiled import CompiledModel
    from flexlink.runtime.model.numeric import NumericModel
    from flexlink.runtime.model.recursive import recursive_inverse_dynamics

    arm = _arm(rng, modes, gravity, stiffening)
    cm, nm = CompiledModel(arm, assembly="recursive"), NumericModel(arm)
    q, qd, tau = _states(rng, arm, 30, stiffening)
    qdd = rng.normal(size=q.shape)
    got = cm.inverse_dynamics(q, qd, qdd)
    scale = _id_scale(nm, q, qd, qdd)
    _id_check(got, recursive_inverse_dynamics(nm, q, qd, qdd), scale, arm.nq)
    M, F = nm.terms(q, qd)
    _id_check(got, np.einsum("nij,nj->ni", M, qdd) + F, scale, arm.nq)
    acc = cm.forward_dynamics(q, qd, tau)
    back = cm.inverse_dynamics(q, qd, acc)
    b = tau @ nm.B.T - q @ nm.Kq.T
    scale = np.abs(M).sum(axis=2).max(axis=1) * np.abs(acc).max(axis=1) + np.abs(b - F).max(axis=1) + np.abs(F).max(axis=1)
    assert np.all(np.abs(back - b).max(axis=1) <= 32 * arm.nq * EPS * scale)
    with pytest.raises(ValueError, match="recursive path"):
        CompiledModel(arm, assembly="noc").inverse_dynamics(q, qd, qdd)
