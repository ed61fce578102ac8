"""``flexlink verify-fe``: one scenario on the assumed-mode model and on the nonlinear FE model (Exudyn),
with mesh (and step) refinement until the FE answer stops changing, side by side."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..model.numeric import rigid_end_effector
from ..sim.simulate import deviation_index
from .fe import cantilever_frequencies, simulate_fe

__all__ = ["verify"]


def _converged(runs: list[dict], tol: float, length: float) -> bool:
    """The refinement has converged when the last doubling changed the joint angles by less than
    ``tol`` (rad) AND the end effector by less than ``tol`` times the first link's length (m)."""
    return len(runs) > 1 and runs[-1]["change_theta"] < tol and runs[-1]["change_ee"] < tol * length


def memo_torque(tau: Callable, dt: float | None = None, t_end: float | None = None, block: int = 256) -> Callable:
    """``tau(t) -> (1, r)`` as the FE loads ask for it: every joint load (a joint's torque on its link
    and, equal and opposite, on the previous link) is called at every Newton iteration of a step, all at
    the same time ``t``. Each value is remembered per exact ``t``, so it is the scenario's torque at the
    time asked (no table, no snapping to a grid: a bang-bang switch falls on the same side as before).
    With ``dt``, a time not seen yet also evaluates, in one batch, the next ``block`` times the solver
    will reach by adding ``dt`` (the FE solver advances ``t += dt``, so these keys are the same floats;
    any other time, e.g. after a step reduction, is a miss and is evaluated as asked), up to ``t_end``."""
    seen: dict[float, np.ndarray] = {}

    def torque(t):
        v = seen.get(t)
        if v is None:
            ts = [t]
            if dt is not None:
                while len(ts) < block and (t_end is None or ts[-1] < t_end):
                    ts.append(ts[-1] + dt)
            vals = np.asarray(tau(np.array(ts)), float).reshape(len(ts), -1)
            for tk, vk in zip(ts, vals):
                seen.setdefault(tk, vk)
            v = seen[t]
        return v

    return torque


