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
    name = load_topology(model_file).name.replace("-", "_")
    src = ROOT / "generated" / model_file.stem / f"{name}.c"
    p = subprocess.run(["gcc", "-std=c99", "-pedantic", "-Wall", "-Werror", "-O1", "-c", str(src),
                        "-o", str(tmp_path / "m.o")], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
