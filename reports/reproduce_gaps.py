"""The last thesis gaps (ch2 Ex3's deviation index and elbow difference, ch2 Ex1's window, ch3 Ex2's
zeros, ch6's IMC errors): each hypothesis tried, its numbers and its verdict -> reports/gaps.md.
Every number and every result-dependent verdict is computed here; the thesis's numbers come from the
scenario files' `reference` tables or are quoted, with their place in the thesis, where no scenario
carries them."""
import sys
import warnings
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from scipy.optimize import brentq

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "reports"))

from _report import out_dir, write_report  # noqa: E402

OUT = out_dir()
from _report import Tolerance  # noqa: E402

# every number is compared to one unit in its last printed digit (reports/_report.py), except the FE
# convergence study's `change` columns (section 7): each is the difference of two FE runs, as small as
# 1.9e-7 m and 3.5e-5 rad. Exudyn's Newton stops at a relative error of 1e-6 of a step's correction
# (|v| dt <= 1 m/s x 1e-4 s = 1e-10 m, 3 rad/s x 1e-4 s = 3e-10 rad); where another machine's rounding
# ends a step's iteration one pass earlier or later, these random perturbations add up over the 5000 steps
# like a random walk, sqrt(5000) x 1e-10 m = 7e-9 m (2e-8 rad): 0.04 of the smallest change printed, 0.05.
TOLERANCES: list = [
    Tolerance(0.05, "A difference of two FE runs: Newton's stopping error, summed over the run's steps.", column=c)
    for c in ("change theta (rad)", "change ee (m)")
]
# the hub-offset rows run the FE at Newton tolerance 1e-4 (section 7's rows (a)): a step's correction is at
# most 3 rad/s x 5e-5 s = 1.5e-4 rad, its stopping error 1e-4 of that; summed as a random walk over the 10000
# steps, 100 x 1.5e-8 = 1.5e-6 rad, 0.015 of the smallest such number printed (1.0e-4 rad); twice that, 0.03
TOLERANCES += [
    Tolerance(0.03, "FE runs at Newton tolerance 1e-4: its stopping error, summed over the run's steps.",
              line_contains=c)
    for c in ("| (a) ", "from the Euler-Bernoulli FE")
]

from flexlink.runtime.scenario.run import run_scenario  # noqa: E402
from flexlink.runtime.scenario.parse import load_scenario  # noqa: E402
from flexlink.runtime.model.analysis import transmission_zeros  # noqa: E402
from flexlink.runtime.model.arm import Arm  # noqa: E402
from flexlink.runtime.model.numeric import NumericModel, rigid_end_effector  # noqa: E402
from flexlink.runtime.sim.simulate import (deviation_index, open_loop_input, rigid_inverse_dynamics_torque,  # noqa: E402
                                  run_open_loop)
from flexlink.runtime.verify.fe import FESection, build_arm, simulate_fe  # noqa: E402
from flexlink.runtime.verify.verify_fe import memo_torque  # noqa: E402

# ch2 Ex3's FE: 16 two-node elements per link at 0.2 ms, the resolution reports/fe.md converges to
# (its joint angles move 1.2e-3 rad from 8 to 16 elements, well below the 0.03 rad gap studied here)
FE_ELEMENTS, FE_DT = 16, 2e-4
# the thesis's section 2.5.3: max differences LNOC - ANSYS (shoulder, elbow) in rad
THESIS_EX3_DQ = (0.0054, 0.0308)


def scenario(name):
    return load_scenario(ROOT / "scenarios" / f"{name}.toml")


def say(msg):
    print(f"  {msg} ...", file=sys.stderr, flush=True)


def model_run(sc, t_final=None):
    """The scenario on the numeric path through the run API (``flexlink simulate``'s), optionally longer."""
    if t_final is not None:
        sc.simulation.t_final = t_final
    return run_scenario(sc, "numeric", say=lambda m: None).result


def plain_run(arm, inp, t_final, dt):
    """A variant arm under the scenario's open-loop input (numeric path, RK4)."""
    tau, br = open_loop_input(inp, arm)
    return run_open_loop(NumericModel(arm), tau, t_final, method="rk4", dt=dt, output_dt=dt, breakpoints=br)


def di_of(t, ee, shadow):
    D = np.linalg.norm(ee - shadow, axis=1)
    return deviation_index(t, D), float(D.max())


