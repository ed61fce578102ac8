"""``flexlink optimize``: the compiled oracle, the Radau element-size rule, minimum time with Radau and
the scenario's ``[optimize.ipopt]`` options.

CI cost: the compiled-oracle tests JIT-compile one state derivative and its derivatives (a few
seconds each, one-mode models); the solves are the small problems of tests/test_optimize*.py."""
import sys
import tomllib

import numpy as np
import pytest

from conftest import ROOT  # noqa: F401  (puts the repository on sys.path)
from flexlink.runtime.scenario.parse import ScenarioError, parse_scenario

sys.path.insert(0, str(ROOT / "tests"))
from test_optimize import TIME  # noqa: E402
from test_optimize_constraints import LINK  # noqa: E402


def _spec(text, name="t"):
    from flexlink.runtime.scenario.optimize import parse_optimize
    sc = parse_scenario(tomllib.loads(text), name)
    return sc, parse_optimize(sc.raw["optimize"], sc.arm)


# ------------------------------------------------------------------ Radau's stability function

@pytest.mark.parametrize("d, pade", [
    # the (d - 1, d) Pade approximants of exp(z), written out (an independent oracle for the
    # function built from the collocation points)
    (1, lambda z: 1 / (1 - z)),
    (2, lambda z: (1 + z / 3) / (1 - 2 * z / 3 + z ** 2 / 6)),
    (3, lambda z: (1 + 2 * z / 5 + z ** 2 / 20) / (1 - 3 * z / 5 + 3 * z ** 2 / 20 - z ** 3 / 60)),
])
def test_stability_modulus_is_the_pade_approximant(d, pade):
    from flexlink.runtime.plan.radau import stability_modulus
    for y in (0.1, 0.7, 2.0, 5.0):
        assert stability_modulus(y, d) == pytest.approx(abs(pade(1j * y)), rel=1e-13)


def test_element_size_rule_meets_the_damping_budget():
    from flexlink.runtime.plan.radau import (DAMPING_BUDGET, MAX_H_OMEGA, element_h_omega,
                                                  numerical_damping)
    # the two-modes-per-link ch2 Example 3 arm: omega T = 1464 rad over the 0.5 s move
    y = element_h_omega(1464.0, 5)
    assert numerical_damping(1464.0, y, 5) == pytest.approx(DAMPING_BUDGET, rel=1e-6)
    assert numerical_damping(1464.0, 1.01 * y, 5) > DAMPING_BUDGET  # the largest such step
    assert 2.0 < y < 2.5  # between the two measured plans' element sizes (0.15 % and 1.0 %)
    # a slow arm: the cap (phase accuracy), not the budget, sets the element
    assert element_h_omega(50.0, 5) == MAX_H_OMEGA
    # more points per element: a larger admissible step
    assert element_h_omega(1464.0, 7) > y


def test_default_elements_follow_the_rule():
    """No ``collocation_h_omega`` in the scenario: the elements per interval come from the budget."""
    import math
    from flexlink.runtime.plan import plan_motion
    from flexlink.runtime.plan.analysis import fastest_rate_at_equilibria, static_equilibrium
    from flexlink.runtime.plan.radau import element_h_omega
    text = LINK.format(g=0.0, initial=0.0, extra='transcription = "radau"\nmax_iter = 1\ncompile = "none"')
    sc, spec = _spec(text)
    q0, t0 = static_equilibrium(sc.arm, spec.initial)
    q1, t1 = static_equilibrium(sc.arm, spec.final)
    wT = fastest_rate_at_equilibria(sc.arm, [(q0, t0), (q1, t1)]) * spec.duration
    plan = plan_motion(sc.arm, spec, show_progress=False)
    assert plan.stats["elements"] == math.ceil(wT / spec.intervals / element_h_omega(wT, 5))


# ------------------------------------------------------------------ the compiled oracle

