"""A run imports and builds only what it uses (docs/cli.md, ``simulate --no-plot``).

An open-loop ``simulate`` of ch2 Ex3 on a model that is already generated loads neither the control
layer (nor scipy.signal through it), nor sympy (nor the derivation modules of ``flexlink.codegen``),
and, with ``--no-plot``, not matplotlib; it builds the numeric model of each arm once.  The checks
look at ``sys.modules`` at the end of a run in a fresh interpreter, never at times.
"""

import json
import subprocess
import sys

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
}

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
