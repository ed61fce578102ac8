"""The studies layer on its own (no scenario parser, no simulation): the cases of a grid crossed with
seeded draws, each checked by the caller's function; a chunk's failures recorded with their message;
the table in case order whatever order the chunks come back in; and the sweep's Monte-Carlo plots
comparing the values of whichever path is varied (nothing hard-coded about controllers)."""

import math

import numpy as np
import pandas as pd
import pytest

from flexlink.runtime.model.limits import InputError
from flexlink.runtime.studies import cases, run_chunk, run_study
from flexlink.runtime.studies.table import result_frame

RAW = {"arm": {"link": [{"EI": 10.0, "tip_mass": 1.0}, {"EI": 20.0, "tip_mass": 0.5}]}, "input": {"kind": "a"}}


def accept(raw, name):
    return raw


def refuse_negative_ei(raw, name):
    for i, lk in enumerate(raw["arm"]["link"], 1):
        if lk["EI"] <= 0:
            raise InputError(f"arm.link[{i}].EI: must be > 0, got {lk['EI']:g}")


def test_grid_times_samples_with_common_draws():
    raws, labels = cases(RAW, "s", accept, vary=[("input.kind", "a,b")], perturb=[("arm.link.2.EI", "uniform:0.5")],
                         samples=3, seed=7)
    assert len(raws) == 6 and [lab["input.kind"] for lab in labels] == ["a"] * 3 + ["b"] * 3
    # the same draws at every grid point, and each case carries exactly its labelled values
    assert [lab["arm.link.2.EI"] for lab in labels[:3]] == [lab["arm.link.2.EI"] for lab in labels[3:]]
    u = np.random.default_rng(7).uniform(-1.0, 1.0, 3)
    assert [lab["arm.link.2.EI"] for lab in labels[:3]] == [20.0 * (1 + 0.5 * x) for x in u]
    for raw, lab in zip(raws, labels):
        assert raw["input"]["kind"] == lab["input.kind"] and raw["arm"]["link"][1]["EI"] == lab["arm.link.2.EI"]
        assert raw["arm"]["link"][0] == RAW["arm"]["link"][0]
    assert RAW["arm"]["link"][1]["EI"] == 20.0  # the scenario itself is not modified
    again, _ = cases(RAW, "s", accept, vary=[("input.kind", "a,b")], perturb=[("arm.link.2.EI", "uniform:0.5")],
                     samples=3, seed=7)
    assert again == raws


def test_the_callers_check_names_the_flag_and_the_value():
    with pytest.raises(InputError, match=r"^--vary arm.link.1.EI=-1: arm.link\[1\].EI: must be > 0"):
        cases(RAW, "s", refuse_negative_ei, vary=["arm.link.1.EI=1,-1"])
    with pytest.raises(InputError, match="arm.link.3.EI"):
        cases(RAW, "s", accept, perturb=["arm.link.3.EI=normal:0.1"], samples=2)


def flaky_case(raw, name, scale):
    """A module-level case function (what Dask sends by reference): fails on EI 2 and 3 differently."""
    ei = raw["arm"]["link"][0]["EI"]
    if ei == 2:
        raise InputError("arm.link[1].EI: refused by the run")
    if ei == 3:
        raise KeyError("boom")
    return {"value": scale * ei, "pair": None}


def test_run_chunk_records_failures_with_their_messages():
    chunk = [(k, {"arm": {"link": [{"EI": float(k + 1)}]}}, "s") for k in range(4)]
    rows = run_chunk(flaky_case, chunk, (10.0,), (InputError,))
    assert [r["status"] for r in rows] == ["ok", "failed", "failed", "ok"]
    assert rows[1]["message"] == "arm.link[1].EI: refused by the run"  # expected: its own message
    assert rows[2]["message"] == "KeyError: 'boom'"  # anything else: prefixed with its type
    assert rows[0]["value"] == 10.0 and rows[3]["value"] == 40.0


def test_result_frame_is_in_case_order():
    labels = [{"p": v} for v in (1.0, 2.0, 3.0)]
    rows = [{"case": 2, "m": 30, "status": "ok", "message": ""}, {"case": 0, "m": 10, "status": "ok", "message": ""},
            {"case": 1, "status": "failed", "message": "x"}]
    f = result_frame(rows, labels)
    assert f["case"].tolist() == [1, 2, 3] and f["p"].tolist() == [1.0, 2.0, 3.0]
    assert f["m"].tolist()[::2] == [10, 30] and math.isnan(f["m"][1])
    assert list(f.columns) == ["case", "p", "m", "status", "message"]


def test_run_study_on_an_in_process_cluster():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False, dashboard_address=":0") as lc, \
            distributed.Client(lc) as client:
        seen = []
        res = run_study(RAW, "s", flaky_case, accept, vary=["arm.link.1.EI=1:5:5"], case_args=(2.0,),
                        expected=(InputError,), client=client, chunk_size=2,
                        on_progress=lambda done, failed: seen.append((done, failed)))
    f = res.frame
    assert f["arm.link.1.EI"].tolist() == [1, 2, 3, 4, 5]
    assert f["status"].tolist() == ["ok", "failed", "failed", "ok", "ok"]
    assert f.loc[f["status"] == "ok", "value"].tolist() == [2.0, 8.0, 10.0]
    assert res.meta["cases"] == 5 and res.meta["failed"] == 2 and res.meta["chunks"] == 3
    assert res.meta["vary"] == {"arm.link.1.EI": [1, 2, 3, 4, 5]} and res.meta["kind"] == "grid"
    assert seen[-1] == (5, 2) and sorted(d for d, _ in seen) == [d for d, _ in seen]


@pytest.mark.slow  # matplotlib: 3-6 s on this machine
def test_monte_carlo_plots_compare_the_varied_paths_values(tmp_path):
    pytest.importorskip("matplotlib")
    from flexlink.runtime.view.plots import plot_monte_carlo

    rng = np.random.default_rng(0)
    rows = []
    for gain in ("low", "high", "mid"):
        for s in range(1, 6):
            rows.append({"case": len(rows) + 1, "loop.gain": gain, "fixed": 1.0, "sample": s, "arm.link.1.EI": 10 + s,
                         "err": rng.random(), "status": "ok", "message": ""})
    frame = pd.DataFrame(rows)
    files = plot_monte_carlo(tmp_path, frame, ["loop.gain", "fixed"], ["arm.link.1.EI"])
    # loop.gain has three values: compared; "fixed" has one: nothing to compare
    assert files == ["histograms.png", "compare_loop_gain.png", "vs_arm_link_1_EI.png"]
    assert all((tmp_path / f).stat().st_size > 0 for f in files)
