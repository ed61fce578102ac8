"""generated/ is in sync with codegen/ + templates/, and the emitted C equals the numeric path."""
import shutil
import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT, random_arm
from codegen.generate import load_topology
from runtime.numeric import NumericModel


def test_generated_is_current():
    p = subprocess.run([sys.executable, "-m", "runtime", "generate", "--check"], capture_output=True,
                       text=True, cwd=ROOT)
    assert p.returncode == 0, p.stdout + p.stderr


MODELS = sorted((ROOT / "models").glob("*.toml"))


@pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler")
@pytest.mark.parametrize("model_file", MODELS, ids=[m.stem for m in MODELS])
def test_generated_c_equals_numeric_path(model_file, tmp_path, rng):
    import cffi
    topo = load_topology(model_file)
    name = topo.name.replace("-", "_")
    src = ROOT / "generated" / model_file.stem / f"{name}.c"
    lib_path = tmp_path / f"lib{name}.so"
    subprocess.run(["gcc", "-O2", "-shared", "-fPIC", "-std=c99", "-o", str(lib_path), str(src), "-lm"],
                   check=True)
    ffi = cffi.FFI()
    ffi.cdef("\n".join(f"void {name}_{f}(const double *q, const double *qd, const double *p, double *out);"
                       for f in ("mass_matrix", "bias", "stiffness")))
    lib = ffi.dlopen(str(lib_path))
    ptr = lambda a: ffi.cast("double *", ffi.from_buffer(a))
    worst = 0.0
    for _ in range(20):
        arm = random_arm(rng, topo.modes, gravity=9.81 if topo.gravity else 0.0, damping=True)
        nm = NumericModel(arm)
        nq = arm.nq
        p = np.ascontiguousarray(arm.parameter_vector())
        q, qd = rng.normal(size=nq), rng.normal(size=nq)
        M, F = nm.terms(q, qd)
        Mc, Fc, Kc = np.zeros(nq * nq), np.zeros(nq), np.zeros(nq * nq)
        getattr(lib, f"{name}_mass_matrix")(ptr(q), ptr(qd), ptr(p), ptr(Mc))
        getattr(lib, f"{name}_bias")(ptr(q), ptr(qd), ptr(p), ptr(Fc))
        getattr(lib, f"{name}_stiffness")(ptr(q), ptr(qd), ptr(p), ptr(Kc))
        worst = max(worst, np.abs(Mc.reshape(nq, nq) - M[0]).max() / np.abs(M[0]).max(),
                    np.abs(Fc - F[0]).max() / np.abs(F[0]).max())
        assert np.allclose(Kc.reshape(nq, nq), nm.Kq, rtol=1e-12, atol=0)
    assert worst < 1e-12, worst
