"""The scalable path (codegen/kernels.py + templates/c/noc_chain.c: one-link SFLMB kernels, the chain
assembled numerically in C) against three references: the symbolic full-chain expansion (the golden
reference, r <= 3), the brute-force whole-chain Lagrangian (codegen/brute_force.py: its own kinematics
and energy integrals) and the numpy numeric path (r up to 10).

Tolerances: the scalable path computes the same sums in a different order, so its results differ from
the references by rounding only: ~1e-16 per operation, grown by the depth of the sums and, for the
accelerations, by the condition number of M (1e2..1e6 for these arms).  1e-12 relative (of the largest
entry) leaves that margin for the matrices and sums; the accelerations get ``_solve_bound`` (cond(M)
times the solves' backward error, computed per state); a wrong term (a sign, a missing link's
contribution, a swapped index) moves entries by O(1) relative to their size and fails by ten orders of
magnitude.
"""

import numpy as np
import pytest

from conftest import brute, chain, random_arm

TOL = 1e-12
EPS = np.finfo(float).eps


def _solve_bound(M):
    """Relative difference allowed between two solves of M x = b whose M and b agree to rounding.

    Each backward-stable solve (LDL / Cholesky / LU) has a backward error of at most ~3 nq eps, the two
    inputs differ by ~nq eps more, so the forward difference is at most 8 nq eps cond_2(M), times
    sqrt(nq) for comparing in the max-norm: 8 nq^1.5 eps cond_2(M), per state (M: (nq, nq) or (N, nq, nq)).
    """
    nq = M.shape[-1]
    return 8 * nq * np.sqrt(nq) * EPS * np.linalg.cond(M)

# every function of the model API with a batch wrapper: (name, output size), from the API's own table
def _sizes(nq, r):
    # written out from the functions' meaning, deliberately NOT read from flexlink.codegen.generate._API (the
    # table the batch wrappers are generated from): a wrong size there must fail here, not agree
    return [("mass_matrix", nq * nq), ("bias", nq), ("stiffness", nq * nq), ("input_matrix", nq * r),
            ("energy", 1), ("tips", 2 * r), ("tip_velocities", 2 * r), ("end_effector", 4), ("shadow", 2),
            ("chord", r), ("abs_mass_matrix", nq * nq), ("abs_bias", nq), ("abs_stiffness", nq * nq),
            ("abs_input_matrix", nq * r)]


def test_the_size_table_covers_every_batched_function():
    from flexlink.codegen.generate import _API
    assert {name for name, _, _, _, batch in _API(6, 2) if batch} == {name for name, _ in _sizes(6, 2)}


def _batch(lib, fn, q, qd, p, size):
    out = np.empty((q.shape[0], size))
    lib.fn(f"{fn}_batch")(q.shape[0], lib.ptr(q), lib.ptr(qd), lib.ptr(p), 0, lib.ptr(out))
    return out


def _fd(lib, q, qd, u, p):
    out = np.empty_like(q)
    failed = lib.fn("forward_dynamics_batch")(q.shape[0], lib.ptr(q), lib.ptr(qd), lib.ptr(u), lib.ptr(p), 0,
                                              lib.ptr(out))
    assert failed == 0
    return out


def _rel(a, b):
    return np.abs(a - b).max() / max(np.abs(b).max(), 1e-300)


def _arm_for(topo, rng, damping=True):
    arm = random_arm(rng, topo.modes, gravity=9.81 if topo.gravity else 0.0, damping=damping)
    if any(topo.stiffening):
        from dataclasses import replace

        from flexlink.runtime.model.arm import Arm
        arm = Arm([replace(lk, geometric_stiffening=g) for lk, g in
                   zip(arm.links, topo.stiffening)], gravity=arm.gravity, hub_inertia=arm.hub_inertia)
    return arm


