"""Command line: outputs of INTERFACE.md and one-line errors (exit 2) for bad input."""
import json
import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT
from runtime.app.cli import main
from runtime.app.output import timeseries_header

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
final = [0.5, 0.3]
duration = 0.2
[simulation]
t_final = 0.2
dt = 1e-3
output_dt = 1e-2
"""


def run_cli(tmp_path, text, *extra, command="simulate"):
    f = tmp_path / "s.toml"
    f.write_text(text)
    args = [sys.executable, "-m", "runtime", command, str(f)]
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
    assert header == timeseries_header((1, 1))
    data = np.loadtxt(out / "timeseries.csv", delimiter=",", skiprows=1)
    assert data.shape == (21, len(header))
    assert (out / "plot.png").stat().st_size > 10000


BAD = [
    ("EI = 1.0\nmodes = 1\ntip_mass = 1.0", "EI = -1.0\nmodes = 1\ntip_mass = 1.0", "arm.link[1].EI"),
    ("length = 0.5\nmass_per_length = 0.2\nEI = 1.0\nmodes = 1\ntip_mass = 0.1",
     "length = 0.0\nmass_per_length = 0.2\nEI = 1.0\nmodes = 1\ntip_mass = 0.1", "arm.link[2].length"),
    ("mass_per_length = 0.2\nEI = 1.0\nmodes = 1\ntip_mass = 1.0",
     "mass_per_length = -0.2\nEI = 1.0\nmodes = 1\ntip_mass = 1.0", "arm.link[1].mass_per_length"),
    ("modes = 1\ntip_mass = 1.0", "modes = -1\ntip_mass = 1.0", "arm.link[1].modes"),
    ("final = [0.5, 0.3]", "final = [0.5]", "input.final"),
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
