"""The scenario schema (runtime/schema): the validator's one-line messages, defaults and limits,
and that the parsers use the declared tables (an unknown key in any table lists exactly the keys
the schema declares for it, which are the keys docs/scenario.md renders)."""
import copy
import dataclasses
import tomllib

import numpy as np
import pytest

from conftest import ROOT
from flexlink.runtime.schema import ABSENT, REQUIRED, Key, ScenarioError, Table, validate
from flexlink.runtime.schema import tables as T

SCENARIOS = ROOT / "scenarios"


def _raw(name):
    return tomllib.loads((SCENARIOS / name).read_text())


def _parse_all(raw):
    """Every parser a scenario meets before a run: the scenario, its controller, its plan."""
    from flexlink.runtime.scenario.controllers import controller_entry
    from flexlink.runtime.scenario.optimize import parse_optimize
    from flexlink.runtime.scenario.parse import parse_scenario
    sc = parse_scenario(raw)
    if sc.input["type"] == "controller":
        controller_entry(raw["input"]).parse(raw["input"], sc.arm)
    if "optimize" in raw:
        parse_optimize(raw["optimize"], sc.arm)
    return sc


DEMO = Table("demo", (
    Key("n", "number", "a number", default=REQUIRED, low=0, low_open=True),
    Key("w", "whole", "a count", default=3, low=1),
    Key("j", "whole", "a joint", default=lambda c: c["r"], low=1, high="r"),
    Key("v", "numbers", "per joint", default=0.0, length="r", broadcast=True, low=0),
    Key("x", "numbers", "per coordinate", length="nq"),
    Key("c", "choice", "a choice", default="a", choices=("a", "b")),
    Key("b", "bool", "a flag", default=False),
    Key("opt", "number", "optional", default=ABSENT, high=2.8, high_open=True, bound_note="(a limit)"),
))
CTX = {"r": 2, "nq": 4}


@pytest.mark.parametrize("raw, says", [
    ({}, "demo.n: missing"),
    ({"n": True}, "demo.n: must be a number, got True"),
    ({"n": "1"}, "demo.n: must be a number, got '1'"),
    ({"n": float("inf")}, "demo.n: must be finite, got inf"),
    ({"n": 10**400}, "demo.n: the number 100000000000... is too large"),
    ({"n": 0}, "demo.n: must be > 0, got 0"),
    ({"n": 1, "w": 0}, "demo.w: must be a whole number >= 1, got 0"),
    ({"n": 1, "w": 2.0}, "demo.w: must be a whole number >= 1, got 2.0"),
    ({"n": 1, "j": 3}, "demo.j: must be a joint number 1..2, got 3"),
    ({"n": 1, "v": [1.0]}, "demo.v: needs 2 values, got 1"),
    ({"n": 1, "v": [1.0, -1.0]}, "demo.v[2]: must be >= 0, got -1"),
    ({"n": 1, "v": [1.0, False]}, "demo.v[2]: must be a number, got False"),
    ({"n": 1, "x": 1.0}, "demo.x: must be a list of numbers, got 1.0"),
    ({"n": 1, "c": "z"}, "demo.c: must be 'a' or 'b', got 'z'"),
    ({"n": 1, "b": 1}, "demo.b: must be true or false, got 1"),
    ({"n": 1, "opt": 2.8}, "demo.opt: must be < 2.8 (a limit), got 2.8"),
    ({"n": 1, "zz": 1, "aa": 2}, "demo.aa: unknown key (allowed: b, c, j, n, opt, v, w, x)"),
    ([], "demo: must be a table"),
])
def test_messages_name_the_field(raw, says):
    with pytest.raises(ScenarioError) as e:
        validate(DEMO, raw, "demo", CTX)
    assert str(e.value) == says


def test_defaults_are_filled_and_checked():
    v = validate(DEMO, {"n": 2}, "demo", CTX)
    assert v.keys() == {"n", "w", "j", "v", "c", "b"}  # absent optional keys stay absent
    assert v["w"] == 3 and v["j"] == 2 and v["c"] == "a" and v["b"] is False
    assert isinstance(v["v"], np.ndarray) and v["v"].tolist() == [0.0, 0.0]  # one number for all joints


def test_range_limits_are_the_models():
    with pytest.raises(ScenarioError, match=r"^arm\.link\[1\]\.length: 2000 m is outside the supported range"):
        validate(T.ARM, {"link": [{"length": 2e3, "mass_per_length": 1.0, "EI": 1.0}]}, "arm")


