"""Output sampling: the last sample is t_final exactly, and the adaptive integrator fills every row.

Found as an environment-dependent failure of tests/test_stiffening.py: output_times(1.2, 1e-3, 0.1)
ended at 12 * 0.1 = 1.2000000000000002, which the adaptive branch (sampling within [0, t_final])
never filled, so the last state was whatever np.empty left in memory."""
import numpy as np
import pytest

from conftest import ROOT  # noqa: F401  (puts the repository on sys.path)
from flexlink.runtime.sim.simulate import integrate, output_times


@pytest.mark.parametrize("t_final, output_dt", [(1.2, 0.1), (0.3, 0.1), (0.7, 0.1), (2.9, 0.1), (1.0, 0.25)])
def test_last_sample_is_t_final(t_final, output_dt):
    t = output_times(t_final, 1e-3, output_dt)
    assert t[-1] == t_final and np.all(np.diff(t) > 0)


@pytest.mark.parametrize("method", ["adaptive", "rk4"])
def test_every_sample_is_the_solution(method):
    """y' = -y: every sampled state equals exp(-t) (rtol 1e-8 adaptive; RK4 at dt = 1e-3 is good to
    ~1e-13 per unit time, cubic Hermite output to dt^4)."""
    t_out = output_times(1.2, 1e-3, 0.1)
    Y, _ = integrate(lambda t, y: -y, np.array([1.0]), 1.2, t_out, method, 1e-3, 1e-10, 1e-12, [0.4, 0.8])
    assert np.allclose(Y[:, 0], np.exp(-t_out), rtol=1e-7, atol=0)
