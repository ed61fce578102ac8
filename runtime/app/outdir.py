"""Output directories: checked before any work, written atomically.

``check_out(path)`` runs first (an empty path, an existing file, a directory that is not a previous
flexlink output, an unwritable parent are refused in one line).  ``atomic_output(path)`` yields a
fresh temporary sibling directory; only when everything is written is it renamed into place,
replacing a previous output directory.  Ctrl-C or a crash leaves the previous directory (or none) and
removes the temporary one; concurrent runs on the same ``--out`` each write their own temporary
directory and swap under a lock, so the result is one run's complete set of files, never a mix.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from pathlib import Path

from ..backends.build import file_lock

__all__ = ["MARKER", "OutputError", "atomic_output", "check_out"]

MARKER = ".flexlink-output"  # written into every output directory; marks it as safe to replace
KNOWN = {
    "timeseries.csv",
    "summary.json",
    "plot.png",
    "tracking.csv",
    "tracking.png",
    "comparison.csv",
    "comparison.png",
    "torques.csv",
    "replay.toml",
    "results.csv",
    "results.parquet",
    "histograms.png",
    "imc_vs_rlc.png",
    "samples.csv",
    "geometry.json",
    "view.html",
    MARKER,
}


class OutputError(ValueError):
    """A bad ``--out`` (exit 2)."""


def _replaceable(d: Path) -> bool:
    try:
        names = {p.name for p in d.iterdir()}
    except OSError:
        return False
    return not names or MARKER in names or names <= KNOWN


def check_out(path, flag: str = "--out") -> Path:
    """``path`` as a ``Path`` if a run can write its output directory there; ``OutputError`` naming
    ``flag`` otherwise (nothing is left behind: the probe directory is removed at once)."""
    if path is None or not str(path).strip():
        raise OutputError(f"{flag}: empty path (give the directory to write, e.g. {flag} out/run1)")
    try:
        return _check_out(Path(path), flag)
    except (OSError, ValueError) as exc:  # a name too long, a loop of links, a NUL byte, /proc ...
        if isinstance(exc, OutputError):
            raise
        raise OutputError(f"{flag}: {str(path)!r} cannot be used ({getattr(exc, 'strerror', None) or exc})") from None


def _check_out(p: Path, flag: str) -> Path:
    if p.exists() or p.is_symlink():
        if not p.is_dir():
            raise OutputError(f"{flag}: {str(p)!r} exists and is not a directory")
        if not _replaceable(p):
            raise OutputError(
                f"{flag}: {str(p)!r} is a directory with other files in it; flexlink only "
                "replaces its own output directories (choose a new or empty directory)"
            )
    parent = p.absolute().parent
    probe = parent
    while not probe.exists():  # the directories that will be created
        probe = probe.parent
    if not probe.is_dir():
        raise OutputError(f"{flag}: {str(probe)!r} is not a directory")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise OutputError(f"{flag}: cannot write in {str(probe)!r} (permission denied)")
    # access() trusts the mode bits: /proc, /sys and read-only mounts can still refuse (root included),
    # so create (and remove) the kind of directory the run will create there
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".flexlink-probe-", dir=probe))
    except OSError as exc:
        raise OutputError(f"{flag}: cannot create a directory in {str(probe)!r} ({exc.strerror or exc})") from None
    return p


@contextlib.contextmanager
def atomic_output(path, flag: str = "--out"):
    """Yield a temporary directory that becomes ``path`` once the block completes without error."""
    final = check_out(path, flag).absolute()
    try:
        final.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{final.name}.tmp-", dir=final.parent))
    except OSError as exc:  # the directory changed since check_out, or a file system that lies to access()
        raise OutputError(f"{flag}: cannot create {str(final)!r} ({exc.strerror or exc})") from None
    try:
        with _interrupt_seen() as seen:
            yield tmp
        if seen:  # a Ctrl-C that Python swallowed (raised inside a lazy import's lock callback) still aborts
            raise KeyboardInterrupt
        (tmp / MARKER).write_text("written by flexlink; this directory is replaced by the next run\n")
        with file_lock(final.parent / f".{final.name}.lock"), _no_interrupt():
            old = None
            if final.exists() or final.is_symlink():
                if not final.is_dir() or not _replaceable(final):
                    raise OutputError(
                        f"{flag}: {str(final)!r} changed during the run and is no longer "
                        "replaceable; nothing was written"
                    )
                old = Path(tempfile.mkdtemp(prefix=f".{final.name}.old-", dir=final.parent))
                os.replace(final, old / "d")
            os.replace(tmp, final)
            if old is not None:
                shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


@contextlib.contextmanager
def _interrupt_seen():
    """Record every SIGINT while the block runs (and raise it as usual): Python ignores exceptions in
    some callbacks (an import lock's), so a Ctrl-C while writing could be lost and the run committed."""
    import signal
    import threading

    seen: list[int] = []
    prev = signal.getsignal(signal.SIGINT) if threading.current_thread() is threading.main_thread() else None
    if not callable(prev):  # not the main thread, or SIGINT ignored / default: leave it alone
        yield seen
        return

    def handler(signum, frame):
        seen.append(signum)
        prev(signum, frame)

    signal.signal(signal.SIGINT, handler)
    try:
        yield seen
    finally:
        signal.signal(signal.SIGINT, prev)


@contextlib.contextmanager
def _no_interrupt():
    """Hold SIGINT/SIGTERM for the two renames of the swap (delivered right after it)."""
    import signal

    sigs = {signal.SIGINT, signal.SIGTERM}
    try:
        old = signal.pthread_sigmask(signal.SIG_BLOCK, sigs)
    except (AttributeError, OSError, ValueError):
        yield
        return
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)
