"""Writes reports/robustness.md and reports/figures/robustness_*.png: the ch6 arm (thesis section 6.4)
under IMC and RLC when the simulated arm differs from the one the controller is designed on (model
error): each link's EI and the payload mass drawn independently, uniformly within +-20 %.  Every number
in the report is computed here, by `flexlink.runtime.scenario.sweep` on a local Dask cluster.

    PYTHONPATH=$PWD .venv/bin/python reports/reproduce_robustness.py [--samples N] [--workers N]
"""
import argparse
import shutil
import sys
import tempfile
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "reports"))

from _report import out_dir, write_report  # noqa: E402

OUT = out_dir()
# every number is compared to one unit in its last printed digit (reports/_report.py)
TOLERANCES: list = []

# the scenarios studied (edit here; everything else is read from the files)
SCENARIOS = ["scenarios/ch6_tf3.toml"]
SPREAD = 0.2          # relative half-width of the uniform model error
DEFAULT_SAMPLES = 60  # per controller; see the report for why not more
SEED = 20261215

import numpy as np  # noqa: E402

from flexlink.runtime.app.sweep import write_sweep  # noqa: E402
from flexlink.runtime.scenario.sweep import apply_override, run_sweep  # noqa: E402
from flexlink.runtime.studies.execute import local_cluster  # noqa: E402

METRICS = [("max_abs_error_1", "max abs e1 (rad)"), ("max_abs_error_2", "max abs e2 (rad)"),
           ("nmse", "NMSE (rad)"), ("max_dadp", "max DADP (m)")]


def fmt(x):
    return f"{x:.4f}" if abs(x) >= 1e-3 else f"{x:.2e}"


def study(path, samples, client, figures):
    raw = tomllib.loads((ROOT / path).read_text())
    name = raw.get("name", Path(path).stem)
    r = len(raw["arm"]["link"])
    # the controller keeps the scenario's arm; the simulated arm's EI (each link) and payload mass are
    # the scenario's times factors drawn here (input.plant_factors, nominal 1)
    raw = apply_override(raw, "input.plant_factors", {"EI": [1.0] * r, "tip_mass": [1.0] * r})
    perturb = {f"input.plant_factors.EI.{i + 1}": f"uniform:{SPREAD}" for i in range(r)}
    perturb[f"input.plant_factors.tip_mass.{r}"] = f"uniform:{SPREAD}"
    vary = {"input.controller": ["imc", "rlc"]}
    nominal = run_sweep(raw, vary=vary, client=client).frame
    t0 = time.perf_counter()
    res = run_sweep(raw, vary=vary, perturb=perturb, samples=samples, seed=SEED, client=client, show_progress=True)
    elapsed = time.perf_counter() - t0
    df = res.frame
    tmp = Path(tempfile.mkdtemp(prefix="robustness-"))
    write_sweep(tmp / "out", res)
    plots = []
    for f in sorted((tmp / "out").glob("*.png")):
        target = figures / f"robustness_{name}_{f.name}"
        shutil.copyfile(f, target)
        plots.append(target.name)
    shutil.rmtree(tmp, ignore_errors=True)
    return dict(name=name, raw=raw, nominal=nominal, df=df, meta=res.meta, elapsed=elapsed, perturb=perturb,
                plots=sorted(plots))


