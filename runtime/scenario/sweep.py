"""Parameter grids and Monte-Carlo runs of one scenario on Dask: ``run_sweep``.

Every case is the scenario's TOML table with a few values replaced (``arm.link.2.tip_mass``: dotted
path, 1-based index into arrays of tables and lists), parsed and validated exactly as ``simulate``
parses a file, and run by the same function (``flexlink.runtime.scenario.run.run_scenario``).  The
cases, their execution on Dask and the result table are the studies layer's
(``flexlink.runtime.studies``); this module gives it the two functions that know what a scenario is
(``check_case``, ``run_case``: module-level, so Dask sends them to the workers by reference) and the
progress bar.  ``flexlink.sweep`` (the table, and with ``out`` the output directory with its plots)
and the command line are ``flexlink.runtime.app.sweep``'s.

    res = run_sweep("scenarios/ch2_ex3.toml", vary={"arm.link.2.tip_mass": "0.5:2.5:5"})
    res = run_sweep(raw_dict, perturb={"arm.link.1.EI": "normal:0.1"}, samples=200, seed=1)
"""

from __future__ import annotations

import math
import sys
import time
import warnings
from collections.abc import Sequence
from copy import deepcopy
from pathlib import Path
from typing import Any

import numpy as np

from ..studies import StudyResult, cases, check_chunk_size, flatten_summary, run_chunk, run_study, study_result
from ..studies.paths import apply_override, get_path, parse_perturb, parse_vary
from .parse import Scenario, ScenarioError, parse_scenario

__all__ = [
    "BATCH_MODES",
    "SweepResult",
    "apply_override",
    "check_case",
    "get_path",
    "parse_perturb",
    "parse_vary",
    "run_case",
    "run_sweep",
]

SweepResult = StudyResult  # the name this module has always returned

# --------------------------------------------------------------------------- what a case is, and runs


def check_case(raw: dict, name: str) -> Scenario:
    """The validation ``simulate`` applies before it runs (the whole file, controllers included)."""
    from .guards import validate_input

    sc = parse_scenario(raw, name)
    validate_input(sc)
    return sc


def run_case(raw: dict, name: str, backend: str = "auto") -> dict[str, Any]:
    """Worker side: one case parsed as ``simulate`` parses a file, run by ``run_scenario``, its summary
    flattened to one row (``flatten_summary``).  Raises as the run does; the study records it."""
    from .run import run_scenario

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sc = parse_scenario(raw, name)
        summary = run_scenario(sc, backend, None, say=lambda m: None).summary
    return flatten_summary(summary)


def _expected_failures() -> tuple[type[BaseException], ...]:
    """A case's failures whose own message says what went wrong (others are prefixed with their type)."""
    from ..backends.select import BackendUnavailable
    from ..model.errors import RunError, UsageError

    return (ScenarioError, UsageError, BackendUnavailable, RunError, FloatingPointError)


def _load(scenario) -> tuple[dict, str]:
    if isinstance(scenario, dict):
        return deepcopy(scenario), str(scenario.get("name", "scenario"))
    from .guards import load_checked

    sc = load_checked(scenario)  # the loader every command reads its file with (size limit, UTF-8, TOML)
    return deepcopy(sc.raw), sc.name


class _Bar:
    """The progress line on stderr: redrawn in place on a terminal, every tenth of the cases otherwise."""

    def __init__(self, total: int, stream=None):
        self.total, self.done, self.stream = total, 0, stream or sys.stderr
        self.tty = getattr(self.stream, "isatty", lambda: False)()
        self.last = -1
        self.t0 = time.perf_counter()

    def show(self, done: int, failed: int) -> None:
        """``on_progress`` of the study: ``done`` cases back so far, ``failed`` of them failed."""
        self.done = done
        frac = self.done / max(self.total, 1)
        tenth = int(frac * 10)
        if not self.tty and tenth == self.last and self.done < self.total:
            return
        self.last = tenth
        width = 30
        bar = "#" * int(frac * width) + "-" * (width - int(frac * width))
        el = time.perf_counter() - self.t0
        line = f"sweep [{bar}] {self.done}/{self.total} cases, {failed} failed, {el:.1f} s"
        self.stream.write(("\r" + line) if self.tty else line + "\n")
        if self.tty and self.done >= self.total:
            self.stream.write("\n")
        self.stream.flush()


def _count(vary: Sequence, samples: int | None) -> int:
    """The number of cases (for the progress bar; ``cases`` has checked the specifications)."""
    return math.prod(len(parse_vary(v)[1]) for v in vary) * (samples or 1)


# --------------------------------------------------------------------------- many runs in one C call

BATCH_MODES = ("auto", "off")
# the batched path's sampled states and torques in memory at once (bytes): a block of cases per call
BLOCK_BYTES = 64 * 2**20


