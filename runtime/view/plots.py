"""The figures of the runs, plans and studies (PNG), drawn off screen.

matplotlib is imported inside the function that draws, never at import: a run written without its
figures (``--no-plot``) never loads it.  The data drawn come in as arrays and tables; nothing here
parses or runs a scenario.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # annotations only
    from ..sim.simulate import SimulationResult

__all__ = ["plot_controller", "plot_grid", "plot_monte_carlo", "plot_plan", "plot_redefinition", "plot_run"]

# bookkeeping fields of a run's summary that are not results (left out of the plots, kept in the table)
BOOKKEEPING = {"wall_time_s", "steps", "final_time", "trajectory_end", "case"}


# ------------------------------------------------------------------------------------------- a run


def _figure(rows: int, cols: int, **kw):
    """``(Figure, axes)`` drawn off screen: matplotlib's ``Figure`` without pyplot (no GUI backend,
    no global figure registry to close), imported only here, when a figure is asked for."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=kw.pop("figsize"))
    return fig, fig.subplots(rows, cols, **kw)


def plot_run(path: Path, res: SimulationResult, r: int, title: str = "") -> None:
    """``plot.png`` of a run: joint angles, the end-effector path and its rigid shadow, the deviation, the torques."""
    fig, ax = _figure(2, 2, figsize=(11, 7.5))
    for i in range(r):
        ax[0, 0].plot(res.t, res.q[:, i], label=f"theta_{i + 1}")
    ax[0, 0].set(xlabel="t (s)", ylabel="relative joint angle (rad)", title="joint angles")
    ax[0, 0].legend()
    ax[0, 1].plot(res.ee[:, 0], res.ee[:, 1], label="flexible end-effector")
    ax[0, 1].plot(res.shadow[:, 0], res.shadow[:, 1], "--", label="rigid shadow")
    ax[0, 1].set(xlabel="X (m)", ylabel="Y (m)", title="end-effector path")
    ax[0, 1].axis("equal")
    ax[0, 1].legend()
    ax[1, 0].plot(res.t, res.deviation * 1e3)
    ax[1, 0].set(xlabel="t (s)", ylabel="|D| (mm)", title="deviation from the rigid shadow")
    for i in range(res.tau.shape[1]):
        ax[1, 1].plot(res.t, res.tau[:, i], label=f"tau_{i + 1}")
    ax[1, 1].set(xlabel="t (s)", ylabel="N m", title="joint torques")
    ax[1, 1].legend()
    for a in ax.flat:
        a.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    # fixed margins for this fixed 2 x 2 layout of short labels: tight_layout would measure every
    # text's extent first, a second rendering that costs about as much as the saved one
    fig.subplots_adjust(left=0.075, right=0.985, bottom=0.07, top=0.91 if title else 0.95, wspace=0.22, hspace=0.32)
    fig.savefig(path, dpi=110)


def plot_redefinition(path: Path, run: Any, summary: dict, title: str = "") -> None:
    """``tracking.png`` of an output-redefinition run: desired, redefined and actual tip displacement,
    the tracking error, the hub torque and its feedforward."""
    t = run.result.t
    fig, ax = _figure(3, 1, figsize=(9, 9), sharex=True)
    ax[0].plot(t, run.y_desired, label="desired y_d")
    ax[0].plot(t, run.y_redefined, "--", label="redefined y~_d")
    ax[0].plot(t, run.y, ":", label="actual y")
    ax[0].set(ylabel="tip displacement (m)", title="tip arc displacement")
    ax[0].legend()
    ax[1].plot(t, (run.y - run.y_desired) * 1e3)
    ax[1].set(ylabel="y - y_d (mm)", title="tracking error")
    ax[2].plot(t, run.result.tau[:, 0], label="total torque")
    ax[2].plot(t, run.tau_ff, "--", label="feedforward (inversion)")
    ax[2].set(xlabel="t (s)", ylabel="N m", title="hub torque")
    ax[2].legend()
    for a in ax:
        a.grid(alpha=0.3)
        a.axvline(summary.get("trajectory_end", t[-1]), color="k", lw=0.6, alpha=0.5)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def plot_controller(path: Path, res: SimulationResult, run: Any, title: str = "") -> None:
    """``tracking.png`` of an IMC / RLC run: outputs and desired, tracking errors, end-effector path, torques."""
    r = run.r.shape[1]
    e = run.r - run.r_d
    fig, ax = _figure(2, 2, figsize=(11, 7.5))
    for i in range(r):
        ax[0, 0].plot(run.t, run.r_d[:, i], label=f"r_d_{i + 1}")
        ax[0, 0].plot(run.t, run.r[:, i], "--", label=f"r_{i + 1}")
        ax[0, 1].plot(run.t, e[:, i], label=f"error_{i + 1}")
        ax[1, 1].plot(run.t, run.tau[:, i], label=f"tau_{i + 1}")
    ax[0, 0].set(xlabel="t (s)", ylabel="rad", title="outputs (chord angles) and desired")
    ax[0, 1].set(xlabel="t (s)", ylabel="rad", title="tracking error r - r_d")
    ax[1, 1].set(xlabel="t (s)", ylabel="N m", title="joint torques")
    ax[1, 0].plot(res.ee[:, 0], res.ee[:, 1], label="end effector")
    ax[1, 0].set(xlabel="X (m)", ylabel="Y (m)", title="end-effector path")
    ax[1, 0].axis("equal")
    for a in ax.flat:
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


# ------------------------------------------------------------------------------------------ a plan


def plot_plan(path: Path, runs: dict, duration: float, r: int, title: str) -> None:
    """``plot.png`` of ``flexlink optimize``: torques, joint angles and tip deflections of each replay
    (``runs``: ``{label: (replay, W)}``), the plan's end marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(3, 1, figsize=(10, 10), sharex=True)
    styles = {"optimised": "-", "rigid quintic": "--"}
    for label, (res, W) in runs.items():
        ls = styles.get(label, ":")
        for i in range(r):
            ax[0].plot(res.t, res.tau[:, i], ls, label=f"tau_{i + 1} {label}")
            ax[1].plot(res.t, res.q[:, i], ls, label=f"theta_{i + 1} {label}")
            ax[2].plot(res.t, 1e3 * (res.q @ W.T)[:, i], ls, label=f"w_{i + 1} {label}")
    ax[0].set(ylabel="N m", title="joint torques")
    ax[1].set(ylabel="rad", title="relative joint angles")
    ax[2].set(ylabel="mm", xlabel="t (s)", title="link tip deflections (base frame)")
    for a in ax:
        a.axvline(duration, color="k", lw=0.8, alpha=0.5)
        a.grid(alpha=0.3)
        a.legend(fontsize=7, ncol=2)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ----------------------------------------------------------------------------------------- a study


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