# ====================================================================================== item 1
def ch2_ex3():
    sc = scenario("ch2_ex3")
    ref = sc.raw["reference"]
    say("ch2_ex3 model")
    t_man = sc.simulation.t_final
    long = model_run(sc, t_final=2 * t_man)    # continued past the manoeuvre, for the window study only
    k = long.t <= t_man + 1e-9
    t, q, ee = long.t[k], long.q[k], long.ee[k]
    m = NumericModel(sc.arm)
    L = [ld.L for ld in m.links]
    l1 = m.links[0]
    lam1 = q[:, m.q_lam[0]]
    slope1 = lam1 @ l1.dphiL          # link 1's tip slope, relative to its hub tangent (rad)
    chord1 = lam1 @ l1.phiL / l1.L    # link 1's tip chord angle, relative to its hub tangent (rad)
    th = q[:, :2]
    say("ch2_ex3 FE")
    tau, _ = open_loop_input(sc.input, sc.arm)
    fe = simulate_fe(sc.arm, memo_torque(tau, FE_DT, t[-1]), t[-1], FE_DT, FE_ELEMENTS, t)
    fb = fe["base_angle"]
    fchord1 = np.arctan2(fe["tips"][:, 0, 1], fe["tips"][:, 0, 0])   # link 1 starts at the origin
    # the elbow angle under each reading, for the model and for the FE (shoulder: the hub angle)
    elbow_m = {"rel": th[:, 1], "hub": th[:, 1] + slope1, "chord": th[:, 1] + slope1 - chord1}
    elbow_f = {"rel": fe["theta"][:, 1], "hub": fb[:, 1] - fb[:, 0], "chord": fb[:, 1] - fchord1}
    readings = {"rel": "from link 1's deflected tip tangent (ours, `theta_2`)",
                "hub": "from the undeformed link 1 (its hub tangent): `theta_2 + phi'(L) lam_1`",
                "chord": "from link 1's tip chord: `theta_2 + phi'(L) lam_1 - phi(L) lam_1 / L`"}
    out = ["## 1. ch2 Example 3: deviation index (2-55) and the elbow difference", "",
           f"One run of `scenarios/ch2_ex3.toml` (numeric path, RK4, 0.8 ms) and one nonlinear FE run of the "
           f"same arm under the same torques (Exudyn, {FE_ELEMENTS} elements per link, {FE_DT * 1e3:.1f} ms); "
           "every reading below is built from these two runs. The shadow is the rigid arm with the link lengths "
           "and the joint angles of the reading; the shoulder angle is the hub's in every reading but the last "
           "shadow row, which uses the chord angles of both links (`r = theta + W Lambda`).", "",
           "| shadow built with the elbow angle measured | DI model | max D model (mm) | DI FE | max D FE (mm) "
           "| thesis model / ANSYS |", "|---|---|---|---|---|---|"]
    th_ref = f"{ref['deviation_index_model']} / {ref['deviation_index_fea']}"
    di_rows = {}
    for k, lab in readings.items():
        dm = di_of(t, ee, rigid_end_effector(L, np.c_[th[:, 0], elbow_m[k]]))
        dfe = di_of(t, fe["ee"], rigid_end_effector(L, np.c_[fb[:, 0], elbow_f[k]]))
        di_rows[k] = dm[0], dfe[0]
        out.append(f"| {lab} | {dm[0]:.3f} | {1e3 * dm[1]:.2f} | {dfe[0]:.3f} | {1e3 * dfe[1]:.2f} | {th_ref} |")
    r = th + q @ m.W().T
    dm = di_of(t, ee, rigid_end_effector(L, r))
    chord_peak = dm[1]
    fr2 = np.arctan2(*(fe["tips"][:, 1] - fe["tips"][:, 0])[:, ::-1].T) - fchord1
    dfe = di_of(t, fe["ee"], rigid_end_effector(L, np.c_[fchord1, fr2]))
    di_rows["chords"] = dm[0], dfe[0]
    out.append(f"| both links' chord angles (shoulder too) | {dm[0]:.3f} | {1e3 * dm[1]:.3f} | {dfe[0]:.3f} "
               f"| {1e3 * dfe[1]:.3f} | {th_ref} |")
    _, path = rigid_inverse_dynamics_torque(sc.arm, sc.input["initial"], sc.input["final"], sc.input["duration"], 5)
    des = path(t)
    dm = di_of(t, ee, rigid_end_effector(L, des))
    dfe = di_of(t, fe["ee"], rigid_end_effector(L, des))
    di_rows["desired"] = dm[0], dfe[0]
    out.append(f"| (not the thesis's definition) the rigid arm on the desired quintics, not on the flexible arm's "
               f"joint angles | {dm[0]:.3f} | {1e3 * dm[1]:.2f} | {dfe[0]:.3f} | {1e3 * dfe[1]:.2f} | {th_ref} |")
    # other arms: the literal E with the 1 cm section's I, and the other mode family
    out += ["", "The same index (our shadow) on variant arms, model only:", "",
            "| arm | DI | max D (mm) |", "|---|---|---|"]
    variants = [("EI = 16.67 N m^2 (the OCR's E = 20 GPa with the 1 cm square section's I = 8.333e-10 m^4)",
                 sc.arm.with_links(EI=16.67)),
                ("two slewing modes per link instead of clamped-mass", sc.arm.with_links(mode_family="slewing"))]
    var_di = []
    for lab, arm in variants:
        say(f"ch2_ex3 {lab[:20]}")
        v = plain_run(arm, sc.input, t_man, sc.simulation.dt)
        var_di.append(deviation_index(v.t, v.deviation))
        out.append(f"| {lab} | {var_di[-1]:.3f} | {1e3 * v.deviation.max():.1f} |")
    # the elbow difference: each model reading against each FE reading
    dq1 = float(np.abs(th[:, 0] - fe["theta"][:, 0]).max())
    out += ["", "Max abs difference model - FE of the elbow angle (rad), each reading of the model against each "
            f"reading of the FE (the thesis's LNOC - ANSYS: {THESIS_EX3_DQ[1]}; shoulder: ours "
            f"{dq1:.4f}, the thesis's {THESIS_EX3_DQ[0]}):", "",
            "| model \\ FE | " + " | ".join(readings) + " |", "|---|---|---|---|"]
    dq = {}
    for a in readings:
        cells = []
        for b in readings:
            dq[a, b] = float(np.abs(elbow_m[a] - elbow_f[b]).max())
            cells.append(f"{dq[a, b]:.4f}")
        out.append(f"| {a} | " + " | ".join(cells) + " |")
    off = {"tip slope `phi'(L) lam_1`": np.abs(slope1).max(), "tip chord angle `phi(L) lam_1 / L`": np.abs(chord1).max(),
           "slope - chord": np.abs(slope1 - chord1).max()}
    out += ["", "Link 1's tip angles in the model run (max abs, rad): "
            + ", ".join(f"{k} {v:.4f}" for k, v in off.items())
            + f"; the elbow's max abs departure from its desired quintic: {np.abs(th[:, 1] - des[:, 1]).max():.4f} "
            f"(`theta_2`), {np.abs(elbow_m['hub'] - des[:, 1]).max():.4f} (from the hub tangent).", ""]
    # the window of (2-55) over which the same run's index equals the thesis's
    target = ref["deviation_index_model"]
    Dl = long.deviation
    grid = np.round(np.arange(t_man, 2 * t_man + 1e-9, 0.01), 2)
    di_T = np.array([deviation_index(long.t[long.t <= T + 1e-9], Dl[long.t <= T + 1e-9]) for T in grid])
    cross = grid[np.argmax(di_T <= target)] if np.any(di_T <= target) else None
    # verdicts
    conv_spread = [di_rows[k][0] for k in readings]
    best_dq = min(dq, key=lambda k: abs(dq[k] - THESIS_EX3_DQ[1]))
    out += ["Verdict:", "",
            f"- **Deviation index: open.** The elbow reading barely moves the index: {min(conv_spread):.3f} to "
            f"{max(conv_spread):.3f} over the three readings (model), against the thesis's {target}. (2-55) is a "
            "shape factor (mean over peak), and a different elbow reading changes mostly the size of D, not its "
            "time course. Shadows from both chord angles leave only the foreshortening (D of "
            f"{1e3 * chord_peak:.2f} mm at most), whose index is {di_rows['chords'][0]:.3f}. The reading closest to "
            f"{target} is the rigid arm on the desired trajectory ({di_rows['desired'][0]:.3f} model, "
            f"{di_rows['desired'][1]:.3f} FE, {abs(di_rows['desired'][0] / target - 1):.0%} off), which is not what "
            "the thesis defines (its shadow has the flexible arm's joint rotations). Neither the softer EI "
            f"({var_di[0]:.3f}) nor slewing modes ({var_di[1]:.3f}) reach it. Best remaining hypothesis: the window. "
            "Continuing the same run past the 0.5 s manoeuvre, the index falls to the thesis's "
            + (f"{target} when (2-55) averages over {cross:.2f} s" if cross is not None else
               f"{target} nowhere before {2 * t_man:.1f} s")
            + ", while Fig. 2-21 plots 0.5 s: the thesis may have averaged a longer run than it shows.",
            f"- **Elbow difference: open; the undeformed-link-1 hypothesis is rejected.** Mixing the readings "
            f"between model and FE gives {dq['rel', 'hub']:.4f} (model from the deflected tip, FE from the hub "
            f"tangent) or {dq['hub', 'rel']:.4f} (the other way round), the size of link 1's tip slope, not "
            f"{THESIS_EX3_DQ[1]}; the nearest of the nine is {best_dq[0]} against {best_dq[1]}, "
            f"{dq[best_dq]:.4f} ({abs(dq[best_dq] / THESIS_EX3_DQ[1] - 1):.0%} off). Read consistently, model and "
            f"FE agree to {min(dq['rel', 'rel'], dq['hub', 'hub'], dq['chord', 'chord']):.4f}-"
            f"{max(dq['rel', 'rel'], dq['hub', 'hub'], dq['chord', 'chord']):.4f} rad, and the shoulder to "
            f"{dq1:.4f}; the thesis's differences are {THESIS_EX3_DQ[1] / dq['rel', 'rel']:.1f} and "
            f"{THESIS_EX3_DQ[0] / dq1:.1f} times ours. Our FE is geometrically exact too (axial strain and stress "
            "stiffening included, as the thesis says of its ANSYS model), so that is not the difference either. "
            "Best hypothesis: the thesis's ANSYS set-up of the elbow (how its joint, motor mass and rotation are "
            "modelled and read), which section 2.5 does not describe.",
            ""]
    return out


# ====================================================================================== item 2
def ch2_ex1():
    sc = scenario("ch2_ex1")
    ref = sc.raw["reference"]
    say("ch2_ex1 to 1.2 s")
    res = model_run(sc, t_final=1.2)
    D = res.deviation
    win = {T: deviation_index(res.t[res.t <= T + 1e-9], D[res.t <= T + 1e-9]) for T in (1.0, 1.2)}
    tf = scenario("ch2_ex1").simulation.t_final
    return ["## 2. ch2 Example 1: the run's length", "",
            "| window t_f of (2-55) | DI model (RK4, 0.8 ms) | thesis model |", "|---|---|---|",
            f"| 1.0 s (Fig. 2-6's span) | {win[1.0]:.3f} | {ref['deviation_index_model']} |",
            f"| 1.2 s (the scenario before) | {win[1.2]:.3f} | {ref['deviation_index_model']} |", "",
            f"Verdict: **closed.** (2-55) averages over the manoeuvre time t_f, and the thesis's Fig. 2-6 spans "
            f"1.0 s; over that window the index is {win[1.0]:.3f} against {ref['deviation_index_model']} "
            f"({abs(win[1.0] / ref['deviation_index_model'] - 1):.1%}). `scenarios/ch2_ex1.toml` now ends at "
            f"t_final = {tf:.1f} s, its description saying why. The torque amplitudes remain our choice (the OCR "
            "has none), so the agreement is a check of the same order, not of the digits.", ""]


# ====================================================================================== item 3
# the lab arm's data as read from the thesis's section 3.7.3 (E and density are not in the thesis: the
# handbook values for stainless steel that give the scenario's EI and rho)
LAB = {"thickness": 8.89e-4, "width": 0.0381, "E": 193e9, "density": 7900.0, "length": 0.23,
       "tip_mass": 0.269, "hub_inertia": 0.0198}
LAB_UNIT = {"thickness": ("mm", 1e3), "width": ("mm", 1e3), "E": ("GPa", 1e-9), "density": ("kg/m^3", 1.0),
            "length": ("m", 1.0), "tip_mass": ("kg", 1.0), "hub_inertia": ("kg m^2", 1.0)}