@pytest.mark.parametrize("name", ["r1_n2", "r1_n3_gs", "r2_n0-2", "r2_n1-1", "r2_n2-2", "r2_n1-2_g_gs"])
def test_scalable_path_equals_the_symbolic_expansion(name, rng):
    """Every function of the model API, the forward dynamics and the rigid counterpart's inverse
    dynamics: scalable path = symbolic path to 1e-12 (with gravity, stiffening and damping where the
    topology has them; r2_n1-2_g_gs is derived on first use, seconds)."""
    from flexlink.runtime.backends.compiled import load_library
    from flexlink.runtime.model.parameters import parameter_vector
    noc, sym = load_library(name, assembly="noc"), load_library(name, assembly="symbolic")
    assert (noc.assembly, sym.assembly) == ("noc", "symbolic")
    assert noc.np == sym.np and noc.np_rigid == sym.np_rigid and noc.nq == sym.nq
    nq, r, N = noc.nq, noc.r, 40
    q = rng.normal(size=(N, nq))
    qd = rng.normal(size=(N, nq))
    u = rng.normal(size=(N, r))
    # polynomial identities: any parameter values (not only physical ones) must agree
    p = np.ascontiguousarray(rng.uniform(0.2, 2.0, size=noc.np))
    for fn, size in _sizes(nq, r):
        a, b = _batch(noc, fn, q, qd, p, size), _batch(sym, fn, q, qd, p, size)
        assert _rel(a, b) < TOL, (fn, _rel(a, b))
    # forward dynamics on a physical arm (M positive definite)
    arm = _arm_for(noc.topology, rng)
    pa = np.ascontiguousarray(parameter_vector(arm))
    qs = np.ascontiguousarray(np.concatenate([0.5 * q[:, :r], 1e-4 * q[:, r:]], axis=1))  # modes in m (the truncated stiffened M is definite only near 0)
    # a solve: per state, against cond(M) there (1e2..1e6; a flat 1e-12 had a 6x margin at other draws)
    a, b = _fd(noc, qs, qd, u, pa), _fd(sym, qs, qd, u, pa)
    M = _batch(sym, "mass_matrix", qs, qd, pa, nq * nq).reshape(-1, nq, nq)
    assert np.all(np.abs(a - b).max(axis=1) / np.abs(b).max(axis=1) < _solve_bound(M))
    pr = np.ascontiguousarray(parameter_vector(arm.rigid_counterpart()))
    for k in range(3):
        taus = []
        for lib in (noc, sym):
            tau = np.empty(r)
            lib.fn("rigid_inverse_dynamics")(lib.ptr(np.ascontiguousarray(q[k, :r])), lib.ptr(np.ascontiguousarray(qd[k, :r])),
                                             lib.ptr(np.ascontiguousarray(u[k])), lib.ptr(pr), lib.ptr(tau))
            taus.append(tau)
        assert _rel(*taus) < TOL


@pytest.mark.parametrize("modes", [(2, 1, 0), (2, 2, 2)])
def test_scalable_path_equals_the_symbolic_expansion_three_links(modes, rng):
    """r = 3 (with gravity): against the symbolic chain model evaluated by lambdify (deriving it takes
    seconds; emitting and compiling its C would take minutes, which bench/scaling.py measures)."""
    from flexlink.codegen.chain import Topology
    from flexlink.codegen.evaluate import lambdify_model
    from flexlink.runtime.backends.compiled import load_library
    topo = Topology(modes, True)
    noc = load_library(topo, assembly="noc")
    f = lambdify_model(chain(modes), which=("M", "F"))
    p = np.ascontiguousarray(rng.uniform(0.2, 2.0, size=noc.np))
    worst = 0.0
    for _ in range(8):
        q, qd = rng.normal(size=(1, noc.nq)), rng.normal(size=(1, noc.nq))
        M = _batch(noc, "mass_matrix", q, qd, p, noc.nq ** 2).reshape(noc.nq, noc.nq)
        F = _batch(noc, "bias", q, qd, p, noc.nq)[0]
        worst = max(worst, _rel(M, f["M"](q[0], qd[0], p)), _rel(F, f["F"](q[0], qd[0], p).ravel()))
    assert worst < TOL, worst


def test_scalable_path_equals_the_brute_force_lagrangian(rng):
    """The absolute-coordinate M^, F^ (damping off), K^, B^ of a three-link arm against the brute-force
    whole-chain Lagrangian, which shares no kinematics or energy code with the kernels."""
    import sympy as sp

    from flexlink.codegen.chain import Topology
    from flexlink.runtime.backends.compiled import load_library
    modes = (2, 1, 0)
    b = brute(modes)
    noc = load_library(Topology(modes, True), assembly="noc")
    m = chain(modes)
    args = [*b.ZD, *b.ZDd, *m.params]
    fb = [sp.lambdify(args, e, "numpy", cse=True) for e in (b.M_D, b.F_D, b.K_D, b.B_D)]
    nq, r = noc.nq, noc.r
    p = rng.uniform(0.2, 2.0, size=noc.np)
    for ls in m.links:  # the brute-force model has no damping
        p[m.params.index(ls.cj)] = p[m.params.index(ls.beta)] = 0.0
    p = np.ascontiguousarray(p)
    for _ in range(8):
        z, zd = rng.normal(size=(1, nq)), rng.normal(size=(1, nq))
        got = [_batch(noc, fn, z, zd, p, size) for fn, size in
               [("abs_mass_matrix", nq * nq), ("abs_bias", nq), ("abs_stiffness", nq * nq), ("abs_input_matrix", nq * r)]]
        want = [np.asarray(f(*z[0], *zd[0], *p), float).ravel() for f in fb]
        for g, w in zip(got, want):
            assert _rel(g[0], w) < TOL


