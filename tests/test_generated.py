"""generated/ is in sync with codegen/ + templates/, and the emitted C compiles warning-free."""
import shutil
import subprocess
import sys

import pytest

from conftest import ROOT
from flexlink.codegen.generate import load_topology


def test_generated_is_current():
    p = subprocess.run([sys.executable, "-m", "flexlink", "generate", "--check"], capture_output=True,
                       text=True, cwd=ROOT)
    assert p.returncode == 0, p.stdout + p.stderr


MODELS = sorted((ROOT / "models").glob("*.toml"))


@pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler")
@pytest.mark.parametrize("model_file", MODELS, ids=[m.stem for m in MODELS])
def test_generated_c_compiles_cleanly(model_file, tmp_path):
    """The model's math and the hand-written C runtime, as the build compiles them (through the glue
    header, every compile unit), compile warning-free under -Wall -pedantic and link into one object
    (a function in no unit, or in two, fails here)."""
    from flexlink.runtime.backends.compiled import runtime_sources
    name = load_topology(model_file).name.replace("-", "_")
    d = ROOT / "generated" / model_file.stem
    sources, _, _ = runtime_sources(name, (d / f"{name}.h").read_text(), (d / f"{name}.c").read_text(),
                                    (d / f"{name}.cdef").read_text())
    for fname, text in sources.items():
        (tmp_path / fname).write_text(text)
    units = sorted(n for n in sources if n.endswith(".c"))
    assert f"{name}_runtime.c" in units and len(units) == 2  # the symbolic models: two units
    objs = []
    for unit in units:
        objs.append(str(tmp_path / f"{unit}.o"))
        p = subprocess.run(["gcc", "-std=c99", "-pedantic", "-Wall", "-Werror", "-O1", "-c",
                            str(tmp_path / unit), "-o", objs[-1]], capture_output=True, text=True)
        assert p.returncode == 0, p.stderr
    # relocatable link: a duplicate definition fails; then every function of the header is defined
    p = subprocess.run(["ld", "-r", *objs, "-o", str(tmp_path / "m.o")], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    nm = subprocess.run(["nm", "--defined-only", str(tmp_path / "m.o")], capture_output=True, text=True).stdout
    defined = {line.split()[-1] for line in nm.splitlines() if line.strip()}
    declared = {line.split("(")[0].split()[-1] for line in (d / f"{name}.h").read_text().splitlines()
                if line.startswith("void ")}
    assert declared and declared <= defined, declared - defined