def section(s):
    raw, df, nom, meta = s["raw"], s["df"], s["nominal"], s["meta"]
    fast = raw["input"]["fast"]
    out = [f"## {s['name']}", "",
           f"Fast design as in the scenario file: `design = \"{fast.get('design', 'lqr')}\"`, "
           f"`q_weight = {fast.get('q_weight', 1.0)}`, `r_weight = {fast.get('r_weight', 1.0)}`; "
           f"trajectory duration {raw['input']['trajectory']['duration']} s, run to "
           f"{raw['simulation']['t_final']} s.", "",
           f"Perturbed: {', '.join(f'`{p}` ({d})' for p, d in s['perturb'].items())}; "
           f"{meta['samples']} samples per controller, the same samples for IMC and RLC (seed {SEED}); "
           f"{meta['cases']} runs, {meta['failed']} failed.", "",
           "Nominal arm (factors 1, the controller's own model):", "",
           "| controller | " + " | ".join(lab for _, lab in METRICS) + " |",
           "|---|" + "---|" * len(METRICS)]
    for c in ("imc", "rlc"):
        row = nom[nom["input.controller"] == c].iloc[0]
        out.append(f"| {c.upper()} | " + " | ".join(fmt(row[m]) for m, _ in METRICS) + " |")
    out += ["", f"Under the +-{SPREAD:.0%} model error (median / 90th percentile / worst over the samples "
            "that ran; a diverged run counts as failed):", "",
            "| controller | failed | " + " | ".join(lab for _, lab in METRICS) + " |",
            "|---|---|" + "---|" * len(METRICS)]
    ok = df[df["status"] == "ok"]
    for c in ("imc", "rlc"):
        g = ok[ok["input.controller"] == c]
        nf = int((df[df["input.controller"] == c]["status"] != "ok").sum())
        cells = []
        for m, _ in METRICS:
            v = g[m].to_numpy(dtype=float)
            cells.append(f"{fmt(np.median(v))} / {fmt(np.percentile(v, 90))} / {fmt(v.max())}" if v.size else "-")
        out.append(f"| {c.upper()} | {nf} | " + " | ".join(cells) + " |")
    imc = ok[ok["input.controller"] == "imc"].set_index("sample")
    rlc = ok[ok["input.controller"] == "rlc"].set_index("sample")
    common = imc.index.intersection(rlc.index)
    out += ["", "Growth from the nominal value (median over the samples against the nominal run):", ""]
    for c in ("imc", "rlc"):
        g = ok[ok["input.controller"] == c]
        n0 = nom[nom["input.controller"] == c].iloc[0]
        if len(g):
            parts = [f"{lab} {fmt(np.median(g[m]))} against {fmt(n0[m])} ({np.median(g[m]) / n0[m]:.1f}x)"
                     for m, lab in METRICS]
            out.append(f"- {c.upper()}: " + "; ".join(parts))
    out += ["", f"Paired on the {len(common)} samples both controllers ran: IMC has the smaller value in"]
    for m, lab in METRICS:
        frac = float((imc.loc[common, m] < rlc.loc[common, m]).mean()) if len(common) else float("nan")
        out.append(f"- {lab}: {frac:.0%} of the samples")
    left = int(ok["schedule_range_left"].astype(bool).sum()) if "schedule_range_left" in ok else 0
    # sensitivity: correlation of each metric with each factor (IMC)
    out += ["", f"Runs in which the scheduled joint left the gain table's range (gains held at the ends): {left}.",
            "", "Correlation of each IMC metric with each sampled factor (which parameter matters):", "",
            "| factor | " + " | ".join(lab for _, lab in METRICS) + " |", "|---|" + "---|" * len(METRICS)]
    g = ok[ok["input.controller"] == "imc"]
    for p in s["perturb"]:
        cells = [f"{np.corrcoef(g[p], g[m])[0, 1]:+.2f}" if len(g) > 2 else "-" for m, _ in METRICS]
        out.append(f"| `{p}` | " + " | ".join(cells) + " |")
    out += ["", "Figures: " + ", ".join(f"[{p}](figures/{p})" for p in s["plots"]), ""]
    for p in s["plots"]:
        out.append(f"![{p}](figures/{p})")
    out.append("")
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=DEFAULT_SAMPLES)
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args()
    figures = OUT / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    from distributed import Client
    cluster = local_cluster(a.workers)
    client = Client(cluster)
    try:
        studies = [study(p, a.samples, client, figures) for p in SCENARIOS]
    finally:
        client.close()
        cluster.close()
    families = sorted({lk.get("mode_family", "clamped-mass") for p in SCENARIOS
                       for lk in tomllib.loads((ROOT / p).read_text())["arm"]["link"]})
    lines = ["# Robustness of IMC and RLC to model error (ch6 arm)", "",
             "Generated by `reports/reproduce_robustness.py` (every number below is computed there, with "
             "`flexlink sweep`'s Python API on a local Dask cluster).", "",
             "**Question.** The integral-manifold controller (IMC) uses the model twice: for the slow "
             "computed torque and for the manifold correction `h1` that makes the end effector (not the "
             "joints) track. How much of its advantage over the rigid-link controller (RLC) survives when "
             "the arm it controls is not the arm it was designed for?", "",
             f"**Set-up.** The controller (gains, `mu`, the manifold terms, the observer) is designed and "
             f"run on the scenario's arm. The simulated arm differs through `[input.plant_factors]`: each "
             f"link's `EI` and the payload mass (the last link's `tip_mass`) times independent factors "
             f"uniform in [{1 - SPREAD:g}, {1 + SPREAD:g}]. The mode shapes of the simulated arm follow its "
             f"own parameters ({' and '.join(families)} eigenfunctions of that arm). Metrics as in the ch4-ch6 report: "
             "chord-angle tracking errors `e = r - r_d`, their RMS (NMSE), and the end effector's largest "
             "distance from the rigid path (DADP).", "",
             f"**Sample size.** {a.samples} samples per controller, kept small so the report regenerates in "
             "a few minutes on two cores (one closed-loop run of the ch6 arm is 100 000 RK4 steps in C plus "
             "the design, 14 Riccati solutions); the percentiles below are therefore coarse. "
             "`--samples N` reruns it with more.", ""]
    for s in studies:
        lines += section(s)
    lines += ["## Reading it", "",
              "The tables are the whole result; the comparison is paired (the same sampled arm under both "
              "controllers), so the percentages are not blurred by sample-to-sample spread. A controller "
              "redesigned for each sampled arm (no model error, only a different arm) is a different "
              "question; `flexlink sweep SCENARIO --samples N --perturb arm.link.1.EI=uniform:0.2 ...` "
              "answers that one.", ""]
    write_report("robustness.md", "\n".join(lines), TOLERANCES)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