@pytest.mark.parametrize("modes", [(2, 2, 2, 2), (1, 2, 0, 3, 1, 2), (2,) * 10])
def test_scalable_path_equals_the_numeric_path_many_links(modes, rng):
    """Four, six and ten links: M, F, the forward dynamics, the energy and the tips against the numpy
    numeric path (its own link terms and complement, written by hand)."""
    from flexlink.runtime.backends.compiled import CompiledModel
    from flexlink.runtime.model.numeric import NumericModel
    arm = random_arm(rng, modes, gravity=9.81, damping=True)
    cm, nm = CompiledModel(arm, assembly="noc"), NumericModel(arm)
    assert cm.assembly == "noc"
    for _ in range(4):
        q, qd, tau = rng.normal(size=arm.nq), rng.normal(size=arm.nq), rng.normal(size=arm.r)
        q[arm.r:] *= 0.01  # modal amplitudes in m
        assert _rel(cm.mass_matrix(q)[0], nm.mass_matrix(q)) < TOL
        assert _rel(cm.bias(q, qd)[0], nm.terms(q, qd)[1][0]) < TOL
        # a solve: with a third mode on a light link cond(M) reaches 1e5 here, so the accelerations
        # get the solve's bound (and the M, F above 1e-12)
        bound = _solve_bound(nm.mass_matrix(q)[0])
        assert _rel(cm.forward_dynamics(q, qd, tau).ravel(), nm.forward_dynamics(q, qd, tau)) < bound
        assert _rel(cm.energy(q, qd).ravel(), np.atleast_1d(nm.energy(q, qd))) < TOL
        assert _rel(cm.tips(q)[0].ravel(), np.asarray(nm.tips(q)).ravel()) < TOL


def test_six_link_energy_is_conserved_through_the_c_loop(rng):
    """Six links, no damping, no input, no gravity: the adaptive C loop at rtol 1e-10 keeps T + V to
    1e-7 relative over 0.3 s (a wrong Coriolis term in the assembly breaks the balance at O(1))."""
    from flexlink.runtime.backends.compiled import CompiledModel
    arm = random_arm(rng, (2,) * 6, gravity=0.0, damping=False)
    cm = CompiledModel(arm, assembly="noc")
    x0 = np.concatenate([0.2 * rng.normal(size=arm.nq), 0.5 * rng.normal(size=arm.nq)])
    t = np.linspace(0, 0.3, 31)
    x, _, _ = cm.simulate({"type": "zero"}, 0.3, t, x0=x0, method="adaptive", rtol=1e-10, atol=1e-12)
    E = cm.energy(x[:, :arm.nq], x[:, arm.nq:]).ravel()
    assert np.abs(E - E[0]).max() / abs(E[0]) < 1e-7


def test_the_choice_of_assembly_is_automatic_and_can_be_forced(monkeypatch):
    from flexlink.codegen.chain import Topology
    from flexlink.runtime.backends.compiled import AUTO_SYMBOLIC_LINKS, choose_assembly
    monkeypatch.delenv("FLEXLINK_ASSEMBLY", raising=False)
    assert choose_assembly(Topology((2,) * AUTO_SYMBOLIC_LINKS)) == "symbolic"
    assert choose_assembly(Topology((2,) * (AUTO_SYMBOLIC_LINKS + 1))) == "recursive"
    assert choose_assembly(Topology((2, 2)), "noc") == "noc"
    monkeypatch.setenv("FLEXLINK_ASSEMBLY", "noc")
    assert choose_assembly(Topology((2, 2))) == "noc"
    monkeypatch.setenv("FLEXLINK_ASSEMBLY", "fast")
    with pytest.raises(ValueError, match="assembly"):
        choose_assembly(Topology((2, 2)))


