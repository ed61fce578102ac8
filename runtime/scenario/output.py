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
    if plot:  # the figure module (and matplotlib) imported only to draw
        from ..view.plots import plot_run

        plot_run(out / "plot.png", res, len(modes), title)
    return out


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
    if plot:
        from ..view.plots import plot_redefinition

        plot_redefinition(out / "tracking.png", run, summary, title)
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
    if plot:
        from ..view.plots import plot_controller

        plot_controller(out / "tracking.png", res, run, title)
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
    if plot:  # the figure module (and matplotlib) imported only to draw
        from ..view.plots import plot_run

        plot_run(out / "plot.png", res, arm.r, title)
    return out
