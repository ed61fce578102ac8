"""How many threads a batched C call gets (``CompiledModel``'s batched forward dynamics and RK4)."""

from __future__ import annotations

# The batched forward dynamics and RK4 split their rows over threads in C (flexlink_runtime.c): as many
# as the process may run on, or $FLEXLINK_THREADS, or CompiledModel(threads=...).  Every row is the
# same arithmetic whatever the split, so the results do not depend on the number of threads.  A batch
# gets one thread per MIN_ROWS_PER_THREAD rows at most: starting a thread costs tens of microseconds,
# about 100 states' forward dynamics of a small arm.
MIN_ROWS_PER_THREAD = 256


def default_threads() -> int:
    """``$FLEXLINK_THREADS`` if set (a positive integer), else the number of cores this process may use."""
    import os

    env = os.environ.get("FLEXLINK_THREADS")
    if env:
        try:
            n = int(env)
        except ValueError:
            n = 0
        if n < 1:
            raise ValueError(f"FLEXLINK_THREADS: expected a positive integer, got {env!r}")
        return n
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def threads_for(threads: int, n: int) -> int:
    """The threads a batch of ``n`` evaluations gets: at most ``threads``, one per ``MIN_ROWS_PER_THREAD``."""
    return max(1, min(threads, n // MIN_ROWS_PER_THREAD))