def _quiet(message: str) -> None:
    """``say`` of the cases (``run_case``'s: the notes of a build or a fallback are not shown)."""


def _batch_settings(sc: Scenario, sel: Any) -> tuple | None:
    """What the cases of one batched call must share (the model library, the run's settings), or None
    when the case cannot run in a batch (a closed loop, a prescribed motion, the numeric backend)."""
    from ..sim.simulate import open_loop_input

    if sc.input["type"] in ("controller", "prescribed_motion") or sel.compiled is None:
        return None
    s = sc.simulation
    # the C loop reads breakpoints on the adaptive integrator only (RK4 steps straight through them)
    breaks = tuple(open_loop_input(sc.input, sc.arm)[1]) if s.integrator == "adaptive" else ()
    return (id(sel.compiled.lib), s.t_final, s.integrator, s.dt, s.rtol, s.atol, s.output_dt, breaks)


def _batched_study(
    raws: list[dict], name: str, backend: str, expected: tuple, on_progress: Any, run_one: Any = None
) -> tuple[list[dict[str, Any]], dict[str, Any]] | None:
    """The cases' rows by ONE batched C run (``CompiledModel.simulate_batch``, in chunks, on threads),
    or None when the cases cannot share one (then they go to Dask).  Each case is parsed as
    ``run_case`` parses it and checked as ``run_scenario`` checks it; its summary is ``open_loop_run``'s
    and ``deflection_check``'s, so the rows are ``run_case``'s bit for bit (timings aside).  A case that
    fails anywhere is run again by ``run_case`` alone, so its message is exactly the per-case one."""
    from ..backends.select import select
    from ..sim.simulate import compiled_result, initial_state, output_times
    from .guards import check_step_size
    from .run import deflection_check, model_hash, open_loop_run

    parsed: dict[int, tuple[Scenario, Any]] = {}
    again: list[int] = []  # cases that failed before the batch: run alone (their own message)
    key = None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for i, raw in enumerate(raws):
            try:
                sc = parse_scenario(raw, name)
                if sc.input["type"] in ("controller", "prescribed_motion"):
                    return None
                check_step_size(sc)
                sel = select(sc.arm, backend, say=_quiet)
            except Exception:  # noqa: BLE001 -- the case is run alone below and fails with its own message
                again.append(i)
                continue
            k = _batch_settings(sc, sel)
            if k is None or (key is not None and k != key):
                return None  # not one batch: Dask as for any study
            key = key or k
            parsed[i] = (sc, sel.compiled)
    rows: list[dict[str, Any]] = []
    n, done = len(raws), 0
    batch_call = 0.0
    threads = calls = 0
    order = sorted(parsed)
    if order:
        assert key is not None  # set by the first parsed case
        base = parsed[order[0]][1]
        threads = base.threads
        s = parsed[order[0]][0].simulation
        t_out = output_times(s.t_final, s.dt, s.output_dt)
        # cases per batched call: the sampled states and torques of a block stay under BLOCK_BYTES
        per_row = t_out.size * (2 * base.nq + base.r) * 8
        block = max(1, min(len(order), BLOCK_BYTES // per_row))
        mh = None
        for lo in range(0, len(order), block):
            part = order[lo : lo + block]
            models = [parsed[i][1] for i in part]

            def progress(frac: float, lo: int = lo, m: int = len(part)) -> None:
                if on_progress is not None:
                    on_progress(lo + round(frac * m), 0)

            x0 = np.array(
                [
                    initial_state(base.nq, parsed[i][0].simulation.initial_q, parsed[i][0].simulation.initial_qd)
                    for i in part
                ]
            )
            t0 = time.perf_counter()
            X, U, steps, status = base.simulate_batch(
                [parsed[i][0].input for i in part],
                s.t_final,
                t_out,
                x0,
                np.array([m.p for m in models]),
                s.integrator,
                s.dt,
                s.rtol,
                s.atol,
                key[-1],
                progress,
                p_rigid=np.array([m.p_rigid for m in models]),
            )
            took = time.perf_counter() - t0
            batch_call += took
            calls += math.ceil(len(part) / (4 * threads))
            per_case = took / len(part)  # a case's share of the batched call (its summary's wall_time_s)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                for j, i in enumerate(part):
                    if status[j] != 0:
                        again.append(i)
                        continue
                    sc, model = parsed[i]
                    try:
                        res = compiled_result(model, t_out, X[j], U[j], int(steps[j]), per_case)
                        if mh is None:  # the cases share one library: one topology and assembly, one hash
                            mh = model_hash(sc.arm)
                        run = deflection_check(open_loop_run(sc, res, "c", mh))
                    except Exception:  # noqa: BLE001 -- run alone below: its own message
                        again.append(i)
                        continue
                    rows.append({"case": i, **flatten_summary(run.summary), "status": "ok", "message": ""})
            del X, U
        done = len(rows)
    failed = 0
    for i in sorted(again):
        rows.extend(run_chunk(run_one or run_case, [(i, raws[i], name)], (backend,), expected))
        done += 1
        failed += rows[-1]["status"] != "ok"
        if on_progress is not None:
            on_progress(done, failed)
    if on_progress is not None and not again and not order:
        on_progress(n, 0)  # nothing ran (no case): the bar still ends
    execution = {
        "scheduler": None,
        "workers": 1,
        "threads": threads,
        "chunks": calls,  # the C calls (CompiledModel.simulate_batch's chunks)
        "chunk_size": 4 * threads,
        "rerun_alone": len(again),
        "batch_call_s": batch_call,  # the batched C runs alone (the rest of wall_time_s: parsing, outputs)
    }
    return rows, execution


def run_chunk_batched(
    run_one: Any, chunk: list[tuple[int, dict, str]], case_args: tuple = (), expected: tuple = ()
) -> list[dict[str, Any]]:
    """Worker side of a Dask study with ``batch="auto"``: the chunk's cases as one batched C call
    (``_batched_study``; on the threads ``$FLEXLINK_THREADS`` gives, 1 in a ``LocalCluster``'s
    single-threaded workers) when they can share one, else one by one (``run_chunk``); the rows are
    ``run_chunk``'s either way, timings aside."""
    if not chunk:
        return []
    backend = case_args[0] if case_args else "auto"
    out = _batched_study([raw for _, raw, _ in chunk], chunk[0][2], backend, expected, None, run_one)
    if out is None:
        return run_chunk(run_one, chunk, case_args, expected)
    rows = out[0]
    for row in rows:
        row["case"] = chunk[row["case"]][0]  # the chunk's positions back to the study's case numbers
    return sorted(rows, key=lambda r: r["case"])


def run_sweep(
    scenario: str | Path | dict,
    vary: dict | Sequence = (),
    perturb: dict | Sequence = (),
    samples: int | None = None,
    seed: int = 0,
    client: Any = None,
    scheduler: str | None = None,
    workers: int | None = None,
    backend: str = "auto",
    chunk_size: int | None = None,
    show_progress: bool = False,
    batch: str = "auto",
) -> SweepResult:
    """Validate all cases, run them, return the table and the run's metadata.

    ``batch="auto"`` (default): a study run locally (no ``client``, ``scheduler`` or ``workers``) whose
    cases are all open-loop runs on the compiled backend sharing one model and the same
    ``[simulation]`` settings -- differing in the arm's parameters, the initial state or the
    ``[input]``'s values -- runs in this process as ONE batched C call on threads
    (``metadata["execution"] = "batched threads"``); anything else on Dask (``"dask"``), as with
    ``batch="off"``.  The table is the same either way (timings aside)."""
    if batch not in BATCH_MODES:
        raise ScenarioError(f"--batch: must be one of {', '.join(BATCH_MODES)}, got {batch!r}")
    if isinstance(vary, dict):
        vary = list(vary.items())
    if isinstance(perturb, dict):
        perturb = list(perturb.items())
    check_chunk_size(chunk_size)
    raw, name = _load(scenario)
    on_progress = None
    if show_progress:
        bar = _Bar(0)  # its clock starts now; its total once the cases are known to be valid

        def on_progress(done: int, failed: int) -> None:
            bar.total = bar.total or _count(vary, samples)
            bar.show(done, failed)

    built = None
    if batch == "auto" and client is None and scheduler is None and workers is None:
        t_start = time.perf_counter()
        built = cases(raw, name, check_case, vary, perturb, samples, seed)
        t_run = time.perf_counter()  # as on Dask: the run's time from here (the cases' parsing included)
        out = _batched_study(built[0], name, backend, _expected_failures(), on_progress)
        if out is not None:
            rows, execution = out
            end = time.perf_counter()
            res = study_result(
                rows,
                built[1],
                name,
                vary,
                perturb,
                samples,
                seed,
                end - t_run,
                end - t_start,
                "batched threads",
                execution,
            )
            res.meta["backend"] = backend
            res.frame.attrs["summary"] = res.meta
            return res
    res = run_study(
        raw,
        name,
        run_case,
        check_case,
        vary,
        perturb,
        samples,
        seed,
        case_args=(backend,),
        expected=_expected_failures(),
        client=client,
        scheduler=scheduler,
        workers=workers,
        chunk_size=chunk_size,
        on_progress=on_progress,
        built=built,
        chunk_runner=run_chunk_batched if batch == "auto" else None,
    )
    # each chunk a batched C call when its cases can share one (run_chunk_batched), else case by case
    res.meta["batched_chunks"] = batch == "auto"
    res.meta["backend"] = backend
    res.frame.attrs["summary"] = res.meta
    return res
