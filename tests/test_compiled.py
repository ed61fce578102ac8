"""The compiled runtime: generated C (through cffi), CasADi SX and CasADi's own C against the numeric
path at random states and parameter vectors, the C simulation loops, model lookup and the build cache."""
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT, random_arm
from flexlink.codegen.generate import load_topology
from flexlink.runtime.model.numeric import NumericModel
from flexlink.runtime.model.parameters import parameter_vector

pytestmark = pytest.mark.skipif(shutil.which(os.environ.get("CC", "gcc").split()[0]) is None,
                                reason="no C compiler")

MODELS = sorted((ROOT / "models").glob("*.toml"))
N_STATES = 100


EPS = np.finfo(float).eps


def _rel(a, b):
    return float(np.abs(np.asarray(a) - b).max() / max(np.abs(b).max(), 1e-300))


def _solve_factor(nq):
    """Forward difference of two backward-stable solves of M x = b whose M, b agree to rounding, per unit
    of cond_2(M): each solve's backward error is at most ~3 nq eps (Cholesky / LU), the inputs differ by
    ~nq eps more (checked to 1e-12 above it), and sqrt(nq) converts cond_2 to the max-norm."""
    return 8 * nq * np.sqrt(nq) * EPS


def _states(rng, arm, n):
    """Random configurations: joint angles anywhere, modal amplitudes of a few percent, rates ~ 1."""
    q = rng.normal(size=(n, arm.nq))
    q[:, arm.r:] *= 0.03
    return q, rng.normal(size=(n, arm.nq)), rng.normal(size=(n, arm.r))


@pytest.fixture(scope="module")
def cases():
    return _cases()


def _cases():
    """Per model: 100 random arms (one parameter vector each) and one random state per arm."""
    rng = np.random.default_rng(7)
    out = {}
    for f in MODELS:
        topo = load_topology(f)
        arms = [random_arm(rng, topo.modes, gravity=9.81 if topo.gravity else 0.0, damping=True,
                           geometric_stiffening=any(topo.stiffening))
                for _ in range(N_STATES)]
        q, qd, tau = _states(rng, arms[0], N_STATES)
        # with phi(L) = 1 a high clamped-mass mode under a heavy tip body has slopes of many times 1/L
        # (up to 1.6e5 / m at these random arms), so a tip deflection of a few percent would turn the
        # links' absolute angles by thousands of radians at thousands of rad/s: the outputs' rounding
        # then grows by |angle| |angle rate| (tip velocities 2e-13 apart under OpenBLAS's generic
        # kernels, 4x under 1e-12).  Scale each mode, and its rate, to a slope of a few percent instead,
        # the range the model is for; the foreshortening model (second order in the slopes, its
        # M_th,th loses lam' (Eg + mt L PsiL) lam) is positive definite only there anyway.
        for k, a in enumerate(arms):
            off = a.r
            for i, lk in enumerate(a.links):
                x = np.linspace(0.0, lk.length, 401)
                slope = np.abs(a.shapes(i)(x, 1)).max(axis=1)
                q[k, off:off + lk.modes] /= slope * lk.length
                qd[k, off:off + lk.modes] /= slope * lk.length
                off += lk.modes
        out[f.stem] = (arms, [NumericModel(a) for a in arms], q, qd, tau)
    return out


def _numeric_reference(nms, q, qd, tau):
    """Row k of every output from arm k's numeric model."""
    ref = {k: [] for k in ("M", "F", "K", "B", "E", "tips", "tipv", "ee", "eev", "shadow", "chord",
                           "MD", "FD", "KD", "BD", "rhs")}
    for k, nm in enumerate(nms):
        M, F = nm.terms(q[k], qd[k])
        ref["M"].append(M[0]); ref["F"].append(F[0]); ref["K"].append(nm.Kq); ref["B"].append(nm.B)
        ref["rhs"].append(nm.B @ tau[k] - F[0] - nm.Kq @ q[k])
        ref["E"].append(nm.energy(q[k], qd[k])[0]); ref["tips"].append(nm.tips(q[k])[0])
        ref["tipv"].append(nm.tip_velocities(q[k], qd[k])[0])
        p, v = nm.end_effector(q[k], qd[k]); ref["ee"].append(p[0]); ref["eev"].append(v[0])
        ref["shadow"].append(nm.shadow(q[k])[0]); ref["chord"].append(nm.chord_angles(q[k])[0])
        MD, FD = nm.terms_ZD(q[k], qd[k])  # q, qd used as Z_D, Z_D' directly
        ref["MD"].append(MD[0]); ref["FD"].append(FD[0]); ref["KD"].append(nm._K_D())
        ref["BD"].append(np.linalg.solve(nm.P.T, nm.B))
    return {k: np.array(v) for k, v in ref.items()}


