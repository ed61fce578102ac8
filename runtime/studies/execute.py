"""A study's cases on Dask: in chunks (one task per chunk, so task overhead stays small), on a
``LocalCluster`` of single-threaded worker processes by default or on the cluster at a scheduler's
address.

Cases travel to the workers as plain dicts; the function that runs one is the caller's and travels by
reference (a module-level function, imported again by each worker), so no compiled object is ever
pickled.  A case that fails is recorded with its message; the others finish.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ..model.limits import InputError
from .cases import CheckCase, cases
from .paths import parse_perturb, parse_vary
from .table import StudyResult, result_frame

__all__ = ["RunCase", "check_chunk_size", "local_cluster", "run_chunk", "run_study", "study_result"]

# (raw scenario dict, name, *case_args) -> the run's results as one flat row; raises if the run fails
RunCase = Callable[..., dict[str, Any]]


def _repo_root() -> str:
    return str(Path(__file__).resolve().parents[2])


def local_cluster(workers: int | None = None) -> Any:
    """A ``LocalCluster`` of single-threaded worker processes with this package importable."""
    from distributed import LocalCluster

    n = workers or os.cpu_count() or 1
    env = {
        "PYTHONPATH": os.pathsep.join(p for p in (_repo_root(), os.environ.get("PYTHONPATH", "")) if p),
        "OMP_NUM_THREADS": "1",
        "OPENBLAS_NUM_THREADS": "1",
        "MKL_NUM_THREADS": "1",
        "FLEXLINK_THREADS": "1",  # the batched C calls too: the workers are the parallelism
    }
    return LocalCluster(
        n_workers=n,
        threads_per_worker=1,
        processes=True,
        dashboard_address=":0",
        scheduler_kwargs={"dashboard": False},
        env=env,
        silence_logs=40,
    )


def run_chunk(
    run_case: RunCase,
    chunk: list[tuple[int, dict, str]],
    case_args: tuple = (),
    expected: tuple[type[BaseException], ...] = (),
) -> list[dict[str, Any]]:
    """Worker side: ``run_case(raw, name, *case_args)`` for each ``(case number, raw, name)``; one row
    per case with ``status`` ("ok" / "failed") and ``message`` (an ``expected`` failure's own
    message, any other prefixed with its type)."""
    rows = []
    for index, raw, name in chunk:
        row: dict[str, Any] = {"case": index}
        try:
            row.update(run_case(raw, name, *case_args))
            row.update(status="ok", message="")
        except expected as exc:
            row.update(status="failed", message=str(exc))
        except Exception as exc:  # noqa: BLE001 -- recorded, the study goes on
            row.update(status="failed", message=f"{type(exc).__name__}: {exc}")
        rows.append(row)
    return rows


def check_chunk_size(chunk_size: int | None) -> None:
    """``--chunk-size``: None (automatic) or a whole number >= 1."""
    if chunk_size is not None and (isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size < 1):
        raise InputError(f"--chunk-size: must be a whole number >= 1, got {chunk_size!r}")


def run_study(
    raw: dict,
    name: str,
    run_case: RunCase,
    check_case: CheckCase,
    vary: Sequence = (),
    perturb: Sequence = (),
    samples: int | None = None,
    seed: int = 0,
    *,
    case_args: tuple = (),
    expected: tuple[type[BaseException], ...] = (),
    client: Any = None,
    scheduler: str | None = None,
    workers: int | None = None,
    chunk_size: int | None = None,
    on_progress: Callable[[int, int], None] | None = None,
    built: tuple[list[dict], list[dict[str, Any]]] | None = None,
    chunk_runner: Callable[..., list[dict[str, Any]]] | None = None,
) -> StudyResult:
    """Check all cases (``cases``), run them on Dask (``client``; default: a ``LocalCluster`` of
    ``workers`` processes, or the cluster at ``scheduler``), return the table and the study's
    metadata.  ``on_progress(cases_done, cases_failed)`` is called as each chunk comes back.  A
    cluster made here is closed on the way out; on an interruption the pending tasks are cancelled.
    ``built``: the ``(raws, labels)`` that ``cases`` already returned for these arguments;
    ``chunk_runner``: what a worker runs a chunk with (``run_chunk``'s signature; module-level), default
    ``run_chunk``."""
    from distributed import Client, as_completed

    check_chunk_size(chunk_size)
    raws, labels = built if built is not None else cases(raw, name, check_case, vary, perturb, samples, seed)
    n = len(raws)
    cluster = own_client = None
    t_start = time.perf_counter()
    if client is None:
        if scheduler:
            client = own_client = Client(scheduler)
        else:
            cluster = local_cluster(workers)
            client = own_client = Client(cluster)
    futures = []
    try:
        n_workers = len(client.nthreads())
        cs = chunk_size or max(1, min(100, math.ceil(n / (4 * max(n_workers, 1)))))
        chunks = [[(i, raws[i], name) for i in range(a, min(a + cs, n))] for a in range(0, n, cs)]
        t_run = time.perf_counter()
        runner = chunk_runner or run_chunk
        futures = [client.submit(runner, run_case, ch, case_args, expected, pure=False) for ch in chunks]
        rows: list[dict[str, Any]] = []
        done = failed = 0
        for fut in as_completed(futures):
            part = fut.result()
            rows.extend(part)
            done += len(part)
            failed += sum(r["status"] != "ok" for r in part)
            if on_progress is not None:
                on_progress(done, failed)
        wall = time.perf_counter() - t_run
        address = client.scheduler.address
        n_workers = len(client.nthreads())
    except BaseException:
        if futures:
            client.cancel(futures)
        raise
    finally:
        if own_client is not None:
            own_client.close()
        if cluster is not None:
            cluster.close()
    execution = {"scheduler": address, "workers": n_workers, "chunks": len(chunks), "chunk_size": cs}
    return study_result(
        rows, labels, name, vary, perturb, samples, seed, wall, time.perf_counter() - t_start, "dask", execution
    )


def study_result(
    rows: list[dict[str, Any]],
    labels: list[dict[str, Any]],
    name: str,
    vary: Sequence,
    perturb: Sequence,
    samples: int | None,
    seed: int,
    wall: float,
    total: float,
    how: str,
    execution: dict[str, Any],
) -> StudyResult:
    """The table of ``rows`` and the study's metadata: what was varied, how many cases failed, the
    times, ``execution`` (``how``: "dask" or "batched threads") and its details (``execution``:
    scheduler, workers, chunks, chunk_size)."""
    frame = result_frame(rows, labels)
    meta = {
        "scenario": name,
        "kind": "monte_carlo" if perturb else "grid",
        "cases": len(rows),
        "failed": sum(r["status"] != "ok" for r in rows),
        "wall_time_s": wall,
        "total_time_s": total,
        **execution,
        "execution": how,
        "vary": {p: v for p, v in (parse_vary(x) for x in vary)},
        "perturb": {p: f"{d}:{r:g}" for p, d, r in (parse_perturb(x) for x in perturb)},
        "samples": samples,
        "seed": seed if perturb else None,
    }
    frame.attrs["summary"] = meta
    return StudyResult(frame, meta)
