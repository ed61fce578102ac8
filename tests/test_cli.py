"""Command line: the output contract (docs/outputs.md) and one-line errors (exit 2) for bad input."""
import json
import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT
from flexlink.runtime.app.cli import main
from flexlink.runtime.scenario.output import timeseries_header

# a gentle move (tip deflections ~10% of the links: these 1-EI links would swing past their length,
# outside the model's range, under ten times the angles in 0.2 s)
BASE = """
[arm]
hub_inertia = 1.2e-4
[[arm.link]]
length = 0.5
mass_per_length = 0.2
EI = 1.0
modes = 1
tip_mass = 1.0
[[arm.link]]
length = 0.5
mass_per_length = 0.2
EI = 1.0
modes = 1
tip_mass = 0.1
[input]
type = "rigid_inverse_dynamics"
final = [0.05, 0.03]
duration = 0.2
[simulation]
t_final = 0.2
dt = 1e-3
output_dt = 1e-2
"""


def run_cli(tmp_path, text, *extra, command="simulate"):
    f = tmp_path / "s.toml"
    f.write_text(text)
    args = [sys.executable, "-m", "flexlink", command, str(f)]
    if command == "simulate":
        args += ["--out", str(tmp_path / "out")]
    return subprocess.run(args + list(extra), capture_output=True, text=True, cwd=ROOT)


def test_simulate_writes_the_output_contract(tmp_path):
    p = run_cli(tmp_path, BASE)
    assert p.returncode == 0, p.stderr
    out = tmp_path / "out"
    s = json.loads((out / "summary.json").read_text())
    for key in ("deviation_index", "max_deviation", "final_time", "steps", "wall_time_s", "model_hash"):
        assert key in s
    assert s["final_time"] == pytest.approx(0.2)
    header = (out / "timeseries.csv").read_text().splitlines()[0].split(",")
    assert header == timeseries_header((1, 1)) + ["tau_1", "tau_2", "tip_w_1", "tip_w_2"]
    data = np.loadtxt(out / "timeseries.csv", delimiter=",", skiprows=1)
    assert data.shape == (21, len(header))
    col = {name: data[:, k] for k, name in enumerate(header)}
    # phi(L) = 1: a link's tip deflection is the sum of its modal amplitudes; the torques are the input's
    assert np.allclose(col["tip_w_1"], col["lam_1_1"]) and np.allclose(col["tip_w_2"], col["lam_2_1"])
    assert np.abs(col["tau_1"]).max() == pytest.approx(s["max_abs_torque"][0], rel=1e-8)
    assert len(s["max_tip_deflection_ratio"]) == 2
    assert (out / "plot.png").stat().st_size > 10000


def test_tip_deflection_columns_use_each_shapes_tip_value(tmp_path):
    """A user shape that vanishes at the tip (``(x/L)^2 (1 - x/L)``, left unnormalised: phi(L) = 0) adds
    nothing to ``tip_w``; summing modal amplitudes (right only for phi(L) = 1) would count it."""
    text = BASE.replace("EI = 1.0\nmodes = 1\ntip_mass = 0.1",
                        'EI = 1.0\nmodes = 2\nmode_family = "user"\nshapes = ["(x/L)**2", "(x/L)**2*(1 - x/L)"]\n'
                        "tip_mass = 0.1")
    p = run_cli(tmp_path, text, "--backend", "numeric")
    assert p.returncode == 0, p.stderr
    out = tmp_path / "out"
    header = (out / "timeseries.csv").read_text().splitlines()[0].split(",")
    data = np.loadtxt(out / "timeseries.csv", delimiter=",", skiprows=1)
    col = {name: data[:, k] for k, name in enumerate(header)}
    assert np.abs(col["lam_2_2"]).max() > 1e-6  # the interior shape is excited
    assert np.allclose(col["tip_w_2"], col["lam_2_1"], rtol=1e-9, atol=1e-12)


BAD = [
    ("EI = 1.0\nmodes = 1\ntip_mass = 1.0", "EI = -1.0\nmodes = 1\ntip_mass = 1.0", "arm.link[1].EI"),
    ("length = 0.5\nmass_per_length = 0.2\nEI = 1.0\nmodes = 1\ntip_mass = 0.1",
     "length = 0.0\nmass_per_length = 0.2\nEI = 1.0\nmodes = 1\ntip_mass = 0.1", "arm.link[2].length"),
    ("mass_per_length = 0.2\nEI = 1.0\nmodes = 1\ntip_mass = 1.0",
     "mass_per_length = -0.2\nEI = 1.0\nmodes = 1\ntip_mass = 1.0", "arm.link[1].mass_per_length"),
    ("modes = 1\ntip_mass = 1.0", "modes = -1\ntip_mass = 1.0", "arm.link[1].modes"),
    ("final = [0.05, 0.03]", "final = [0.05]", "input.final"),
    ("[simulation]", "[simulation]\nwobble = 3", "simulation.wobble"),
    ("hub_inertia = 1.2e-4", "hub_inertia = 1.2e-4\ncolour = 'red'", "arm.colour"),
    ("output_dt = 1e-2", "output_dt = 1e-2\ninitial_q = [0.0, 0.0]", "simulation.initial_q"),
]


@pytest.mark.parametrize("old,new,field", BAD)
def test_bad_input_exits_2_naming_the_field(tmp_path, old, new, field):
    assert old in BASE
    p = run_cli(tmp_path, BASE.replace(old, new, 1))
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and field in lines[0], p.stderr
    assert "Traceback" not in p.stderr


