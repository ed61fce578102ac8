"""Thesis Chapter 3 (causal inversion by output redefinition) beside the thesis -> reports/ch3.md,
with tracking plots in reports/figures/.  Every number and every result-dependent sentence is
computed here; the thesis's numbers come from the scenario files' `reference` tables."""
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "reports"))

from _report import Tolerance, out_dir, write_report  # noqa: E402

from flexlink.runtime.model.analysis import canonical_order, linear_state_space, transmission_zeros  # noqa: E402
from flexlink.runtime.model.arm import Arm  # noqa: E402
from flexlink.runtime.control.inversion import closed_loop_matrix  # noqa: E402
from flexlink.runtime.scenario.controllers import parse_redefinition_input  # noqa: E402
from flexlink.runtime.scenario.run import run_scenario  # noqa: E402
from flexlink.runtime.scenario.parse import load_scenario  # noqa: E402

OUT = out_dir()
FIG = OUT / "figures"
# How the regenerated report is compared with the committed one (reports/_report.py); the quantities
# that need more than one unit in their last printed digit, and why.
_STICK = ("The dry-friction hub sticks at the first RK4 step where its rate changes sign and the pulse-width "
          "stage ends at such events, so a rounding difference can move an event by one step and the final "
          "position by the hub's travel over that step (the committed run and one on another CPU differed by 0.4%).")
TOLERANCES = [Tolerance(0.02, _STICK, column=c) for c in
              ("final hub error (rad)", "as tip arc (m)", "pulses (start, hub error, width)", "ours, with PWC")]
FAMILIES = ("slewing", "clamped-mass")


def fmt(z):
    z = complex(z[0], z[1]) if isinstance(z, (list, tuple)) else complex(z)
    if abs(z.real) < 1e-9 * abs(z):
        z = complex(0.0, z.imag)
    if abs(z.imag) < 1e-9 * max(abs(z), 1):
        return f"{z.real:.4g}"
    return f"{z.real:.4g} {'+' if z.imag > 0 else '-'} {abs(z.imag):.4g}i"


def cplx(pairs):
    return [complex(a, b) for a, b in pairs]


def worst_match(ours, ref):
    """Largest relative distance of a reference value to the nearest of ours."""
    ours = np.asarray(ours, complex)
    return max(np.min(np.abs(ours - r)) / abs(r) for r in ref)


def pct(x):
    return f"{100 * x:.2f}%"


def linear(arm, **changes):
    a = arm.with_links(**changes) if changes else arm
    return Arm(a.links, 0.0, a.hub_inertia, "linear")


def run(name, **red_override):
    """One run through the same API as ``flexlink simulate`` (``run_scenario``), with the study's
    overrides of the redefinition settings; returns the scenario, its settings and the run."""
    sc = load_scenario(ROOT / "scenarios" / f"{name}.toml")
    spec = parse_redefinition_input(sc.input, sc.arm)
    spec.update(red_override)
    r = run_scenario(sc, "auto", say=lambda m: None, spec_overrides=red_override)
    return sc, spec, r


JUMP_FLOOR = 1e-9


def jump(s):
    """The torque jump at the segment ends, against the rounding floor ``JUMP_FLOOR`` x peak torque (its
    computed value, 1e-13 ... 1e-11 N m, is rounding and differs between CPUs)."""
    rel = s["torque_jump_max"] / s["torque_peak_feedforward"]
    return f"< {JUMP_FLOOR:g} x peak" if rel < JUMP_FLOOR else f"{s['torque_jump_max']:.1e} N m"


