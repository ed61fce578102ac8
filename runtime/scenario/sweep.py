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

from ..studies import StudyResult, check_chunk_size, flatten_summary, run_study
from ..studies.paths import apply_override, get_path, parse_perturb, parse_vary
from .parse import Scenario, ScenarioError, parse_scenario

__all__ = [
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
) -> SweepResult:
    """Validate all cases, run them on Dask, return the table and the run's metadata."""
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
    )
    res.meta["backend"] = backend
    res.frame.attrs["summary"] = res.meta
    return res
