"""A non-editable install works outside the checkout: wheel -> fresh venv -> CLI and API, C backend.

The wheel is built by pip (PEP 517, isolated build: setuptools >= 77 for the SPDX license), installed
with ``--no-deps --no-index`` into a fresh virtual environment of the base interpreter that sees the
project venv's dependencies through a ``.pth`` line (a plain path line: the editable install's own
``.pth`` finder there is not run, so the source tree is not importable), and driven from a directory
outside the checkout.
"""
import fcntl
import os
import re
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

from conftest import ROOT

pytestmark = pytest.mark.slow


def _run(args, cwd, env, check=True):
    p = subprocess.run([str(a) for a in args], cwd=cwd, env=env, capture_output=True, text=True, timeout=900)
    if check and p.returncode != 0:
        raise AssertionError(f"{args} exited {p.returncode}\nstdout:\n{p.stdout}\nstderr:\n{p.stderr}")
    return p


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("install")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV", "PYTHONHOME")}
    # one wheel build of the checkout at a time: setuptools writes build/ and *.egg-info in the source
    # tree, so two builds at once (the test files spread over the cores, `pytest -n`) break each other
    (ROOT / "build").mkdir(exist_ok=True)
    with open(ROOT / "build" / "wheel.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        build = _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-w", tmp / "wheel", ROOT], tmp, env)
    wheel = next((tmp / "wheel").glob("flexlink-*.whl"))
    venv = tmp / "venv"
    _run([getattr(sys, "_base_executable", sys.executable), "-m", "venv", "--without-pip", venv], tmp, env)
    py = venv / "bin" / "python"
    site = Path(_run([py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], tmp, env).stdout.strip())
    deps = [sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]]
    (site / "_flexlink_test_deps.pth").write_text("\n".join(dict.fromkeys(deps)) + "\n")
    _run([sys.executable, "-m", "pip", "--python", py, "install", "--no-deps", "--no-index", wheel], tmp, env)
    work = tmp / "outside"
    work.mkdir()
    env["PATH"] = f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    return dict(tmp=tmp, wheel=wheel, build=build, py=py, site=site, work=work, env=env,
                flexlink=venv / "bin" / "flexlink")


def test_wheel_builds_without_warnings_and_carries_the_data(installed):
    out = installed["build"].stdout + installed["build"].stderr
    # the build backend's warnings (setuptools deprecations, undeclared data packages), not pip's own
    # notes about the machine's index configuration
    lines = [ln for ln in out.splitlines() if re.search(r"warn|deprecat", ln, re.IGNORECASE)
             and not re.match(r"\s*(WARNING: (Location|Retrying|The directory)|\[notice\])", ln)]
    assert not lines, out
    names = set(zipfile.ZipFile(installed["wheel"]).namelist())
    expected = [f"flexlink/codegen/_{p.relative_to(ROOT).as_posix()}" for d in ("models", "templates", "generated")
                for p in (ROOT / d).rglob("*") if p.is_file() and "__pycache__" not in p.parts]
    expected += [f"flexlink/{p.relative_to(ROOT).as_posix()}" for p in (ROOT / "runtime" / "backends" / "c").iterdir()]
    expected += ["flexlink/" * (d != "flexlink") + p.relative_to(ROOT).as_posix() for d in ("flexlink", "codegen", "runtime")
                 for p in (ROOT / d).rglob("*.py") if "__pycache__" not in p.parts]
    expected.append("flexlink/py.typed")  # PEP 561: type checkers use the installed package's annotations
    missing = sorted(set(expected) - names)
    assert not missing, f"not in the wheel: {missing}"
    # one name in site-packages: the package and its distribution's metadata, nothing else at top level
    top = {n.split("/")[0] for n in names}
    assert {t for t in top if not t.endswith(".dist-info")} == {"flexlink"}, sorted(top)
    meta = zipfile.ZipFile(installed["wheel"]).read(
        next(n for n in names if n.endswith(".dist-info/METADATA"))).decode()
    assert "License-Expression: MIT" in meta


