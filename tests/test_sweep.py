"""flexlink sweep on a real LocalCluster of 2 worker processes: each row is what `flexlink simulate`
writes for the same modified scenario (bit for bit), bad paths exit 2 before anything runs, a failing
case is recorded while the others finish, and the output directory follows docs/outputs.md."""
import json
import tomllib

import numpy as np
import pandas as pd
import pytest

from conftest import ROOT
from flexlink.runtime.app.cli import main
from flexlink.runtime.app.sweep import sweep
from flexlink.runtime.scenario.sweep import apply_override, get_path, parse_vary
from flexlink.runtime.studies import local_cluster

pytest.importorskip("distributed")


def _toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)  # repr round-trips a float64 exactly
    if isinstance(v, str):
        return json.dumps(v)  # JSON string escapes are valid TOML basic-string escapes
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(v)


def dump_toml(d, prefix=""):
    """Enough TOML for scenario dicts: scalars and arrays, tables, arrays of tables."""
    lines, tables = [], []
    for k, v in d.items():
        if isinstance(v, dict):
            tables.append((f"[{prefix}{k}]", v, f"{prefix}{k}."))
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            tables.extend((f"[[{prefix}{k}]]", x, f"{prefix}{k}.") for x in v)
        else:
            lines.append(f"{k} = {_toml_value(v)}")
    for head, sub, pre in tables:
        lines += ["", head, dump_toml(sub, pre)]
    return "\n".join(lines)


def direct_simulate(tmp_path, raw, tag):
    """`flexlink simulate` on the modified scenario, written as a file; its summary.json."""
    f = tmp_path / f"{tag}.toml"
    f.write_text(dump_toml(raw) + "\n")
    assert tomllib.loads(f.read_text()) == raw  # the file is the case, exactly
    assert main(["simulate", str(f), "--out", str(tmp_path / tag)]) == 0
    return json.loads((tmp_path / tag / "summary.json").read_text())


@pytest.fixture(scope="module")
def client():
    from distributed import Client
    cluster = local_cluster(2)
    c = Client(cluster)
    yield c
    c.close()
    cluster.close()


def load(name):
    return tomllib.loads((ROOT / "scenarios" / name).read_text())


def test_paths_and_specs():
    raw = load("ch2_ex3.toml")
    assert get_path(raw, "arm.link.2.tip_mass") == 2.0
    assert get_path(apply_override(raw, "arm.link.1.EI", 7.5), "arm.link.1.EI") == 7.5
    assert get_path(raw, "arm.link.1.EI") == 166.7  # the copy, not the original, was changed
    assert parse_vary("input.duration=0.3:0.5:3") == ("input.duration", [0.3, 0.4, 0.5])
    assert parse_vary("arm.link.1.modes=1:3:3") == ("arm.link.1.modes", [1, 2, 3])
    assert parse_vary('input.controller=imc,"rlc"') == ("input.controller", ["imc", "rlc"])


def test_controller_rows_equal_direct_simulate_and_a_failing_case_is_recorded(client, tmp_path):
    # ch4 Example 1 (single link, IMC) cut to 0.3 s; the rk4 / adaptive axis makes the adaptive cases
    # fail at run time (the closed loop integrates with rk4 only) while the rk4 cases finish
    raw = apply_override(load("ch4_ex1.toml"), "simulation.t_final", 0.3)
    vary = {"input.controller": "imc,rlc", "arm.link.1.tip_mass": [4.0, 3.2],
            "simulation.integrator": "rk4,adaptive"}
    df = sweep(raw, vary=vary, client=client)
    assert len(df) == 8
    assert df.attrs["summary"]["workers"] == 2
    bad = df[df["simulation.integrator"] == "adaptive"]
    good = df[df["simulation.integrator"] == "rk4"]
    assert (bad["status"] == "failed").all() and bad["message"].str.contains("simulation.integrator").all()
    assert (good["status"] == "ok").all() and len(good) == 4
    for k, row in good.iterrows():
        case = raw
        for path in vary:
            case = apply_override(case, path, row[path])
        ref = direct_simulate(tmp_path, case, f"c{k}")
        # exact: the same scenario through the same parser and the same compiled closed loop
        assert row["max_abs_error_1"] == ref["max_abs_error"][0]
        assert row["nmse"] == ref["nmse"] and row["max_dadp"] == ref["max_dadp"]
        assert row["deviation_index"] == ref["deviation_index"]
        assert row["max_abs_torque_1"] == ref["max_abs_torque"][0]
        assert row["controller"] == row["input.controller"] == ref["controller"]
    # the varied values did something
    assert good["max_abs_error_1"].nunique() == 4


