"""The C simulation loop's status paths other than the indefinite mass matrix (test_compiled.py has
that one): an invalid argument is refused by C itself (status 5) before any step, and a progress
callback that raises (what a Ctrl-C does) stops the C loop at that report (status 4)."""
import os
import shutil

import numpy as np
import pytest

from conftest import ROOT

pytestmark = pytest.mark.skipif(shutil.which(os.environ.get("CC", "gcc").split()[0]) is None,
                                reason="no C compiler")


@pytest.fixture(scope="module")
def ch2_ex3():
    from flexlink.runtime.scenario.parse import load_scenario
    from flexlink.runtime.backends.compiled import CompiledModel
    sc = load_scenario(ROOT / "scenarios" / "ch2_ex3.toml")
    return sc, CompiledModel(sc.arm)


@pytest.mark.parametrize("t_final,method,dt,rtol,atol", [
    (0.0, "rk4", 1e-3, 1e-8, 1e-10),      # no time to run
    (-1.0, "adaptive", 1e-3, 1e-8, 1e-10),
    (0.1, "rk4", 0.0, 1e-8, 1e-10),       # a zero step
    (0.1, "rk4", -1e-3, 1e-8, 1e-10),
    (0.1, "adaptive", 1e-3, 0.0, 1e-10),  # tolerances must be positive
    (0.1, "adaptive", 1e-3, 1e-8, -1.0),
    (0.1, "adaptive", 1e-3, float("nan"), 1e-10),
])
def test_c_refuses_an_invalid_argument(ch2_ex3, t_final, method, dt, rtol, atol):
    from flexlink.runtime.backends.compiled import SimulationError
    sc, cm = ch2_ex3
    with pytest.raises(SimulationError, match="invalid argument"):
        cm.simulate(sc.input, t_final, np.linspace(0.0, 0.1, 5), None, method, dt=dt, rtol=rtol, atol=atol)


def test_the_same_arguments_valid_run(ch2_ex3):
    """The control for the test above: the same call with valid values runs (status 0)."""
    sc, cm = ch2_ex3
    X, U, steps = cm.simulate(sc.input, 0.1, np.linspace(0.0, 0.1, 5), None, "rk4", dt=1e-3)
    assert steps == 100 and np.all(np.isfinite(X)) and np.abs(X[-1]).max() > 0


@pytest.mark.parametrize("method", ["rk4", "adaptive"])
def test_a_raising_progress_callback_stops_the_c_loop_there(ch2_ex3, method):
    """The callback runs every 5% of the run; it raises at the first report past 25%: the C loop
    returns status 4 (KeyboardInterrupt in Python) and reports no further progress."""
    sc, cm = ch2_ex3
    seen = []

    def progress(frac):
        seen.append(frac)
        if frac >= 0.25:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        cm.simulate(sc.input, 0.4, np.linspace(0.0, 0.4, 41), None, method, dt=1e-3, on_progress=progress)
    assert seen and seen[-1] >= 0.25 and all(f < 0.25 for f in seen[:-1])
    assert seen[-1] < 0.5  # it stopped at that report, not at the end of the run
    done = []
    cm.simulate(sc.input, 0.4, np.linspace(0.0, 0.4, 41), None, method, dt=1e-3, on_progress=done.append)
    assert done[-1] == 1.0 and len(done) > len(seen)  # the control: a quiet callback runs to the end
