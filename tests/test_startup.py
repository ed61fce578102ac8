"""A run imports and builds only what it uses (docs/cli.md, ``simulate --no-plot``).

An open-loop ``simulate`` of ch2 Ex3 on a model that is already generated loads neither the control
layer (nor scipy.signal through it), nor sympy (nor the derivation modules of ``flexlink.codegen``),
nor scipy at all (the clamped-mass roots by ``model.brent``, their finite-element check and the
step-size guard's eigenvalues by numpy), and, with ``--no-plot``, not matplotlib; it builds the
numeric model of each arm once.  The checks look at ``sys.modules`` at the end of a run, or at
``python -X importtime``'s list, in a fresh interpreter, never at times.  The numpy and plain-Python
replacements of scipy on that path are checked against scipy here too: the roots bit for bit, the
eigenvalues within bounds derived from the arithmetic.
"""

import functools
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT

SCENARIO = ROOT / "scenarios" / "ch2_ex3.toml"

# modules a compiled open-loop run must not load (what each would mean is in the message)
HEAVY = {
    "sympy": "the derivation (sympy) for a model that is already generated",
    "flexlink.codegen.chain": "the symbolic chain (it imports sympy)",
    "flexlink.codegen.generate": "the emitter (it imports sympy)",
    "scipy.signal": "scipy.signal (the control layer's)",
    "flexlink.runtime.control": "the control layer for an open-loop input",
    "matplotlib": "matplotlib without a figure to draw",
    "scipy": "scipy (the mode roots, their FE check and the step guard run on numpy)",
}

# what `python -X importtime` must not list for `simulate ch2_ex3 --no-plot` (a package or any of its
# sub-modules): the scipy parts the run used to load (scipy.optimize for the mode roots pulled in
# scipy.linalg, scipy.sparse, scipy.spatial.transform, scipy.fft and numpy.f2py), and the rest of HEAVY
NOT_IMPORTED = (
    "scipy",
    "scipy.optimize",
    "scipy.linalg",
    "scipy.sparse",
    "scipy.spatial",
    "scipy.fft",
    "scipy.signal",
    "numpy.f2py",
    "sympy",
    "matplotlib",
    "casadi",
    "dask",
    "pandas",
    "jinja2",
    "flexlink.runtime.control",
    "flexlink.codegen.chain",
    "flexlink.codegen.generate",
)

PROBE = """
import json, sys
from flexlink.runtime.app.cli import main
rc = main(sys.argv[1:])
print(json.dumps({"rc": rc, "modules": sorted(m for m in sys.modules if m in %r)}))
""" % (sorted(HEAVY),)


