"""flexlink: planar flexible-link manipulators, from symbolic derivation to compiled simulation.

The public Python API, a thin layer over the pipeline's packages (``codegen`` derives and emits
the models, ``runtime`` simulates and controls them)::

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

from runtime.app.version import version as _version

__version__ = _version()

# public name -> (module, attribute)
_API = {
    "Arm": ("runtime.model.arm", "Arm"),
    "Link": ("runtime.model.arm", "Link"),
    "Scenario": ("runtime.app.scenario", "Scenario"),
    "ScenarioError": ("runtime.app.scenario", "ScenarioError"),
    "load_scenario": ("runtime.app.scenario", "load_scenario"),
    "parse_scenario": ("runtime.app.scenario", "parse_scenario"),
    "Run": ("runtime.app.run", "Run"),
    "run_scenario": ("runtime.app.run", "run_scenario"),
    "SimulationResult": ("runtime.sim.simulate", "SimulationResult"),
    "NumericModel": ("runtime.model.numeric", "NumericModel"),
    "parameter_vector": ("runtime.model.parameters", "parameter_vector"),
    "parameter_names": ("runtime.model.parameters", "parameter_names"),
    "frequencies": ("runtime.model.analysis", "frequencies"),
    "transmission_zeros": ("runtime.model.analysis", "transmission_zeros"),
    "compiled_model": ("runtime", "compiled_model"),
    "load_model": ("runtime", "load_model"),
    "casadi_functions": ("runtime", "casadi_functions"),
    "BackendUnavailable": ("runtime.backends.select", "BackendUnavailable"),
    "simulate": ("runtime.app.api", "simulate"),
    "rhs": ("runtime.sim.dynamics", "rhs"),
    "simulate_policy": ("runtime.sim.dynamics", "simulate_policy"),
    "linearize": ("runtime.model.linearize", "linearize"),
    "LinearModel": ("runtime.model.linearize", "LinearModel"),
    "state_names": ("runtime.model.linearize", "state_names"),
    "sweep": ("runtime.app.sweep", "sweep"),
    "identify": ("runtime.app.identify", "identify"),
}

__all__ = ["__version__", *_API]


def __getattr__(name):
    try:
        module, attr = _API[name]
    except KeyError:
        raise AttributeError(f"module 'flexlink' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(module), attr)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_API))