def main():
    FIG.mkdir(parents=True, exist_ok=True)
    scs = {n: load_scenario(ROOT / "scenarios" / f"{n}.toml") for n in ("ch3_ex1", "ch3_ex2", "ch3_ex3")}
    fam = {n: sc.arm.links[0].mode_family for n, sc in scs.items()}
    out = ["# Thesis Chapter 3: causal end-effector inversion by output redefinition", "",
           "Made by `reports/reproduce_ch3.py`. Inversion on the linear "
           "single-link model, joint PD on the redefined joint angle until t_f, PD alone after (3-47); RK4. "
           "Scenarios: " + ", ".join(f"`scenarios/{n}.toml` ({fam[n]} modes)" for n in scs) + "; the "
           "clamped-mass variants `scenarios/ch3_ex1_clamped_mass.toml`, `ch3_ex2_clamped_mass.toml`.", "",
           "Mode families: `slewing` = eigenfunctions of the link pinned at its hub inertia with its tip body, "
           "written relative to the hub tangent (the thesis's shapes, its section 3.2); `clamped-mass` = "
           "eigenfunctions of the link clamped at the hub with its tip body.", ""]

    # ------------------------------------------------------------------ zeros and roots, both families
    ztab = ["| case | modes | zeros (ours) | zeros (thesis) | worst rel. diff |", "|---|---|---|---|---|"]
    etab = ["| case | modes | closed-loop eigenvalues (ours) | thesis | worst rel. diff |", "|---|---|---|---|---|"]
    worst = {}
    for name, sc in scs.items():
        ref = sc.raw["reference"]
        spec = parse_redefinition_input(sc.input, sc.arm)
        n_inv = spec["inversion_modes"]
        for f in FAMILIES:
            arm = linear(sc.arm, mode_family=f, modes=n_inv)
            z = transmission_zeros(arm)
            A, B, _ = linear_state_space(arm)
            w = np.linalg.eigvals(closed_loop_matrix(A, B, spec["kp"], spec["kd"]))
            w = w[canonical_order(w, descending=False)]
            wz, ww = worst_match(z, cplx(ref["zeros"])), worst_match(w, cplx(ref["closed_loop_eigenvalues"]))
            worst[name, f] = (wz, ww, z, w)
            label = f"{f}, {n_inv}" + (" (the scenario's)" if f == fam[name] else "")
            ztab.append(f"| {name} | {label} | {', '.join(fmt(v) for v in z)} | "
                        f"{', '.join(fmt(v) for v in ref['zeros'])} | {pct(wz)} |")
            etab.append(f"| {name} | {label} | {', '.join(fmt(v) for v in w)} | "
                        f"{', '.join(fmt(v) for v in ref['closed_loop_eigenvalues'])} | {pct(ww)} |")
    out += ["## Transmission zeros (tip arc displacement / hub torque), thesis Tables 3-1, 3-2 and section 3.7.3", "",
            *ztab, "",
            "## Closed-loop eigenvalues (Appendix 3.III: eig(A - B K_x) with the joint PD)", "", *etab, ""]
    s1, c1 = worst["ch3_ex1", "slewing"], worst["ch3_ex1", "clamped-mass"]
    s2, c2 = worst["ch3_ex2", "slewing"], worst["ch3_ex2", "clamped-mass"]
    fast = {k: float(np.min(v[3].real)) for k, v in worst.items()}
    th_fast = {n: min(z.real for z in cplx(scs[n].raw["reference"]["closed_loop_eigenvalues"])) for n in scs}
    # ch3 Ex2: is the slewing zeros' gap a common scale factor?
    ref2 = cplx(scs["ch3_ex2"].raw["reference"]["zeros"])
    ratios = np.array([abs(min(s2[2], key=lambda v: abs(v - r))) / abs(r) for r in ref2])
    lines = ["## What the table shows", ""]
    lines.append(f"- ch3 Ex1 on slewing modes: zeros within {pct(s1[0])} and every closed-loop eigenvalue within "
                 f"{pct(s1[1])} of Table 3-1 (fastest root {fast['ch3_ex1', 'slewing']:.2f} against "
                 f"{th_fast['ch3_ex1']}). " + ("Table 3-1 is therefore read right; " if max(s1[:2]) < 0.01 else "")
                 + f"on clamped-mass modes the zeros are {pct(c1[0])} off and the fastest root is "
                 f"{fast['ch3_ex1', 'clamped-mass']:.0f}, {fast['ch3_ex1', 'clamped-mass'] / th_fast['ch3_ex1']:.1f}x "
                 "the thesis's" + (": the difference was the mode family." if min(c1[:2]) > 10 * max(s1[:2]) else "."))
    text = (f"- ch3 Ex2 (Rayleigh damping) on slewing modes: fastest root {fast['ch3_ex2', 'slewing']:.1f} against "
            f"{th_fast['ch3_ex2']} ({pct(abs(fast['ch3_ex2', 'slewing'] / th_fast['ch3_ex2'] - 1))}); clamped-mass "
            f"gives {fast['ch3_ex2', 'clamped-mass']:.0f}. The four slewing zeros are the thesis's times "
            f"{ratios.min():.4f} ... {ratios.max():.4f}")
    if np.ptp(ratios) < 2e-3:
        text += (f", one common factor, {pct(abs(ratios.mean() - 1))} {'below' if ratios.mean() < 1 else 'above'}: "
                 "what a slightly different EI / rho ratio would give, not a mode-shape effect (we keep Table 3-2's "
                 "parameters as printed)")
    text += f"; the clamped-mass zeros are within {pct(c2[0])}"
    if abs(fast['ch3_ex2', 'clamped-mass'] / th_fast['ch3_ex2'] - 1) > 0.1:
        text += " but its fast root is not"
    lines.append(text + ".")
    s3 = worst["ch3_ex3", "slewing"]
    agree = abs(fast['ch3_ex3', 'slewing'] / fast['ch3_ex3', 'clamped-mass'] - 1) < 0.01
    lines.append(f"- ch3 Ex3 (lab arm, hub {scs['ch3_ex3'].arm.hub(0):g} kg m^2): the two families "
                 f"{'agree' if agree else 'differ'} (fastest roots {fast['ch3_ex3', 'slewing']:.2f} and "
                 f"{fast['ch3_ex3', 'clamped-mass']:.2f}); the zero is {pct(s3[0])} from the thesis's and the closed-loop "
                 f"eigenvalues up to {pct(s3[1])}"
                 + (", with either family, so the link data we derived from the thesis's text (section geometry, "
                    "modulus, density) are not exactly the thesis's; we did not fit them." if s3[0] > 0.02 and agree else "."))
    out += lines + [""]

    # ------------------------------------------------------------------ the scenarios' runs
    rows, runs = [], {}
    for name in scs:
        sc, spec, run_ = run(name)
        r = run_.detail
        runs[name] = (sc, spec, r)
        s = run_.summary
        tmp = Path(tempfile.mkdtemp())
        run_.write(tmp)
        shutil.copy(tmp / "tracking.png", FIG / f"{name}_tracking.png")
        rows.append(f"| {name} | {fam[name]} | {s['plant']}, {sc.arm.links[0].modes} modes (inversion {s['inversion_modes']}) "
                    f"| {s['unstable_zeros']} | {s['exponentials_per_segment']} | {s['redefinition_condition_max']:.2g} "
                    f"| {s['torque_peak_feedforward']:.3f} | {jump(s)} | {s['torque_jump_at_t_f']:.3g} "
                    f"| {s['redefinition_error_index']:.2e} | {s['max_abs_error'][0]:.2e} | {s['final_abs_error']:.1e} |")
    out += ["## Redefinition and tracking (the scenario files)", "",
            "| case | modes | plant | nu | R | max cond | peak tau_d (N m) | max torque jump at segment ends "
            "| torque jump at t_f (N m) | redefinition error index | max abs(y - y_d) (m) | final abs error (m) |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|", *rows, "",
            "The torque is continuous at the segment ends by construction (the coefficients match the "
            "acceleration and its derivatives there); its computed jump is rounding, shown against "
            f"{JUMP_FLOOR:g} of the peak feedforward torque. "
            "The thesis gives these runs only as figures, so there is no number to set beside them. "
            "Plots: `reports/figures/ch3_ex{1,2,3}_tracking.png` (desired, redefined and actual tip displacement; "
            "tracking error; total and feedforward torque).", ""]

    # ------------------------------------------------------------------ Remark 3.3 on ch3 Ex2
    sc, spec, r_mv = run("ch3_ex2", match_velocity=True)
    base = runs["ch3_ex2"][2].summary
    unstable = [complex(a, b) for a, b in base["zeros"] if a >= 0]
    seg = spec["path"].duration / spec["segments"]
    slowest = np.log(spec["c_fast"]) / seg
    out += ["## Remark 3.3 on ch3 Ex2 (match velocity and displacement at segment ends)", "",
            "| variant | redefinition error index | max abs(y - y_d) (m) | final abs error (m) | peak tau_d (N m) |",
            "|---|---|---|---|---|",
            f"| thesis conditions (3-37a) | {base['redefinition_error_index']:.2e} | {base['max_abs_error'][0]:.2e} "
            f"| {base['final_abs_error']:.1e} | {base['torque_peak_feedforward']:.3f} |",
            f"| + velocity and displacement (3-37b) | {r_mv.summary['redefinition_error_index']:.2e} "
            f"| {r_mv.summary['max_abs_error'][0]:.2e} | {r_mv.summary['final_abs_error']:.1e} "
            f"| {r_mv.summary['torque_peak_feedforward']:.3f} |", ""]
    if r_mv.summary["redefinition_error_index"] < base["redefinition_error_index"]:
        out += ["Without (3-37b) a velocity deficit the redefinition takes on in one segment is never made up in "
                "later ones (only accelerations are matched), so the redefined displacement drifts from the desired "
                f"one; the unstable zero at {max(abs(u) for u in unstable):.1f} rad/s is fast against the exponentials "
                f"the segments allow (`ln(C_fast) / T_seg` = {slowest:.1f} /s for T_seg = {seg:g} s), which is what "
                "forces the distortion. ch3 Ex2's desired acceleration is our reading of Fig. 3-7 (see the scenario "
                "file), so its tracking numbers are ours, not a reproduction.", ""]

    # ------------------------------------------------------------------ ch3 Ex3 details
    sc3 = scs["ch3_ex3"]
    ref3 = sc3.raw["reference"]
    f2 = sc3.arm.link_frequencies(0)[1] / (2 * np.pi)
    out += ["## ch3 Ex3 (lab arm): the model's numbers", "",
            f"- zeros with the inversion's one mode ({fam['ch3_ex3']}): "
            f"{', '.join(fmt(z) for z in worst['ch3_ex3', 'slewing'][2])} (thesis "
            f"{', '.join(fmt(z) for z in ref3['zeros'])})",
            f"- second natural frequency of the two-mode link ({fam['ch3_ex3']} problem): {f2:.2f} Hz "
            f"(thesis {ref3['second_mode_hz']} Hz, {pct(f2 / ref3['second_mode_hz'] - 1)})", ""]

    # ------------------------------------------------------------------ section 3.8
    rows = []
    res38 = {}
    for name in ("ch3_ex4_pd", "ch3_ex4"):
        sc, spec, r = run(name)
        s = r.summary
        res38[name] = (sc, spec, s)
        pul = "; ".join(f"t={p['t']:.3f} s e={p['error']:+.2e} w={p['width'] * 1e3:.1f} ms" for p in s["pwc_pulses"])
        rows.append(f"| {name} | {sc.arm.links[0].mode_family} | {s['final_hub_error']:+.2e} "
                    f"| {s['final_hub_error'] * sc.arm.links[0].length:+.2e} | {pul or '-'} |")
    sc4, spec4, s4 = res38["ch3_ex4"]
    _, _, s4pd = res38["ch3_ex4_pd"]
    fr, ref4 = spec4["friction"], sc4.raw["reference"]
    L4 = sc4.arm.links[0].length
    out += [f"## Section 3.8: joint dry friction ({fr.dry_friction:g} N m), compensation, pulse-width control", "",
            "| case | modes | final hub error (rad) | as tip arc (m) | pulses (start, hub error, width) |",
            "|---|---|---|---|---|", *rows, "",
            "| | thesis (experiment) | ours, PD alone | ours, with PWC |", "|---|---|---|---|",
            f"| steady tip error (m) | {ref4['steady_error_pd_m']} -> {ref4['steady_error_pwc_m']} "
            f"| {abs(s4pd['final_hub_error']) * L4:.2e} | {abs(s4['final_hub_error']) * L4:.2e} |",
            f"| pulses | {ref4['pulses']} | - | {len(s4['pwc_pulses'])} |", "",
            f"The plant's hub sticks when its rate crosses zero and stays stuck while the holding friction is within "
            f"{fr.dry_friction:g} N m (runtime/control/friction.py). With the PD alone after t_f the hub stalls where kp e falls "
            f"below the friction; pulses of {fr.pwc_torque:g} N m, width k sqrt(|e|), "
            + (f"bring it within the {fr.pwc_tolerance:g} rad tolerance. " if abs(s4["final_hub_error"]) <= fr.pwc_tolerance
               else f"leave it at {abs(s4['final_hub_error']):.2e} rad, above the {fr.pwc_tolerance:g} rad tolerance. ")
            + ("Our simulated stage 1 already ends closer than the experiment (the model is exact here), so the "
               "numbers are smaller, the mechanism the same."
               if abs(s4pd["final_hub_error"]) * L4 < ref4["steady_error_pd_m"] else "")]
    write_report("ch3.md", "\n".join(out), TOLERANCES)
    print("\n".join(out))


if __name__ == "__main__":
    main()
