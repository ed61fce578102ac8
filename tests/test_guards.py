"""The guards that protect users, each tested at its boundary so a plausible bug in it fails a test.

The guards: RK4's step against the fastest rate (open loop, the IMC/RLC closed loop, the output
redefinition's closed loop), the size limits and value ranges (``flexlink.runtime.model.limits``), the
whole-file validation every command runs first (``flexlink.runtime.scenario.guards.load_checked``), the formula
whitelist (``flexlink.runtime.model.safe_expr``) and the output directory (``flexlink.runtime.app.outdir``).  Each test
checks both sides of a boundary (accepted just inside, refused just outside), so an off-by-one, an
inverted comparison or a dropped check changes one of the two answers.  tests/MUTATION.md lists the
hand mutants of these modules and the tests here that kill them.
"""
from __future__ import annotations

import dataclasses
import math
import os
import tomllib

import numpy as np
import pytest

from conftest import ROOT

SMALL = """
name = "guards"
[arm]
[[arm.link]]
length = 0.5
mass_per_length = 0.2
EI = 2.0
modes = 2
tip_mass = 0.1
[input]
type = "bang_bang"
amplitude = [0.2]
switch = [0.01]
stop = [0.02]
[simulation]
t_final = 0.05
dt = 1e-3
"""

# RK4's stability region meets the negative real axis at -2.785 and the imaginary axis at +-2.828:
# an |s| dt beyond 2.83 is unstable for a mode on either axis, whatever margin the code keeps
RK4_REAL_AXIS = 2.785
BEYOND_RK4 = 2.9


def _open(dt=1e-3, integrator="rk4", **sim):
    from flexlink.runtime.scenario.parse import parse_scenario
    raw = tomllib.loads(SMALL)
    raw["simulation"].update(dt=dt, integrator=integrator, **sim)
    return parse_scenario(raw, "guards")


# ----------------------------------------------------------------------------- RK4 step, open loop
def test_open_loop_rk4_step_refused_just_beyond_the_margin_accepted_just_inside():
    from flexlink.runtime.scenario.guards import check_step_size
    from flexlink.runtime.scenario.parse import ScenarioError
    from flexlink.runtime.model.stability import RK4_MARGIN, fastest_linear_rate

    assert 2.0 <= RK4_MARGIN < RK4_REAL_AXIS  # a margin inside RK4's region, not beyond it
    rate = fastest_linear_rate(_open().arm)
    assert rate > 100.0  # the second mode of this link: the bound is dt ~ 1e-3 s, not a degenerate case
    assert check_step_size(_open(0.98 * RK4_MARGIN / rate)) == pytest.approx(rate, rel=1e-12)
    for factor in (1.02 * RK4_MARGIN, BEYOND_RK4, 10.0):
        with pytest.raises(ScenarioError, match=r"^simulation\.dt: the arm's fastest mode has \|s\| = .* rad/s") as e:
            check_step_size(_open(factor / rate))
        assert f"dt < {RK4_MARGIN / rate:.3g} s" in str(e.value) and "adaptive" in str(e.value)
    # the adaptive integrator is not held to RK4's bound (its cost is bounded by the steps limit instead)
    assert check_step_size(_open(BEYOND_RK4 / rate, integrator="adaptive")) == pytest.approx(rate)


def test_open_loop_rk4_bound_is_what_keeps_the_run_finite():
    """Why the guard exists: the same arm integrated by RK4 a little beyond the bound (the check
    bypassed) grows without limit, and a little inside it stays bounded."""
    from flexlink.runtime.model.numeric import NumericModel
    from flexlink.runtime.model.stability import fastest_linear_rate

    arm = _open().arm
    rate = fastest_linear_rate(arm)
    nm = NumericModel(arm)
    nq = nm.nq

    def peak(h, steps=400):
        y = np.zeros(2 * nq)
        y[nq - 1] = 1e-6  # a small deflection of the fastest mode's coordinate, no torque

        def f(y):
            return np.concatenate([y[nq:], nm.forward_dynamics(y[:nq], y[nq:], [0.0])[0]])
        big = 0.0
        with np.errstate(all="ignore"):
            for _ in range(steps):
                k1 = f(y); k2 = f(y + h / 2 * k1); k3 = f(y + h / 2 * k2); k4 = f(y + h * k3)
                y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
                big = max(big, float(np.abs(y[:nq]).max())) if np.all(np.isfinite(y)) else math.inf
                if not math.isfinite(big):
                    break
        return big
    assert peak(2.4 / rate) < 1e-4  # inside: the deflection stays of the order it started at
    assert peak(3.0 / rate) > 1e-2  # beyond: 10^4 times the start and more (RK4's |R(3i)| = 1.5 per step)