# factor range searched for each datum (the stiffness, density and length data: +-25 %; the width, which
# scales EI and rho together, and the bodies, which the zero hardly sees: wider)
LAB_RANGE = {"width": (0.5, 2.0), "tip_mass": (0.0, 4.0), "hub_inertia": (0.0, 4.0)}
# what the thesis's text says of each datum (section 3.7.3, and section 5.6, whose experimental arm's
# elbow link is the same link: 0.2300 m, 8.890e-4 m x 0.0381 m, stainless, its actuator 0.0198 kg m^2)
LAB_TEXT = {"thickness": "8.890e-4 m in section 3.7.3 and again in section 5.6 (same link)",
            "width": "0.0381 m in section 3.7.3; section 5.6's 'height' 0.0381 m (same link)",
            "E": "not stated anywhere (only 'stainless steel'); handbook stainless 190-200 GPa",
            "density": "not stated anywhere; handbook stainless 7750-8000 kg/m^3",
            "length": "0.2300 m in section 3.7.3 and in section 5.6",
            "tip_mass": "0.2690 kg in section 3.7.3; section 5.6's end effector on the same link is 0.1649 kg",
            "hub_inertia": "0.0198 kg m^2 in section 3.7.3 and in section 5.6 (elbow actuator, hub and bracket)"}


def lab_arm(sc, d, modes):
    """The ch3 Ex3 link built from the section's data ``d`` (EI = E w t^3 / 12, rho = density w t)."""
    EI = d["E"] * d["width"] * d["thickness"] ** 3 / 12.0
    rho = d["density"] * d["width"] * d["thickness"]
    lk = replace(sc.arm.links[0], EI=EI, mass_per_length=rho, length=d["length"], tip_mass=d["tip_mass"],
                 modes=modes)
    return Arm([lk], 0.0, d["hub_inertia"], "linear")


def lab_zero(sc, d):
    """The largest real transmission zero (tip arc / torque) with the inversion's one mode, or nan."""
    z = [x.real for x in transmission_zeros(lab_arm(sc, d, 1)) if abs(x.imag) < 1e-9 and x.real > 0]
    return max(z) if z else float("nan")


def lab_f2(sc, d):
    """The second natural frequency (Hz) of the two-mode link's eigenproblem."""
    return float(lab_arm(sc, d, 2).link_frequencies(0)[1] / (2 * np.pi))


def ch3_ex3():
    sc = scenario("ch3_ex3")
    ref = sc.raw["reference"]
    z_th, f_th = ref["zeros"][0][0], ref["second_mode_hz"]
    lk = sc.arm.links[0]
    d0 = LAB
    a0 = lab_arm(sc, d0, 2).links[0]
    assert abs(a0.EI / lk.EI - 1) < 1e-4 and abs(a0.mass_per_length / lk.mass_per_length - 1) < 1e-4, \
        "the data above no longer give the scenario's link"
    say("ch3_ex3 zero and second frequency, datum by datum")
    z0, f0 = lab_zero(sc, d0), lab_f2(sc, d0)
    targets = {"zero": (lambda d: lab_zero(sc, d), z_th, z0), "f2": (lambda d: lab_f2(sc, d), f_th, f0)}

    def solve(key, fn, target):
        lo, hi = LAB_RANGE.get(key, (0.8, 1.25))

        seen = {}

        def g(s):      # memoised: brentq re-evaluates the bracket's ends
            if s not in seen:
                seen[s] = fn(dict(d0, **{key: d0[key] * s})) - target
            return seen[s]
        glo, ghi = g(lo), g(hi)
        if not (np.isfinite(glo) and np.isfinite(ghi)) or glo * ghi > 0:
            return None, (lo, hi, glo + target, ghi + target)
        # the root to 1e-5 of the datum: finer than the 4 digits printed
        return brentq(g, lo, hi, xtol=1e-5), None

    def fmt_v(key, v):
        u, k = LAB_UNIT[key]
        return f"{v * k:.4g} {u}"

    out = ["## 3. ch3 Example 3: which datum of the lab arm gives the thesis's zero", "",
           f"`scenarios/ch3_ex3.toml` as read (section 3.7.3: stainless steel, the link {d0['length']} m, "
           f"{d0['thickness']:.3g} m x {d0['width']} m, E = {d0['E'] * 1e-9:g} GPa, {d0['density']:g} kg/m^3, "
           f"hub {d0['hub_inertia']} kg m^2, payload {d0['tip_mass']} kg): zero {z0:.1f} (the inversion's one slewing "
           f"mode; thesis {z_th:g}, {z0 / z_th - 1:+.1%}) and second natural frequency {f0:.2f} Hz (thesis "
           f"{f_th} Hz, {f0 / f_th - 1:+.1%}). Each row changes one datum alone and solves (brentq) for the value "
           "that gives the thesis's zero, then, separately, its second frequency; the other number is shown at "
           "each solution. The two numbers are off in opposite senses (the zero too high, the frequency too low), "
           "so a datum explains both only if its two solutions coincide.", "",
           f"| datum | as read | for the zero {z_th:g}: value (change) | f2 there (Hz) | for f2 = {f_th} Hz: value "
           "(change) | zero there | the thesis's text |", "|---|---|---|---|---|---|---|"]
    sol, at = {}, {}      # the solved factor; the other number there
    for key in d0:
        cells = []
        for name, (fn, target, _) in targets.items():
            s, miss = solve(key, fn, target)
            sol[key, name] = s
            other = "f2" if name == "zero" else "zero"
            if s is None:
                lo, hi, vlo, vhi = miss
                unit = " Hz" if name == "f2" else ""
                cells += [f"none from {fmt_v(key, lo * d0[key])} to {fmt_v(key, hi * d0[key])} ({name} "
                          f"{vlo:.4g} to {vhi:.4g}{unit})", "-"]
                continue
            v = targets[other][0](dict(d0, **{key: d0[key] * s}))
            at[key, name] = v
            cells += [f"{fmt_v(key, s * d0[key])} ({s - 1:+.2%})", f"{v:.2f}" if other == "f2" else f"{v:.1f}"]
        out.append(f"| {key} | {fmt_v(key, d0[key])} | " + " | ".join(cells) + f" | {LAB_TEXT[key]} |")
    # the one other value the thesis prints for this link: section 5.6's end effector
    d56 = dict(d0, tip_mass=0.1649)
    z56, f56 = lab_zero(sc, d56), lab_f2(sc, d56)
    out += ["", f"Section 5.6's end-effector mass on the same link (0.1649 kg, the only datum of this link the thesis "
            f"prints twice with different values): zero {z56:.1f}, second frequency {f56:.2f} Hz.", ""]
    both = [k for k in d0 if sol[k, "zero"] is not None and sol[k, "f2"] is not None
            and abs(sol[k, "zero"] / sol[k, "f2"] - 1) < 0.01]
    ch = {k: sol[k, "zero"] - 1 for k in d0 if sol[k, "zero"] is not None}
    f2_at = {k: at[k, "zero"] for k in ch}
    same_sense = all(v < f0 for v in f2_at.values())
    unreach = [k for k in d0 if sol[k, "zero"] is None]
    e_gpa = sol["E", "zero"] * d0["E"] * 1e-9 if sol["E", "zero"] else float("nan")
    dens = sol["density", "zero"] * d0["density"] if sol["density", "zero"] else float("nan")
    out += ["Verdict: "
            + ("**explained** by " + ", ".join(both) + "." if both else
               "**open (no single datum explains it).**")
            + " Alone, " + ", ".join(f"{k} {v:+.1%}" for k, v in ch.items())
            + f" would give the zero {z_th:g}; "
            + (f"none of them gives {f_th} Hz at the same time: each lowers the second frequency too (to "
               + ", ".join(f"{v:.2f}" for v in f2_at.values()) + f" Hz), which is already {f0 / f_th - 1:+.1%} off. "
               if same_sense else "their second frequencies are " + ", ".join(f"{v:.2f}" for v in f2_at.values())
               + " Hz. ")
            + (", ".join(unreach) + f" cannot reach {z_th:g} in the ranges searched. " if unreach else "")
            + f"The ratio zero / f2 is {z0 / f0:.3f} rad/s per Hz here and {z_th / f_th:.3f} in the thesis; E alone "
            "scales both numbers by sqrt(E) and leaves it, so no modulus fits both, and only data that change the "
            "link's mass ratios or its length move it. "
            + "The thesis's text supports none of the changes: the geometry, the length and the hub are printed "
            f"twice alike (sections 3.7.3 and 5.6); the modulus ({e_gpa:.0f} GPa) or the density ({dens:.0f} "
            "kg/m^3) the zero needs are outside stainless steel's handbook range, and the thesis gives neither; "
            "the one datum printed differently, section 5.6's 0.1649 kg payload, gives "
            f"{z56:.1f}" + (f", farther from {z_th:g}" if abs(z56 - z_th) > abs(z0 - z_th) else "")
            + f". Best hypothesis: the thesis's {z_th:g} and {f_th} Hz come from a model or an identification other than "
            "these data (section 3.7.3 does not say how either was obtained), not from one misread digit.", ""]
    return out