def test_installed_copy_is_what_runs(installed):
    p = _run([installed["py"], "-c", "import flexlink; from flexlink import runtime, codegen; from flexlink.codegen.data import installed; "
              "import importlib.util as u; assert u.find_spec('runtime') is None and u.find_spec('codegen') is None; "
              "print(runtime.__file__, codegen.__file__, flexlink.__file__, installed())"],
             installed["work"], installed["env"])
    *files, flag = p.stdout.split()
    assert flag == "True"
    for f in files:
        assert Path(f).is_relative_to(installed["site"]), files


def test_version(installed):
    import tomllib
    want = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    p = _run([installed["flexlink"], "--version"], installed["work"], installed["env"])
    assert p.stdout.strip() == f"flexlink {want}"
    p = _run([installed["py"], "-c", "import flexlink; print(flexlink.__version__)"], installed["work"], installed["env"])
    assert p.stdout.strip() == want


def test_cli_simulate_with_the_c_backend(installed):
    work, env = installed["work"], installed["env"]
    (work / "ex3.toml").write_text((ROOT / "scenarios" / "ch2_ex3.toml").read_text())
    _run([installed["flexlink"], "simulate", "ex3.toml", "--out", "out_ex3", "--backend", "c"], work, env)
    import json
    summary = json.loads((work / "out_ex3" / "summary.json").read_text())
    assert summary["backend"] == "c"
    assert (work / "out_ex3" / "timeseries.csv").stat().st_size > 0


def test_init_then_simulate(installed):
    work, env = installed["work"], installed["env"]
    _run([installed["flexlink"], "init", "mine.toml"], work, env)
    again = _run([installed["flexlink"], "init", "mine.toml"], work, env, check=False)
    assert again.returncode == 2 and "not overwriting" in again.stderr
    _run([installed["flexlink"], "simulate", "mine.toml", "--out", "out_mine", "--backend", "c"], work, env)
    assert (work / "out_mine" / "summary.json").is_file()


def test_python_api_and_a_derived_topology_go_to_the_cache(installed):
    """A topology not shipped in generated/ (one link, one mode) is derived into the cache: the
    installation is left as it was."""
    work, env = installed["work"], installed["env"]
    before = sorted(p.relative_to(installed["site"]) for p in installed["site"].rglob("*") if "__pycache__" not in p.parts)
    code = """
import numpy as np, flexlink
arm = flexlink.Arm([flexlink.Link(length=0.5, mass_per_length=0.3, EI=10.0, modes=1, tip_mass=0.1)])
cm = flexlink.compiled_model(arm)
M = cm.mass_matrix(np.zeros(arm.nq))
Mn = flexlink.NumericModel(arm).mass_matrix(np.zeros(arm.nq))
print(float(np.max(np.abs(M - Mn))), float(np.max(np.abs(Mn))))
f = flexlink.casadi_functions("r2_n2-2")["mass_matrix"]
print(f.name())
"""
    p = _run([installed["py"], "-c", code], work, env)
    line = p.stdout.split("\n")[0].split()
    # the generated C and the numpy path evaluate the same closed forms: agreement to rounding
    assert float(line[0]) <= 1e-12 * max(1.0, float(line[1]))
    after = sorted(p.relative_to(installed["site"]) for p in installed["site"].rglob("*") if "__pycache__" not in p.parts)
    assert after == before


def test_generate_is_read_only_installed(installed):
    work, env = installed["work"], installed["env"]
    p = _run([installed["flexlink"], "generate"], work, env, check=False)
    assert p.returncode == 2 and "read-only" in p.stderr
    # the shipped model is current against the shipped templates and codegen sources
    model = installed["site"] / "flexlink" / "codegen" / "_models" / "r1_n2.toml"
    _run([installed["flexlink"], "generate", "--check", model], work, env)


def test_declared_python_is_the_tested_one():
    """pyproject.toml admits no Python older than the one the suite runs on in CI (3.11): a
    declaration that no run tests is not made."""
    text = (ROOT / "pyproject.toml").read_text()
    low = tuple(int(x) for x in re.search(r'requires-python = ">=(\d+)\.(\d+)"', text).groups())
    assert low == (3, 11) and sys.version_info[:2] >= low
