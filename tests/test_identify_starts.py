"""flexlink identify --starts N: several fits from the first guess and seeded draws around it, the best
reported, a warning when a start ends in another minimum, and the refusal of a bad N.

The one-link record is tests/test_identify.py's (CasADi engine, ~0.5 s a fit); the two-link one is
bench/identify.py's speed record with noise draw 102 (tests/test_identify_stages.py's fixture), on
which the fit from 30% off ends 41.9 units of likelihood-ratio statistic above the fit from the truth
(EI_1 -2.8%, link 2's damping ratio 0.024 against 0.01)."""

import json
from dataclasses import replace

import numpy as np
import pytest
import test_identify as one
import test_identify_stages as two

from flexlink.runtime.app.cli import main
from flexlink.runtime.identify import api
from flexlink.runtime.identify.api import summary
from flexlink.runtime.identify.fit import fit as fit_records
from flexlink.runtime.identify.starts import OTHER_MINIMUM_LR, START_BOX_LOW, start_points
from flexlink.runtime.scenario.parse import parse_scenario

FIT1 = ["arm.link.1.EI", "arm.link.1.tip_mass", "arm.link.1.damping_ratio"]
record = two.record  # the two-link fixture


@pytest.fixture(scope="module")
def data1():
    return one._noisy(one._clean(), 5)


def test_one_start_is_the_single_fit_bit_for_bit(data1):
    """starts=1 (the default) is ``fit`` called as identify always called it: the same estimates to
    the last bit, and no ``starts`` key in summary.json; the first of several starts is that fit too."""
    sc = parse_scenario(one._guess({"EI": 1.3, "tip_mass": 1.3}))
    params = api.parse_fit(FIT1, sc.arm)
    build = api.arm_builder(sc.arm, params)
    sim = sc.simulation
    max_step = api.rk4_step(build([p.guess for p in params]), sim.initial_q, sim.dt, lambda m: None)
    exps = [api.experiment(data1, sc.arm, api.initial_state(sc.arm, sim.initial_q, sim.initial_qd), "d")]
    direct = fit_records(build, params, exps, one.NOISE, max_step=max_step, engine="casadi")
    single = api.identify(sc, data1, FIT1, noise=one.NOISE, engine="casadi")
    assert single.estimates == direct.estimates and single.ci95 == direct.ci95
    assert "starts" not in summary(single) and single.starts is None
    three = api.identify(sc, data1, FIT1, noise=one.NOISE, engine="casadi", starts=3, seed=7)
    assert three.starts[0]["estimates"] == direct.estimates
    # a convex record: every start at the same minimum, none named in a warning; the draws differ from
    # the first guess and lie in the box 0.7 .. 1/0.7 around it
    assert [s["start"] for s in three.starts] == [1, 2, 3]
    assert all(s["status"] == "converged" and s["lr_to_best"] < OTHER_MINIMUM_LR for s in three.starts)
    assert not [w for w in three.warnings if "another minimum" in w]
    for s in three.starts[1:]:
        for p in params:
            ratio = s["from"][p.path] / p.guess
            assert ratio != 1.0 and START_BOX_LOW <= ratio <= 1 / START_BOX_LOW
    assert json.dumps(summary(three)["starts"])  # JSON-ready


def test_draws_respect_bounds_and_leave_initial_states_alone():
    """A draw is clipped to its parameter's bounds; an initial-state unknown keeps its first value."""
    ps = [api.Parameter("a", 1.0, True, 0.95, 1.02), api.Parameter("q", 0.3, False, state=(0, 0))]
    pts = start_points(ps, 50, seed=3)
    assert pts[0] == ps
    a = np.array([pt[0].guess for pt in pts[1:]])
    assert a.min() >= 0.95 and a.max() <= 1.02 and np.any(a == 0.95) and np.any(a == 1.02)
    assert all(pt[1] == ps[1] for pt in pts)
    assert start_points(ps, 4, seed=3) == pts[:4]  # seeded: the same draws every run


@two.needs_cc
@pytest.mark.slow
def test_a_start_in_the_truths_basin_wins_and_the_other_basin_is_named(record, monkeypatch):
    """Draw 102 from 30% off with a second start at the truth: the second wins (its minimum is 41.9
    units lower), the first is named in the warning, and the reported intervals hold the truth."""
    raw, guess, *_ = record
    truth = {p: float(two.get_path(raw, p)) for p in two.PATHS}
    monkeypatch.setattr(
        api, "start_points", lambda ps, n, seed: [list(ps), [replace(p, guess=truth[p.path]) for p in ps]]
    )
    res = two._identify(
        parse_scenario(guess), two._data(record, 102), two.PATHS, noise=two.NOISE, engine="c", starts=2
    )
    first, second = res.starts
    assert second["lr_to_best"] == 0.0 and first["lr_to_best"] > 30  # 41.9 in bench/IDENTIFY.md
    assert res.estimates == second["estimates"]
    for p in ("arm.link.1.EI", "arm.link.2.damping_ratio"):
        assert res.ci95[p][0] < truth[p] < res.ci95[p][1]
        assert not res.ci95[p][0] <= first["estimates"][p] <= res.ci95[p][1]
    (w,) = [w for w in res.warnings if "another minimum" in w]
    assert w.startswith("start 1 of 2 ended in another minimum") and "the reported fit is the best of 2" in w


@pytest.mark.parametrize("value", ["0", "-2", "1.5", "two"])
def test_a_bad_starts_value_is_one_line_and_exit_2(tmp_path, capsys, value):
    out = tmp_path / "out"
    try:  # a number < 1: identify's own refusal; not a whole number: the parser's (sys.exit(2))
        code = main(["identify", "nowhere.toml", "--data", "d.csv", "--fit", "arm.link.1.EI", "--starts", value,
                     "--out", str(out)])
    except SystemExit as exc:
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2 and "--starts" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()