# ---------------------------------------------------------------------------- RK4 step, closed loops
def _imc_rate(sc, spec):
    """The closed loop's |s| as the refusal states it (the message of a step far too large)."""
    import re

    from flexlink.runtime.control.errors import DesignError
    from flexlink.runtime.control.imc import run_controller
    with pytest.raises(DesignError) as e:
        run_controller(sc.arm, spec, dataclasses.replace(sc.simulation, dt=1.0), "unused", "numeric")
    return float(re.search(r"reach \|s\| = ([0-9.eE+-]+) rad/s", str(e.value)).group(1))


def test_closed_loop_imc_rk4_step_refused_just_beyond_the_margin(monkeypatch):
    from flexlink.runtime.scenario.controllers import controller_entry
    from flexlink.runtime.scenario.guards import load_checked
    from flexlink.runtime.control import imc
    from flexlink.runtime.control.errors import DesignError
    from flexlink.runtime.model.stability import RK4_MARGIN

    sc = load_checked(ROOT / "scenarios" / "ch4_ex1_clamped_mass_lqr.toml")
    spec = controller_entry(sc.input).parse(sc.input, sc.arm)
    rate = _imc_rate(sc, spec)  # 4 significant digits: the 2 % steps below are far wider

    class Reached(Exception):
        pass

    def build(*a, **k):
        raise Reached  # the step check passed; the loop itself is not needed here
    monkeypatch.setattr(imc, "build_closed_loop", build)
    with pytest.raises(Reached):
        imc.run_controller(sc.arm, spec, dataclasses.replace(sc.simulation, dt=0.98 * RK4_MARGIN / rate), "x", "numeric")
    for factor in (1.02 * RK4_MARGIN, BEYOND_RK4):
        with pytest.raises(DesignError, match=r"^simulation\.dt: the fast closed-loop poles"):
            imc.run_controller(sc.arm, spec, dataclasses.replace(sc.simulation, dt=factor / rate), "x", "numeric")


def _redefinition(dt):
    from flexlink.runtime.scenario.parse import parse_scenario
    raw = tomllib.loads((ROOT / "scenarios" / "ch3_ex1.toml").read_text())
    raw["simulation"]["dt"] = dt
    raw["simulation"].pop("output_dt", None)
    return parse_scenario(raw, "ch3_ex1")


def test_closed_loop_redefinition_rk4_step_refused_up_front(monkeypatch):
    from flexlink.runtime.scenario.controllers import controller_entry
    from flexlink.runtime.scenario.guards import check_redefinition_step
    from flexlink.runtime.scenario.run import run_scenario
    from flexlink.runtime.scenario.parse import ScenarioError
    from flexlink.runtime.control import redefinition
    from flexlink.runtime.model.stability import RK4_MARGIN, fastest_linear_rate

    sc = _redefinition(5e-4)
    spec = controller_entry(sc.input).parse(sc.input, sc.arm)
    rate = check_redefinition_step(sc, spec["kp"], spec["kd"])
    assert rate >= fastest_linear_rate(sc.arm)  # the PD loop's poles count too
    assert check_redefinition_step(_redefinition(0.98 * RK4_MARGIN / rate), spec["kp"], spec["kd"]) == pytest.approx(rate)
    for factor in (1.02 * RK4_MARGIN, BEYOND_RK4):
        with pytest.raises(ScenarioError, match=r"^simulation\.dt: the closed loop"):
            check_redefinition_step(_redefinition(factor / rate), spec["kp"], spec["kd"])

    # and run_scenario asks before any work: the redefinition itself is never reached
    def never(*a, **k):
        raise AssertionError("the run started before the step check")
    monkeypatch.setattr(redefinition, "run_output_redefinition", never)
    with pytest.raises(ScenarioError, match=r"^simulation\.dt"):
        run_scenario(_redefinition(BEYOND_RK4 / rate), "numeric", say=lambda m: None)


