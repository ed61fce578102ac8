"""Output redefinition closed on the NONLINEAR plant evaluated in C: the same closed loop as on the
numeric path's nonlinear model (two implementations of one model), and not the linear plant's."""
import os
import shutil
from dataclasses import replace

import numpy as np
import pytest

from conftest import ROOT

pytestmark = pytest.mark.skipif(shutil.which(os.environ.get("CC", "gcc").split()[0]) is None,
                                reason="no C compiler")


def test_redefinition_on_the_nonlinear_c_plant_equals_the_numeric_plant():
    from flexlink.runtime.scenario.controllers import parse_redefinition_input
    from flexlink.runtime.scenario.parse import load_scenario
    from flexlink.runtime.backends.compiled import CompiledModel
    from flexlink.runtime.control.redefinition import run_output_redefinition
    from flexlink.runtime.model.arm import Arm
    sc = load_scenario(ROOT / "scenarios" / "ch3_ex1.toml")
    sim = replace(sc.simulation, t_final=1.0)  # the first second of the 3 s move: enough to compare
    arm = Arm(sc.arm.links, 0.0, sc.arm.hub_inertia, "nonlinear")
    spec = parse_redefinition_input(sc.input, arm)
    c = run_output_redefinition(arm, spec, sim, compiled=CompiledModel(arm))
    n = run_output_redefinition(arm, spec, sim)
    assert c.summary["plant"] == "c" and n.summary["plant"] == "numeric"
    # the same model in C and in numpy: equal to rounding, accumulated over 2000 RK4 steps
    scale = np.abs(n.result.q).max()
    assert np.abs(c.result.q - n.result.q).max() <= 1e-10 * scale
    lin = run_output_redefinition(sc.arm, parse_redefinition_input(sc.input, sc.arm), sim)
    assert lin.summary["plant"].startswith("numeric (linear")
    # ... and the nonlinear plant is not the linear one (the Coriolis and centrifugal terms act)
    assert np.abs(c.result.q - lin.result.q).max() > 1e3 * np.abs(c.result.q - n.result.q).max()
