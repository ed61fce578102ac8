"""``flexlink sweep`` and ``flexlink.sweep``: a study run (``flexlink.runtime.scenario.sweep.run_sweep``)
and its output directory, written the way every command writes its ``--out``.

    df = sweep("scenarios/ch2_ex3.toml", vary={"arm.link.2.tip_mass": "0.5:2.5:5"})
    df = sweep(raw_dict, perturb={"arm.link.1.EI": "normal:0.1"}, samples=200, seed=1, client=client)
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..model.limits import check_size
from ..scenario.parse import ScenarioError
from ..scenario.sweep import SweepResult, run_sweep

__all__ = ["cli_sweep", "sweep", "write_sweep"]


def sweep(
    scenario: str | Path | dict,
    vary: dict | Sequence | None = None,
    perturb: dict | Sequence | None = None,
    samples: int | None = None,
    seed: int = 0,
    client: Any = None,
    scheduler: str | None = None,
    workers: int | None = None,
    backend: str = "auto",
    chunk_size: int | None = None,
    show_progress: bool = False,
    out: str | Path | None = None,
    batch: str = "auto",
) -> Any:
    """Run a grid (``vary={PATH: values | "START:STOP:COUNT" | "v1,v2"}``) and/or a Monte-Carlo set
    (``perturb={PATH: "normal:0.1" | "uniform:0.2"}``, ``samples``, ``seed``) of ``scenario`` (a file or
    a raw scenario dict) on ``client`` (default: a LocalCluster of ``workers`` processes, or the
    cluster at ``scheduler``; ``batch="auto"``: a local study of open-loop runs on one compiled model as
    one batched C call on threads, see ``run_sweep``).  Returns a pandas DataFrame, one row per case (``.attrs["summary"]``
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
        batch,
    )
    if out is not None:
        write_sweep(out, res)
    return res.frame


# ------------------------------------------------------------------------------------------ outputs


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
        from ..view.plots import plot_grid, plot_monte_carlo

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
            batch=getattr(args, "batch", "auto"),
        )
    except KeyboardInterrupt:
        print(
            "flexlink: sweep interrupted; the pending cases were cancelled and any cluster started for it closed",
            file=sys.stderr,
        )
        return 130
    write_sweep(args.out, res)
    print(
        json.dumps(
            {
                k: res.meta[k]
                for k in ("cases", "failed", "wall_time_s", "execution", "scheduler", "workers")
                if k in res.meta
            },
            indent=2,
        )
    )
    return 0