@pytest.mark.parametrize("model_file", MODELS, ids=[m.stem for m in MODELS])
def test_generated_c_equals_numeric_path(model_file, cases):
    from flexlink.runtime.backends.compiled import CompiledModel
    arms, nms, q, qd, tau = cases[model_file.stem]
    cm = CompiledModel(arms[0])
    P = np.array([parameter_vector(a) for a in arms])  # one parameter vector per row, one C call
    ref = _numeric_reference(nms, q, qd, tau)
    assert _rel(cm.mass_matrix(q, P), ref["M"]) < 1e-12
    assert _rel(cm.bias(q, qd, P), ref["F"]) < 1e-12
    nq, r = cm.nq, cm.r
    assert _rel(cm.evaluate("stiffness", q, qd, P, (nq, nq)), ref["K"]) < 1e-12
    assert _rel(cm.evaluate("input_matrix", q, qd, P, (nq, r)), ref["B"]) < 1e-12
    assert _rel(cm.energy(q, qd, P), ref["E"]) < 1e-12
    assert _rel(cm.tips(q, P), ref["tips"]) < 1e-12
    assert _rel(cm.tip_velocities(q, qd, P), ref["tipv"]) < 1e-12
    pos, vel = cm.end_effector(q, qd, P)
    assert _rel(pos, ref["ee"]) < 1e-12 and _rel(vel, ref["eev"]) < 1e-12
    assert _rel(cm.shadow(q, P), ref["shadow"]) < 1e-12
    assert _rel(cm.chord_angles(q, P), ref["chord"]) < 1e-12
    MD, FD, KD, BD = cm.abs_terms(q, qd, P)
    for got, key in ((MD, "MD"), (FD, "FD"), (KD, "KD"), (BD, "BD")):
        assert _rel(got, ref[key]) < 1e-12, key
    # forward dynamics: a linear solve, so compare its backward error (residual of the numeric M, b),
    # which unlike the forward error does not grow with cond(M)
    qdd = cm.forward_dynamics(q, qd, tau, P)
    res = np.einsum("nij,nj->ni", ref["M"], qdd) - ref["rhs"]
    scale = np.abs(ref["M"]).max(axis=(1, 2)) * np.abs(qdd).max(axis=1) + np.abs(ref["rhs"]).max(axis=1)
    assert (np.abs(res).max(axis=1) / scale).max() < 1e-13
    # and the forward error is what the conditioning allows (per state: cond(M) there)
    qdd_n = np.array([nm.forward_dynamics(q[k], qd[k], tau[k])[0] for k, nm in enumerate(nms)])
    cond = np.linalg.cond(ref["M"])
    assert (np.abs(qdd - qdd_n).max(axis=1) / np.abs(qdd_n).max(axis=1) / cond).max() < _solve_factor(nq)


@pytest.mark.parametrize("model_file", MODELS, ids=[m.stem for m in MODELS])
def test_casadi_equals_numeric_path(model_file, cases):
    from flexlink.runtime.backends.casadi_backend import CasadiCompiled, casadi_functions
    arms, nms, q, qd, tau = cases[model_file.stem]
    ref = _numeric_reference(nms, q, qd, tau)
    fns = casadi_functions(model_file.stem)
    gen_M = CasadiCompiled(model_file.stem, "mass_matrix")
    gen_fd = CasadiCompiled(model_file.stem, "forward_dynamics")
    for k, arm in enumerate(arms):
        p = parameter_vector(arm)
        M = np.array(fns["mass_matrix"](q[k], qd[k], p))
        assert _rel(M, ref["M"][k]) < 1e-12
        assert _rel(np.array(fns["bias"](q[k], qd[k], p)).ravel(), ref["F"][k]) < 1e-12
        assert _rel(np.array(fns["energy"](q[k], qd[k], p)).ravel(), ref["E"][k:k + 1]) < 1e-12
        assert _rel(np.array(fns["end_effector"](q[k], qd[k], p)).ravel()[2:], ref["eev"][k]) < 1e-12
        assert _rel(gen_M(q[k], qd[k], p)[0], ref["M"][k]) < 1e-12
        for qdd in (np.array(fns["forward_dynamics"](q[k], qd[k], tau[k], p)).ravel(),
                    gen_fd(q[k], qd[k], tau[k], p)[0].ravel()):
            res = ref["M"][k] @ qdd - ref["rhs"][k]
            scale = np.abs(ref["M"][k]).max() * np.abs(qdd).max() + np.abs(ref["rhs"][k]).max()
            assert np.abs(res).max() / scale < 1e-12