def test_missing_file_and_bad_toml(tmp_path, capsys):
    assert main(["simulate", str(tmp_path / "nope.toml"), "--out", str(tmp_path)]) == 2
    (tmp_path / "x.toml").write_text("[arm\n")
    assert main(["frequencies", str(tmp_path / "x.toml")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2


def test_frequencies_and_zeros_json(tmp_path, capsys):
    assert main(["frequencies", str(ROOT / "scenarios" / "ch2_ex3.toml"), "--json"]) == 0
    f = json.loads(capsys.readouterr().out)
    assert set(f) == {"links_hz", "locked_hz", "free_hz"} and len(f["free_hz"]) == 4
    assert main(["zeros", str(ROOT / "scenarios" / "ch3_ex2.toml"), "--json"]) == 0
    z = json.loads(capsys.readouterr().out)["zeros"]
    assert len(z) == 4
    assert main(["zeros", str(ROOT / "scenarios" / "ch2_ex3.toml")]) == 2


@pytest.mark.parametrize("amplitude, warned", [(0.05, False), (0.6, True)])
def test_large_tip_deflection_is_flagged(amplitude, warned):
    """Past 10% of a link's length the assumed-mode (small-deflection) model is flagged, with the
    largest ratio per link in the summary."""
    from flexlink.runtime.scenario.run import run_scenario
    from flexlink.runtime.scenario.parse import parse_scenario
    raw = {"arm": {"hub_inertia": 0.01, "link": [{"length": 1.0, "mass_per_length": 1.0, "EI": 2.0, "modes": 1,
                                                  "tip_mass": 0.1}]},
           "input": {"type": "bang_bang", "amplitude": [amplitude], "switch": [0.3], "stop": [0.6]},
           "simulation": {"t_final": 0.8, "dt": 1e-3}}
    run = run_scenario(parse_scenario(raw), "numeric", say=lambda m: None)
    ratio = run.summary["max_tip_deflection_ratio"][0]
    assert (ratio > 0.1) == warned
    assert any("verify-fe" in n for n in run.notes) == warned
    # past 1% the foreshortening note (the link is not stiffened); both amplitudes pass it
    assert ratio > 0.01 and any("foreshortening" in n and "link 1" in n for n in run.notes)


def test_foreshortening_note_only_for_a_link_without_stiffening():
    """The note names geometric_stiffening only where it is off: a stiffened link deflecting as much gets none."""
    from flexlink.runtime.scenario.run import run_scenario
    from flexlink.runtime.scenario.parse import parse_scenario

    link = {"length": 1.0, "mass_per_length": 1.0, "EI": 2.0, "modes": 1, "tip_mass": 0.1}
    notes = {}
    for stiff in (False, True):
        raw = {"arm": {"hub_inertia": 0.01, "link": [dict(link, geometric_stiffening=stiff)]},
               "input": {"type": "bang_bang", "amplitude": [0.05], "switch": [0.3], "stop": [0.6]},
               "simulation": {"t_final": 0.8, "dt": 1e-3}}
        run = run_scenario(parse_scenario(raw), "numeric", say=lambda m: None)
        assert run.summary["max_tip_deflection_ratio"][0] > 0.01
        notes[stiff] = [n for n in run.notes if "foreshortening" in n]
    assert notes[False] and not notes[True]


def test_design_prints_the_design_without_simulating(capsys):
    """`flexlink design`: the IMC's fast poles are the scenario's own pole set (design = "poles"), the
    observer's too; the redefinition's closed loop has the thesis's fast root (ch3 Ex1: -573.2)."""
    import tomllib
    from flexlink.runtime.app.cli import main
    assert main(["design", str(ROOT / "scenarios" / "ch4_ex1.toml"), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    fast = tomllib.loads((ROOT / "scenarios" / "ch4_ex1.toml").read_text())["input"]["fast"]
    want = sorted((complex(a, b) for a, b in fast["poles"]), key=lambda z: z.imag)
    got = sorted((complex(a, b) for a, b in d["schedule"][0]["controller_poles"]), key=lambda z: z.imag)
    assert np.allclose(got, want, atol=1e-8) and d["epsilon"] == pytest.approx(1 / np.sqrt(d["mu"]))
    assert main(["design", str(ROOT / "scenarios" / "ch3_ex1.toml"), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    fastest = min(a for a, _ in d["closed_loop_eigenvalues"])
    assert fastest == pytest.approx(-573.2, rel=0.01)
    assert main(["design", str(ROOT / "scenarios" / "ch2_ex3.toml")]) == 2   # not a closed loop


@pytest.mark.parametrize("kind, ok", [("quintic", 5), ("poly5", 5), ("poly9", 9), ("poly21", 21), ("poly6", None),
                                      ("poly1", None), ("poly23", None), ("poly", None), ("cubic", None), (7, None)])
def test_one_polynomial_rule(kind, ok):
    """Rest-to-rest paths are 'quintic' or polyN with N odd in 3..21, for every input that takes one."""
    from flexlink.runtime.scenario.parse import ScenarioError, polynomial_order
    if ok:
        assert polynomial_order("input.path", kind) == ok
    else:
        with pytest.raises(ScenarioError, match="input.path: must be 'quintic' or 'polyN' with N odd"):
            polynomial_order("input.path", kind)