@pytest.mark.parametrize("transcription", ["radau", "rk4"])
def test_compiled_oracle_gives_the_interpreted_plan(transcription):
    """The same NLP with the state derivative compiled to C: the same iterates up to rounding, so the
    same iteration count and the same optimum (both converge to ipopt's tol = 1e-8 from the same
    start; the objective agrees to far better than the tolerance because the paths coincide)."""
    from flexlink.runtime.plan import plan_motion
    plans = {}
    for comp in ("none", "c"):
        text = LINK.format(g=0.0, initial=0.0, extra=f'transcription = "{transcription}"\ncompile = "{comp}"')
        sc, spec = _spec(text)
        plans[comp] = plan_motion(sc.arm, spec, show_progress=False)
    a, b = plans["none"], plans["c"]
    assert a.success and b.success, (a.status, b.status)
    assert (a.compile, b.compile) == ("none", "c")
    assert a.iterations == b.iterations
    assert b.objective == pytest.approx(a.objective, rel=1e-9)
    assert np.max(np.abs(b.tau - a.tau)) < 1e-6 * np.max(np.abs(a.tau))


def test_auto_compiles_only_large_radau_problems(monkeypatch):
    import flexlink.runtime.plan.solve as opt
    text = LINK.format(g=0.0, initial=0.0, extra='transcription = "radau"\nmax_iter = 1')
    sc, spec = _spec(text)
    assert spec.compile == "auto"
    plan = opt.plan_motion(sc.arm, spec, show_progress=False)
    assert plan.compile == "none" and plan.stats["n_variables"] < opt.AUTO_COMPILE_MIN_VARIABLES
    monkeypatch.setattr(opt, "AUTO_COMPILE_MIN_VARIABLES", plan.stats["n_variables"] - 1)
    assert opt.plan_motion(sc.arm, spec, show_progress=False).compile == "c"  # just above the threshold


def test_a_failed_oracle_compile_falls_back_under_auto_and_is_one_error_under_c(monkeypatch):
    """A compiler that runs but fails on the oracle: "auto" plans with the interpreter and says so,
    "c" is CompilerNotFound (one line); no JIT directory is left behind."""
    import glob
    import tempfile
    import flexlink.runtime.plan.solve as opt
    from flexlink.runtime.backends.build import CompilerNotFound
    real = opt.point_function

    def failing(ca, fsd, p, nx, r, opts=None):
        if opts:
            raise opt.OracleBuildFailed("Compilation failed (simulated)")
        return real(ca, fsd, p, nx, r, opts)

    monkeypatch.setattr(opt, "point_function", failing)
    monkeypatch.setattr(opt, "AUTO_COMPILE_MIN_VARIABLES", 0)
    before = set(glob.glob(f"{tempfile.gettempdir()}/flexlink_jit_*"))
    said = []
    sc, spec = _spec(LINK.format(g=0.0, initial=0.0, extra='transcription = "radau"\nmax_iter = 1'))
    plan = opt.plan_motion(sc.arm, spec, show_progress=False, say=said.append)
    assert plan.compile == "none"
    assert any("could not build the oracle" in m and "interpreted" in m for m in said), said
    sc, spec = _spec(LINK.format(g=0.0, initial=0.0, extra='transcription = "radau"\ncompile = "c"'))
    with pytest.raises(CompilerNotFound) as e:
        opt.plan_motion(sc.arm, spec, show_progress=False)
    assert "\n" not in str(e.value) and 'compile = "none"' in str(e.value)
    assert set(glob.glob(f"{tempfile.gettempdir()}/flexlink_jit_*")) <= before


# ------------------------------------------------------------------ minimum time with Radau