def test_rigid_inverse_dynamics_in_c_equals_numeric(rng):
    from flexlink.runtime.backends.compiled import CompiledModel
    arm = random_arm(rng, (2, 2), gravity=0.0, damping=True)
    cm = CompiledModel(arm)
    rigid = NumericModel(arm.rigid_counterpart())
    q, qd, qdd = (rng.normal(size=(20, 2)) for _ in range(3))
    assert _rel(cm.rigid_inverse_dynamics(q, qd, qdd), rigid.inverse_dynamics(q, qd, qdd)) < 1e-12


# ------------------------------------------------------------------------------ simulation loops

def _scenario_runs(path, method="rk4", **override):
    from flexlink.runtime.backends.compiled import CompiledModel
    from flexlink.runtime.scenario.parse import load_scenario
    from flexlink.runtime.sim.simulate import open_loop_input, run_open_loop, run_open_loop_compiled
    sc = load_scenario(path)
    s = sc.simulation
    kw = dict(t_final=s.t_final, q0=s.initial_q, qd0=s.initial_qd, method=method, dt=s.dt, rtol=s.rtol,
              atol=s.atol, output_dt=s.output_dt)
    kw.update(override)
    tau, breaks = open_loop_input(sc.input, sc.arm)
    c = run_open_loop_compiled(CompiledModel(sc.arm), sc.input, breakpoints=breaks, **kw)
    n = run_open_loop(NumericModel(sc.arm), tau, breakpoints=breaks, **kw)
    return c, n


@pytest.mark.parametrize("scenario", ["ch2_ex3", "ch2_ex1"])
def test_c_loop_rk4_matches_numeric_path(scenario):
    c, n = _scenario_runs(ROOT / "scenarios" / f"{scenario}.toml")
    assert c.steps == n.steps
    X, Xn = np.hstack([c.q, c.qd]), np.hstack([n.q, n.qd])
    assert _rel(X, Xn) < 1e-9
    assert _rel(c.tau, n.tau) < 1e-12
    assert _rel(c.ee, n.ee) < 1e-9 and _rel(c.energy, n.energy) < 1e-9
    assert abs(c.summary()["deviation_index"] - n.summary()["deviation_index"]) < 1e-9


def test_c_loop_table_input_and_adaptive(tmp_path):
    """A piecewise-linear torque table, with the adaptive integrators at a tight tolerance: C's
    Dormand-Prince 5(4) and scipy's DOP853 are different methods, so they agree to the tolerance."""
    text = (ROOT / "scenarios" / "ch2_ex3.toml").read_text()
    head = text.split("[input]")[0]
    f = tmp_path / "table.toml"
    f.write_text(head + '[input]\ntype = "table"\nt = [0.0, 0.1, 0.25, 0.4]\n'
                 'tau = [[0.0, 0.0], [3.0, -1.0], [-2.0, 0.5], [0.0, 0.0]]\n'
                 '[simulation]\nt_final = 0.5\nintegrator = "adaptive"\nrtol = 1e-11\natol = 1e-13\n'
                 'dt = 1e-3\noutput_dt = 1e-3\n')
    c, n = _scenario_runs(f, method="adaptive")
    assert _rel(c.q[:, :2], n.q[:, :2]) < 1e-8
    assert _rel(c.ee, n.ee) < 1e-8
    # The C error control does what it says: against scipy's DOP853 at rtol 1e-13 on the numeric
    # path (another integrator, another implementation of the model), the C Dormand-Prince joint
    # angles err by 0.04-0.06 rtol (measured at rtol 1e-6 ... 1e-11: DP5 controls the local error
    # to rtol |y| + atol, and the global error here stays below it).  Bounding it by rtol leaves a
    # 16x margin; an error estimate 1000x too lenient would put it 40x over.  The error must also
    # shrink in proportion to rtol (measured: 750x over three decades; required: 300x).
    from flexlink.runtime.backends.compiled import CompiledModel
    from flexlink.runtime.scenario.parse import load_scenario
    from flexlink.runtime.sim.simulate import open_loop_input, run_open_loop, run_open_loop_compiled
    sc = load_scenario(f)
    tau, breaks = open_loop_input(sc.input, sc.arm)
    ref = run_open_loop(NumericModel(sc.arm), tau, 0.5, method="adaptive", rtol=1e-13, atol=1e-15,
                        output_dt=1e-3, breakpoints=breaks)
    cm = CompiledModel(sc.arm)
    errs = {}
    for rtol in (1e-7, 1e-10):
        r = run_open_loop_compiled(cm, sc.input, 0.5, method="adaptive", rtol=rtol, atol=1e-2 * rtol,
                                   output_dt=1e-3, breakpoints=breaks)
        errs[rtol] = _rel(r.q[:, :2], ref.q[:, :2])
        assert errs[rtol] < rtol, (rtol, errs[rtol])
    assert errs[1e-7] / errs[1e-10] > 300, errs
    c4, n4 = _scenario_runs(f, method="rk4", dt=4e-4)
    assert _rel(np.hstack([c4.q, c4.qd]), np.hstack([n4.q, n4.qd])) < 1e-9
    assert _rel(c4.tau, n4.tau) < 1e-12