def test_cli_grid_on_two_workers(tmp_path):
    out = tmp_path / "grid"
    args = ["sweep", str(ROOT / "scenarios" / "ch2_ex3.toml"), "--vary", "arm.link.2.tip_mass=0.5:2.0:2",
            "--vary", "input.duration=0.3,0.5", "--workers", "2", "--out", str(out)]
    assert main(args) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["cases"] == 4 and summary["failed"] == 0 and summary["workers"] == 2
    assert summary["scheduler"].startswith("tcp://")
    df = pd.read_csv(out / "results.csv")
    pq = pd.read_parquet(out / "results.parquet")
    assert list(df.columns) == list(pq.columns)
    for c in ("arm.link.2.tip_mass", "input.duration", "deviation_index", "max_abs_torque_1",
              "max_abs_torque_2", "status", "message"):
        assert c in df.columns
    assert (out / "vs_arm_link_2_tip_mass.png").is_file() and (out / "vs_input_duration.png").is_file()
    raw = load("ch2_ex3.toml")
    for k, row in pq.iterrows():
        case = apply_override(apply_override(raw, "arm.link.2.tip_mass", row["arm.link.2.tip_mass"]),
                              "input.duration", row["input.duration"])
        ref = direct_simulate(tmp_path, case, f"g{k}")
        assert row["deviation_index"] == ref["deviation_index"]
        assert row["max_deviation"] == ref["max_deviation"]
        assert [row["max_abs_torque_1"], row["max_abs_torque_2"]] == ref["max_abs_torque"]
        # the CSV carries the same numbers (pandas writes floats with round-trip precision)
        assert df.loc[k, "deviation_index"] == ref["deviation_index"]
    assert not list(tmp_path.glob(".grid.tmp-*"))  # the temporary sibling was renamed into place


def test_monte_carlo_is_seeded(client):
    raw = load("ch2_ex3.toml")
    kw = dict(perturb={"arm.link.1.EI": "uniform:0.2", "arm.link.2.tip_mass": "normal:0.1"}, samples=6,
              client=client)
    a = sweep(raw, seed=3, **kw)
    b = sweep(raw, seed=3, **kw)
    assert a["arm.link.1.EI"].tolist() == b["arm.link.1.EI"].tolist()
    assert a["deviation_index"].tolist() == b["deviation_index"].tolist()
    ei = a["arm.link.1.EI"].to_numpy()
    assert np.all(np.abs(ei / 166.7 - 1) <= 0.2) and np.ptp(ei) > 0
    assert a.attrs["summary"]["kind"] == "monte_carlo"