def test_schema_defaults_are_the_models():
    """The defaults the model layer keeps for Python callers are the schema's (one source each)."""
    from flexlink.runtime.scenario.parse import Simulation
    from flexlink.runtime.control.imc import PLANT_FACTOR_KEYS
    from flexlink.runtime.model.arm import Link
    link = {f.name: f.default for f in dataclasses.fields(Link)}
    for key in T.LINK.keys:
        if key.default not in (REQUIRED, ABSENT):
            assert link[key.name] == key.default, key.name
    sim = Simulation()
    for key in T.SIMULATION.keys:
        assert getattr(sim, key.name) == (None if key.default is ABSENT else key.default), key.name
    assert tuple(k.name for k in T.PLANT_FACTORS.keys) == PLANT_FACTOR_KEYS


# (scenario, path to the table in it, its table, its name in messages); a missing table is created empty
TABLES = [
    ("ch2_ex3.toml", (), T.TOP, "scenario"),
    ("ch2_ex3.toml", ("arm",), T.ARM, "arm"),
    ("ch2_ex3.toml", ("arm", "link", 1), T.LINK, "arm.link[2]"),
    ("ch2_ex3.toml", ("simulation",), T.SIMULATION, "simulation"),
    ("ch2_ex3.toml", ("input",), T.RIGID_INVERSE_DYNAMICS, "input"),
    ("ch2_ex1.toml", ("input",), T.BANG_BANG, "input"),
    ("spin_up.toml", ("input",), T.PRESCRIBED, "input"),
    ("ch4_ex1_clamped_mass_lqr.toml", ("input",), T.IMC, "input"),
    ("ch4_ex1_clamped_mass_lqr.toml", ("input", "trajectory"), T.IMC_TRAJECTORY, "input.trajectory"),
    ("ch4_ex1_clamped_mass_lqr.toml", ("input", "gains"), T.IMC_GAINS, "input.gains"),
    ("ch4_ex1_clamped_mass_lqr.toml", ("input", "fast"), T.IMC_FAST, "input.fast"),
    ("ch4_ex1_clamped_mass_lqr.toml", ("input", "noise"), T.IMC_NOISE, "input.noise"),
    ("ch4_ex1_clamped_mass_lqr.toml", ("input", "plant_factors"), T.PLANT_FACTORS, "input.plant_factors"),
    ("ch3_ex1_clamped_mass.toml", ("input",), T.REDEFINITION, "input"),
    ("ch3_ex1_clamped_mass.toml", ("input", "trajectory"), T.REDEFINITION_TRAJECTORY, "input.trajectory"),
    ("ch3_ex1_clamped_mass.toml", ("input", "gains"), T.REDEFINITION_GAINS, "input.gains"),
    ("ch3_ex1_clamped_mass.toml", ("input", "redefinition"), T.REDEFINITION_PARAMETERS, "input.redefinition"),
    ("ch3_ex4.toml", ("input", "friction"), T.FRICTION, "input.friction"),
    ("optimize_ch2_ex3.toml", ("optimize",), T.OPTIMIZE, "optimize"),
    ("optimize_ch2_ex3.toml", ("optimize", "ipopt"), T.IPOPT, "optimize.ipopt"),
]


@pytest.mark.parametrize("name, path, table, where", TABLES, ids=[f"{t[0]}:{t[3]}" for t in TABLES])
def test_each_parser_accepts_exactly_its_tables_keys(name, path, table, where):
    raw = _raw(name)  # (each shipped scenario parses: test_cli, test_api)
    node = raw
    for p in path:
        node = node.setdefault(p, {}) if isinstance(node, dict) else node[p]
    node["zz_unknown"] = 1
    with pytest.raises(ScenarioError) as e:
        _parse_all(raw)
    assert str(e.value) == f"{where}.zz_unknown: {table.unknown} (allowed: {', '.join(sorted(table.names()))})"


def test_table_input_and_its_cross_field_rules():
    from flexlink.runtime.scenario.parse import parse_scenario
    raw = _raw("ch2_ex1.toml")
    raw["input"] = {"type": "table", "t": [0.0, 0.5, 1.0], "tau": [[1.0, 0.5], [0.0, 0.0], [-1.0, -0.5]]}
    sc = parse_scenario(copy.deepcopy(raw))
    assert sc.input["tau"].shape == (3, 2) and sc.input["t"].tolist() == [0.0, 0.5, 1.0]
    for edit, says in ((("tau", [[1.0, 0.5]]), "input.tau: needs one row per time (3), got 1"),
                       (("t", [0.0, 1.0, 0.5]), "input.t: must be strictly increasing"),
                       (("tau", [[1.0, 0.5], [0.0], [1.0, 1.0]]), "input.tau[2]: needs 2 values, got 1"),
                       (("t", None), "input.t: missing")):
        bad = copy.deepcopy(raw)
        if edit[1] is None:
            del bad["input"][edit[0]]
        else:
            bad["input"][edit[0]] = edit[1]
        with pytest.raises(ScenarioError) as e:
            parse_scenario(bad)
        assert str(e.value) == says
