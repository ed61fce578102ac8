"""Thesis Chapter 2 / Chapter 3 model cases beside the thesis's numbers -> reports/ch2_ch3.md.

Runs scenarios/ch2_ex1.toml, ch2_ex3.toml, ch2_ex3_ocr_ei.toml (numeric path), the ch3 Ex2 zeros
and the Appendix 2.VI frequencies; every number is computed here, the thesis's come from
../shared/spec/CASES.md (copied into the scenario files' `reference` tables).
"""
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from runtime.model.analysis import frequencies, transmission_zeros  # noqa: E402
from runtime.model.modes import beam_fe_frequencies  # noqa: E402
from runtime.model.numeric import NumericModel  # noqa: E402
from runtime.app.scenario import load_scenario  # noqa: E402
from runtime.sim.simulate import open_loop_input, run_open_loop  # noqa: E402


def run(name, **override):
    sc = load_scenario(ROOT / "scenarios" / f"{name}.toml")
    s = sc.simulation
    for k, v in override.items():
        setattr(s, k, v)
    tau, br = open_loop_input(sc.input, sc.arm)
    res = run_open_loop(NumericModel(sc.arm), tau, s.t_final, method=s.integrator, dt=s.dt, rtol=s.rtol,
                        atol=s.atol, output_dt=s.output_dt, breakpoints=br)
    return sc, res


def main():
    out = ["# Thesis Chapters 2 and 3: model cases beside the thesis", "",
           f"Made by `reports/reproduce_ch2_ch3.py` on {time.strftime('%Y-%m-%d')}; numeric path, RK4 at "
           "the thesis's dt = 0.8 ms unless stated. The thesis's deviation indices compare its model "
           "with ANSYS; our own nonlinear FE comparison (Exudyn) is in reports/fe.md.", ""]
    out += ["## Deviation index (2-55) and peak deviation from the rigid shadow", "",
            "| case | EI (N m^2) | integrator | deviation index | max D (mm) | thesis model | thesis FEA |",
            "|---|---|---|---|---|---|---|"]
    for name in ("ch2_ex1", "ch2_ex3", "ch2_ex3_ocr_ei"):
        for integ in ("rk4", "adaptive"):
            kw = {"integrator": integ}
            if integ == "adaptive":
                kw.update(rtol=1e-9, atol=1e-11)
            try:
                sc, res = run(name, **kw)
                s = res.summary()
                dev, mx = f"{s['deviation_index']:.4f}", f"{1e3 * s['max_deviation']:.3f}"
            except FloatingPointError as exc:
                sc, dev, mx = load_scenario(ROOT / "scenarios" / f"{name}.toml"), "diverged", str(exc)[:40]
            ref = sc.raw.get("reference", {})
            tm = ref.get("deviation_index_model", "")
            tf = ref.get("deviation_index_fea", ref.get("deviation_index_fea_10_elements", ""))
            out.append(f"| {name} | {sc.arm.links[0].EI:g} | {integ} | {dev} | {mx} | {tm} | {tf} |")
    out += ["", "## ch3 Example 2: transmission zeros (tip arc displacement / torque)", ""]
    sc = load_scenario(ROOT / "scenarios" / "ch3_ex2.toml")
    z = transmission_zeros(sc.arm)
    ref = [complex(a, b) for a, b in sc.raw["reference"]["zeros"]]
    out += ["| thesis | flexlink | relative difference |", "|---|---|---|"]
    for r in ref:
        w = min(z, key=lambda w: abs(w - r))
        out.append(f"| {r.real:+.2f} {r.imag:+.2f}i | {w.real:+.3f} {w.imag:+.3f}i | {abs(w - r) / abs(r):.2%} |")
    out += ["", "## Appendix 2.VI: free-hub link, first five natural frequencies (Hz)", ""]
    sc = load_scenario(ROOT / "scenarios" / "app2_6_frequencies.toml")
    lk = sc.arm.links[0]
    fe_ref = beam_fe_frequencies(lk.length, lk.mass_per_length, lk.EI, lk.tip_mass, lk.tip_inertia,
                                 n_elements=400, count=5, hub_inertia=sc.arm.hub_inertia) / (2 * np.pi)
    out += ["| mode | converged FE (400 el.) | 10 Hermite el. | assumed modes n=2 | n=5 | n=8 |", "|---|---|---|---|---|---|"]
    fe10 = beam_fe_frequencies(lk.length, lk.mass_per_length, lk.EI, lk.tip_mass, lk.tip_inertia,
                               n_elements=10, count=5, hub_inertia=sc.arm.hub_inertia) / (2 * np.pi)
    cols = {}
    for n in (2, 5, 8):
        cols[n] = frequencies(sc.arm.with_links(modes=n))["free_hz"]
    for k in range(5):
        cells = [f"{cols[n][k]:.3f}" if k < len(cols[n]) else "-" for n in (2, 5, 8)]
        out.append(f"| {k + 1} | {fe_ref[k]:.3f} | {fe10[k]:.3f} | " + " | ".join(cells) + " |")
    text = "\n".join(out) + "\n"
    (ROOT / "reports" / "ch2_ch3.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
