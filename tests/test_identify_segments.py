"""flexlink identify --segments K: the segmented first stage (every record cut into K segments, each
from its own free initial state, the physical quantities fitted jointly), then the whole-record fit.

The record is tests/test_identify.py's one-link arm (1 s at 200 Hz, CasADi engine), where the fits
with and without the segmented stage reach the same minimum."""

import json

import numpy as np
import pytest
import test_identify as one

from flexlink.runtime.app.cli import main
from flexlink.runtime.identify import api
from flexlink.runtime.identify.api import summary
from flexlink.runtime.identify.fit import PREDICTED_DECREASE_TOL, _first_weights
from flexlink.runtime.identify.problem import OutputErrorProblem
from flexlink.runtime.identify.segments import SegmentProblem
from flexlink.runtime.model.limits import InputError
from flexlink.runtime.scenario.parse import parse_scenario

FIT1 = ["arm.link.1.EI", "arm.link.1.tip_mass", "arm.link.1.damping_ratio"]


@pytest.fixture(scope="module")
def data1():
    return one._noisy(one._clean(), 5)


@pytest.mark.slow
def test_segments_reach_the_same_minimum_and_appear_in_stages(data1):
    """From 30% off on a record whose cost has one minimum in reach, segments=4 ends where segments=0
    does.  Both fits are ``converged``: one more Gauss-Newton step predicts less than
    ``PREDICTED_DECREASE_TOL`` (1e-3) noise units, i.e. each stops within ``sqrt(2 x 1e-3) = 0.045``
    standard errors (the Mahalanobis distance, which bounds every parameter's) of the minimum, so the
    two estimates lie within ``2 x 0.045 ~ 0.09`` standard errors of each other: the bound 0.1 SE."""
    sc = parse_scenario(one._guess({"EI": 1.3, "tip_mass": 0.7, "damping_ratio": 1.3}))
    plain = api.identify(sc, data1, FIT1, noise=one.NOISE, engine="casadi")
    seg = api.identify(sc, data1, FIT1, noise=one.NOISE, engine="casadi", segments=4)
    assert plain.status == seg.status == "converged"
    bound = 2 * np.sqrt(2 * PREDICTED_DECREASE_TOL) * 1.1  # 0.098: the two stopping radii, 10% headroom
    for p in FIT1:
        assert abs(seg.estimates[p] - plain.estimates[p]) <= bound * plain.std_errors[p], p
    first = summary(seg)["stages"][0]
    assert first["segments"] == 4 and first["samples"] == data1["t"].size and first["evaluations"] > 0
    assert not any("segments" in st for st in summary(plain)["stages"])
    assert all("segments" not in st for st in seg.stages[1:])
    assert json.dumps(api.jsonable(summary(seg)["stages"]))


def test_the_reduced_segment_problem_has_the_exact_cost_and_gradient(data1):
    """The QR-reduced residual of the segments has the cost 0.5 |r|^2 of the segments' own residuals
    (checked against central differences of it: the gradient ``J' r``).  Step 1e-6 on phi (log EI,
    log tip mass, log damping; the initial states in rad and m): the central difference's truncation
    error ~ h^2 |f'''| and rounding ~ eps |f| / h ~ 2e-16 x 300 / 1e-6 ~ 1e-7; against gradients of
    order 1e1..1e3 the relative bound 1e-5 + 1e-6 absolute holds both with a factor > 10."""
    sc = parse_scenario(one._guess({"EI": 1.05, "tip_mass": 0.95}))
    params = api.parse_fit(FIT1, sc.arm)
    build = api.arm_builder(sc.arm, params)
    exps = [api.experiment(data1, sc.arm, api.initial_state(sc.arm, None, None), "d")]
    base = OutputErrorProblem(build, params, exps, 2.5e-3, "casadi")
    base.sd = _first_weights(exps, one.NOISE, sorted(exps[0].columns))
    sp = SegmentProblem(base, 3, 2.5e-3, "casadi")
    z = sp.start(base.phi0())
    assert z.size == 3 + 3 * sp.nx
    r, J = sp.evaluate(z)
    assert r.size == 3 * (3 + sp.nx) + 1  # the reduced rows, one more for the part no step changes
    g = J.T @ r

    def cost(v):
        sp._cache = None
        rr = sp.evaluate(v)[0]
        return 0.5 * float(rr @ rr)

    h = 1e-6
    for j in (0, 1, 2, 3, 3 + sp.nx + 1, sp.k - 1):
        e = np.zeros(sp.k)
        e[j] = h
        fd = (cost(z + e) - cost(z - e)) / (2 * h)
        assert abs(fd - g[j]) <= 1e-5 * abs(g[j]) + 1e-6 * max(1.0, abs(fd)), (j, fd, g[j])


@pytest.mark.parametrize("value", ["-1", "1.5", "two"])
def test_a_bad_segments_value_is_one_line_and_exit_2(tmp_path, capsys, value):
    out = tmp_path / "out"
    try:  # < 0: identify's own refusal; not a whole number: the parser's (sys.exit(2))
        code = main(["identify", "nowhere.toml", "--data", "d.csv", "--fit", "arm.link.1.EI", "--segments", value,
                     "--out", str(out)])
    except SystemExit as exc:
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2 and "--segments" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_segments_too_short_for_the_states_are_refused(tmp_path, capsys, data1):
    """201 samples, 3 fitted quantities and 6 states (one link, two modes): a segment needs 2 x 9 = 18
    samples, so 11 segments (18 each) pass the check and 12 (16 each) do not."""
    sc = one._scenario(tmp_path)
    f = tmp_path / "d.csv"
    one._write_csv(f, data1)
    out = tmp_path / "o"
    code = main(["identify", str(sc), "--data", str(f), "--fit", ",".join(FIT1), "--segments", "12",
                 "--engine", "casadi", "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "--segments: 12 segments leave 16 samples" in err, err
    assert "at most 11 segments" in err and not out.exists()
    from flexlink.runtime.identify.segments import check_segment_length

    check_segment_length(11, [201], 3, 6)  # 18 samples each: enough
    with pytest.raises(InputError):
        check_segment_length(12, [201], 3, 6)
