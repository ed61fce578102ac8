"""``flexlink identify``: the command.  It loads the scenario as every command does, runs the fit
(``flexlink.runtime.identify.api.identify``, the Python API ``flexlink.identify``: reading the records,
the parameter paths, the fit, its intervals) and writes ``summary.json``, ``identified.toml`` and
``fit.png`` into ``--out``.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..identify.api import identify, jsonable, summary
from ..identify.fit import FitResult
from ..identify.starts import check_starts
from ..scenario.parse import ScenarioError

__all__ = ["cli_identify", "identified_toml", "write_identify"]


def identified_toml(res: FitResult, sources: Sequence[str] = ()) -> str:
    """The scenario with the estimates written in (the writer ``optimize`` uses for replay.toml)."""
    from ..scenario.optimize import _toml_table, _toml_value

    raw = res.identified
    if raw is None:
        raise ValueError("identified_toml: the result holds no identified scenario (FitResult.identified)")
    lines = [f"# identified by flexlink identify from {', '.join(sources) or 'data'}"]
    for p, v in res.estimates.items():
        lo, hi = res.ci95[p]
        lines.append(f"#   {p} = {v:.6g}  (95% interval {lo:.6g} .. {hi:.6g})")
    for k, v in raw.items():
        if not isinstance(v, dict):
            lines.append(f"{k} = {_toml_value(v)}")
    lines.append("")
    for k, v in raw.items():
        if isinstance(v, dict):
            lines += _toml_table(k, v)
    return "\n".join(lines) + "\n"


def _plot(path, res: FitResult):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sets = [("fit", e, pr) for e, pr in zip(res.experiments, res.predictions)][:3]
    sets += [
        ("validation", e, pr)
        for e, pr in zip(
            getattr(res, "validation_experiments", []) or [], getattr(res, "validation_predictions", []) or []
        )
    ][:2]
    cols = sorted({c for _, e, _ in sets for c in e.columns})
    fig, ax = plt.subplots(2 * len(sets), 1, figsize=(10, 3.2 * 2 * len(sets)), squeeze=False)
    for n, (kind, e, pr) in enumerate(sets):
        a, b = ax[2 * n, 0], ax[2 * n + 1, 0]
        for c in cols:
            if c not in e.columns:
                continue
            m = pr[c].size
            scale = float(np.max(np.abs(e.columns[c]))) or 1.0
            a.plot(e.t[:m], e.columns[c][:m] / scale, ".", ms=2, alpha=0.5, label=f"{c} data")
            a.plot(e.t[:m], pr[c] / scale, "-", lw=1, label=f"{c} model")
            b.plot(e.t[:m], (pr[c] - e.columns[c][:m]) / res.noise_sd[c], lw=0.7, label=c)
        a.set(title=f"{kind}: {e.name} (each column over its largest |value|)", ylabel="scaled")
        b.set(ylabel="residual / noise sd", xlabel="t (s)")
        for x in (a, b):
            x.grid(alpha=0.3)
            x.legend(fontsize=7, ncol=4)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def write_identify(out, res: FitResult, sources: Sequence[str] = (), validation: Sequence[str] = ()) -> Path:
    """``out/`` with summary.json, identified.toml and fit.png, written atomically."""
    from .outdir import atomic_output

    with atomic_output(out) as tmp:
        (tmp / "summary.json").write_text(json.dumps(summary(res, sources, validation), indent=2) + "\n")
        (tmp / "identified.toml").write_text(identified_toml(res, sources))
        _plot(tmp / "fit.png", res)
    return Path(out)


def cli_identify(args) -> int:
    """``flexlink identify`` (see ``flexlink.runtime.app.cli``)."""
    import sys

    from ..scenario.guards import load_checked
    from .outdir import check_out

    check_out(args.out)
    if args.max_iter < 1:
        raise ScenarioError(f"--max-iter: must be a whole number >= 1, got {args.max_iter}")
    starts = check_starts(getattr(args, "starts", 1))
    say = (lambda m: None) if args.quiet else (lambda m: print(f"flexlink: {m}", file=sys.stderr, flush=True))
    res = identify(
        load_checked(args.scenario),
        args.data,
        args.fit,
        noise=args.noise,
        validate=args.validate,
        engine=args.engine,
        max_iter=args.max_iter,
        intervals=getattr(args, "intervals", "wald"),
        fit_initial=getattr(args, "fit_initial", None),
        modal=getattr(args, "modal", None),
        modal_order=getattr(args, "modal_order", None),
        check_modes=getattr(args, "check_modes", False),
        starts=starts,
        seed=getattr(args, "seed", 0),
        say=say,
    )
    write_identify(args.out, res, [str(d) for d in args.data], [str(v) for v in (args.validate or [])])
    for w in res.warnings:
        print(f"flexlink: warning: {w}", file=sys.stderr)
    show = {
        "status": res.status,
        "iterations": res.iterations,
        "estimates": res.estimates,
        "ci95": res.ci95,
        "residual_rms": res.residual_rms,
    }
    if res.starts:
        show["starts"] = [{k: st[k] for k in ("start", "cost", "lr_to_best", "status")} for st in res.starts]
    if res.mode_check:
        show["mode_check"] = res.mode_check
    if res.modal:
        show["modal"] = {"era": res.modal["era"], "model": res.modal["model"]}
    print(json.dumps(jsonable(show), indent=2))
    if res.status != "converged":
        print(
            f"flexlink: identify did not converge (status {res.status}: {res.message}); the files in "
            f"{args.out} hold the last estimate",
            file=sys.stderr,
        )
        return 1
    return 0