def test_c_loop_conserves_energy():
    """Free vibration of an undamped arm from a deflected state: T + V constant (adaptive, C)."""
    from flexlink.runtime.backends.compiled import CompiledModel
    rng = np.random.default_rng(3)
    arm = random_arm(rng, (2, 2), gravity=0.0)
    cm = CompiledModel(arm)
    x0 = np.zeros(2 * arm.nq)
    x0[arm.r:arm.nq] = 0.01
    x0[arm.nq:arm.nq + 2] = [1.0, -2.0]
    t = np.linspace(0, 1.0, 201)
    rtol = 1e-12
    X, _, steps = cm.simulate({"type": "zero"}, 1.0, t, x0, "adaptive", rtol=rtol, atol=1e-2 * rtol)
    E = cm.energy(X[:, :arm.nq], X[:, arm.nq:])
    # each accepted Dormand-Prince step leaves a local error of at most rtol |y_i| + atol in each
    # component, which moves T + V by at most G = sum_i |dE/dy_i| (rtol |y_i| + atol) (to first order;
    # the gradient by central differences at the output samples), and the steps add up at worst
    # linearly: steps * max G.  (A flat 1e-9 had a 1.6x margin: the drift here is 6e-10, 0.003 steps
    # rtol at every rtol tried, the integrator's truncation; a non-conservative term moves E by O(1e-2).)
    h = 1e-7 * np.maximum(np.abs(X).max(axis=0), 1.0)
    grad = np.empty_like(X)
    for i in range(X.shape[1]):
        dx = np.zeros(X.shape[1])
        dx[i] = h[i]
        Ep, Em = (cm.energy(*np.hsplit(X + sign * dx, 2)).ravel() for sign in (1.0, -1.0))
        grad[:, i] = (Ep - Em) / (2 * h[i])
    G = (np.abs(grad) * (rtol * np.abs(X) + 1e-2 * rtol)).sum(axis=1)
    assert np.abs(E - E[0]).max() < steps * G.max()
    assert np.abs(X[:, arm.r:arm.nq]).max() > 1e-3  # it did vibrate


def test_c_loop_reports_divergence():
    from flexlink.runtime.backends.compiled import CompiledModel, SimulationError
    from flexlink.runtime.scenario.parse import load_scenario
    sc = load_scenario(ROOT / "scenarios" / "ch2_ex3.toml")
    cm = CompiledModel(sc.arm)
    with pytest.raises(SimulationError, match="blew up at t = .*(non-finite|indefinite)"):
        cm.simulate(sc.input, 0.5, np.linspace(0, 0.5, 11), None, "rk4", dt=0.05)


# ------------------------------------------------------------------------------ models and builds

def test_physical_values_need_no_regeneration(rng):
    from flexlink.runtime.backends.compiled import CompiledModel
    a = random_arm(rng, (1, 1), gravity=0.0)
    b = a.with_links(length=0.9, mass_per_length=2.0, EI=50.0)
    ca, cb = CompiledModel(a), CompiledModel(b)
    assert ca.lib is cb.lib
    q = np.array([0.3, -0.2, 0.01, -0.02])
    assert _rel(cb.mass_matrix(q)[0], NumericModel(b).mass_matrix(q)[0]) < 1e-12
    assert _rel(ca.mass_matrix(q)[0], cb.mass_matrix(q)[0]) > 1e-3


