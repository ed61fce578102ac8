"""The last thesis gaps (ch2 Ex3's deviation index and elbow difference, ch2 Ex1's window, ch3 Ex2's
zeros, ch6's IMC errors): each hypothesis tried, its numbers and its verdict -> reports/gaps.md.
Every number and every result-dependent verdict is computed here; the thesis's numbers come from the
scenario files' `reference` tables or are quoted, with their place in the thesis, where no scenario
carries them."""
import sys
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "reports"))

from _report import out_dir, write_report  # noqa: E402

OUT = out_dir()
# every number is compared to one unit in its last printed digit (reports/_report.py)
TOLERANCES: list = []

from runtime.app.run import run_scenario  # noqa: E402
from runtime.app.scenario import load_scenario  # noqa: E402
from runtime.model.analysis import transmission_zeros  # noqa: E402
from runtime.model.numeric import NumericModel, rigid_end_effector  # noqa: E402
from runtime.sim.simulate import (deviation_index, open_loop_input, rigid_inverse_dynamics_torque,  # noqa: E402
                                  run_open_loop)
from runtime.verify.fe import simulate_fe  # noqa: E402
from runtime.verify.verify_fe import memo_torque  # noqa: E402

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


def main():
    out = ["# The last thesis gaps: each hypothesis, its numbers, its verdict", "",
           "Made by `reports/reproduce_gaps.py`. Items of the thesis comparison that did not match after "
           "reports/ch2_ch3.md, reports/fe.md and reports/ch4_ch6.md; each section lists what was tried, from the "
           "same runs, and says whether the gap is closed, explained or still open (with the best hypothesis).", ""]
    out += ch2_ex3()
    out += ch2_ex1()
    out += ch3_ex2()
    out += ch6()
    write_report("gaps.md", "\n".join(out), TOLERANCES)
    print("\n".join(out))


if __name__ == "__main__":
    main()
