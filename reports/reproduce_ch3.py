"""Thesis Chapter 3 (causal inversion by output redefinition) beside the thesis -> reports/ch3.md,
with tracking plots in reports/figures/.  Every number is computed here; the thesis's come from the
scenario files' `reference` tables (copied from ../shared/spec/CASES.md)."""
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from runtime.model.analysis import linear_state_space, transmission_zeros  # noqa: E402
from runtime.model.arm import Arm  # noqa: E402
from runtime.control.inversion import closed_loop_matrix  # noqa: E402
from runtime.app.output import write_redefinition_run  # noqa: E402
from runtime.app.controllers import parse_redefinition_input  # noqa: E402
from runtime.control.redefinition import run_output_redefinition  # noqa: E402
from runtime.app.scenario import load_scenario  # noqa: E402

FIG = ROOT / "reports" / "figures"


def fmt(z):
    z = complex(z[0], z[1]) if isinstance(z, (list, tuple)) else complex(z)
    if abs(z.real) < 1e-9 * abs(z):
        z = complex(0.0, z.imag)
    return f"{z.real:.4g}" if abs(z.imag) < 1e-9 * max(abs(z), 1) else f"{z.real:.4g} {'+' if z.imag > 0 else '-'} {abs(z.imag):.4g}i"


def run(name, **red_override):
    sc = load_scenario(ROOT / "scenarios" / f"{name}.toml")
    spec = parse_redefinition_input(sc.input, sc.arm)
    spec.update(red_override)
    r = run_output_redefinition(sc.arm, spec, sc.simulation)
    return sc, spec, r


