"""The numeric path equals the symbolic model (CI's "symbolic vs numeric matrices" check)."""
import numpy as np
import pytest

from flexlink.codegen.evaluate import lambdify_model
from conftest import chain, random_arm
from flexlink.runtime.model.parameters import parameter_names, parameter_vector
from flexlink.runtime.model.numeric import NumericModel


@pytest.mark.parametrize("modes", [(2, 2), (2, 1, 0), (0, 3), (1,), (3,)])
def test_numeric_path_equals_symbolic(modes, rng):
    m = chain(modes)
    assert [s.name for s in m.params] == parameter_names(modes)
    f = lambdify_model(m)
    worst = 0.0
    for trial in range(10):
        arm = random_arm(rng, modes, damping=True)
        nm = NumericModel(arm)
        p = parameter_vector(arm)
        q, qd = rng.normal(size=(5, arm.nq)), rng.normal(size=(5, arm.nq))
        M, F = nm.terms(q, qd)  # batched
        # max() below skips a NaN (nan > x is False): a non-finite numeric path must fail here
        assert np.all(np.isfinite(M)) and np.all(np.isfinite(F))
        for k in range(5):
            Ms = f["M"](q[k], qd[k], p)
            Fs = f["F"](q[k], qd[k], p).ravel()
            worst = max(worst, np.abs(M[k] - Ms).max() / np.abs(Ms).max(),
                        np.abs(F[k] - Fs).max() / np.abs(Fs).max())
        assert np.allclose(nm.Kq, f["K"](q[0], qd[0], p), rtol=1e-12, atol=0)
        assert np.array_equal(nm.B, f["B"](q[0], qd[0], p))
    assert worst < 1e-10, worst


def test_numeric_detects_a_wrong_parameter(rng):
    """The comparison is sharp: one perturbed modal integral is seen."""
    modes = (2, 2)
    f = lambdify_model(chain(modes))
    arm = random_arm(rng, modes)
    nm = NumericModel(arm)
    p = parameter_vector(arm)
    p[parameter_names(modes).index("b2_1")] *= 1.0 + 1e-6
    q, qd = rng.normal(size=arm.nq), rng.normal(size=arm.nq)
    M, _ = nm.terms(q, qd)
    assert np.abs(M[0] - f["M"](q, qd, p)).max() / np.abs(M[0]).max() > 1e-10