def test_a_six_link_scenario_runs_on_the_scalable_path_and_says_so(tmp_path, monkeypatch):
    """`flexlink simulate` on a six-link arm: built on the recursive path (the scalable path's model with
    the recursive forward dynamics), reported in summary.json, and
    the same trajectory as the numeric path (RK4 at the same step: the two differ by rounding only)."""
    import json

    from flexlink.runtime.app.cli import main
    monkeypatch.delenv("FLEXLINK_ASSEMBLY", raising=False)
    links = "".join("\n[[arm.link]]\nlength = 0.3\nmass_per_length = 0.5\nEI = 20.0\nmodes = 2\n"
                    "tip_mass = 0.05\n" for _ in range(6))
    text = ('name = "six"\n[arm]\ngravity = 0.0\nhub_inertia = 1e-3\n' + links +
            '\n[input]\ntype = "bang_bang"\namplitude = [0.2, 0.1, 0.05, 0.02, 0.01, 0.005]\n'
            f'switch = {[0.05] * 6}\nstop = {[0.1] * 6}\n\n[simulation]\nt_final = 0.1\nintegrator = "rk4"\ndt = 2e-4\n'
            'output_dt = 1e-2\n')
    (tmp_path / "six.toml").write_text(text)
    out = {}
    for backend in ("c", "numeric"):
        assert main(["simulate", str(tmp_path / "six.toml"), "--out", str(tmp_path / backend),
                     "--backend", backend]) == 0
        out[backend] = np.loadtxt(tmp_path / backend / "timeseries.csv", delimiter=",", skiprows=1)
    summary = json.loads((tmp_path / "c" / "summary.json").read_text())
    assert summary["backend"] == "c" and summary["assembly"] == "recursive"
    assert np.abs(out["c"] - out["numeric"]).max() < 1e-9 * max(1.0, np.abs(out["numeric"]).max())


@pytest.mark.parametrize("name", ["r2_n2-2", "r2_n1-2_g_gs"])
def test_scalable_casadi_graphs_equal_the_symbolic_ones(name, rng):
    """The scalable path's CasADi module (the same assembly on SX) against the symbolic module:
    every function, the forward dynamics and the rigid inverse dynamics, to 1e-12."""
    from flexlink.runtime.backends.casadi_backend import casadi_functions
    from flexlink.runtime.backends.compiled import load_library
    from flexlink.runtime.model.parameters import parameter_vector
    noc, sym = casadi_functions(name, "noc"), casadi_functions(name, "symbolic")
    lib = load_library(name, assembly="noc")
    nq, r = lib.nq, lib.r
    p = rng.uniform(0.2, 2.0, size=lib.np)
    q, qd, u = rng.normal(size=nq), rng.normal(size=nq), rng.normal(size=r)
    for fn, _ in _sizes(nq, r):
        a, b = np.array(noc[fn](q, qd, p)), np.array(sym[fn](q, qd, p))
        assert _rel(a, b) < TOL, fn
    arm = _arm_for(lib.topology, rng)
    pa = parameter_vector(arm)
    qs = np.concatenate([q[:r], 1e-4 * q[r:]])
    # the same solve of inputs that differ by rounding: the difference grows by cond(M) (1e4..1e6 here)
    M = np.array(sym["mass_matrix"](qs, qd, pa))
    assert _rel(np.array(noc["forward_dynamics"](qs, qd, u, pa)),
                np.array(sym["forward_dynamics"](qs, qd, u, pa))) < _solve_bound(M)
    pr = parameter_vector(arm.rigid_counterpart())
    a = np.array(noc["rigid_inverse_dynamics"](q[:r], qd[:r], u, pr))
    assert _rel(a, np.array(sym["rigid_inverse_dynamics"](q[:r], qd[:r], u, pr))) < TOL


def test_scalable_casadi_graph_of_six_links_equals_its_c(rng):
    """Six links: the CasADi state derivative (SX) and the C state derivative of the path "auto" takes
    (the recursive path: the scalable path's model, its forward dynamics by the recursion in both)."""
    from flexlink.runtime.backends.casadi_backend import casadi_functions
    from flexlink.runtime.backends.compiled import CompiledModel
    from flexlink.runtime.model.parameters import parameter_vector
    arm = random_arm(rng, (2,) * 6, gravity=9.81, damping=True)
    cm = CompiledModel(arm)
    assert cm.assembly == "recursive"
    f = casadi_functions("r6_n2-2-2-2-2-2_g")["state_derivative"]
    x = np.concatenate([rng.normal(size=arm.r), 1e-3 * rng.normal(size=arm.nq - arm.r), rng.normal(size=arm.nq)])
    u = rng.normal(size=arm.r)
    got = np.array(f(x, u, parameter_vector(arm))).ravel()
    want = cm.state_derivative(x, u).ravel()
    # the same Cholesky on the same M and b, in CasADi and in C: rounding only
    assert _rel(got, want) < TOL
