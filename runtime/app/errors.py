"""How the command line reports failures: one line on stderr and an exit code (docs/limits.md).

    exit 0    success
    exit 1    the run failed (integration blew up, a build failed, out of memory, an I/O error),
              or an internal error of flexlink (a bug: the line says so)
    exit 2    invalid input: the scenario file, the command line or --out (the line names the field)
    exit 130  interrupted (Ctrl-C)
    exit 141  stdout closed early (e.g. piped into ``head``): nothing is printed

Every line reads ``flexlink: FIELD: what is wrong (what is allowed)``.  ``FLEXLINK_DEBUG=1`` adds the
Python traceback of an internal error.
"""

from __future__ import annotations

import os
import sys
import traceback
import warnings

# the two exception types are the model layer's (the floors that raise them sit below this one)
from ..model.errors import RunError, UsageError

__all__ = [
    "EXIT_FAILED",
    "EXIT_INPUT",
    "EXIT_INTERRUPTED",
    "EXIT_OK",
    "EXIT_PIPE",
    "RunError",
    "UsageError",
    "exit_code",
    "one_line",
    "run_guarded",
]

EXIT_OK, EXIT_FAILED, EXIT_INPUT, EXIT_INTERRUPTED, EXIT_PIPE = 0, 1, 2, 130, 141
REPORT_HINT = (
    "this is a bug in flexlink; please report it with the scenario file and the command "
    "(FLEXLINK_DEBUG=1 shows the traceback)"
)


def one_line(text) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= 2000 else text[:1997] + "..."


def _input_types():
    from ..backends.select import BackendUnavailable
    from ..scenario.parse import ScenarioError
    from .outdir import OutputError

    return (ScenarioError, UsageError, OutputError, BackendUnavailable)


def exit_code(exc: BaseException):
    """``(code, line)`` for an exception that reached the top of a command; ``line`` None = quiet."""
    import numpy as np

    from ..backends.build import BuildError, CompilerNotFound

    if isinstance(exc, KeyboardInterrupt):
        return EXIT_INTERRUPTED, "interrupted"
    if isinstance(exc, BrokenPipeError):
        return EXIT_PIPE, None
    if isinstance(exc, _input_types()):
        return EXIT_INPUT, one_line(exc)
    if isinstance(exc, (RunError, FloatingPointError)):  # SimulationError is a FloatingPointError
        return EXIT_FAILED, "run failed: " + one_line(exc)
    if isinstance(exc, np.linalg.LinAlgError):
        return EXIT_FAILED, (
            "run failed: linear algebra failed (" + one_line(exc) + "); the arm's values or "
            "the state are outside what the model resolves"
        )
    if isinstance(exc, (CompilerNotFound, BuildError)):
        return EXIT_FAILED, "build failed: " + one_line(exc)
    if isinstance(exc, MemoryError):
        return EXIT_FAILED, (
            "out of memory (the run needs more memory than the machine has; reduce "
            "t_final, output_dt or the number of modes)"
        )
    if isinstance(exc, OSError) and not isinstance(exc, BrokenPipeError):
        where = exc.filename or "I/O"
        return EXIT_FAILED, f"{where}: {exc.strerror or one_line(exc)}"
    return EXIT_FAILED, f"internal error: {type(exc).__name__}: {one_line(exc)} ({REPORT_HINT})"


def _show_warning(message, category, filename, lineno, file=None, line=None):
    text = one_line(message)
    if issubclass(category, RuntimeWarning):
        text = f"numerical warning: {text} (the results may contain overflowed or undefined values)"
    key = (category, text)
    if key in _SEEN:
        return
    _SEEN.add(key)
    try:
        print(f"flexlink: warning: {text}", file=sys.stderr)
    except (OSError, ValueError):
        pass


_SEEN: set = set()


def run_guarded(func, args) -> int:
    """Run a command; map what it raises to one line and an exit code."""
    _SEEN.clear()
    old = warnings.showwarning
    warnings.showwarning = _show_warning
    try:
        return func(args)
    except BaseException as exc:  # noqa: B902 - every exit path is mapped, SystemExit passes
        if isinstance(exc, SystemExit):
            raise
        code, line = exit_code(exc)
        if code == EXIT_PIPE:
            _quiet_stdout()
        if line is not None:
            try:
                print(f"flexlink: {line}", file=sys.stderr)
                if os.environ.get("FLEXLINK_DEBUG", "") not in ("", "0") and code == EXIT_FAILED:
                    traceback.print_exception(exc, file=sys.stderr)
            except (OSError, ValueError):
                pass
        return code
    finally:
        warnings.showwarning = old


def _quiet_stdout():
    """After a broken pipe: point stdout at /dev/null so the interpreter's final flush is silent."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass
