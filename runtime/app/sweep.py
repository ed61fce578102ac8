"""``flexlink sweep``: parameter grids and Monte-Carlo runs of one scenario on Dask.

Every case is the scenario's TOML table with a few values replaced (``arm.link.2.tip_mass``: dotted
path, 1-based index into arrays of tables and lists), parsed and validated exactly as ``simulate``
parses a file, and run by the same function (``flexlink.runtime.app.run.run_scenario``).  The cases,
their execution on Dask and the result table are the studies layer's (``flexlink.runtime.studies``);
this module gives it the two functions that know what a scenario is (``check_case``, ``run_case``:
module-level, so Dask sends them to the workers by reference) and keeps the command line, the
progress bar, the output directory and the plots.

    df = sweep("scenarios/ch2_ex3.toml", vary={"arm.link.2.tip_mass": "0.5:2.5:5"})
    df = sweep(raw_dict, perturb={"arm.link.1.EI": "normal:0.1"}, samples=200, seed=1, client=client)
"""

from __future__ import annotations

import json
import math
import sys
import time
import warnings
from collections.abc import Sequence
from copy import deepcopy
from pathlib import Path
from typing import Any

import numpy as np

from ..model.limits import check_size
from ..studies import StudyResult, check_chunk_size, flatten_summary, run_study
from ..studies.paths import apply_override, get_path, parse_perturb, parse_vary
from .scenario import Scenario, ScenarioError, parse_scenario

__all__ = [
    "SweepResult",
    "apply_override",
    "check_case",
    "cli_sweep",
    "get_path",
    "parse_perturb",
    "parse_vary",
    "run_case",
    "run_sweep",
    "sweep",
    "write_sweep",
]

SweepResult = StudyResult  # the name this module has always returned

# bookkeeping fields of a run's summary that are not results (left out of the plots, kept in the table)
BOOKKEEPING = {"wall_time_s", "steps", "final_time", "trajectory_end", "case"}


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
    from .errors import RunError, UsageError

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


def sweep(
    scenario: str | Path | dict,
    vary: dict | Sequence | None = None,
    perturb: dict | Sequence | None = None,
    samples: int | None = None,
    seed: int = 0,
    client=None,
    scheduler: str | None = None,
    workers: int | None = None,
    backend: str = "auto",
    chunk_size: int | None = None,
    show_progress: bool = False,
    out: str | Path | None = None,
) -> Any:
    """Run a grid (``vary={PATH: values | "START:STOP:COUNT" | "v1,v2"}``) and/or a Monte-Carlo set
    (``perturb={PATH: "normal:0.1" | "uniform:0.2"}``, ``samples``, ``seed``) of ``scenario`` (a file or
    a raw scenario dict) on ``client`` (default: a LocalCluster of ``workers`` processes, or the
    cluster at ``scheduler``).  Returns a pandas DataFrame, one row per case (``.attrs["summary"]``
    holds the sweep's summary); with ``out`` it also writes the output directory."""
    res = run_sweep(
        scenario,
        vary or (),
        perturb or (),
        samples,
        seed,
        client,
        scheduler,
        workers,
        backend,
        chunk_size,
        show_progress,
    )
    if out is not None:
        write_sweep(out, res)
    return res.frame


# ------------------------------------------------------------------------------------------ outputs


def _metrics(frame, varied: Sequence[str]) -> list[str]:
    ok = frame[frame["status"] == "ok"]
    out = []
    for c in frame.columns:
        if c in varied or c in BOOKKEEPING or c in ("status", "message", "sample"):
            continue
        col = ok[c]
        if col.dtype.kind not in "fi" or col.dtype == bool:
            continue
        v = col.to_numpy(dtype=float)
        if v.size == 0 or not np.all(np.isfinite(v)) or np.ptp(v) == 0:
            continue
        out.append(c)
    return out


def _numeric(frame, c) -> bool:
    return frame[c].dtype.kind in "fi" and frame[c].dtype != bool


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _panels(plt, n: int, height: float = 3.2):
    """A figure with ``n`` panels, three to a row."""
    ncol = min(3, n)
    nrow = math.ceil(n / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, height * nrow), squeeze=False)
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    return fig, list(axes.flat)[:n]


def _save(plt, fig, directory: Path, fname: str, title: str, files: list[str]) -> None:
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(directory / fname, dpi=100)
    plt.close(fig)
    files.append(fname)


def _key(key) -> tuple:
    return key if isinstance(key, tuple) else (key,)


def _file(prefix: str, path: str) -> str:
    return f"{prefix}_{path.replace('.', '_')}.png"


def plot_grid(directory: Path, frame: Any, varied: Sequence[str]) -> list[str]:
    """One figure per varied path: every metric against it, one line per point of the other paths."""
    plt = _pyplot()
    metrics = _metrics(frame, varied)
    ok = frame[frame["status"] == "ok"]
    files: list[str] = []
    for p in varied:
        if not metrics:
            break
        others = [q for q in varied if q != p]
        fig, axes = _panels(plt, len(metrics))
        groups = list(ok.groupby(others)) if others else [((), ok)]
        for ax, m in zip(axes, metrics):
            for key, g in groups[:12]:
                g = g.sort_values(p)
                lab = ", ".join(
                    f"{q}={v:.4g}" if isinstance(v, float) else f"{q}={v}" for q, v in zip(others, _key(key))
                )
                ax.plot(g[p].astype(str) if not _numeric(ok, p) else g[p], g[m], "o-", ms=3, label=lab or None)
            ax.set(xlabel=p, ylabel=m)
            ax.grid(alpha=0.3)
        if others and len(groups) <= 12:
            axes[0].legend(fontsize=6)
        title = f"metrics against {p}" + (f" (one line per {', '.join(others)})" if others else "")
        _save(plt, fig, directory, _file("vs", p), title, files)
    return files


def _comparison(plt, directory: Path, ok, metrics: list[str], varied: Sequence[str], p: str, values: list):
    """Each metric at ``p = values[1:]`` against its value at ``p = values[0]`` on the same sampled
    cases (the same draws and the same point of the other varied paths): ``compare_<p>.png``."""
    keys = [q for q in varied if q != p] + ["sample"]
    base = ok[ok[p] == values[0]].set_index(keys)
    fig, axes = _panels(plt, len(metrics), 3.6)
    for ax, m in zip(axes, metrics):
        lo, hi = np.inf, -np.inf
        for v in values[1:]:
            other = ok[ok[p] == v].set_index(keys)
            common = base.index.intersection(other.index)
            x, y = base.loc[common, m], other.loc[common, m]
            ax.scatter(x, y, s=6, alpha=0.6, label=f"{p}={v}")
            lo, hi = min(lo, x.min(), y.min()), max(hi, x.max(), y.max())
        ax.plot([lo, hi], [lo, hi], "k--", lw=0.8, label="equal")
        ax.set(xlabel=f"{m} at {p}={values[0]}", ylabel=m)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    title = f"{p}: each value against {values[0]} on the same sampled cases (below the dashed line: smaller)"
    files: list[str] = []
    _save(plt, fig, directory, _file("compare", p), title, files)
    return files


def plot_monte_carlo(directory: Path, frame: Any, varied: Sequence[str], perturbed: Sequence[str]) -> list[str]:
    """The distribution of each metric (one histogram per grid point, up to six), each varied path's
    values compared on common samples (a path of 2 to 6 values), each metric against each sampled
    value."""
    plt = _pyplot()
    metrics = _metrics(frame, list(varied) + list(perturbed))
    ok = frame[frame["status"] == "ok"]
    files: list[str] = []
    groups = list(ok.groupby(list(varied))) if varied else [((), ok)]

    def label(key) -> str:
        return ", ".join(f"{q}={v}" for q, v in zip(varied, _key(key)))

    if not metrics:
        return files
    fig, axes = _panels(plt, len(metrics))
    for ax, m in zip(axes, metrics):
        bins = np.linspace(ok[m].min(), ok[m].max(), 31)
        for key, g in groups[:6]:
            ax.hist(g[m], bins=bins, alpha=0.55, label=label(key) or None)
        ax.set(xlabel=m, ylabel="cases")
        ax.grid(alpha=0.3)
    if varied:
        axes[0].legend(fontsize=7)
    _save(plt, fig, directory, "histograms.png", "Monte Carlo: distribution of each metric", files)
    for p in varied:
        values = list(dict.fromkeys(ok[p]))  # in the order of the --vary values
        if 2 <= len(values) <= 6:
            files += _comparison(plt, directory, ok, metrics, varied, p, values)
    for p in perturbed:
        fig, axes = _panels(plt, len(metrics))
        for ax, m in zip(axes, metrics):
            for key, g in groups[:6]:
                ax.scatter(g[p], g[m], s=5, alpha=0.6, label=label(key) or None)
            ax.set(xlabel=p, ylabel=m)
            ax.grid(alpha=0.3)
        if varied:
            axes[0].legend(fontsize=7)
        _save(plt, fig, directory, _file("vs", p), f"metrics against the sampled {p}", files)
    return files


def write_sweep(out: str | Path, res: SweepResult) -> Path:
    """``out/`` with results.csv, results.parquet, summary.json and the plots, written the way every
    command writes its ``--out`` (``outdir.atomic_output``: a temporary sibling renamed into place)."""
    from .outdir import atomic_output

    with atomic_output(out) as tmp:
        frame, meta = res.frame, dict(res.meta)
        frame.to_csv(tmp / "results.csv", index=False)
        frame.to_parquet(tmp / "results.parquet", index=False)
        varied = list(meta["vary"])
        perturbed = list(meta["perturb"])
        if meta["kind"] == "grid":
            plots = plot_grid(tmp, frame, varied)
        else:
            plots = plot_monte_carlo(tmp, frame, varied, perturbed)
        meta["plots"] = plots
        (tmp / "summary.json").write_text(json.dumps(meta, indent=2, default=str) + "\n")
    return Path(out)


# -------------------------------------------------------------------------------------------- CLI


def cli_sweep(args: Any) -> int:
    """``flexlink sweep`` (see ``flexlink.runtime.cli``)."""
    if args.workers is not None and args.workers < 1:
        raise ScenarioError(f"--workers: must be >= 1, got {args.workers}")
    if args.workers is not None:
        check_size("--workers", "sweep_workers", args.workers)
    if args.seed < 0:
        raise ScenarioError(f"--seed: must be a whole number >= 0, got {args.seed}")
    if args.workers is not None and args.scheduler:
        raise ScenarioError("--workers: the size of an existing cluster (--scheduler) is the cluster's own")
    try:
        res = run_sweep(
            args.scenario,
            args.vary or (),
            args.perturb or (),
            args.samples,
            args.seed,
            scheduler=args.scheduler,
            workers=args.workers,
            backend=args.backend,
            chunk_size=args.chunk_size,
            show_progress=True,
        )
    except KeyboardInterrupt:
        print("flexlink: sweep interrupted; the pending cases were cancelled and the cluster closed", file=sys.stderr)
        return 130
    write_sweep(args.out, res)
    print(json.dumps({k: res.meta[k] for k in ("cases", "failed", "wall_time_s", "scheduler", "workers")}, indent=2))
    return 0
