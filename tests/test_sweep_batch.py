"""`flexlink sweep` on the batched C path (``run_sweep(batch="auto")``): open-loop cases on one
compiled model run as one threaded C call in this process, and the result table is the Dask path's
(``batch="off"``) in every column but the timing, float for float -- including a case refused before
the run (RK4's step against a stiffened link) and a case that blows up inside the batch (a huge modal
rate), whose messages are the per-case path's."""

import json
import tomllib

import pandas as pd
import pytest

from conftest import ROOT
from flexlink.runtime.app.cli import main
from flexlink.runtime.scenario.sweep import run_sweep

pytest.importorskip("distributed")

TIMING = ["wall_time_s"]  # the only column that depends on the machine (a case's share of the batch's time)


def _raw(t_final=0.2):
    raw = tomllib.loads((ROOT / "scenarios" / "ch2_ex3.toml").read_text())
    raw["simulation"]["t_final"] = t_final
    raw["simulation"]["initial_qd"] = [0.0] * 6
    return raw


def test_batched_table_equals_the_dask_table_with_failing_cases(monkeypatch):
    kw = dict(
        vary={"arm.link.2.tip_mass": [1.0, 2.0], "simulation.initial_qd.4": [0.0, 0.5, 1e4],
              "arm.link.2.EI": [166.7, 1e5]},
        perturb={"arm.link.1.EI": "normal:0.1"}, samples=1, seed=5)
    a = run_sweep(_raw(), batch="auto", **kw)
    b = run_sweep(_raw(), batch="off", workers=1, **kw)
    assert a.meta["execution"] == "batched threads" and b.meta["execution"] == "dask"
    fa, fb = a.frame.drop(columns=TIMING), b.frame.drop(columns=TIMING)
    pd.testing.assert_frame_equal(fa, fb, check_exact=True)  # exact: the same runs, the same summary code
    ok = fa[fa["status"] == "ok"]
    bad = fa[fa["status"] == "failed"]
    # EI = 1e5: refused before the run (RK4's step); modal rate 1e4 /s: blows up in the batch
    assert len(ok) == 4 and (ok["arm.link.2.EI"] == 166.7).all() and (ok["simulation.initial_qd.4"] < 1).all()
    assert bad[bad["arm.link.2.EI"] == 1e5]["message"].str.startswith("simulation.dt: ").all()
    blown = bad[(bad["arm.link.2.EI"] == 166.7)]
    assert len(blown) == 2 and blown["message"].str.contains("the integration blew up").all()
    assert a.meta["failed"] == b.meta["failed"] == 8 and a.meta["rerun_alone"] == 8
    # in blocks of 5 cases per batched call (the memory bound made small): the same table
    import flexlink.runtime.scenario.sweep as sw
    from flexlink.runtime.sim.simulate import output_times

    n_out = output_times(0.2, 8e-4, 8e-4).size
    monkeypatch.setattr(sw, "BLOCK_BYTES", 5 * n_out * (12 + 2) * 8)  # 5 cases' states (12) and torques (2)
    monkeypatch.setenv("FLEXLINK_THREADS", "1")  # C calls of 4 x 1 runs
    c = run_sweep(_raw(), batch="auto", **kw)
    assert c.meta["threads"] == 1
    assert c.meta["chunks"] == 3  # 12 cases - 6 refused = 6 in blocks of 5 (calls of 4 + 1) and 1
    pd.testing.assert_frame_equal(c.frame.drop(columns=TIMING), fb, check_exact=True)
    # the varied values reached the runs: four different results
    assert ok["deviation_index"].nunique() == 4 and ok["energy_final"].nunique() == 4


def test_dask_chunks_run_batched_with_the_same_table():
    """On Dask with ``batch="auto"`` each worker runs its chunk as one batched call (a chunk of 3 with
    a failing case and a refused one): the table is the one of the case-by-case chunks, exactly."""
    kw = dict(vary={"arm.link.2.tip_mass": [1.0, 2.0], "simulation.initial_qd.4": [0.0, 1e4],
                    "arm.link.2.EI": [166.7, 1e5]}, workers=1, chunk_size=3)
    a = run_sweep(_raw(), batch="auto", **kw)
    b = run_sweep(_raw(), batch="off", **kw)
    assert a.meta["execution"] == b.meta["execution"] == "dask"
    assert a.meta["batched_chunks"] and not b.meta["batched_chunks"]
    fa, fb = a.frame.drop(columns=TIMING), b.frame.drop(columns=TIMING)
    pd.testing.assert_frame_equal(fa, fb, check_exact=True)
    assert (fa["status"] == "ok").sum() == 2 and fa["case"].tolist() == list(range(1, 9))


def test_a_study_that_is_not_one_batch_goes_to_dask(monkeypatch):
    """Cases with different [simulation] settings (here dt) cannot share one batched call: Dask runs
    them (its cluster stubbed: what is tested is the choice, not the run)."""
    import flexlink.runtime.studies.execute as ex

    def no_cluster(*a, **k):
        raise RuntimeError("cluster reached")

    monkeypatch.setattr(ex, "local_cluster", no_cluster)
    with pytest.raises(RuntimeError, match="cluster reached"):
        run_sweep(_raw(), vary={"simulation.dt": [8e-4, 4e-4]})
    with pytest.raises(RuntimeError, match="cluster reached"):  # a closed loop
        run_sweep(tomllib.loads((ROOT / "scenarios" / "ch4_ex1.toml").read_text()),
                  vary={"arm.link.1.tip_mass": [4.0, 3.2]})
    with pytest.raises(RuntimeError, match="cluster reached"):  # asked for
        run_sweep(_raw(), vary={"arm.link.2.tip_mass": [1.0, 2.0]}, batch="off")
    res = run_sweep(_raw(), vary={"arm.link.2.tip_mass": [1.0, 2.0]})  # the same, batched: no cluster
    assert res.meta["execution"] == "batched threads" and res.meta["failed"] == 0


def test_cli_batch_flag(tmp_path, capsys):
    scen = str(ROOT / "scenarios" / "ch2_ex3.toml")
    out = tmp_path / "g"
    assert main(["sweep", scen, "--vary", "arm.link.2.tip_mass=0.5:2.0:3", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["execution"] == "batched threads" and summary["cases"] == 3 and summary["failed"] == 0
    df = pd.read_csv(out / "results.csv")
    assert (df["status"] == "ok").all() and df["deviation_index"].nunique() == 3
    capsys.readouterr()
    with pytest.raises(SystemExit) as e:  # argparse's refusal (cli.py's one-line parser error)
        main(["sweep", scen, "--vary", "arm.link.2.tip_mass=1,2", "--batch", "always", "--out", str(tmp_path / "x")])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--batch" in err[0] and not (tmp_path / "x").exists()