@pytest.mark.parametrize("spec, named", [
    ("arm.link.3.EI=1,2", "arm.link.3.EI"),              # no third link
    ("arm.link.1.EIx=1,2", "arm.link[1].EIx"),           # not a link key
    ("arm.link.1.EI=1,-2", "arm.link[1].EI"),            # a bad value (EI > 0)
    ("input.duratoin=0.1", "input.duratoin"),
])
def test_bad_path_exits_2_naming_it_before_anything_runs(tmp_path, capsys, spec, named):
    out = tmp_path / "o"
    assert main(["sweep", str(ROOT / "scenarios" / "ch2_ex3.toml"), "--vary", spec, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert named in err and "Traceback" not in err and len(err.splitlines()) == 1
    assert not out.exists()


def test_plant_factors_model_error(tmp_path, capsys):
    """[input.plant_factors]: the simulated arm differs, the controller keeps the scenario's arm."""
    from flexlink.runtime.scenario.run import run_scenario
    from flexlink.runtime.scenario.parse import parse_scenario
    raw = apply_override(load("ch4_ex1.toml"), "simulation.t_final", 0.3)

    def run(r):
        return run_scenario(parse_scenario(r, "ch4"), "auto", say=lambda m: None).summary
    base = run(raw)
    ones = run(apply_override(raw, "input.plant_factors", {"EI": [1.0], "tip_mass": [1.0]}))
    assert ones["max_abs_error"] == base["max_abs_error"] and ones["max_dadp"] == base["max_dadp"]
    off = run(apply_override(raw, "input.plant_factors", {"EI": [0.8], "tip_mass": [1.2]}))
    # with the exact model the IMC's residual error is the singular-perturbation remainder (1e-5 rad
    # here); a 20 % stiffness / payload error adds a model-error term on top, so it must grow
    assert off["max_abs_error"][0] > base["max_abs_error"][0]
    assert off["epsilon"] == base["epsilon"]  # the design is the nominal arm's
    f = tmp_path / "bad.toml"
    f.write_text(dump_toml(apply_override(raw, "input.plant_factors", {"length": [1.1]})) + "\n")
    assert main(["simulate", str(f), "--out", str(tmp_path / "o")]) == 2
    assert "input.plant_factors.length" in capsys.readouterr().err


# --------------------------------------------------------------------- the doors every command shares
@pytest.mark.parametrize("args, field, limit", [
    (["--vary", "arm.link.1.EI=1:2:99999999999"], "--vary arm.link.1.EI", "sweep_cases"),  # one huge COUNT
    (["--vary", "arm.link.1.EI=1:2:1000", "--vary", "arm.link.2.EI=1:2:101"], "--vary", "sweep_cases"),  # product
    (["--samples", "99999999999", "--perturb", "arm.link.1.EI=normal:0.1"], "--samples", "sweep_cases"),
    (["--vary", "arm.link.1.EI=1:2:400", "--samples", "251", "--perturb", "arm.link.2.EI=normal:0.1"], "--vary",
     "sweep_cases"),
    (["--vary", "arm.link.1.EI=1:2:2", "--workers", "100000"], "--workers", "sweep_workers"),
])
def test_sweep_size_refused_up_front_naming_the_flag_and_the_limit(tmp_path, capsys, args, field, limit):
    """Refused before any case is built or a cluster started: exit 2, one line naming the flag and
    the limit."""
    from flexlink.runtime.model.limits import LIMITS

    out = tmp_path / "o"
    assert main(["sweep", str(ROOT / "scenarios" / "ch2_ex3.toml"), *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"flexlink: {field}"), err
    assert f"beyond the limit {int(LIMITS[limit].value):,}" in err[0] and "--allow-large" in err[0]
    assert not out.exists()


@pytest.mark.parametrize("args, n", [
    (["--vary", "arm.link.1.EI=1:2:3", "--vary", "arm.link.2.EI=1:2:4"], 12),
    (["--vary", "arm.link.1.EI=1:2:12"], 12),
    (["--vary", "arm.link.1.EI=1:2:3", "--samples", "4", "--perturb", "arm.link.2.EI=normal:0.1"], 12),
    (["--vary", "arm.link.1.EI=1:2:13"], 13),
    (["--vary", "arm.link.1.EI=1:2:2", "--vary", "arm.link.2.EI=1:2:7"], 14),
    (["--vary", "arm.link.1.EI=1:2:3", "--samples", "5", "--perturb", "arm.link.2.EI=normal:0.1"], 15),
    (["--samples", "13", "--perturb", "arm.link.2.EI=normal:0.1"], 13),
])
def test_sweep_case_limit_counts_the_product_and_allow_large_lifts_it(tmp_path, capsys, monkeypatch, args, n):
    """With the case limit set to 12 for the test: exactly 12 cases (a product, a COUNT, a grid times
    --samples) pass, 13 and more are refused; ``--allow-large`` lets them through to the cluster
    (stubbed: what is tested is the count check, not the run)."""
    import flexlink.runtime.studies.execute as ex
    from flexlink.runtime.app.errors import RunError
    from flexlink.runtime.model import limits

    monkeypatch.setitem(limits.LIMITS, "sweep_cases", limits.Limit(12, "cases of a sweep", "test"))
    monkeypatch.setitem(limits._ALLOW, "large", False)

    def no_cluster(*a, **k):
        raise RunError("cluster stub reached with the cases built")
    monkeypatch.setattr(ex, "local_cluster", no_cluster)
    # --batch off: these open-loop cases would otherwise run batched in this process, not on the cluster
    argv = ["sweep", str(ROOT / "scenarios" / "ch2_ex3.toml"), *args, "--batch", "off", "--out", str(tmp_path / "o")]
    code = main(argv)
    err = capsys.readouterr().err
    if n <= 12:
        assert code == 1 and "cluster stub reached" in err, err
    else:
        assert code == 2 and f"would be {n}, beyond the limit 12" in err, err
        assert main([*argv, "--allow-large"]) == 1 and "cluster stub reached" in capsys.readouterr().err


@pytest.mark.parametrize("data, says", [(b"\xff\xfe[arm]\n", "is not UTF-8 text"),
                                        (b"# padding\n" * 110_000, "beyond the limit")])
def test_sweep_reads_its_file_through_the_common_loader(tmp_path, capsys, data, says):
    f = tmp_path / "s.toml"
    f.write_bytes(data)
    assert main(["sweep", str(f), "--vary", "arm.link.1.EI=1:2:2", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("flexlink: scenario: ") and says in err[0], err
    assert "internal error" not in err[0]


def _fake_sweep_result():
    meta = {"scenario": "x", "kind": "grid", "cases": 2, "failed": 0, "wall_time_s": 0.0, "scheduler": "none",
            "workers": 1, "vary": {"arm.link.1.EI": [1.0, 2.0]}, "perturb": {}}
    frame = pd.DataFrame({"case": [1, 2], "arm.link.1.EI": [1.0, 2.0], "m": [0.1, 0.3], "status": ["ok", "ok"],
                          "message": ["", ""]})
    from flexlink.runtime.scenario.sweep import SweepResult
    return SweepResult(frame, meta)


@pytest.mark.parametrize("command", ["sweep", "optimize"])
def test_second_run_on_the_same_out_behaves_as_simulate(tmp_path, capsys, monkeypatch, command):
    """``optimize`` and ``sweep`` write through ``outdir.atomic_output``: the marker, a second run
    replacing the first whole, a failing run leaving the previous output, a foreign directory refused.
    (The plan / the cases are stubbed: what is tested is the door, not the solve.)"""
    import flexlink.runtime.scenario.optimize as opt
    import flexlink.runtime.app.sweep as sw
    from flexlink.runtime.app.outdir import MARKER

    calls = []

    def fake_optimize(sc, out_dir, say=None, show_progress=True, baseline=True):
        calls.append(out_dir)
        if len(calls) == 3:
            raise RuntimeError("the replay failed")
        (out_dir / "torques.csv").write_text(f"run {len(calls)}\n")
        return {"success": True, "status": "Solve_Succeeded", "n": len(calls)}

    def fake_sweep(*a, **k):
        calls.append(1)
        if len(calls) == 3:
            raise RuntimeError("the cluster failed")
        return _fake_sweep_result()
    monkeypatch.setattr(opt, "run_optimize", fake_optimize)
    monkeypatch.setattr(sw, "run_sweep", fake_sweep)
    scen = "optimize_flexible.toml" if command == "optimize" else "ch2_ex3.toml"
    out = tmp_path / "o"
    argv = [command, str(ROOT / "scenarios" / scen), "--out", str(out)]
    argv += ["--vary", "arm.link.1.EI=1,2"] if command == "sweep" else ["--quiet"]
    main_file = "torques.csv" if command == "optimize" else "results.csv"
    assert main(argv) == 0
    if command == "optimize":
        assert calls[0] != out and calls[0].parent == out.parent  # written into a temporary sibling
    assert (out / MARKER).is_file() and (out / main_file).is_file()
    first = (out / main_file).read_text()
    (out / "stale.txt").write_text("from the first run")
    assert main(argv) == 0
    assert not (out / "stale.txt").exists()  # replaced as a whole
    second = (out / main_file).read_text()
    assert main(argv) == 1  # a run that fails: the previous output stays, whole
    assert (out / main_file).read_text() == second and (out / MARKER).is_file()
    if command == "optimize":
        assert first != second
    assert [p.name for p in tmp_path.iterdir() if "tmp-" in p.name or "old-" in p.name] == []
    capsys.readouterr()
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "thesis.tex").write_text("precious")
    assert main([*argv[:2], "--out", str(foreign), *argv[4:]]) == 2
    assert "--out" in capsys.readouterr().err and (foreign / "thesis.tex").read_text() == "precious"