def _simulate(out, *extra):
    """``flexlink simulate ch2_ex3 --out out`` in a fresh interpreter: (exit code, heavy modules loaded)."""
    proc = subprocess.run(
        [sys.executable, "-c", PROBE, "simulate", str(SCENARIO), "--out", str(out), *extra],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    assert report["rc"] == 0, proc.stderr
    return set(report["modules"])


def _importtime_modules(out, *extra):
    """The module names ``python -X importtime -m flexlink simulate ch2_ex3`` lists (its stderr)."""
    proc = subprocess.run(
        [sys.executable, "-X", "importtime", "-m", "flexlink", "simulate", str(SCENARIO), "--out", str(out), *extra],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert proc.returncode == 0, proc.stderr
    names = set()
    for line in proc.stderr.splitlines():  # "import time: self [us] | cumulative | imported package"
        if line.startswith("import time:") and line.count("|") == 2:
            names.add(line.rsplit("|", 1)[1].strip())
    names.discard("imported package")  # the header
    return names


def _loaded(names, package):
    return sorted(n for n in names if n == package or n.startswith(package + "."))


@pytest.mark.slow  # a fresh interpreter loading numpy and the compiled model, under -X importtime
def test_no_plot_run_imports_no_heavy_module(tmp_path):
    names = _importtime_modules(tmp_path / "out", "--no-plot")
    # the list is read right: the run's own modules and numpy are in it
    assert {"numpy", "flexlink.runtime.model.brent", "flexlink.runtime.backends.compiled"} <= names
    loaded = {m: _loaded(names, m) for m in NOT_IMPORTED}
    assert not any(loaded.values()), {m: v[:3] for m, v in loaded.items() if v}
    assert (tmp_path / "out" / "timeseries.csv").is_file()


def _without_timing(summary_path):
    summary = json.loads(summary_path.read_text())
    summary.pop("wall_time_s")  # the one value that depends on the machine
    return summary


@pytest.mark.slow  # two fresh interpreters, each loading numpy and the compiled model
def test_open_loop_run_imports_only_what_it_uses(tmp_path):
    bare = _simulate(tmp_path / "bare", "--no-plot")
    assert not bare, "loaded " + "; ".join(HEAVY[m] for m in sorted(bare))
    assert not (tmp_path / "bare" / "plot.png").exists()
    for name in ("timeseries.csv", "summary.json", "geometry.json"):
        assert (tmp_path / "bare" / name).is_file(), name

    # the probe sees a heavy import when there is one: the figure brings matplotlib, and only it
    plotted = _simulate(tmp_path / "plotted")
    assert plotted == {"matplotlib"}
    assert (tmp_path / "plotted" / "plot.png").is_file()
    # and --no-plot changes nothing else
    for name in ("timeseries.csv", "geometry.json"):
        assert (tmp_path / "bare" / name).read_bytes() == (tmp_path / "plotted" / name).read_bytes(), name
    assert _without_timing(tmp_path / "bare" / "summary.json") == _without_timing(tmp_path / "plotted" / "summary.json")


@pytest.mark.slow  # a whole run on each backend
def test_numeric_model_built_once_per_arm(tmp_path, monkeypatch):
    """Load, run and write ch2 Ex3 (the step-size guard, the parameter vector of the compiled model or
    the numeric path, the rigid counterpart's input torques, the deflection check, the drawing):
    ``NumericModel.__init__`` runs once for the scenario's arm and once for its rigid counterpart."""
    from flexlink.runtime.scenario.guards import load_checked
    from flexlink.runtime.scenario.run import run_scenario
    from flexlink.runtime.model import numeric

    built = []
    init = numeric.NumericModel.__init__

    def counting(self, arm):
        built.append(arm)
        init(self, arm)

    monkeypatch.setattr(numeric.NumericModel, "__init__", counting)
    # ch2 Ex3 cut to its first 50 ms (the numpy path's 625 steps take seconds): every construction site
    # is on the way whatever the length
    text = SCENARIO.read_text(encoding="utf-8")
    assert "\nt_final = 0.5\n" in text
    short = tmp_path / "ch2_ex3_short.toml"
    short.write_text(text.replace("\nt_final = 0.5\n", "\nt_final = 0.05\n"), encoding="utf-8")
    for backend in ("auto", "numeric"):
        built.clear()
        sc = load_checked(short)
        run = run_scenario(sc, backend, say=lambda msg: None)
        run.write(tmp_path / backend, plot=False)
        ids = [id(arm) for arm in built]
        assert len(ids) == len(set(ids)), f"{backend}: an arm's numeric model was built {len(ids)} times"
        assert [a for a in built if a is sc.arm] == [sc.arm], backend
        assert [a for a in built if a is not sc.arm] == [sc.arm.rigid_counterpart()], backend


def test_numeric_model_is_shared_not_stale():
    """``numeric_model`` gives one model per Arm object; a variant (``with_link``) is a new arm with
    its own model, whose matrices differ where the change says."""
    import numpy as np

    from flexlink.runtime.scenario.guards import load_checked
    from flexlink.runtime.model.numeric import NumericModel, numeric_model

    arm = load_checked(SCENARIO).arm
    assert numeric_model(arm) is numeric_model(arm)
    heavier = arm.with_link(1, tip_mass=3.0)
    assert numeric_model(heavier) is not numeric_model(arm)
    q = np.zeros(arm.nq)
    # the shared model is the one a fresh construction gives, bit for bit
    np.testing.assert_array_equal(numeric_model(heavier).mass_matrix(q), NumericModel(heavier).mass_matrix(q))
    assert not np.array_equal(numeric_model(heavier).mass_matrix(q), numeric_model(arm).mass_matrix(q))


# ---------------------------------------------------------------------------------------------------
# the replacements of scipy on the run's path give scipy's numbers
# ---------------------------------------------------------------------------------------------------

EPS = np.finfo(float).eps


@functools.cache
def _shipped_arms():
    from flexlink.runtime.scenario.parse import load_scenario

    return [(p.stem, load_scenario(p).arm) for p in sorted((ROOT / "scenarios").glob("*.toml"))]


@functools.cache
def _clamped_links():
    """``(name, L, rho, EI, modes, boundary tip mass, tip inertia)`` of every clamped-mass or clamped-free
    flexible link of the shipped scenarios (the families ``clamped_mass_modes`` serves)."""
    out = []
    for name, arm in _shipped_arms():
        for i, lk in enumerate(arm.links):
            if lk.modes and lk.mode_family in ("clamped-mass", "clamped-free"):
                mt, jt = arm.boundary_tip_load(i) if lk.mode_family == "clamped-mass" else (0.0, 0.0)
                out.append((f"{name} link {i + 1}", lk.length, lk.mass_per_length, lk.EI, lk.modes, mt, jt))
    assert len(out) >= 15  # ch2 and its variants, ch5, ch6, the optimize scenarios (ch3/ch4 are slewing)
    return out


@pytest.mark.slow  # the first user of _shipped_arms: it loads every shipped scenario (their modes, their checks)
def test_brent_root_is_scipys_brentq_bit_for_bit():
    """The same doubles as ``scipy.optimize.brentq`` (same steps, same arithmetic order): on every
    sign change the clamped-mass scan finds for the shipped links, on the slewing family's equation
    and on random brackets of smooth functions, at the tolerances the families use and at scipy's
    defaults."""
    from scipy.optimize import brentq

    from flexlink.runtime.model.brent import brent_root
    from flexlink.runtime.model.mode_families import characteristic_determinant, slewing_determinant

    cases = []
    for _, L, rho, _, n, mt, jt in _clamped_links():
        fun = lambda Y, L=L, rho=rho, mt=mt, jt=jt: characteristic_determinant(Y, rho, L, mt, jt)  # noqa: E731
        grid = np.concatenate([np.geomspace(1e-5, 0.5, 600), np.arange(0.5, (n + 2) * np.pi, 2e-3)])
        vals = fun(grid)
        for i in np.nonzero(np.signbit(vals[:-1]) != np.signbit(vals[1:]))[0][: n + 1]:
            cases.append((fun, grid[i], grid[i + 1], 1e-15, 1e-15))
    slew = lambda y: float(slewing_determinant(np.array([y]), 1.2, 0.7, 0.05, 0.1, 1e-3)[0])  # noqa: E731
    grid = np.linspace(0.5, 12.0, 737)
    vals = np.array([slew(y) for y in grid])
    for i in np.nonzero(np.signbit(vals[:-1]) != np.signbit(vals[1:]))[0]:
        cases.append((slew, grid[i], grid[i + 1], 1e-14, 4 * EPS))
    rng = np.random.default_rng(24)
    for c in rng.uniform(0.05, 3.0, 40):
        cases.append((lambda x, c=c: math.cos(x) - c * x, -0.3, 2.0, 2e-12, 4 * EPS))  # one root on [-0.3, 2]
        cases.append((lambda x, c=c: x**3 - c, 0.0, 2.0, 1e-6, 1e-6))
        fun = lambda x, c=c: math.exp(x) - 2 - c * x * x  # noqa: E731
        if math.copysign(1.0, fun(-1.0)) != math.copysign(1.0, fun(0.9)):
            cases.append((fun, -1.0, 0.9, 5e-324, 1e-15))
    assert len(cases) > 150
    differ = []
    for fun, a, b, xtol, rtol in cases:
        ref = brentq(fun, a, b, xtol=xtol, rtol=rtol, maxiter=200)
        got = brent_root(fun, a, b, xtol=xtol, rtol=rtol, maxiter=200)
        if got != ref:
            differ.append((a, b, got, ref))
    assert not differ, differ[:3]


def test_brent_root_refuses_what_brentq_refuses():
    from flexlink.runtime.model.brent import brent_root

    with pytest.raises(ValueError, match="different signs"):
        brent_root(lambda x: x * x + 1.0, -1.0, 1.0)
    with pytest.raises(ValueError, match="rtol too small"):
        brent_root(lambda x: x, -1.0, 1.0, rtol=EPS)
    with pytest.raises(ValueError, match="NaN"):
        brent_root(lambda x: math.nan if x > 0.1 else x, -1.0, 1.0)
    with pytest.raises(RuntimeError, match="no convergence"):
        brent_root(lambda x: math.copysign(1.0, x - 1e-3), -1.0, 1.0, xtol=1e-300, rtol=4 * EPS, maxiter=3)
    assert brent_root(lambda x: x, 0.0, 1.0) == 0.0  # an end that is a root is returned as it is


def test_clamped_fe_check_within_its_bound_of_the_exact_pencil():
    """``_clamped_fe_frequencies`` against the pencil's eigenvalues in 40-digit arithmetic (mpmath), on
    the shipped links discretized with 2 elements per mode and at least 6 (so mpmath stays fast):
    within the rounding bound it returns with them (derived in its docstring)."""
    import mpmath

    from flexlink.runtime.model.beam_fe import _beam_fe_pencil, _clamped_fe_frequencies

    mpmath.mp.dps = 40
    seen = set()
    for name, L, rho, EI, n, mt, jt in _clamped_links():
        if (L, rho, EI, n, mt, jt) in seen:
            continue
        seen.add((L, rho, EI, n, mt, jt))
        ne = max(6, 2 * n)
        K, M = _beam_fe_pencil(L, rho, EI, mt, jt, ne, None)
        C = mpmath.cholesky(mpmath.matrix(M.tolist()))  # the doubles of K and M, exactly
        Ci = mpmath.inverse(C)
        S = Ci * mpmath.matrix(K.tolist()) * Ci.T
        exact = np.sqrt(sorted(float(v) for v in mpmath.eigsy((S + S.T) / 2, eigvals_only=True))[:n])
        got, bound = _clamped_fe_frequencies(L, rho, EI, mt, jt, ne, n)
        assert np.all(np.abs(got - exact) <= bound * exact), (name, got, exact, bound)
        assert np.all(bound < 1e-4), (name, bound)  # the bound is a useful one


@pytest.mark.slow  # scipy's and numpy's FE frequencies of every shipped link at 80 to 192 dofs
def test_clamped_fe_check_verdict_does_not_depend_on_the_solver():
    """On every shipped clamped link at the check's discretization: the analytic roots pass the check
    (rtol = 1e-3) with the numpy frequencies' disagreement plus their bound, so they pass it with the
    exact pencil's frequencies too; scipy's frequencies pass it; and numpy's agree with scipy's to
    1e-7 (what the two reductions leave: scipy's direct one alone is good to about its
    ``3 ndof eps sqrt(kappa) w_max^2 / w_i^2``, 1e-2 on some low modes, but does far better)."""
    from flexlink.runtime.model.mode_families import (
        _clamped_fe_frequencies,
        beam_fe_frequencies,
        clamped_mass_modes,
    )

    for name, L, rho, EI, n, mt, jt in _clamped_links():
        ne = max(40, 12 * n)
        got, bound = _clamped_fe_frequencies(L, rho, EI, mt, jt, ne, n)
        analytic = clamped_mass_modes(L, rho, EI, n, mt, jt, check=False).betas ** 2 * np.sqrt(EI / rho)
        assert np.all(np.abs(analytic - got) / got + bound < 1e-3), (name, analytic, got, bound)
        ref = beam_fe_frequencies(L, rho, EI, mt, jt, n_elements=ne, count=n)
        assert np.allclose(analytic, ref, rtol=1e-3), name
        np.testing.assert_allclose(got, ref, rtol=1e-7, atol=0, err_msg=name)


def test_fastest_linear_rate_is_scipys(monkeypatch):
    """``fastest_linear_rate`` (numpy's geev) against scipy.linalg.eig on the same matrix, for every
    shipped arm at rest: within ``10 ndof eps |A|_F cond(s)`` of the largest |s|, ``cond(s) = 1/|y^H x|``
    of its unit left and right eigenvectors (a backward-stable eigensolver's first-order error bound)."""
    import scipy.linalg

    from flexlink.runtime.model import stability

    seen = []
    eigvals = np.linalg.eigvals

    def recording(a):
        seen.append(np.array(a))
        return eigvals(a)

    monkeypatch.setattr(stability.np.linalg, "eigvals", recording)
    for name, arm in _shipped_arms():
        seen.clear()
        rate = stability.fastest_linear_rate(arm)
        A = seen[-1]  # the rate's matrix: its eigenvalues are the function's last step
        w, vl, vr = scipy.linalg.eig(A, left=True, right=True)
        k = int(np.argmax(np.where(np.isfinite(w), np.abs(w), -1.0)))
        cond = 1.0 / abs(np.vdot(vl[:, k], vr[:, k]))  # eig's vectors have unit 2-norm
        tol = 10 * A.shape[0] * EPS * np.linalg.norm(A) * cond
        assert abs(rate - abs(w[k])) <= tol, (name, rate, abs(w[k]), tol)