def test_minimum_time_with_radau(tmp_path):
    """Radau with ``hessian = "auto"`` (limited-memory for minimum time: with the exact Hessian this
    problem did not converge in 500 iterations), started from the RK4 shooting solution of the same
    problem, so the solve does not depend on a lucky iterate path. Checked on the solution's
    properties: converged well inside its iteration limit, the duration of RK4 shooting (both
    transcriptions resolve the same dynamics: RK4 at h |lambda| <= 0.25, Radau within its damping
    budget, each to well under 1e-3 of the motion), shorter than the shortest admissible rigid
    quintic, within the torque limits, and the replay lands."""
    from flexlink.runtime.scenario.optimize import run_optimize
    from flexlink.runtime.plan import quintic_min_duration
    text = TIME.replace('compile = "none"', 'compile = "none"\ntranscription = "radau"')
    sc = parse_scenario(tomllib.loads(text), "time_radau")
    s = run_optimize(sc, tmp_path, show_progress=False)
    assert s["success"], s["status"]
    assert s["transcription"] == "radau" and s["hessian"] == "limited-memory"
    assert s["warm_start"] == "rk4 shooting"
    max_iter = sc.raw["optimize"].get("max_iter", 500)  # the default
    assert s["iterations"] <= max_iter // 4, s["iterations"]
    t_rk4 = s["warm_start_duration"]  # the converged RK4 shooting solution it started from
    assert abs(s["duration"] - t_rk4) <= 1e-3 * t_rk4, (s["duration"], t_rk4)
    lim = np.array([5.0, 2.0])
    tq = quintic_min_duration(sc.arm, np.zeros(2), np.array([0.785, -0.785]), lim)
    assert s["duration"] < tq
    assert np.all(np.array(s["max_abs_torque"]) <= lim * (1 + 1e-6))
    for kind in ("rk4", "adaptive"):
        assert s["replay"][kind]["final_abs_error"] < 1e-3, (kind, s["replay"][kind])


# ------------------------------------------------------------------ [optimize.ipopt]

def test_ipopt_options_reach_ipopt():
    from flexlink.runtime.plan import plan_motion
    text = LINK.format(g=0.0, initial=0.0, extra="[optimize.ipopt]\nmax_cpu_time = 1e-9")
    sc, spec = _spec(text)
    assert spec.ipopt == {"max_cpu_time": 1e-9}
    plan = plan_motion(sc.arm, spec, show_progress=False)
    assert plan.status == "Maximum_CpuTime_Exceeded"


@pytest.mark.parametrize("body, where", [
    ('output_file = "/tmp/x"', "optimize.ipopt.output_file"),   # names a file: not allowed
    ('linear_solver = "ma57"', "optimize.ipopt.linear_solver"),
    ('mu_strategy = "fast"', "optimize.ipopt.mu_strategy"),
    ("mumps_pivtol = -1.0", "optimize.ipopt.mumps_pivtol"),
    ("acceptable_iter = 2.5", "optimize.ipopt.acceptable_iter"),
    # inside the type but outside ipopt's range: ipopt would refuse them (an internal error before)
    ("bound_frac = 0.9", "optimize.ipopt.bound_frac"),
    ("mumps_pivtol = 5.0", "optimize.ipopt.mumps_pivtol"),
    ("acceptable_iter = 9223372036854775807", "optimize.ipopt.acceptable_iter"),
    ("limited_memory_max_history = 3000000000", "optimize.ipopt.limited_memory_max_history"),
    ("max_cpu_time = 0.0", "optimize.ipopt.max_cpu_time"),
])
def test_bad_ipopt_options_name_the_option(body, where):
    text = LINK.format(g=0.0, initial=0.0, extra=f"[optimize.ipopt]\n{body}")
    with pytest.raises(ScenarioError) as e:
        _spec(text)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(where), msg


def test_every_allowed_ipopt_option_at_its_range_ends_is_accepted_by_ipopt():
    """The allowlist's ranges are ipopt's: each option at the closed ends of its range (or a value
    inside an open end) is taken by ipopt itself, on a one-variable problem."""
    import casadi as ca
    from flexlink.runtime.schema import validate
    from flexlink.runtime.schema.tables import IPOPT
    x = ca.SX.sym("x")
    for option in IPOPT.keys:
        key = option.name
        if option.choices:
            values = list(option.choices)
        else:
            typ, lo, hi = (float if option.kind == "number" else int), option.low, option.high
            a = lo if not option.low_open else (lo + 1e-3 if typ is float else lo + 1)
            b = hi if not option.high_open and np.isfinite(hi) else a * 10 + 1
            values = [typ(a), typ(b)]
        for v in values:
            opts = {f"ipopt.{k}": w for k, w in validate(IPOPT, {key: v}, "optimize.ipopt").items()}
            opts.update({"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes"})
            solver = ca.nlpsol("s", "ipopt", {"x": x, "f": (x - 1) ** 2}, opts)
            solver(x0=0.0)
            assert solver.stats()["return_status"] != "Invalid_Option", (key, v)