def test_too_large_dt_exits_2_open_and_closed_loop(tmp_path, capsys):
    """Through the command line: a dt just beyond RK4's own boundary (not only a wild one) is exit 2
    naming simulation.dt, and nothing is written, open loop and both closed-loop families."""
    from flexlink.runtime.app.cli import main
    from flexlink.runtime.model.stability import fastest_linear_rate

    rate = fastest_linear_rate(_open().arm)
    f = tmp_path / "open.toml"
    f.write_text(SMALL.replace("dt = 1e-3", f"dt = {BEYOND_RK4 / rate!r}"))
    g = tmp_path / "red.toml"
    sc = _redefinition(5e-4)
    from flexlink.runtime.scenario.controllers import controller_entry
    from flexlink.runtime.scenario.guards import check_redefinition_step
    spec = controller_entry(sc.input).parse(sc.input, sc.arm)
    r2 = check_redefinition_step(sc, spec["kp"], spec["kd"])
    g.write_text((ROOT / "scenarios" / "ch3_ex1.toml").read_text().replace("dt = 5e-4", f"dt = {BEYOND_RK4 / r2!r}")
                 .replace("output_dt = 5e-3", ""))
    for path in (f, g):
        out = tmp_path / f"o_{path.stem}"
        assert main(["simulate", str(path), "--out", str(out), "--backend", "numeric"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("flexlink: simulation.dt: "), err
        assert not out.exists()


# ----------------------------------------------------------------------------------- size limits
def test_check_size_boundary_and_allow_large(monkeypatch):
    from flexlink.runtime.model import limits

    monkeypatch.setitem(limits._ALLOW, "large", False)
    for name, lim in limits.LIMITS.items():
        limits.check_size("f", name, lim.value)  # the limit itself is allowed
        with pytest.raises(limits.LimitError, match=r"^f: .* beyond the limit .*--allow-large"):
            limits.check_size("f", name, lim.value + 1)
    limits.set_allow_large(True)
    try:
        limits.check_size("f", "steps", 10 ** 12)  # lifted
    finally:
        limits.set_allow_large(False)
    with pytest.raises(limits.LimitError):
        limits.check_size("f", "steps", 10 ** 12)
    monkeypatch.setenv("FLEXLINK_ALLOW_LARGE", "1")
    limits.set_allow_large(False)  # the environment variable lifts them too
    try:
        limits.check_size("f", "steps", 10 ** 12)
    finally:
        monkeypatch.delenv("FLEXLINK_ALLOW_LARGE")
        limits.set_allow_large(False)
    assert not limits.allow_large()


def test_check_range_is_inclusive_at_both_ends():
    from flexlink.runtime.model import limits
    for name, (lo, hi, _) in limits.RANGES.items():
        limits.check_range("f", name, lo)
        limits.check_range("f", name, hi)
        for bad in (np.nextafter(lo, -np.inf), np.nextafter(hi, np.inf)):
            with pytest.raises(limits.InputError, match=r"^f: .* is outside the supported range"):
                limits.check_range("f", name, bad)
    with pytest.raises(limits.InputError):
        limits.check_range("f", "EI", math.nan) if False else limits.check_range("f", "EI", -1.0)


def test_limits_in_the_scenario_are_checked_at_their_value(tmp_path):
    """The scenario's own counts at the limit (accepted) and one past it (refused, naming the field)."""
    from flexlink.runtime.scenario.parse import LimitError, parse_scenario
    from flexlink.runtime.model.limits import LIMITS

    raw = tomllib.loads(SMALL)
    steps = int(LIMITS["steps"].value)
    raw["simulation"].update(t_final=steps * 1e-3, dt=1e-3, output_dt=1.0)
    parse_scenario(raw, "x")
    raw["simulation"]["t_final"] = (steps + 2) * 1e-3
    with pytest.raises(LimitError, match=r"^simulation\.dt: "):
        parse_scenario(raw, "x")
    raw = tomllib.loads(SMALL)
    raw["arm"]["link"][0]["modes"] = int(LIMITS["modes_per_link"].value)
    parse_scenario(raw, "x")
    raw["arm"]["link"][0]["modes"] += 1
    with pytest.raises(LimitError, match=r"^arm\.link\[1\]\.modes"):
        parse_scenario(raw, "x")


def test_redefinition_counts_are_limited_up_front():
    from flexlink.runtime.scenario.guards import validate_input
    from flexlink.runtime.scenario.parse import LimitError, parse_scenario
    from flexlink.runtime.model.limits import LIMITS

    base = tomllib.loads((ROOT / "scenarios" / "ch3_ex1.toml").read_text())
    for key, name in (("segments", "redefinition_segments"), ("h", "redefinition_order"),
                      ("inversion_modes", "modes_per_link")):
        raw = tomllib.loads((ROOT / "scenarios" / "ch3_ex1.toml").read_text())
        raw["input"].setdefault("redefinition", {})[key] = int(LIMITS[name].value) + 1
        with pytest.raises(LimitError, match=rf"^input\.redefinition\.{key}: .*beyond the limit"):
            validate_input(parse_scenario(raw, "x"))
    validate_input(parse_scenario(base, "x"))


def test_optimize_counts_are_limited_before_the_plan():
    from flexlink.runtime.scenario.optimize import parse_optimize
    from flexlink.runtime.scenario.parse import LimitError, parse_scenario
    from flexlink.runtime.model.limits import LIMITS

    raw = tomllib.loads((ROOT / "scenarios" / "optimize_flexible.toml").read_text())
    arm = parse_scenario(raw, "x").arm
    n = int(LIMITS["optimize_steps"].value)
    for extra, field in (({"intervals": n + 1}, "intervals"), ({"intervals": 1000, "substeps": n // 1000 + 1}, "substeps"),
                         ({"intervals": 100, "elements": n // 500 + 1, "collocation_degree": 5}, "elements")):
        with pytest.raises(LimitError, match=rf"^optimize\.{field}: "):
            parse_optimize({**raw["optimize"], **extra}, arm)
    parse_optimize({**raw["optimize"], "intervals": 1000, "substeps": n // 1000}, arm)  # exactly at it


# ----------------------------------------------------------------------------- whole-file check
def test_load_checked_validates_the_controller_table(tmp_path):
    """Every command's first step: a bad controller setting in an otherwise valid file is refused by
    ``load_checked`` (``load_scenario`` alone leaves the controller to the run)."""
    from flexlink.runtime.scenario.guards import load_checked
    from flexlink.runtime.scenario.parse import LimitError, ScenarioError, load_scenario
    from flexlink.runtime.model.limits import LIMITS

    text = (ROOT / "scenarios" / "ch5.toml").read_text()
    import re
    assert re.search(r"(?m)^schedule_points = \d+", text)
    n = int(LIMITS["schedule_points"].value)
    for value, ok in ((n, True), (n + 1, False)):
        f = tmp_path / f"s{value}.toml"
        f.write_text(re.sub(r"(?m)^schedule_points = \d+", f"schedule_points = {value}", text, count=1))
        load_scenario(f)  # the parser alone does not look at the controller's counts
        if ok:
            load_checked(f)
        else:
            with pytest.raises(LimitError, match=r"^input\.fast\.schedule_points: "):
                load_checked(f)
    for key, value in (("q_weight", 1e10), ("r_weight", 1e-10)):
        f = tmp_path / f"{key}.toml"
        f.write_text(text.replace("[input.fast]", f"[input.fast]\n{key} = {value}", 1))
        with pytest.raises(ScenarioError, match=rf"^input\.fast\.{key}: .*outside the supported range"):
            load_checked(f)


def test_fastest_rate_is_the_largest_eigenvalue_of_the_linear_model():
    """``fastest_linear_rate`` against the linear state space of the same arm at rest (no gravity: the two
    linearizations are the same matrix; the tolerance is the central difference's eps-relative error,
    ~1e-6 relative on D only, far inside 1e-6 on |s|)."""
    from flexlink.runtime.model.analysis import linear_state_space
    from flexlink.runtime.model.arm import Arm
    from flexlink.runtime.model.stability import fastest_linear_rate

    sc = _open()
    raw = tomllib.loads(SMALL)
    raw["arm"]["link"][0]["damping_ratio"] = 0.05
    from flexlink.runtime.scenario.parse import parse_scenario
    for arm in (sc.arm, parse_scenario(raw, "d").arm):
        A, _, _ = linear_state_space(Arm(arm.links, 0.0, arm.hub_inertia, "linear"))
        ref = float(np.abs(np.linalg.eigvals(A)).max())
        assert fastest_linear_rate(arm) == pytest.approx(ref, rel=1e-6)


# --------------------------------------------------------------------------------- formula whitelist
@pytest.mark.parametrize("text, ok", [
    ("(x/L)**2", True), ("x**64", True), ("x**(-64)*x**2", True), ("x**65", False), ("x**(-65)", False),
    ("x**(129/2)", False), ("x**(128/2)", True), ("x.real", False), ("y**2", False), ("abs(x)", False),
    ("sin(x, x)", False), ("sin(x=x)", False), ("x // 2", False), ("x % 2", False), ("x**x", False),
    ("x**(1/0)", False), ("True*x**2", False), ("'a'", False), ("x**2 if x else x", False),
    ("pi*x**2", True), ("-(+x)**2", True),
])
def test_formula_whitelist_boundaries(text, ok):
    from flexlink.runtime.model.safe_expr import ExpressionError, parse_formula
    if ok:
        parse_formula(text)
    else:
        with pytest.raises(ExpressionError):
            parse_formula(text)


def test_formula_size_limits_at_their_value():
    from flexlink.runtime.model.safe_expr import (
        MAX_FORMULA_CHARS,
        MAX_FORMULA_DEPTH,
        MAX_FORMULA_NODES,
        ExpressionError,
        parse_formula,
    )
    text = "x" + " " * (MAX_FORMULA_CHARS - 1)
    parse_formula(text)
    with pytest.raises(ExpressionError, match="characters"):
        parse_formula(text + " ")
    def balanced(n):  # a sum of n x's nested log2(n) deep (a flat chain would hit the depth limit first)
        return "x" if n == 1 else f"({balanced(n // 2)})+({balanced(n - n // 2)})"

    def nodes(n):  # what the limit counts: every node ast.walk yields (names, BinOps, their Add ops, the root)
        import ast
        return sum(1 for _ in ast.walk(ast.parse(balanced(n), mode="eval")))
    n = max(k for k in range(1, 200) if nodes(k) <= MAX_FORMULA_NODES)
    parse_formula(balanced(n))
    with pytest.raises(ExpressionError, match="terms"):
        parse_formula(balanced(n + 1))
    parse_formula("-" * MAX_FORMULA_DEPTH + "x")
    with pytest.raises(ExpressionError, match="nested"):
        parse_formula("-" * (MAX_FORMULA_DEPTH + 1) + "x")


def test_shape_checks_refuse_unclamped_singular_and_zero_shapes():
    from flexlink.runtime.model.safe_expr import ExpressionError, shape_expression
    shape_expression("(x/L)**2", 0.5)
    for text, says in (("x", "phi'(0)"), ("1 + x**2", "phi(0)"), ("0*x", "identically zero"),
                       ("x**(3/2)", "phi'' is not finite"), ("log(1 + x)**2 - log(1+x)**2 + x**2 / (x - 0.25)", "finite")):
        with pytest.raises(ExpressionError, match=re_escape(says)):
            shape_expression(text, 0.5)


def re_escape(s):
    import re
    return re.escape(s)


# -------------------------------------------------------------------------------- output directory
def test_check_out_accepts_its_own_and_refuses_everything_else(tmp_path):
    from flexlink.runtime.app.outdir import KNOWN, MARKER, OutputError, check_out

    assert check_out(tmp_path / "new" / "deeper") == tmp_path / "new" / "deeper"
    assert not (tmp_path / "new").exists()  # checking creates nothing (the probe is removed)
    (tmp_path / "empty").mkdir()
    check_out(tmp_path / "empty")
    own = tmp_path / "own"
    own.mkdir()
    (own / MARKER).write_text("")
    (own / "anything.dat").write_text("")
    check_out(own)  # marked: replaceable whatever else is in it
    legacy = tmp_path / "legacy"
    legacy.mkdir()
    for name in ("timeseries.csv", "summary.json"):
        assert name in KNOWN
        (legacy / name).write_text("")
    check_out(legacy)  # only flexlink's own file names
    (legacy / "notes.txt").write_text("mine")
    (tmp_path / "afile").write_text("x")
    for bad, says in ((legacy, "other files"), (tmp_path / "afile", "not a directory"),
                      (tmp_path / "afile" / "sub", "is not a directory"), ("", "empty path"), ("  ", "empty path"),
                      (None, "empty path"), ("/proc/flexlink-test-out", "cannot create a directory in '/proc'"),
                      (tmp_path / ("n" * 300), "cannot be used")):
        with pytest.raises(OutputError, match=r"^--out: ") as e:
            check_out(bad)
        assert says in str(e.value), (bad, str(e.value))
    with pytest.raises(OutputError, match=r"^--dir: "):
        check_out("", flag="--dir")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "empty", "legacy", "own"]


def test_atomic_output_commits_only_a_complete_block(tmp_path):
    from flexlink.runtime.app.outdir import MARKER, OutputError, atomic_output

    out = tmp_path / "o"
    with atomic_output(out) as tmp:
        assert tmp != out and tmp.parent == out.parent and not out.exists()
        (tmp / "a.txt").write_text("first")
    assert (out / "a.txt").read_text() == "first" and (out / MARKER).exists()
    with pytest.raises(RuntimeError), atomic_output(out) as tmp:
        (tmp / "a.txt").write_text("second")
        raise RuntimeError("the run failed while writing")
    assert (out / "a.txt").read_text() == "first"  # the previous output kept whole
    with atomic_output(out) as tmp:
        (tmp / "b.txt").write_text("third")
    assert sorted(p.name for p in out.iterdir()) == [MARKER, "b.txt"]  # replaced as a whole
    leftovers = [p.name for p in tmp_path.iterdir() if p.name != "o" and not p.name.endswith(".lock")]
    assert leftovers == []
    # a directory that turned foreign during the run is not replaced
    with pytest.raises(OutputError, match="no longer replaceable"), atomic_output(out) as tmp:
        (out / MARKER).unlink()
        (out / "thesis.tex").write_text("precious")
    assert (out / "thesis.tex").read_text() == "precious"


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="needs /proc")
@pytest.mark.parametrize("command", ["simulate", "verify-fe", "optimize", "sweep"])
def test_every_out_that_cannot_be_made_exits_2_naming_out(tmp_path, capsys, command):
    from flexlink.runtime.app.cli import main
    scen = {"simulate": "ch2_ex3.toml", "verify-fe": "ch2_ex3.toml", "optimize": "optimize_flexible.toml",
            "sweep": "ch2_ex3.toml"}[command]
    extra = ["--vary", "arm.link.1.EI=1:2:2"] if command == "sweep" else []
    (tmp_path / "afile").write_text("x")
    for out in ("/proc/flexlink-test-out", str(tmp_path / "afile" / "sub")):
        assert main([command, str(ROOT / "scenarios" / scen), "--out", out, *extra]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("flexlink: --out: "), err
