"""generated/ is in sync with codegen/ + templates/, and the emitted C compiles warning-free."""
import shutil
import subprocess
import sys

import pytest

from conftest import ROOT
from codegen.generate import load_topology


def test_generated_is_current():
    p = subprocess.run([sys.executable, "-m", "runtime", "generate", "--check"], capture_output=True,
                       text=True, cwd=ROOT)
    assert p.returncode == 0, p.stdout + p.stderr


MODELS = sorted((ROOT / "models").glob("*.toml"))


@pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler")
@pytest.mark.parametrize("model_file", MODELS, ids=[m.stem for m in MODELS])
def test_generated_c_compiles_cleanly(model_file, tmp_path):
    """The model's math and the hand-written C runtime, as the build compiles them (one translation
    unit through the glue header), compile warning-free under -Wall -pedantic."""
    from runtime.backends.compiled import runtime_sources
    name = load_topology(model_file).name.replace("-", "_")
    d = ROOT / "generated" / model_file.stem
    sources, _, _ = runtime_sources(name, (d / f"{name}.h").read_text(), (d / f"{name}.c").read_text(),
                                    (d / f"{name}.cdef").read_text())
    for fname, text in sources.items():
        (tmp_path / fname).write_text(text)
    p = subprocess.run(["gcc", "-std=c99", "-pedantic", "-Wall", "-Werror", "-O1", "-c",
                        str(tmp_path / f"{name}_runtime.c"), "-o", str(tmp_path / "m.o")],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
