"""flexlink runtime: arms and scenarios, the numeric path, the compiled models, simulation.

from flexlink import runtime
lib = runtime.load_model("r2_n2-2")        # the compiled library of a generated model (cffi)
cm = runtime.compiled_model(arm)           # bound to an Arm's parameters; picks/builds the model
cm.forward_dynamics(q, qd, tau)            # (N, nq) in one C call
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the backends are imported on first use
    import casadi

    from .backends.build import Say
    from .backends.compiled import CompiledModel, Library
    from .model.arm import Arm

__all__ = ["casadi_functions", "compiled_model", "load_model"]


def load_model(name: str, say: Say | None = None, *, progress: Say | None = None) -> Library:
    """The compiled library of model ``name`` (``"r2_n2-2"``, as in ``generated/``), built on first use.
    ``say(message)`` gets the one-line build notes; ``progress=`` is its old name (deprecated)."""
    from .backends.compiled import load_library
    from .model.deprecated import renamed_keyword

    return load_library(name, renamed_keyword("load_model", "progress", "say", progress, say))


def compiled_model(
    arm: Arm, say: Say | None = None, assembly: str | None = None, *, progress: Say | None = None
) -> CompiledModel:
    """``CompiledModel`` for an ``Arm``: the generated model of its topology with its parameter vector.
    ``say(message)`` gets the one-line build notes (``progress=`` is its old name, deprecated);
    ``assembly``: ``"auto"`` (default), ``"symbolic"``, ``"noc"`` or ``"recursive"`` (see ``CompiledModel``)."""
    from .backends.compiled import CompiledModel
    from .model.deprecated import renamed_keyword

    return CompiledModel(arm, renamed_keyword("compiled_model", "progress", "say", progress, say), assembly)


def casadi_functions(model: str | Arm, assembly: str | None = None) -> dict[str, casadi.Function]:
    """``{function name: casadi.Function}`` (SX) of ``model``: a model name (``"r2_n2-2"``) or an
    ``Arm`` (its topology's model).  The functions take ``(q, qd, p)``, ``(q, qd, u, p)`` for the
    forward dynamics, ``(x, u, p)`` for ``state_derivative``; ``p`` is ``parameter_vector(arm)``."""
    from .backends.casadi_backend import casadi_functions as f

    if not isinstance(model, str):
        model = model.topology().name
    return f(model, assembly)