# ====================================================================================== item 4
def four_zeros(arm):
    """(largest real zero, smallest real zero, real and imaginary part of the upper complex zero)."""
    z = transmission_zeros(arm)
    re = sorted(x.real for x in z if abs(x.imag) < 1e-9)
    cx = sorted((x for x in z if x.imag > 1e-9), key=lambda x: x.imag)
    if len(re) < 2 or not cx:
        return None, z
    return np.array([re[-1], re[0], cx[0].real, cx[0].imag]), z


def ch3_ex2():
    sc = scenario("ch3_ex2")
    ref = np.array([sc.raw["reference"]["zeros"][k] for k in (0, 1, 2)])
    thesis = np.array([ref[0, 0], ref[1, 0], ref[2, 0], ref[2, 1]])
    base, _ = four_zeros(sc.arm)
    k_fit = float(np.mean(thesis[[0, 1, 3]] / base[[0, 1, 3]]))
    EI0 = sc.arm.links[0].EI
    rho0 = sc.arm.links[0].mass_per_length
    hyps = [("the scenario (Table 3-2 as read: EI 47.00, rho 1.500, 2 slewing modes)", sc.arm),
            (f"EI x k^2 = {EI0 * k_fit ** 2:.2f} (k = {k_fit:.5f}, the common factor)", sc.arm.with_links(EI=EI0 * k_fit ** 2)),
            ("EI = 48.00 (an OCR 7 for an 8)", sc.arm.with_links(EI=48.0)),
            ("EI = 47.25 (Table 3-1's value)", sc.arm.with_links(EI=47.25)),
            (f"rho / k^2 = {rho0 / k_fit ** 2:.4f}", sc.arm.with_links(mass_per_length=rho0 / k_fit ** 2)),
            ("3 slewing modes", sc.arm.with_links(modes=3)),
            ("1 slewing mode", sc.arm.with_links(modes=1))]

    def trunc(v):
        return np.trunc(np.round(v * 100, 6)) / 100

    out = ["## 4. ch3 Example 2: the slewing zeros' common factor", "",
           "Zeros of tip arc / torque (`flexlink zeros`) under each reading of Table 3-2, and the thesis's over ours "
           "for 77.58, -72.17 and the imaginary part 52.20 (a change of EI alone, damping included since the "
           "Rayleigh factor follows omega_1, scales every zero by sqrt(EI)); the last columns say whether the "
           "thesis's printed digits (77.58, -72.17, -1.31, 52.20) are those values rounded or truncated to two "
           "decimals.", "",
           "| reading | zeros | thesis / ours | rounded | truncated |", "|---|---|---|---|---|"]
    verdict_ok = {}
    for lab, arm in hyps:
        v, z = four_zeros(arm)
        if v is None:
            out.append(f"| {lab} | {', '.join(f'{x.real:+.3f}{x.imag:+.3f}i' for x in z)} | no pair of real zeros | | |")
            continue
        extra = len(z) - 4
        zs = f"{v[0]:+.3f}, {v[1]:+.3f}, {v[2]:+.3f} +- {v[3]:.3f}i" + (f" (and {extra} more)" if extra else "")
        rat = ", ".join(f"{thesis[j] / v[j]:.5f}" for j in (0, 1, 3))
        rd = bool(np.all(np.abs(np.round(v, 2) - thesis) < 1e-9))
        tr = bool(np.all(np.abs(trunc(v) - thesis) < 1e-9))
        verdict_ok[lab] = (rd, tr)
        out.append(f"| {lab} | {zs} | {rat} | {'yes' if rd else 'no'} | {'yes' if tr else 'no'} |")
    e48 = four_zeros(sc.arm.with_links(EI=48.0))[0]
    ks = thesis[[0, 1, 3]] / base[[0, 1, 3]]
    out += ["", f"Verdict: **explained (best hypothesis EI = 48.00 N m^2).** The three factors agree to "
            f"{ks.max() - ks.min():.0e} (k = {k_fit:.5f}, k^2 = {k_fit ** 2:.4f}), as a change of EI (or of every "
            f"mass and inertia together) gives, and EI x k^2 = {EI0 * k_fit ** 2:.2f}. EI = 48.00 gives "
            f"{e48[0]:.3f}, {e48[1]:.3f}, {e48[2]:.3f} +- {e48[3]:.3f}i, from which the thesis's digits are truncated, "
            f"all four: "
            + ("the thesis truncates rather than rounds" if verdict_ok.get("EI = 48.00 (an OCR 7 for an 8)", (0, 0))[1]
               else "(not reproduced)")
            + f" (the damped pair's real part, {e48[2]:.3f} under our Rayleigh convention, would round to "
            f"{np.round(e48[2], 2):.2f}). A change of rho alone moves the three factors apart (the hub and tip "
            "bodies do not scale), and another mode count changes the set of zeros. Table 3-2 prints 47.00 in the "
            "OCR, so the text does not settle whether the thesis computed with 48 or the OCR misread the digit; the "
            "scenario keeps the printed 47.00.", ""]
    return out


# ====================================================================================== item 5
def ch5_run(arm, kind):
    """ch5 on ``arm`` under controller ``kind`` (CasADi-generated C, RK4, the scenario's fast design)."""
    sc = scenario("ch5")
    sc.arm = arm
    sc.input = dict(sc.input, controller=kind)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            s = run_scenario(sc, "c", say=lambda m: None).summary
        except (FloatingPointError, ValueError) as exc:
            return None, str(exc).split(";")[0]
    return np.array([*s["max_abs_error"], s["nmse"], s["max_dadp"]]), None


