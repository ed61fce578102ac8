"""Assumed-mode model against the nonlinear FE model (Exudyn) -> reports/fe.md, beside the thesis's
section 2.5 (ANSYS): ch2 Ex3 and Ex1 with mesh refinement, the Appendix 2.VI frequencies, and where the
model departs from FE as the torques grow."""
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "reports"))

from _report import out_dir, write_report  # noqa: E402

OUT = out_dir()
# every number is compared to one unit in its last printed digit (reports/_report.py)
TOLERANCES: list = []

from flexlink.runtime.model.analysis import frequencies  # noqa: E402
from flexlink.runtime.verify.fe import cantilever_frequencies, free_frequencies, simulate_fe  # noqa: E402
from flexlink.runtime.model.numeric import NumericModel  # noqa: E402
from flexlink.runtime.scenario.parse import load_scenario  # noqa: E402
from flexlink.runtime.sim.simulate import open_loop_input, run_open_loop  # noqa: E402
from flexlink.runtime.scenario.run import fe_model_runner  # noqa: E402
from flexlink.runtime.verify.verify_fe import memo_torque, verify  # noqa: E402


def main():
    out = ["# Assumed-mode model against nonlinear finite elements (Exudyn)", "",
           "Made by `reports/reproduce_fe.py`. FE: geometrically exact 2D beams "
           "(Simo-Reissner, 2-node linear elements: this report's numbers predate the 3-node default of "
           "`verify-fe`; gaps.md section 7 compares the two), thin section (height 0.03 L), generalized-alpha (spectral radius 0.9); the "
           "elements per link double and the step halves until two runs agree to 1e-3 rad. Model: the "
           "assumed-mode plant (2 clamped-mass modes per link), RK4 at the scenario's step.", ""]
    out += ["## ch2 (thesis section 2.5)", "",
            "| case | FE elements/link | max abs dtheta (rad) | max abs d ee (m) | max abs d v_ee x, y (m/s) | deviation index model / FE | peak deflection / L |",
            "|---|---|---|---|---|---|---|"]
    thesis = {"ch2_ex3": "thesis: 0.0054, 0.0308 rad; 6.3e-4 m; 0.0059, 0.0031 m/s; 0.406 / 0.383"}
    for name in ("ch2_ex3", "ch2_ex1"):
        sc = load_scenario(ROOT / "scenarios" / f"{name}.toml")
        print(f"  {name} ...", file=sys.stderr, flush=True)
        s = verify(sc, tempfile.mkdtemp(), fe_model_runner(sc, say=lambda m: None), max_elements=16, element="linear",
                   say=lambda m: print("   ", m, file=sys.stderr))
        out.append(f"| {name} | {s['fe_elements']} | {', '.join(f'{x:.4f}' for x in s['max_abs_dtheta'])} "
                   f"| {s['max_abs_dee']:.2e} | {', '.join(f'{x:.4f}' for x in s['max_abs_dvee_xy'])} "
                   f"| {s['deviation_index_model']:.3f} / {s['deviation_index_fe']:.3f} | {s['peak_deflection_ratio']:.3f} |")
        conv = ", ".join(f"{c['elements']} el: {c['max_change_theta']:.1e}" for c in s["convergence"][1:])
        out.append(f"|  | convergence (max change of theta vs the coarser run) | {conv} | | | | |")
        if name in thesis:
            out.append(f"|  | {thesis[name]} | | | | | |")
    out += ["", "The model and the FE agree on the deviation index of ch2 Ex3 to 0.2% (0.595 / 0.594), so the "
            "thesis's 0.406 / 0.383 (which differ from each other by 6%) measure something else; reports/ch2_ch3.md "
            "shows how strongly the index depends on the averaging window. The joint-angle and end-effector "
            "differences are of the thesis's order (below its values). ch2 Ex1's bang-bang torques switch "
            "instantly, which excites the high bending modes the FE resolves more and more finely: its joint "
            "angles still change by ~7e-3 rad between 8 and 16 elements, so that row is not converged to the "
            "1e-3 rad target (16 elements per link is the cap this report uses; `verify-fe` goes to 32).", ""]
    # Appendix 2.VI: FE eigenvalues against the analytic clamped-mass frequencies
    sc = load_scenario(ROOT / "scenarios" / "app2_6_frequencies.toml")
    out += ["## Appendix 2.VI: clamped-mass frequencies (Hz), analytic against FE", "",
            "| link | mode | analytic | FE 16 el | FE 32 el | rel. diff (32 el) |", "|---|---|---|---|---|---|"]
    for i, lk in enumerate(sc.arm.links):
        if not lk.modes:
            continue
        an = sc.arm.link_frequencies(i)[:5] / (2 * np.pi)
        f16 = cantilever_frequencies(lk, 16, an.size) / (2 * np.pi)
        f32 = cantilever_frequencies(lk, 32, an.size) / (2 * np.pi)
        for k in range(an.size):
            out.append(f"| {i + 1} | {k + 1} | {an[k]:.4f} | {f16[k]:.4f} | {f32[k]:.4f} | {f32[k] / an[k] - 1:+.1e} |")
    model_free = np.array(frequencies(sc.arm)["free_hz"])[:5]
    fe_free = free_frequencies(sc.arm, 32, 5) / (2 * np.pi)
    out += ["", "The same link on its freely rotating hub (Appendix 2.VI's case): the assumed-mode model with "
            f"{sc.arm.links[0].modes} clamped-mass modes against the FE (32 elements, pinned root with the hub inertia):", "",
            "| mode | model (Hz) | FE (Hz) | rel. diff |", "|---|---|---|---|"]
    for k in range(min(model_free.size, fe_free.size)):
        out.append(f"| {k + 1} | {model_free[k]:.4f} | {fe_free[k]:.4f} | {model_free[k] / fe_free[k] - 1:+.1e} |")
    out += ["", "The FE list holds every mode in order; a mode near 460 Hz there is axial (the 2 kg payload on the "
            "axially stiff beam), which the assumed-mode model does not have, so later rows pair bending modes "
            "with it and stop matching. Modes 1-3 agree to 0.3% or better."]
    # growing torques: ch2 Ex3's torque profile scaled
    sc = load_scenario(ROOT / "scenarios" / "ch2_ex3.toml")
    tau, br = open_loop_input(sc.input, sc.arm)
    t = np.arange(0, 0.5 + 1e-9, 4e-3)
    out += ["", "## Where the model departs: ch2 Ex3's torques scaled by k", "",
            "| k | peak deflection / L (FE) | max abs dtheta (rad) | max abs d ee (m) | d ee / peak deviation |",
            "|---|---|---|---|---|"]
    for k in (1, 2, 4, 8, 12):
        print(f"  torque x{k} ...", file=sys.stderr, flush=True)
        f = lambda s, k=k: k * tau(s)  # noqa: E731
        m = run_open_loop(NumericModel(sc.arm), f, 0.5, method="rk4", dt=4e-4, output_dt=4e-3, breakpoints=br)
        try:
            fe = simulate_fe(sc.arm, memo_torque(f, 4e-4, 0.5), 0.5, 4e-4, 8, t)
        except Exception as exc:  # noqa: BLE001
            out.append(f"| {k} | FE failed: {type(exc).__name__} | | | |")
            continue
        dth = np.abs(m.q[:, :2] - fe["theta"]).max()
        dee = np.linalg.norm(m.ee - fe["ee"], axis=1).max()
        peak = np.linalg.norm(m.ee - m.shadow, axis=1).max()
        L = np.array([lk.length for lk in sc.arm.links])
        out.append(f"| {k} | {(np.abs(fe['deflection']) / L).max():.3f} | {dth:.4f} | {dee:.2e} | {dee / peak:.3f} |")
    out += ["", "As the deflection grows past about a tenth of the link length the assumed-mode model (linear "
            "modal kinematics: no foreshortening of the tip along the link, no geometric stiffening) drifts from "
            "the geometrically exact FE: the end-effector difference grows faster than the deflection itself.", ""]
    write_report("fe.md", "\n".join(out), TOLERANCES)
    print("\n".join(out))


if __name__ == "__main__":
    main()
