"""The output directory of a run: timeseries.csv, summary.json, plot.png."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..model.linearize import state_names
from ..model.stability import tip_deflections

if TYPE_CHECKING:  # annotations only: writing a run imports no simulation code
    from ..sim.prescribed import PrescribedResult
    from ..sim.simulate import SimulationResult

__all__ = ["timeseries_header", "write_controller_run", "write_redefinition_run", "write_run"]


def timeseries_header(modes) -> list:
    """The state columns of ``timeseries.csv`` (``t``, the state ``[q; qd]``, end effector, shadow, energy)."""
    return ["t"] + state_names(modes) + ["ee_x", "ee_y", "ee_vx", "ee_vy", "shadow_x", "shadow_y", "energy"]


def write_run(out_dir, res: SimulationResult, arm, summary: dict, title: str = "", plot: bool = True) -> Path:
    """``timeseries.csv`` (the state, end effector, shadow, energy, then the joint torques ``tau_i``
    (N m) and the tip deflections ``tip_w_i`` (m)), ``summary.json`` and ``plot.png`` (unless not
    ``plot``: matplotlib is then never imported)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    modes = arm.modes
    r = len(modes)
    data = np.column_stack(
        [
            res.t,
            res.q,
            res.qd,
            res.ee,
            res.ee_v,
            res.shadow,
            res.energy,
            np.asarray(res.tau).reshape(len(res.t), -1)[:, :r],
            tip_deflections(arm, res.q),
        ]
    )
    head = timeseries_header(modes) + [f"tau_{i + 1}" for i in range(r)] + [f"tip_w_{i + 1}" for i in range(r)]
    np.savetxt(out / "timeseries.csv", data, delimiter=",", header=",".join(head), comments="", fmt="%.10g")
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    if plot:
        plot_run(out / "plot.png", res, len(modes), title)
    return out


def _figure(rows: int, cols: int, **kw):
    """``(Figure, axes)`` drawn off screen: matplotlib's ``Figure`` without pyplot (no GUI backend,
    no global figure registry to close), imported only here, when a figure is asked for."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=kw.pop("figsize"))
    return fig, fig.subplots(rows, cols, **kw)


def plot_run(path, res: SimulationResult, r: int, title: str = ""):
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
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def write_redefinition_run(out_dir, run, arm, summary: dict, title: str = "", plot: bool = True) -> Path:
    """``write_run`` plus ``tracking.csv`` (desired, redefined and actual tip displacement, torques)
    and ``tracking.png`` (the figures only when ``plot``)."""
    out = write_run(out_dir, run.result, arm, summary, title, plot)
    t = run.result.t
    data = np.column_stack(
        [t, run.y_desired, run.y_redefined, run.y, run.y - run.y_desired, run.result.tau[:, 0], run.tau_ff]
    )
    np.savetxt(
        out / "tracking.csv",
        data,
        delimiter=",",
        comments="",
        fmt="%.10g",
        header="t,y_desired,y_redefined,y,error,tau,tau_feedforward",
    )
    if not plot:
        return out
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
    fig.savefig(out / "tracking.png", dpi=110)
    return out


def write_samples(path, log, r: int) -> None:
    """``samples.csv`` of a sampled-data run: ``t_k``, the measurements ``y`` given to the controller
    (``theta_i``, ``dtheta_i``, ``lambda_j``), its torques ``u_i`` and return code, every double with 17
    significant digits (exactly: the exported replay program reads the same numbers back)."""
    ny = log.y.shape[1]
    head = (
        ["t"]
        + [f"theta_{i + 1}" for i in range(r)]
        + [f"dtheta_{i + 1}" for i in range(r)]
        + [f"lambda_{j + 1}" for j in range(ny - 2 * r)]
        + [f"u_{i + 1}" for i in range(r)]
        + ["status"]
    )
    with open(path, "w") as fh:
        fh.write(",".join(head) + "\n")
        fh.writelines(
            ",".join(repr(float(v)) for v in (log.t[k], *log.y[k], *log.u[k])) + f",{int(log.status[k])}\n"
            for k in range(log.t.size)
        )


def write_controller_run(
    out_dir, res: SimulationResult, run, arm, summary: dict, title: str = "", plot: bool = True
) -> Path:
    """``write_run`` plus ``tracking.csv`` (outputs r, desired r_d, errors, manifold output, torques)
    and ``tracking.png`` (the figures only when ``plot``)."""
    out = write_run(out_dir, res, arm, summary, title, plot)
    r = run.r.shape[1]
    e = run.r - run.r_d
    cols = [run.t, run.r, run.r_d, e, run.r_manifold, run.tau]
    head = (
        ["t"]
        + [f"r_{i + 1}" for i in range(r)]
        + [f"r_d_{i + 1}" for i in range(r)]
        + [f"error_{i + 1}" for i in range(r)]
        + [f"r_manifold_{i + 1}" for i in range(r)]
        + [f"tau_{i + 1}" for i in range(r)]
    )
    np.savetxt(
        out / "tracking.csv", np.column_stack(cols), delimiter=",", comments="", fmt="%.10g", header=",".join(head)
    )
    if getattr(run, "samples", None) is not None:  # sampled data: what the controller read and returned
        write_samples(out / "samples.csv", run.samples, r)
    if not plot:
        return out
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
    fig.savefig(out / "tracking.png", dpi=110)
    return out


def write_prescribed_run(out_dir, pr: PrescribedResult, arm, summary: dict, title: str = "", plot: bool = True):
    """The run directory: ``timeseries.csv`` (the usual columns plus ``tau_i`` of the driven joint and
    every link's tip deflection ``w_i(L)``), ``summary.json`` and ``plot.png`` (when ``plot``)."""
    import json
    from pathlib import Path

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    res = pr.result
    defl = tip_deflections(arm, res.q)
    data = np.column_stack([res.t, res.q, res.qd, res.ee, res.ee_v, res.shadow, res.energy, res.tau, defl])
    head = timeseries_header(arm.modes) + [f"tau_{pr.joint}"] + [f"tip_deflection_{i + 1}" for i in range(arm.r)]
    if not np.all(np.isfinite(data)):  # cannot happen by construction; never write NaN
        raise FloatingPointError("non-finite values in a prescribed-motion result")
    np.savetxt(out / "timeseries.csv", data, delimiter=",", header=",".join(head), comments="", fmt="%.10g")
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    if plot:
        plot_run(out / "plot.png", res, arm.r, title)
    return out