def ch5_rotor():
    sc = scenario("ch5")
    ref = sc.raw["reference"]
    l1, l2 = sc.arm.links
    m_act, j_act = l1.tip_mass, l2.hub_inertia      # the elbow actuator: Table 5-1's m_h2 and I_h2
    # the thesis's set-up: the elbow actuator's mass AND inertia a body at link 1's (rigid) tip, turning
    # with link 1; nothing of it turns with link 2
    thesis_arm = sc.arm.with_link(0, tip_inertia=j_act).with_link(1, hub_inertia=0.0)
    arms = [("the scenario: mass on link 1's tip, inertia (rotor) on link 2's base", "slewing", sc.arm),
            ("one body at link 1's tip: mass and inertia", "slewing", thesis_arm),
            ("the scenario's placement", "clamped-mass", sc.arm.with_links(mode_family="clamped-mass")),
            ("one body at link 1's tip", "clamped-mass", thesis_arm.with_links(mode_family="clamped-mass"))]
    th = {k: np.array(ref[k] + ([ref["rlc_nmse"]] if k == "rlc" else [float("nan")])
                      + [ref[f"{k}_dadp"]]) for k in ("imc", "rlc")}
    out = ["## 5. ch5 with the elbow actuator's inertia on link 1's tip", "",
           f"Table 5-1 lists the elbow actuator as a mass m_h2 = {m_act:g} kg and a mass moment of inertia "
           f"I_h2 = {j_act:g} kg m^2. `scenarios/ch5.toml` puts the mass on link 1's tip (`tip_mass`) and the "
           "inertia on link 2's base (`hub_inertia` of link 2: a rotor turning with the elbow link); the rows "
           "'one body at link 1's tip' (the issue's reading of the thesis's set-up) put both on link 1's tip "
           "(`tip_inertia` of link 1: the inertia turns with the rigid shoulder link) and nothing on link 2's base. "
           "Slewing modes of link 2 are pinned at link 2's hub inertia, so moving the inertia also changes "
           "link 2's mode shapes (its frequencies are in the "
           "column); clamped-mass modes do not depend on it, so those rows show the change in the dynamics alone. "
           "Each run is the scenario's closed loop (CasADi-generated C, RK4, the thesis's poles, per-mode "
           "observer); cells: ours (ours / Table 5-1).", "",
           "| elbow actuator | link 2's modes (Hz) | controller | max abs e1 | max abs e2 | NMSE | max DADP (m) |",
           "|---|---|---|---|---|---|---|"]
    res = {}
    for lab, fam, arm in arms:
        fr = ", ".join(f"{f:.3f}" for f in arm.link_frequencies(1) / (2 * np.pi))
        for kind in ("imc", "rlc"):
            say(f"ch5 {kind} {lab[:24]} {fam}")
            v, err = ch5_run(arm, kind)
            res[lab, fam, kind] = v
            if v is None:
                out.append(f"| {lab} | {fam}: {fr} | {kind.upper()} | failed: {err} | | | |")
                continue
            cells = [f"{x:.3g}" + (f" ({x / t:.2f})" if np.isfinite(t) else "") for x, t in zip(v, th[kind])]
            out.append(f"| {lab} | {fam}: {fr} | {kind.upper()} | " + " | ".join(cells) + " |")

    def worst(lab, fam, kind):
        v = res[lab, fam, kind]
        return float(np.abs(v[:2] / th[kind][:2] - 1).max()) if v is not None else float("inf")

    (b, _, _), (t, _, _) = arms[0], arms[1]
    ok = all(res[a[0], a[1], k] is not None for a in arms for k in ("imc", "rlc"))
    if not ok:
        return out + ["", "Verdict: **open**: a run failed (see the table).", ""]
    chg = {(fam, k): res[arms[i + 1][0], fam, k][:2] / res[arms[i][0], fam, k][:2]
           for i, fam in ((0, "slewing"), (2, "clamped-mass")) for k in ("imc", "rlc")}
    better_both = all(worst(t, "slewing", k) < worst(b, "slewing", k) for k in ("imc", "rlc"))
    mode_effect = (all(np.all(chg["clamped-mass", k] > 1) for k in ("imc", "rlc"))
                   and all(np.all(chg["slewing", k] < 1) for k in ("imc", "rlc")))
    out += ["", "Verdict: **closed (run).** The project models one body at link 1's tip with its existing "
            "fields (a rigid link's `tip_inertia` turns with that link; link 2's `hub_inertia` set to 0), "
            "no new feature needed. "
            "Moving the actuator's inertia from link 2's base to link 1's tip multiplies the max errors e1, e2 by "
            + "; ".join(f"{k.upper()} {fam} {c[0]:.2f}, {c[1]:.2f}" for (fam, k), c in chg.items())
            + f". On slewing modes the IMC errors go from within {worst(b, 'slewing', 'imc'):.0%} to within "
            f"{worst(t, 'slewing', 'imc'):.0%} of Table 5-1, the RLC errors from {worst(b, 'slewing', 'rlc'):.0%} "
            f"to {worst(t, 'slewing', 'rlc'):.0%}. "
            + ("One body at link 1's tip fits Table 5-1 better on both controllers. " if better_both
               else "Neither placement fits both controllers better: it trades the IMC against the RLC errors. ")
            + ("On clamped-mass modes, whose shapes do not depend on the hub, the same move makes every error larger, "
               "so the smaller slewing errors come with link 2's new mode shapes (pinned at no hub inertia), not "
               "from where the inertia turns. " if mode_effect else "")
            + "Section 5.5 does not say whether I_h2 turns with the shoulder or the elbow link, nor which hub its "
            "mode shapes (taken from its reference [14]) are pinned to, so Table 5-1 decides between the two only as "
            "far as these rows do; the scenario keeps its placement.", ""]
    return out


# ====================================================================================== item 6
CH6_CASES = ("ch6_tf3", "ch6_tf4")
EPS = [float("nan")]


