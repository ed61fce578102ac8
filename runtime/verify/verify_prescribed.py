"""``flexlink verify-fe`` for a prescribed-motion scenario: the assumed-mode model with the joint driven
exactly, and the FE model (``flexlink.runtime.fe_prescribed``) driven the same way, with mesh and step refinement.

The FE drive is joint 1 (the hub); the comparison is every link's tip deflection in its base frame and
the hub angle (a check that both follow the profile)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["verify_prescribed"]


def verify_prescribed(
    sc,
    out_dir,
    elements: int | None = None,
    fe_dt: float | None = None,
    tol: float = 1e-3,
    max_elements: int = 32,
    say=print,
) -> dict:
    from ..model.numeric import NumericModel
    from ..sim.prescribed import profile_of, run_prescribed, tip_deflections
    from .fe import require_exudyn
    from .fe_prescribed import simulate_fe_prescribed

    if sc.input["joint"] != 1:
        raise ValueError("input.joint: verify-fe drives the FE model at joint 1 (the hub) only")
    require_exudyn()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    arm, s = sc.arm, sc.simulation
    step = s.output_dt or s.dt
    t_out = np.arange(int(np.floor(s.t_final / step + 1e-9)) + 1) * step
    pr = run_prescribed(
        NumericModel(arm), arm, sc.input, s.t_final, s.initial_q, s.initial_qd, s.integrator, s.dt, s.rtol, s.atol, step
    )
    v_m = tip_deflections(arm, pr.result.q)
    k = pr.result.t.size  # the model's samples (fewer when it diverged)
    profile = profile_of(sc.input)
    L = max(lk.length for lk in arm.links)
    runs: list[dict] = []
    ne, dt = elements or 8, fe_dt or s.dt
    while True:
        say(f"FE run: {ne} elements per link, dt = {dt:.3g} s")
        run: dict[str, Any] = simulate_fe_prescribed(arm, profile, s.t_final, dt, ne, t_out)  # + the run's scalars
        run["elements"], run["dt"] = ne, dt
        if runs:
            run["change_deflection"] = float(np.abs(run["deflection"] - runs[-1]["deflection"]).max())
        runs.append(run)
        converged = len(runs) > 1 and runs[-1]["change_deflection"] < tol * L
        if converged or ne >= max_elements or (elements and len(runs) == 2):
            break
        ne, dt = 2 * ne, dt / 2
    fe = runs[-1]
    v_f = fe["deflection"]
    peak_f = np.abs(v_f).max(axis=0)
    summary = {
        "scenario": sc.name,
        "model_status": "diverged" if pr.diverged else "ok",
        "peak_tip_deflection_model": np.abs(v_m).max(axis=0).tolist(),
        "peak_tip_deflection_fe": peak_f.tolist(),
        "max_abs_tip_deflection_difference": np.abs(v_m - v_f[:k]).max(axis=0).tolist(),
        "max_abs_tip_deflection_difference_over_fe_peak": (
            np.abs(v_m - v_f[:k]).max(axis=0) / np.where(peak_f > 0, peak_f, 1.0)
        ).tolist(),
        "max_abs_hub_angle_difference": float(np.abs(pr.result.q[:, 0] - fe["hub"][:k]).max()),
        "fe_elements": int(fe["elements"]),
        "fe_dt": float(fe["dt"]),
        "convergence": [
            {
                "elements": r["elements"],
                "dt": r["dt"],
                "max_change_deflection": r.get("change_deflection"),
                "wall_time_s": r["wall_time_s"],
            }
            for r in runs
        ],
        "converged": bool(len(runs) > 1 and runs[-1]["change_deflection"] < tol * L),
        "geometric_stiffening": list(arm.stiffening),
    }
    if pr.diverged:
        summary.update(
            {
                "model_t_diverged": pr.t_diverged,
                "model_message": pr.message,
                "note": "the model stopped where it left its range; compared up to there",
            }
        )
    r = arm.r
    model_cols = np.full((t_out.size, r + 1), np.nan)
    model_cols[:k, 0], model_cols[:k, 1:] = pr.result.q[:, 0], v_m
    rows = np.column_stack([t_out, model_cols, fe["hub"], v_f])[:k]  # never NaN: only the model's samples
    head = (
        ["t", "theta_1_model"]
        + [f"tip_deflection_{i + 1}_model" for i in range(r)]
        + ["theta_1_fe"]
        + [f"tip_deflection_{i + 1}_fe" for i in range(r)]
    )
    np.savetxt(out / "comparison.csv", rows, delimiter=",", header=",".join(head), comments="", fmt="%.10g")
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(r, 1, figsize=(9, 3.5 * r), squeeze=False)
    for i in range(r):
        ax[i, 0].plot(t_out, v_f[:, i], "k", lw=2, alpha=0.5, label=f"FE ({fe['elements']} el/link)")
        ax[i, 0].plot(pr.result.t, v_m[:, i], "--", label="assumed modes" + (" (diverged)" if pr.diverged else ""))
        ax[i, 0].set(xlabel="t (s)", ylabel="m", title=f"link {i + 1} tip deflection in its base frame")
        ax[i, 0].grid(alpha=0.3)
        ax[i, 0].legend(fontsize=8)
    fig.suptitle(f"{sc.name}: prescribed joint motion, model against FE")
    fig.tight_layout()
    fig.savefig(out / "comparison.png", dpi=110)
    plt.close(fig)
    return summary