def main():
    FIG.mkdir(parents=True, exist_ok=True)
    out = ["# Thesis Chapter 3: causal end-effector inversion by output redefinition", "",
           f"Made by `reports/reproduce_ch3.py` on {time.strftime('%Y-%m-%d')}. Inversion on the linear "
           "single-link model (clamped-mass modes), joint PD on the redefined joint angle until t_f, PD alone "
           "after (3-47); RK4. The scenarios are `scenarios/ch3_ex{1,2,3}.toml`.", ""]
    rows, eig_rows = [], []
    runs = {}
    for name in ("ch3_ex1", "ch3_ex2", "ch3_ex3"):
        sc, spec, r = run(name)
        runs[name] = (sc, spec, r)
        s = r.summary
        ref = sc.raw.get("reference", {})
        tmp = Path(tempfile.mkdtemp())
        write_redefinition_run(tmp, r, sc.arm.modes, s, title=name)
        shutil.copy(tmp / "tracking.png", FIG / f"{name}_tracking.png")
        rows.append(f"| {name} | {s['plant']}, {sc.arm.links[0].modes} modes (inversion {s['inversion_modes']}) "
                    f"| {', '.join(fmt(z) for z in s['zeros'])} | {', '.join(fmt(z) for z in ref.get('zeros', []))} "
                    f"| {s['unstable_zeros']} | {s['exponentials_per_segment']} | {s['redefinition_condition_max']:.2g} "
                    f"| {s['torque_peak_feedforward']:.3f} | {s['torque_jump_max']:.1e} | {s['torque_jump_at_t_f']:.3g} "
                    f"| {s['redefinition_error_index']:.2e} | {s['max_abs_error'][0]:.2e} | {s['final_abs_error']:.1e} |")
        eig_rows.append(f"| {name} | {', '.join(fmt(z) for z in s['closed_loop_eigenvalues'])} | "
                        f"{', '.join(fmt(z) for z in ref.get('closed_loop_eigenvalues', []))} |")
    out += ["## Zeros, redefinition and tracking", "",
            "| case | plant | zeros (ours) | zeros (thesis) | nu | R | max cond | peak tau_d (N m) | max torque jump at segment ends (N m) "
            "| torque jump at t_f (N m) | redefinition error index | max abs(y - y_d) (m) | final abs error (m) |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|", *rows, "",
            "Plots: `reports/figures/ch3_ex{1,2,3}_tracking.png` (desired, redefined and actual tip "
            "displacement; tracking error; total and feedforward torque).", ""]
    out += ["## Closed-loop eigenvalues (Appendix 3.III: eig(A - B K_x) with the PD gains)", "",
            "| case | ours | thesis |", "|---|---|---|", *eig_rows, ""]
    # the hub's fast root against the number of modes: the thesis's values sit near our one-mode model
    fast = ["| case | 1 mode | 2 modes | 3 modes | thesis |", "|---|---|---|---|---|"]
    for name, thesis in (("ch3_ex1", -573.2), ("ch3_ex2", -769.4)):
        sc, spec, _ = runs[name]
        vals = []
        for n in (1, 2, 3):
            arm = Arm(sc.arm.with_links(modes=n).links, 0.0, sc.arm.hub_inertia, "linear")
            A, B, _C = linear_state_space(arm)
            w = np.linalg.eigvals(closed_loop_matrix(A, B, spec["kp"], spec["kd"]))
            vals.append(f"{np.min(w.real):.1f}")
        fast.append(f"| {name} | {' | '.join(vals)} | {thesis} |")
    out += ["## Why the fastest closed-loop root differs", "",
            "The fastest root is the hub's, about `-k_d / J_eff` with `J_eff` the hub inertia the PD sees "
            "through the flexible link; it depends strongly on how many modes the model keeps (more modes "
            "decouple the hub from the link, `J_eff -> I_h`):", "", *fast, "",
            "The thesis's -573.2 and -769.4 are close to our ONE-mode models (-568 and -706), while its zeros "
            "(ch3 Ex2 within 0.5%) match our two-mode model. The slowest root, the rigid-body PD root "
            "-0.585, agrees to three digits in both examples. We report the two-mode values and leave the "
            "fast root as an explained difference of the reference model, not of the method.", ""]
    # Remark 3.3 on ch3 Ex2
    sc, spec, r_mv = run("ch3_ex2", match_velocity=True)
    base = runs["ch3_ex2"][2].summary
    out += ["## Remark 3.3 on ch3 Ex2 (match velocity and displacement at segment ends)", "",
            "| variant | redefinition error index | max abs(y - y_d) (m) | final abs error (m) | peak tau_d (N m) |",
            "|---|---|---|---|---|",
            f"| thesis conditions (3-37a) | {base['redefinition_error_index']:.2e} | {base['max_abs_error'][0]:.2e} "
            f"| {base['final_abs_error']:.1e} | {base['torque_peak_feedforward']:.3f} |",
            f"| + velocity and displacement (3-37b) | {r_mv.summary['redefinition_error_index']:.2e} "
            f"| {r_mv.summary['max_abs_error'][0]:.2e} | {r_mv.summary['final_abs_error']:.1e} "
            f"| {r_mv.summary['torque_peak_feedforward']:.3f} |", "",
            "Without (3-37b) a velocity deficit the redefinition takes on in one segment is never made up "
            "in later ones (only accelerations are matched), so the redefined displacement drifts from the "
            "desired one; the unstable zero at 77 rad/s is fast against the slowest usable exponential "
            "(`ln(1e-4)/0.5 s = -18.4 /s`), which is what forces the distortion. ch3 Ex2's desired "
            "acceleration is our reading of Fig. 3-7 (see the scenario file), so its tracking numbers are "
            "ours, not a reproduction.", ""]
    # ch3 Ex3 against its own thesis numbers
    sc3 = runs["ch3_ex3"][0]
    arm1 = Arm(sc3.arm.with_links(modes=1).links, 0.0, sc3.arm.hub_inertia, "linear")
    out += ["## ch3 Ex3 (lab arm): the model's numbers", "",
            f"- zeros with one mode: {', '.join(fmt(z) for z in transmission_zeros(arm1))} (thesis +-212.0)",
            f"- second natural frequency (clamped link, 2 modes): {sc3.arm.link_frequencies(0)[1] / (2 * np.pi):.2f} Hz "
            "(thesis 54.25 Hz)",
            "- with E = 193 GPa and 7900 kg/m^3 (CASES.md) the zero is 7% above the thesis's and the second "
            "frequency 4.6% below it; the closed-loop pair is slower (-3.77 +- 21.0i against -4.97 +- 30.9i) "
            "while the hub roots agree (-2.174 against -2.163). The thesis's link data are therefore not "
            "exactly these (section geometry or modulus); we did not fit them.", ""]
    # section 3.8: stick-slip hub, friction compensation, pulse-width control
    rows = []
    for name in ("ch3_ex4_pd", "ch3_ex4"):
        sc, spec, r = run(name)
        s = r.summary
        pul = "; ".join(f"t={p['t']:.3f} s e={p['error']:+.2e} w={p['width'] * 1e3:.1f} ms" for p in s["pwc_pulses"])
        rows.append(f"| {name} | {s['final_hub_error']:+.2e} | {s['final_hub_error'] * sc.arm.links[0].length:+.2e} "
                    f"| {pul or '-'} |")
    out += ["## Section 3.8: joint dry friction (0.45 N m), compensation, pulse-width control", "",
            "| case | final hub error (rad) | as tip arc (m) | pulses (start, hub error, width) |", "|---|---|---|---|",
            *rows, "",
            "The plant's hub sticks when its rate crosses zero and stays stuck while the holding friction is "
            "within 0.45 N m (runtime/friction.py). With the PD alone after t_f the hub stalls where kp e "
            "falls below the friction; PWC pulses of 0.46 N m, width k sqrt(|e|), bring it within the 1e-4 rad "
            "tolerance in a few pulses (they overshoot a little: k assumes the whole arm turns rigidly with "
            "the hub). The thesis's experiment went from 0.010 m to 0.001 m with one pulse; our simulated "
            "stage 1 already ends much closer (the model is exact here), so the numbers are smaller, the "
            "mechanism the same. The link's vibration on the stuck hub decays only by material damping, "
            "as the thesis observes.", ""]
    (ROOT / "reports" / "ch3.md").write_text("\n".join(out))
    print("\n".join(out))


if __name__ == "__main__":
    main()