def verify(
    sc,
    out_dir,
    model_run: Callable,
    elements: int | None = None,
    fe_dt: float | None = None,
    tol: float = 1e-3,
    max_elements: int = 32,
    say=print,
    on_result: Callable | None = None,
    element: str = "quadratic",
) -> dict:
    """The open-loop scenario ``sc`` (``arm``, ``simulation``, ``name``) on the FE model beside the
    assumed-mode model; ``model_run(t_out) -> (SimulationResult, tau(t))`` runs the latter (the
    application layer picks its backend).  ``on_result(out_dir, model, fe)``, when given, is called
    with the model's result and the converged FE run (with every node's position, ``fe["nodes"]``).
    ``element``: the FE element kind (``fe.ELEMENTS``; ``"quadratic"`` converges with fewer elements)."""
    from .fe import require_exudyn

    require_exudyn()  # before any work: a clear message when the extra is missing
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    arm = sc.arm
    s = sc.simulation
    step = s.output_dt or s.dt
    t_out = np.arange(int(np.floor(s.t_final / step + 1e-9)) + 1) * step
    model, tau = model_run(t_out)
    # the FE is sampled at the model's own output times: they end at t_final also when t_final is off
    # the output grid (then one row more than t_out); on the grid they are t_out exactly
    t_out = np.asarray(model.t, dtype=float)
    theta_m = model.q[:, : arm.r]
    q0 = s.initial_q
    dt0 = fe_dt or min(s.dt, 1e-3)
    # refinement: elements doubling (and the step halving with them) until two runs agree to tol
    runs: list[dict] = []
    ne = elements or 2
    dt = dt0
    while True:
        say(f"FE run: {ne} elements per link, dt = {dt:.3g} s")
        run: dict[str, Any] = simulate_fe(  # its arrays, and the run's scalars added below
            arm,
            memo_torque(tau, dt, s.t_final),
            s.t_final,
            dt,
            ne,
            t_out,
            q0,
            record_nodes=on_result is not None,
            element=element,
        )
        run["elements"], run["dt"] = ne, dt
        if runs:
            prev = runs[-1]
            run["change_theta"] = float(np.abs(run["theta"] - prev["theta"]).max())
            run["change_ee"] = float(np.abs(run["ee"] - prev["ee"]).max())
        runs.append(run)
        converged = _converged(runs, tol, arm.links[0].length)
        if converged or ne >= max_elements or (elements and len(runs) == 2):
            break
        ne, dt = 2 * ne, dt / 2
    fe = runs[-1]
    D_m = np.linalg.norm(model.ee - model.shadow, axis=1)
    D_f = np.linalg.norm(fe["ee"] - rigid_end_effector([lk.length for lk in arm.links], fe["theta"]), axis=1)
    L = np.array([lk.length for lk in arm.links])
    freq = []
    for i, lk in enumerate(arm.links):
        if lk.modes:
            an = arm.own_tip_ritz_frequencies(i)
            w = cantilever_frequencies(lk, max(fe["elements"], 16), len(an), element=element)
            freq.append(
                {"link": i + 1, "analytic_hz": (an / (2 * np.pi)).tolist(), "fe_hz": (w / (2 * np.pi)).tolist()}
            )
    summary = {
        "scenario": sc.name,
        "max_abs_dtheta": np.abs(theta_m - fe["theta"]).max(axis=0).tolist(),
        "max_abs_dee": float(np.linalg.norm(model.ee - fe["ee"], axis=1).max()),
        "max_abs_dvee": float(np.linalg.norm(model.ee_v - fe["ee_v"], axis=1).max()),
        "max_abs_dvee_xy": np.abs(model.ee_v - fe["ee_v"]).max(axis=0).tolist(),
        "deviation_index_model": deviation_index(t_out, D_m),
        "deviation_index_fe": deviation_index(t_out, D_f),
        "fe_elements": int(fe["elements"]),
        "fe_element": element,
        "fe_dt": float(fe["dt"]),
        "peak_deflection_ratio": float((np.abs(fe["deflection"]) / L).max()),
        "peak_deflection_ratio_per_link": (np.abs(fe["deflection"]) / L).max(axis=0).tolist(),
        "convergence": [
            {
                "elements": r["elements"],
                "dt": r["dt"],
                "max_change_theta": r.get("change_theta"),
                "max_change_ee": r.get("change_ee"),
                "wall_time_s": r["wall_time_s"],
            }
            for r in runs
        ],
        "converged": bool(converged),
        "tolerance": {"theta_rad": tol, "ee_m": tol * arm.links[0].length},
        "cantilever_frequencies": freq,
        "model_wall_time_s": float(model.wall_time_s),
    }
    cols = [t_out, theta_m, fe["theta"], model.ee, fe["ee"], model.ee_v, fe["ee_v"], D_m, D_f, fe["deflection"]]
    r = arm.r
    head = (
        ["t"]
        + [f"theta_{i + 1}_model" for i in range(r)]
        + [f"theta_{i + 1}_fe" for i in range(r)]
        + [
            "ee_x_model",
            "ee_y_model",
            "ee_x_fe",
            "ee_y_fe",
            "ee_vx_model",
            "ee_vy_model",
            "ee_vx_fe",
            "ee_vy_fe",
            "deviation_model",
            "deviation_fe",
        ]
        + [f"tip_deflection_{i + 1}_fe" for i in range(r)]
    )
    np.savetxt(
        out / "comparison.csv", np.column_stack(cols), delimiter=",", header=",".join(head), comments="", fmt="%.10g"
    )
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    _plot(out / "comparison.png", t_out, theta_m, fe, model, D_m, D_f, sc.name)
    if on_result is not None:
        on_result(out, model, fe)
    return summary


def _plot(path, t, theta_m, fe, model, D_m, D_f, title):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 2, figsize=(11, 7.5))
    for i in range(theta_m.shape[1]):
        ax[0, 0].plot(t, theta_m[:, i], label=f"theta_{i + 1} model")
        ax[0, 0].plot(t, fe["theta"][:, i], "--", label=f"theta_{i + 1} FE")
    ax[0, 0].set(xlabel="t (s)", ylabel="rad", title="relative joint angles")
    ax[0, 1].plot(model.ee[:, 0], model.ee[:, 1], label="assumed modes")
    ax[0, 1].plot(fe["ee"][:, 0], fe["ee"][:, 1], "--", label=f"FE ({fe['elements']} el/link)")
    ax[0, 1].set(xlabel="X (m)", ylabel="Y (m)", title="end-effector path")
    ax[0, 1].axis("equal")
    ax[1, 0].plot(t, D_m * 1e3, label="model")
    ax[1, 0].plot(t, D_f * 1e3, "--", label="FE")
    ax[1, 0].set(xlabel="t (s)", ylabel="mm", title="deviation from the rigid shadow")
    ax[1, 1].plot(t, model.ee_v[:, 0], label="vx model")
    ax[1, 1].plot(t, fe["ee_v"][:, 0], "--", label="vx FE")
    ax[1, 1].plot(t, model.ee_v[:, 1], label="vy model")
    ax[1, 1].plot(t, fe["ee_v"][:, 1], "--", label="vy FE")
    ax[1, 1].set(xlabel="t (s)", ylabel="m/s", title="end-effector velocity")
    for a in ax.flat:
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    fig.suptitle(f"{title}: assumed-mode model against nonlinear FE")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
