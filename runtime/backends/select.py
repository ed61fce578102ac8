"""The one backend policy: which path evaluates a run, and what happens when the compiled one cannot.

``--backend`` (and the ``backend=`` argument of the Python API) takes one of ``BACKENDS``:

- ``"c"``: the generated C (open loop) or the CasADi-generated C closed loop; anything that prevents
  it (no compiler, a build failure, the linear single-link model, which has no generated code) is a
  ``BackendUnavailable`` error, one line;
- ``"numeric"``: the numpy path (open loop) or CasADi's SX interpreter (closed loop);
- ``"auto"`` (default): ``"c"`` where it can be had, else ``"numeric"`` with a note saying why.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from .build import BuildError, CompilerNotFound, require_cache, require_compiler

if TYPE_CHECKING:  # imported where it is built: a numeric run never loads the compiled backend
    from ..model.arm import Arm
    from .compiled import CompiledModel

__all__ = ["BACKENDS", "BackendUnavailable", "Selection", "select"]

BACKENDS = ("auto", "c", "numeric")


class BackendUnavailable(RuntimeError):
    """The requested backend cannot run this arm here (the message says why, in one line)."""


@dataclass
class Selection:
    name: str  # "c" or "numeric"
    compiled: CompiledModel | None = None  # CompiledModel of the arm (open loop, "c"), else None
    note: str | None = None  # why "auto" fell back to "numeric"


def select(
    arm: Arm, requested: str = "auto", *, closed_loop: bool = False, say: Callable[[str], None] | None = None
) -> Selection:
    """The backend for ``arm``; ``closed_loop`` runs need a C compiler but no compiled plant model."""
    if requested not in BACKENDS:
        raise BackendUnavailable(f"--backend: must be one of {', '.join(BACKENDS)}, got {requested!r}")
    if requested == "numeric":
        return Selection("numeric")
    if not closed_loop and arm.model != "nonlinear":
        if requested == "c":
            raise BackendUnavailable(
                "--backend c: the compiled backend has the nonlinear model only; "
                f"arm.model = {arm.model!r} runs with --backend numeric"
            )
        return Selection("numeric")
    fallback = "The closed loop runs through CasADi's interpreter." if closed_loop else "Using the numeric path."
    _check_environment(arm)
    try:
        require_compiler()
        require_cache()  # an unusable cache directory: one line (c) or the numeric path (auto)
        if closed_loop:
            return Selection("c")
        from .compiled import CompiledModel

        return Selection("c", CompiledModel(arm, say=say))
    except (CompilerNotFound, BuildError) as exc:  # CacheUnavailable is a BuildError
        if requested == "c":
            raise BackendUnavailable(f"--backend c: {exc}") from None
        return Selection("numeric", note=f"{exc} {fallback}")


def _check_environment(arm: Arm) -> None:
    """``$FLEXLINK_THREADS`` and ``$FLEXLINK_ASSEMBLY``, when set, as one-line input errors (exit 2)."""
    import os

    from .library import choose_assembly
    from .threads import default_threads

    try:
        default_threads()
        if os.environ.get("FLEXLINK_ASSEMBLY"):
            choose_assembly(arm.topology())
    except ValueError as exc:
        raise BackendUnavailable(str(exc).replace("assembly:", "FLEXLINK_ASSEMBLY:", 1)) from None