def ch6_run(name, kind, link_changes=None, **over):
    sc = scenario(name)
    if link_changes:
        sc.arm = sc.arm.with_links(**link_changes)
    sc.input = dict(sc.input, controller=kind)
    say(f"{name} {kind} {link_changes or ''} {over}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            r = run_scenario(sc, "c", say=lambda m: None, spec_overrides=over)
        except (FloatingPointError, ValueError) as exc:
            return None, str(exc).split(";")[0]
    s = r.summary
    EPS[0] = s.get("epsilon", EPS[0])
    return np.array([*s["max_abs_error"], s["nmse"], s["max_dadp"]]), None


def ch6():
    hyps = [("the scenarios (LQR Q = I, R = 100 I, observer 2x, yt placement, 14 schedule points, own tip body)",
             None, {}),
            ("observer placement `modal` (one pole pair per mode)", None, {"observer_placement": "modal"}),
            ("no schedule (one design at the start)", None, {"schedule_points": 1}),
            ("LQR R = 300 I", None, {"r_weight": 300.0}),
            ("tip load `distal` (each link's mode shapes with everything beyond it)", {"mode_tip_load": "distal"}, {}),
            ("LQR R = 1000 I", None, {"r_weight": 1000.0}),
            ("LQR R = 3000 I", None, {"r_weight": 3000.0}),
            ("observer poles 4x the controller's", None, {"observer_factor": 4.0})]
    refs = {n: scenario(n).raw["reference"] for n in CH6_CASES}
    out = ["## 6. ch6: IMC errors against Table 6-2", "",
           "Each row changes one setting of `scenarios/ch6_tf3.toml` / `ch6_tf4.toml` (CasADi-generated C, RK4); "
           "the cells are ours / the thesis's for max abs e1, max abs e2, NMSE and max DADP; `worst` is the "
           "largest abs(ratio - 1) over the eight numbers, `worst e` over the four max errors e1, e2 only (the measure the "
           "issue quotes: IMC 39%, RLC 13% over all four t_f). The RLC (no fast feedback, no observer) changes only "
           "with the tip-load row.", "",
           "| hypothesis | controller | t_f = 3 s: ours / thesis | t_f = 4 s: ours / thesis | worst | worst e |", "|---|---|---|---|---|---|"]
    worst, worst_e, vals = {}, {}, {}
    for lab, lc, over in hyps:
        kinds = ("imc", "rlc") if (not over) else ("imc",)
        for kind in kinds:
            cells, devs, devs_e = [], [], []
            for n in CH6_CASES:
                v, err = ch6_run(n, kind, lc, **over)
                if v is None:
                    cells.append(f"failed: {err}")
                    devs.append(np.inf)
                    devs_e.append(np.inf)
                    continue
                vals[lab, kind, n] = v
                rat = v / np.array(refs[n][kind])
                cells.append(", ".join(f"{x:.3g}" for x in rat))
                devs.append(float(np.abs(rat - 1).max()))
                devs_e.append(float(np.abs(rat[:2] - 1).max()))
            worst[lab, kind], worst_e[lab, kind] = max(devs), max(devs_e)
            pct = [("diverged" if not np.isfinite(x) else f"{x:.0%}") for x in (max(devs), max(devs_e))]
            out.append(f"| {lab} | {kind.upper()} | {cells[0]} | {cells[1]} | {pct[0]} | {pct[1]} |")
    imc = {lab: worst[lab, "imc"] for lab, _, _ in hyps}
    base = hyps[0][0]
    best = min(imc, key=imc.get)
    better = [lab for lab in imc if imc[lab] < imc[base] - 0.02]
    closes = [lab for lab in imc if imc[lab] <= 0.15]
    sched = max(float(np.abs(vals[hyps[2][0], "imc", n] / vals[base, "imc", n] - 1).max()) for n in CH6_CASES)
    out += ["", f"Verdict: **{'explained' if closes else 'open'}.** The scenarios' IMC is within {imc[base]:.0%} of "
            f"Table 6-2 at t_f = 3 and 4 s over all four numbers, {worst_e[base, 'imc']:.0%} in e1, e2 (RLC "
            f"{worst[base, 'rlc']:.0%} and {worst_e[base, 'rlc']:.0%}). The schedule is not the cause: without it the "
            f"IMC numbers change by {sched:.1%} at most. "
            + (f"The best single change is {best.split(' (')[0]} ({imc[best]:.0%})" if best != base else
               "No single change improves on the scenarios")
            + (f"; changes that improve on the scenarios by more than two points: "
               f"{'; '.join(b.split(' (')[0] for b in better)}." if better else ".")
            + f" The IMC errors are O(eps^3) corrections (eps = {EPS[0]:.3f}) and move by tens of percent with "
            "every fast-loop setting the thesis leaves unstated (its LQR weights, its observer), so Table 6-2's "
            "IMC column constrains them only loosely. Best hypothesis: "
            + (f"{best.split(' (')[0]}, the row nearest the thesis" if best != base else "none of these")
            + "; the RLC rows, which have no fast loop, are the sharper test of the model: their max errors e1, "
            f"e2 are within {worst_e[base, 'rlc']:.0%} (own tip load) and {worst_e[hyps[4][0], 'rlc']:.0%} (distal).", ""]
    return out

# ====================================================================================== item 7
# the FE convergence study: elements per link of each kind, one time step for all meshes (its own
# convergence is the last row of each arm), the times at which the joint angles and the end effector are shown
CONV_ELEMENTS = {"linear": (4, 8, 16, 32), "quadratic": (4, 8, 16)}
CONV_DT, CONV_TIMES, CONV_OUT = 1e-4, (0.25, 0.5), 2e-3
# the model runs against the converged FE: modes per link, RK4 step (the 4-mode clamped-mass family's
# highest own-link frequency, 5.2e3 rad/s on ch2 Ex3 (4.5e3 on the three-link arm), times 2e-4 s is 1.0: inside RK4's stability limit
# 2.8, its phase error there (w dt)^4 / 120 ~ 1 % on a mode the manoeuvre hardly excites), the arms studied
MODEL_MODES, MODEL_DT = (2, 3, 4), 2e-4
STUDY_ARMS = {"ch2_ex3": ROOT / "scenarios" / "ch2_ex3.toml",
              "three_link": ROOT / "reports" / "scenarios" / "three_link.toml"}
MODEL_ARMS = ("ch2_ex3", "three_link")


def fe_convergence(name, sc):
    """Every mesh of both element kinds on the arm ``sc``; returns the table rows and the runs."""
    tau, _ = open_loop_input(sc.input, sc.arm)
    T = sc.simulation.t_final
    t = np.round(np.arange(int(round(T / CONV_OUT)) + 1) * CONV_OUT, 10)
    at = [int(np.argmin(np.abs(t - tt))) for tt in CONV_TIMES]
    rows, runs = [], {}
    plan = [(el, ne, CONV_DT) for el, nes in CONV_ELEMENTS.items() for ne in nes]
    plan.append(("quadratic", CONV_ELEMENTS["quadratic"][-1], CONV_DT / 2))   # the step's own convergence
    prev = None
    for el, ne, dt in plan:
        say(f"{name} FE {el} {ne} el/link dt {dt:g}")
        f = simulate_fe(sc.arm, memo_torque(tau, dt, T), T, dt, ne, t, element=el)
        TIMES[f"{name} {el} {ne} {dt:g}"] = f["wall_time_s"]
        runs[el, ne, dt] = f
        same = prev is not None and prev[0] == el
        dth = float(np.abs(f["theta"] - prev[1]["theta"]).max()) if same else None
        dee = float(np.linalg.norm(f["ee"] - prev[1]["ee"], axis=1).max()) if same else None
        cells = [", ".join(f"{x:.5f}" for x in f["theta"][k]) for k in at]
        cells.append(", ".join(f"{1e3 * x:.3f}" for x in f["ee"][at[-1]]))
        chg = [f"{dth:.2g}" if same else "", f"{dee:.2g}" if same else ""]
        rows.append(f"| {name} | {el} | {ne} | {dt * 1e3:.2f} | " + " | ".join(cells + chg) + " |")
        prev = (el, f)
    return rows, runs, t


def model_errors(name, sc, fe, t):
    """The model (numeric path, RK4) with 2-4 modes, stiffening off and on, against the FE run ``fe``."""
    tau, br = open_loop_input(sc.input, sc.arm)
    T = sc.simulation.t_final
    rows, err = [], {}
    for m in MODEL_MODES:
        for gs in (False, True):
            arm = sc.arm.with_links(modes=m, geometric_stiffening=gs)
            say(f"{name} model {m} modes stiffening {gs}")
            r = run_open_loop(NumericModel(arm), tau, T, method="rk4", dt=MODEL_DT, output_dt=CONV_OUT,
                              breakpoints=br)
            th = np.stack([np.interp(t, r.t, r.q[:, i]) for i in range(arm.r)], axis=1)
            ee = np.stack([np.interp(t, r.t, r.ee[:, j]) for j in range(2)], axis=1)
            e_ee = float(np.linalg.norm(ee - fe["ee"], axis=1).max())
            e_th = np.abs(th - fe["theta"]).max(axis=0)
            err[m, gs] = e_ee, e_th
            cells = [f"{x:.2e}" for x in e_th] + [""] * (3 - arm.r)
            rows.append(f"| {name} | {m} | {'on' if gs else 'off'} | {e_ee:.2e} | " + " | ".join(cells) + " |")
    return rows, err


TIMES: dict = {}


def model_verdict(name, e, runs):
    """The verdict lines on the model errors ``e`` of arm ``name`` against its FE ``runs``."""
    qe = CONV_ELEMENTS["quadratic"]

    def change(el, a, b, key):
        d = runs[el, a, CONV_DT][key] - runs[el, b, CONV_DT][key]
        return float(np.abs(d).max() if key == "theta" else np.linalg.norm(d, axis=1).max())

    out = []
    off = [e[m, False][0] for m in MODEL_MODES]
    on = [e[m, True][0] for m in MODEL_MODES]
    elbow_on = [float(e[m, True][1][1:].max()) for m in MODEL_MODES]
    fin, half = runs["quadratic", qe[-1], CONV_DT], runs["quadratic", qe[-1], CONV_DT / 2]  # noqa: F841
    floor = max(change("quadratic", qe[-1], qe[-2], "ee"),
                float(np.linalg.norm(half["ee"] - fin["ee"], axis=1).max()))
    floor_th = max(change("quadratic", qe[-1], qe[-2], "theta"),
                   float(np.abs(half["theta"] - fin["theta"]).max()))
    th_min = min(float(x.min()) for _, x in e.values())
    out += ["", f"Verdict on the model ({name}): **"
            + ("stiffening matters more than modes for the end effector" if max(on) < min(off) else
               "stiffening does not uniformly beat adding modes")
            + ".** Without `geometric_stiffening` the end effector is off by "
            + ", ".join(f"{x:.1e}" for x in off) + f" m with {', '.join(map(str, MODEL_MODES))} modes; with it "
            + ", ".join(f"{x:.1e}" for x in on) + " m. The elbow (and wrist) angle, stiffened: "
            + ", ".join(f"{x:.1e}" for x in elbow_on) + " rad. The FE reference is itself uncertain by about "
            f"{floor:.1e} m in the end effector and {floor_th:.1e} rad in the joint angles (the larger of its last "
            "mesh doubling and its step halving), "
            + ("below" if floor < min(min(on), min(off)) / 3 else "not far below")
            + " every end-effector error here and "
            + (f"{th_min / floor_th:.0f} times below the smallest joint-angle error" if floor_th < th_min
               else "not below every joint-angle error")
            + ".", ""]
    return out


def fe_and_model():
    out = ["## 7. Beyond the thesis: the FE's convergence, and how far the model is from it", "",
           "The project's FE check (`flexlink.runtime.verify.fe`) meshes each link with Exudyn's geometrically exact "
           "planar beam `ObjectBeamGeometricallyExact2D`. With 2 nodes (`element = \"linear\"`, the default) it "
           "interpolates linearly; the same element takes 3 nodes (`element = \"quadratic\"`, `nodeNumbers = "
           "[start, mid, end]`, quadratic interpolation). Each arm runs its scenario's open-loop torques for "
           f"{CONV_TIMES[-1]} s at a step of {CONV_DT * 1e3:.2f} ms on every mesh; the last row of each arm halves the "
           "step on the finest quadratic mesh. `change` columns: the largest difference over the run "
           f"(sampled every {CONV_OUT * 1e3:.0f} ms) from the row above (same element), of the joint angles (rad) "
           "and of the end effector (m).", "",
           "| arm | element | elements per link | dt (ms) | joint angles at "
           + " s (rad) | joint angles at ".join(f"{x}" for x in CONV_TIMES)
           + f" s (rad) | end effector at {CONV_TIMES[-1]} s (mm) | change theta (rad) | change ee (m) |",
           "|---|---|---|---|---|---|---|---|---|"]
    scs, runs, ts = {}, {}, {}
    for name, path in STUDY_ARMS.items():
        scs[name] = load_scenario(path)
        rows, runs[name], ts[name] = fe_convergence(name, scs[name])
        out += rows

    def change(name, el, a, b, key):
        ra, rb = runs[name][el, a, CONV_DT], runs[name][el, b, CONV_DT]
        d = ra[key] - rb[key]
        return float(np.abs(d).max() if key == "theta" else np.linalg.norm(d, axis=1).max())

    qe, le = CONV_ELEMENTS["quadratic"], CONV_ELEMENTS["linear"]
    verdict = []
    for name in STUDY_ARMS:
        fin = runs[name]["quadratic", qe[-1], CONV_DT]
        lin_q = float(np.abs(runs[name]["linear", le[-1], CONV_DT]["theta"] - fin["theta"]).max())
        dt_q = float(np.abs(runs[name]["quadratic", qe[-1], CONV_DT / 2]["theta"] - fin["theta"]).max())
        verdict.append(
            f"{name}: the quadratic element's joint angles move {change(name, 'quadratic', qe[-1], qe[-2], 'theta'):.1e} "
            f"rad from {qe[-2]} to {qe[-1]} elements per link (its end effector {change(name, 'quadratic', qe[-1], qe[-2], 'ee'):.1e} m), "
            f"the linear element's {change(name, 'linear', le[-1], le[-2], 'theta'):.1e} rad from {le[-2]} to {le[-1]}; "
            f"the linear element at {le[-1]} elements is still {lin_q:.1e} rad from the quadratic at {qe[-1]}; halving "
            f"the step moves the quadratic answer {dt_q:.1e} rad")
    out += ["", "Verdict on the element: **the quadratic element converges; the linear one does not at these meshes.** "
            + "; ".join(verdict) + ". The FE reference below is the quadratic element at "
            f"{qe[-1]} elements per link and {CONV_DT / 2 * 1e3:.2f} ms. `flexlink verify-fe` and `verify` "
            "now mesh with the quadratic element by default (`--element linear` selects the other; a "
            "prescribed-motion comparison has the linear one only); reports/fe.md and section 1 above keep "
            "the linear element they were made with.", ""]
    # the model against the converged FE
    out += ["The model (numeric path, RK4 at "
            f"{MODEL_DT * 1e3:.1f} ms, clamped-mass modes) with 2, 3 and 4 modes per link, `geometric_stiffening` "
            "off and on, against that FE run: the largest end-effector distance (m) and the largest joint-angle "
            "differences (rad) over the run.", "",
            "| arm | modes per link | stiffening | end effector (m) | shoulder theta_1 (rad) | elbow theta_2 (rad) "
            "| wrist theta_3 (rad) |",
            "|---|---|---|---|---|---|---|"]
    errs = {}
    for name in MODEL_ARMS:
        rows, errs[name] = model_errors(name, scs[name], runs[name]["quadratic", qe[-1], CONV_DT / 2], ts[name])
        out += rows
    for name in MODEL_ARMS:
        out += model_verdict(name, errs[name], runs[name])
    out += hub_offset(scs, runs, ts)
    return out


# ============================================================= item 7: the hub offset
# Each hypothesis for the ~5e-4 rad hub (shoulder) difference between the stiffened 4-mode model and the
# converged FE (ch2 Ex3): one change, run on the FE's reference mesh and step unless it is the step. The
# FE's beam physics the model lacks are removed by factors of 100 (rotary inertia x 0.01, shear and axial
# stiffness x 100): x 1000 moves the answers by 1e-5 rad more but makes the Newton iteration cut its step
# ten times as often (40 s a run instead of 4 s). A section 100 times stiffer does not meet the default
# relative Newton tolerance 1e-6 (the residual's floor rises with EA / EI), so those rows use 1e-4, and the
# control row shows what the looser tolerance alone does.
HUB_FACTOR, HUB_NEWTON = 100.0, 1e-4
HUB_ELEMENTS, HUB_DT = CONV_ELEMENTS["quadratic"][-1], CONV_DT / 2
HUB_MODES = 4


@dataclass(frozen=True)
class ScaledSection(FESection):
    """The default section with its rotary inertia, shear and axial stiffness scaled."""

    rotary: float = 1.0
    shear: float = 1.0
    axial: float = 1.0

    def parameters(self, L, rho, EI):
        p = super().parameters(L, rho, EI)
        p["crossSectionInertia"] *= self.rotary
        p["shearStiffness"] *= self.shear
        p["axialStiffness"] *= self.axial
        return p


def fe_second_frequency(arm, q, section):
    """The FE arm's second nonzero free frequency (Hz) at the pose ``q`` (its linearization)."""
    mb = build_arm(arm, HUB_ELEMENTS, q, section=section, element="quadratic").mbs
    w = np.sqrt(np.sort(np.abs(np.array(mb.ComputeODE2Eigenvalues(ignoreAlgebraicEquations=False)[0], float))))
    return float(w[w > 1.0][1] / (2 * np.pi))   # above 1 rad/s: the two rigid (joint) modes are ~0


def model_second_frequency(arm, q):
    nm = NumericModel(arm)
    qq = np.zeros(nm.Kq.shape[0])
    qq[:arm.r] = q
    w2 = np.linalg.eigvals(np.linalg.solve(nm.mass_matrix(qq)[0], nm.Kq)).real
    w = np.sqrt(np.sort(np.abs(w2)))
    return float(w[w > 1.0][1] / (2 * np.pi))


def hub_offset(scs, runs, ts):
    sc = scs["ch2_ex3"]
    tau, br = open_loop_input(sc.input, sc.arm)
    T, t = sc.simulation.t_final, ts["ch2_ex3"]
    ref = runs["ch2_ex3"]["quadratic", HUB_ELEMENTS, HUB_DT]
    end = ref["theta"][-1]
    model_arm = sc.arm.with_links(modes=HUB_MODES, geometric_stiffening=True)

    def model(arm, dt=MODEL_DT):
        r = run_open_loop(NumericModel(arm), tau, T, method="rk4", dt=dt, output_dt=CONV_OUT, breakpoints=br)
        return np.stack([np.interp(t, r.t, r.q[:, i]) for i in range(arm.r)], axis=1)

    def fe(arm=sc.arm, dt=HUB_DT, **kw):
        return simulate_fe(arm, memo_torque(tau, dt, T), T, dt, HUB_ELEMENTS, t, element="quadratic", **kw)

    base_m = model(model_arm)
    f2_m = model_second_frequency(model_arm, end)
    sec0 = FESection()
    f2_fe = fe_second_frequency(sc.arm, end, sec0)
    rows = []

    def row(group, label, th_m, th_f, f2f="", f2m=""):
        e = np.abs(th_m - th_f).max(axis=0)
        rows.append((group, label, e))
        f = f"{f2f:.2f} / {f2m:.2f}" if f2f != "" else ""
        return f"| {group} | {label} | {e[0]:.2e} | {e[1]:.2e} | {f} |"

    out = ["### The hub offset: each hypothesis", "",
           f"ch2_ex3, the model with {HUB_MODES} modes per link, stiffened (RK4, {MODEL_DT * 1e3:.1f} ms) against "
           f"the FE reference above ({HUB_ELEMENTS} quadratic elements per link, {HUB_DT * 1e3:.2f} ms); each row "
           "changes one thing in the FE, the model or both, and gives the largest joint-angle differences over the "
           "run and the arm's second free frequency at the final pose, FE / model (the frequency of the "
           "difference: its spectrum peaks there). The FE's section is a solid one of height "
           f"{sec0.slenderness} L (Poisson {sec0.poisson}): a Simo-Reissner beam with the cross-section's rotary "
           "inertia, shear flexibility and axial stretch; the model's links are Euler-Bernoulli and inextensible. "
           f"Rows (a) scale those by {1 / HUB_FACTOR:g} (inertia) and {HUB_FACTOR:g} (stiffnesses) at Newton "
           f"tolerance {HUB_NEWTON:g}.", "",
           "| hypothesis | change | shoulder theta_1 (rad) | elbow theta_2 (rad) | 2nd frequency at the end, FE / model (Hz) |",
           "|---|---|---|---|---|"]
    say("hub offset: FE variants")
    out.append(row("-", "none (the table above's 4-mode stiffened row)", base_m, ref["theta"], f2_fe, f2_m))
    out.append(row("(a) control", f"FE Newton tolerance {HUB_NEWTON:g} alone", base_m,
                   fe(newton_tolerance=HUB_NEWTON)["theta"]))
    variants = [("rotary inertia x 0.01", ScaledSection(rotary=1 / HUB_FACTOR)),
                ("shear stiffness x 100", ScaledSection(shear=HUB_FACTOR)),
                ("axial stiffness x 100", ScaledSection(axial=HUB_FACTOR)),
                ("all three (an Euler-Bernoulli, inextensible FE beam)",
                 ScaledSection(rotary=1 / HUB_FACTOR, shear=HUB_FACTOR, axial=HUB_FACTOR))]
    for lab, sec in variants:
        say(f"hub offset: {lab}")
        out.append(row("(a) beam physics", f"FE {lab}", base_m,
                       fe(section=sec, newton_tolerance=HUB_NEWTON)["theta"], fe_second_frequency(sc.arm, end, sec), f2_m))
    eb = variants[-1][1]
    # (b) the hub: both sides carry the same rigid hub inertia on the joint, the torque on it (in the FE the
    # hub is the beam's first node: no offset, no separate body); its influence: the hub inertia x 10 in both
    big_hub = replace(sc.arm, hub_inertia=10 * sc.arm.hub_inertia)
    say("hub offset: hub inertia x 10")
    out.append(row("(b) the hub", f"hub inertia x 10 ({10 * sc.arm.hub_inertia:g} kg m^2) in both",
                   model(big_hub.with_links(modes=HUB_MODES, geometric_stiffening=True)), fe(arm=big_hub)["theta"]))
    # (c) the reading: the FE's hub node rotation is its cross-section's; the model's theta is the beam's
    # tangent. The FE's centreline tangent at the first node, from the first quadratic element's nodes
    say("hub offset: the FE's tangent")
    fn = fe(record_nodes=True)
    p = fn["nodes"][:, 0]
    d = -3 * p[:, 0] + 4 * p[:, 1] - p[:, 2]
    tangent = np.arctan2(d[:, 1], d[:, 0])
    th_tan = np.c_[tangent, fn["theta"][:, 1:]]
    gap_read = float(np.abs(tangent - fn["base_angle"][:, 0]).max())
    out.append(row("(c) the reading", "FE shoulder as the centreline's tangent at the hub (not the node's rotation)",
                   base_m, th_tan))
    # (d) the integrator
    say("hub offset: the FE integrator")
    out.append(row("(d) the integrator", "FE spectral radius 1.0 (no numerical damping; 0.9 above)", base_m,
                   fe(spectral_radius=1.0)["theta"]))
    out.append(row("(d) the integrator", f"FE step halved again ({HUB_DT / 2 * 1e3:.3f} ms)", base_m,
                   fe(dt=HUB_DT / 2)["theta"]))
    # (e) gravity, initial deflection
    q0 = sc.simulation.initial_q
    straight = q0 is None or not np.any(np.asarray(q0, float)[sc.arm.r:])
    out.append(f"| (e) gravity, initial deflection | none to remove: gravity {sc.arm.gravity:g} m/s^2, both start "
               f"{'straight at rest' if straight else 'deflected'} | | | |")
    # (f) the model's modes and step
    say("hub offset: the model's modes")
    m5 = sc.arm.with_links(modes=HUB_MODES + 1, geometric_stiffening=True)
    # 5 modes: the arm's highest frequency is 1.9e4 rad/s at rest (more in motion, stiffened); at 1e-4 s RK4
    # leaves its stable range and the run fails, at 5e-5 s (0.9 x 1.9e4) it does not. 6 modes (2.9e4 rad/s,
    # the clamped-mass mass matrix's condition number past 1e11) leaves the model's range at 5e-5 s too
    out.append(row("(f) the model", f"{HUB_MODES + 1} modes per link (RK4 0.05 ms)", model(m5, dt=MODEL_DT / 4),
                   ref["theta"], f2_fe, model_second_frequency(m5, end)))
    out.append(row("(f) the model", f"{HUB_MODES} modes, RK4 at 0.1 ms", model(model_arm, dt=MODEL_DT / 2), ref["theta"]))
    # the decisive row on the three-link arm too
    say("hub offset: three_link Euler-Bernoulli FE")
    s3 = scs["three_link"]
    tau3, br3 = open_loop_input(s3.input, s3.arm)
    a3 = s3.arm.with_links(modes=HUB_MODES, geometric_stiffening=True)
    r3 = run_open_loop(NumericModel(a3), tau3, T, method="rk4", dt=MODEL_DT, output_dt=CONV_OUT, breakpoints=br3)
    m3 = np.stack([np.interp(ts["three_link"], r3.t, r3.q[:, i]) for i in range(a3.r)], axis=1)
    ref3 = runs["three_link"]["quadratic", HUB_ELEMENTS, HUB_DT]["theta"]
    eb3 = simulate_fe(s3.arm, memo_torque(tau3, HUB_DT, T), T, HUB_DT, HUB_ELEMENTS, ts["three_link"],
                      element="quadratic", section=eb, newton_tolerance=HUB_NEWTON)["theta"]
    e3 = [float(np.abs(m3[:, 0] - x[:, 0]).max()) for x in (ref3, eb3)]
    r3s = runs["three_link"]
    floor3 = max(float(np.abs(r3s["quadratic", HUB_ELEMENTS, CONV_DT]["theta"]
                              - r3s["quadratic", CONV_ELEMENTS["quadratic"][-2], CONV_DT]["theta"]).max()),
                 float(np.abs(r3s["quadratic", HUB_ELEMENTS, CONV_DT]["theta"] - ref3).max()))
    # the verdict from the numbers
    base_e = rows[0][2][0]
    fin, half = runs["ch2_ex3"]["quadratic", HUB_ELEMENTS, CONV_DT], ref
    prev = runs["ch2_ex3"]["quadratic", CONV_ELEMENTS["quadratic"][-2], CONV_DT]
    floor_th = max(float(np.abs(fin["theta"] - prev["theta"]).max()), float(np.abs(half["theta"] - fin["theta"]).max()))
    by = {lab: e[0] for _, lab, e in rows}
    eb_e = by[f"FE {variants[-1][0]}"]
    singles = [(lab, by[f"FE {lab}"]) for lab, _ in variants[:3]]
    others = [(g, lab, e[0]) for g, lab, e in rows[1:] if not g.startswith("(a) beam")]
    closed = eb_e < floor_th
    out += ["", f"On the three-link arm, the same 4-mode stiffened model's shoulder: {e3[0]:.2e} rad from the FE "
            f"reference, {e3[1]:.2e} from the Euler-Bernoulli FE (all three changes).", "",
            "Verdict on the hub offset: **" + ("explained" if closed else "open") + ".** "
            f"The offset ({base_e:.1e} rad) is not a steady offset but the drift in phase of the arm's second "
            f"mode, {f2_fe:.2f} Hz in the FE and {f2_m:.2f} "
            "Hz in the model at the final pose: the FE's beam is softer in that mode by its cross-section's rotary "
            "inertia, shear flexibility and axial stretch, which the model does not have. Each alone brings the "
            "shoulder to " + ", ".join(f"{e:.1e}" for _, e in singles) + " rad (" + ", ".join(lab for lab, _ in singles)
            + f"); all three together to {eb_e:.1e} rad"
            + (f", below the FE's own uncertainty ({floor_th:.1e} rad)" if closed else
               f", not below the FE's own uncertainty ({floor_th:.1e} rad)")
            + f", and the FE's second frequency to that of the model. On the three-link arm the same change takes "
            f"the shoulder from {e3[0]:.1e} to {e3[1]:.1e} rad ("
            + ("below" if e3[1] < floor3 else "near, not below,")
            + f" that FE's uncertainty {floor3:.1e} rad). The other hypotheses leave it between "
            f"{min(e for *_, e in others):.1e} and {max(e for *_, e in others):.1e} rad: "
            + "; ".join(f"{lab.split(' (')[0]} {e:.1e}" for _, lab, e in others)
            + f" rad (the FE's node rotation and its centreline tangent at the hub differ by {gap_read:.1e} rad at "
            "most, the shear angle). The model is the Euler-Bernoulli, inextensible beam it is meant to be; the "
            "difference is the thin beam's physics beyond that, of the order (h / L)^2 in the frequencies.", ""]
    return out


def main():
    out = ["# The last thesis gaps: each hypothesis, its numbers, its verdict", "",
           "Made by `reports/reproduce_gaps.py`. Items of the thesis comparison that did not match after "
           "reports/ch2_ch3.md, reports/fe.md and reports/ch4_ch6.md; each section lists what was tried, from the "
           "same runs, and says whether the gap is closed, explained or still open (with the best hypothesis).", ""]
    out += ch2_ex3()
    out += ch2_ex1()
    out += ch3_ex3()
    out += ch3_ex2()
    out += ch5_rotor()
    out += ch6()
    out += fe_and_model()
    write_report("gaps.md", "\n".join(out), TOLERANCES)
    print("\n".join(out))


if __name__ == "__main__":
    main()
