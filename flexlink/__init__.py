"""flexlink: planar flexible-link manipulators, from symbolic derivation to compiled simulation.

The public Python API, a thin layer over the pipeline's sub-packages (``flexlink.codegen`` derives
and emits the models, ``flexlink.runtime`` simulates and controls them)::

    import flexlink
    sc = flexlink.load_scenario("arm.toml")         # validated, as on the command line
    run = flexlink.run_scenario(sc, backend="c")    # a Run: .result (SimulationResult), .summary
    run.write("out/")                               # timeseries.csv, summary.json, plot.png
    cm = flexlink.compiled_model(sc.arm)            # the arm's generated C model, parameters bound
    fns = flexlink.casadi_functions("r2_n2-2")      # CasADi SX Functions of a generated model
    res = flexlink.simulate(arm, {"type": "bang_bang", ...}, t_final=1.0)   # validated like TOML
    f = flexlink.rhs(arm)                           # f(t, x, u) for scipy.integrate.solve_ivp
    A, B, C, D = flexlink.linearize(arm, q0)        # numeric, any arm; .to_control() -> control.ss
    df = flexlink.sweep(sc, vary={"arm.link.2.tip_mass": [0.5, 1.0]})   # pandas DataFrame, on Dask
    fit = flexlink.identify(sc, "run1.csv", fit=["arm.link.1.EI"])      # estimates, ci95, correlation

Names are imported on first use, so ``import flexlink`` stays cheap.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import TYPE_CHECKING, Any

# In a source checkout the pipeline's folders (codegen/, runtime/) are top-level, beside this package,
# and flexlink/codegen, flexlink/runtime are symbolic links to them; in a wheel they are real
# sub-packages.  Where a checkout has no symbolic links (git on a file system without them writes
# each link as a small text file), the parent folder joins the package's search path instead, so
# ``flexlink.runtime`` is the same module either way.
_HERE = Path(__file__).resolve().parent
if not (_HERE / "runtime").is_dir() and (_HERE.parent / "runtime" / "__init__.py").is_file():
    __path__.append(str(_HERE.parent))


# public name -> (module, attribute)
_API = {
    "Arm": ("flexlink.runtime.model.arm", "Arm"),
    "Link": ("flexlink.runtime.model.arm", "Link"),
    "Scenario": ("flexlink.runtime.scenario.parse", "Scenario"),
    "ScenarioError": ("flexlink.runtime.scenario.parse", "ScenarioError"),
    "load_scenario": ("flexlink.runtime.scenario.parse", "load_scenario"),
    "parse_scenario": ("flexlink.runtime.scenario.parse", "parse_scenario"),
    "Run": ("flexlink.runtime.scenario.run", "Run"),
    "run_scenario": ("flexlink.runtime.scenario.run", "run_scenario"),
    "SimulationResult": ("flexlink.runtime.sim.simulate", "SimulationResult"),
    "NumericModel": ("flexlink.runtime.model.numeric", "NumericModel"),
    "parameter_vector": ("flexlink.runtime.model.parameters", "parameter_vector"),
    "parameter_names": ("flexlink.runtime.model.parameters", "parameter_names"),
    "frequencies": ("flexlink.runtime.model.analysis", "frequencies"),
    "transmission_zeros": ("flexlink.runtime.model.analysis", "transmission_zeros"),
    "compiled_model": ("flexlink.runtime", "compiled_model"),
    "load_model": ("flexlink.runtime", "load_model"),
    "casadi_functions": ("flexlink.runtime", "casadi_functions"),
    "BackendUnavailable": ("flexlink.runtime.backends.select", "BackendUnavailable"),
    "simulate": ("flexlink.runtime.scenario.api", "simulate"),
    "rhs": ("flexlink.runtime.sim.dynamics", "rhs"),
    "simulate_policy": ("flexlink.runtime.sim.dynamics", "simulate_policy"),
    "linearize": ("flexlink.runtime.model.linearize", "linearize"),
    "LinearModel": ("flexlink.runtime.model.linearize", "LinearModel"),
    "state_names": ("flexlink.runtime.model.linearize", "state_names"),
    "sweep": ("flexlink.runtime.app.sweep", "sweep"),
    "identify": ("flexlink.runtime.identify.api", "identify"),
}

# the same names, written out (sorted): a type checker and ``from flexlink import *`` read the literal list
# (tests/test_api.py checks it against _API and the imports below)
__all__ = [
    "Arm",
    "BackendUnavailable",
    "LinearModel",
    "Link",
    "NumericModel",
    "Run",
    "Scenario",
    "ScenarioError",
    "SimulationResult",
    "__version__",
    "casadi_functions",
    "compiled_model",
    "frequencies",
    "identify",
    "linearize",
    "load_model",
    "load_scenario",
    "parameter_names",
    "parameter_vector",
    "parse_scenario",
    "rhs",
    "run_scenario",
    "simulate",
    "simulate_policy",
    "state_names",
    "sweep",
    "transmission_zeros",
]

if TYPE_CHECKING:  # what a type checker sees for each lazily imported name (never run)
    from flexlink.runtime import casadi_functions, compiled_model, load_model
    from flexlink.runtime.app.sweep import sweep
    from flexlink.runtime.backends.select import BackendUnavailable
    from flexlink.runtime.identify.api import identify
    from flexlink.runtime.model.analysis import frequencies, transmission_zeros
    from flexlink.runtime.model.arm import Arm, Link
    from flexlink.runtime.model.linearize import LinearModel, linearize, state_names
    from flexlink.runtime.model.numeric import NumericModel
    from flexlink.runtime.model.parameters import parameter_names, parameter_vector
    from flexlink.runtime.scenario.api import simulate
    from flexlink.runtime.scenario.parse import Scenario, ScenarioError, load_scenario, parse_scenario
    from flexlink.runtime.scenario.run import Run, run_scenario
    from flexlink.runtime.sim.dynamics import rhs, simulate_policy
    from flexlink.runtime.sim.simulate import SimulationResult


def __getattr__(name: str) -> Any:
    if name == "__version__":  # read from the package metadata on first use, not on every import
        from flexlink.runtime.app.version import version

        globals()[name] = value = version()
        return value
    try:
        module, attr = _API[name]
    except KeyError:
        raise AttributeError(f"module 'flexlink' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(module), attr)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_API) | {"__version__"})