def test_new_mode_count_is_derived_and_built(tmp_path, rng):
    """A topology not in models/ (one link, one mode, gravity on) is derived, emitted, compiled."""
    code = f"""
import sys, numpy as np
sys.path.insert(0, {str(ROOT / 'tests')!r}); sys.path.insert(0, {str(ROOT)!r})
from conftest import random_arm
from flexlink.runtime.backends.compiled import CompiledModel
from flexlink.runtime.model.numeric import NumericModel
from flexlink.runtime.model.parameters import parameter_vector
arm = random_arm(np.random.default_rng(5), (1,), gravity=9.81, damping=True)
cm = CompiledModel(arm)
q, qd = np.array([0.4, 0.02]), np.array([1.0, -0.5])
nm = NumericModel(arm)
assert cm.lib.topology.name == 'r1_n1_g', cm.lib.topology.name
assert np.abs(cm.bias(q, qd)[0] - nm.terms(q, qd)[1][0]).max() < 1e-12 * np.abs(nm.terms(q, qd)[1]).max()
assert abs(cm.energy(q, qd)[0] - nm.energy(q, qd)[0]) < 1e-12 * abs(nm.energy(q, qd)[0])
print('ok', cm.lib.dir)
"""
    env = dict(os.environ, FLEXLINK_CACHE=str(tmp_path / "cache"))
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=600)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "not in generated/" in p.stderr
    assert str(tmp_path) in p.stdout


def test_concurrent_builds_share_one_library(tmp_path):
    code = f"""
import sys; sys.path.insert(0, {str(ROOT)!r})
from flexlink.runtime.backends.compiled import load_library
lib = load_library('r1_n2')
print(lib.module.__file__)
"""
    env = dict(os.environ, FLEXLINK_CACHE=str(tmp_path / "cache"))
    procs = [subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True, env=env) for _ in range(3)]
    outs = [p.communicate(timeout=600) for p in procs]
    assert all(p.returncode == 0 for p in procs), outs
    paths = {o[0].strip() for o in outs}
    assert len(paths) == 1
    built = list((tmp_path / "cache" / "build").glob("*.so"))
    assert len(built) == 1 and not list((tmp_path / "cache" / "build").glob(".*-*"))  # no leftovers


def test_missing_compiler_is_a_clear_error(tmp_path):
    code = f"""
import sys; sys.path.insert(0, {str(ROOT)!r})
from flexlink.runtime.backends.build import CompilerNotFound
from flexlink.runtime.backends.compiled import load_library
try:
    load_library('r1_n2')
except CompilerNotFound as e:
    print('CLEAR:', e)
"""
    env = dict(os.environ, FLEXLINK_CACHE=str(tmp_path / "cache"), CC="no-such-compiler-xyz")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert "CLEAR: no C compiler found" in p.stdout, p.stdout + p.stderr


def test_c_cholesky_refuses_an_indefinite_mass_matrix():
    """The in-C Cholesky checks its pivots: a parameter vector whose M is indefinite (a negative link
    mass, confirmed by numpy's eigenvalues) makes the batch call name the failing row, and a
    positive-definite row beside it still solves."""
    from flexlink.runtime.backends.compiled import CompiledModel, SimulationError
    from flexlink.runtime.model.parameters import parameter_names
    rng = np.random.default_rng(11)
    arm = random_arm(rng, (2, 2), gravity=0.0)
    cm = CompiledModel(arm)
    q, qd, _ = _states(rng, arm, 2)
    tau = np.zeros((2, arm.r))
    bad = cm.p.copy()
    names = parameter_names(arm.modes)
    for k in ("m2", "S2", "I2"):  # link 2 with negative inertia: M loses definiteness
        bad[names.index(k)] *= -50.0
    P = np.vstack([cm.p, bad])
    assert np.linalg.eigvalsh(cm.mass_matrix(q[1], bad)[0]).min() < 0
    assert np.linalg.eigvalsh(cm.mass_matrix(q[0])[0]).min() > 0
    with pytest.raises(SimulationError, match="row 1 is not positive definite"):
        cm.forward_dynamics(q, qd, tau, P)
    good = cm.forward_dynamics(q[:1], qd[:1], tau[:1])
    assert np.all(np.isfinite(good))
