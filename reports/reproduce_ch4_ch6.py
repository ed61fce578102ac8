"""Thesis Chapters 4-6 (integral-manifold controller against the rigid-link controller) beside the
thesis -> reports/ch4_ch6.md, with tracking plots in reports/figures/. Every number and every
result-dependent sentence is computed here; the thesis's numbers come from the scenario files'
`reference` tables."""
import shutil
import sys
import tempfile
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

from flexlink.codegen.chain import Topology  # noqa: E402
from flexlink.runtime.model.analysis import frequencies  # noqa: E402
from flexlink.runtime.scenario.controllers import parse_controller_input  # noqa: E402
from flexlink.runtime.control.imc import build_closed_loop, design  # noqa: E402
from flexlink.runtime.scenario.run import run_scenario  # noqa: E402
from flexlink.runtime.scenario.parse import ScenarioError, load_scenario  # noqa: E402
from flexlink.runtime.control.errors import DesignError  # noqa: E402
from flexlink.runtime.model.parameters import parameter_vector  # noqa: E402

FIG = OUT / "figures"
KINDS = ("rlc", "imc")


def scenario(name):
    return load_scenario(ROOT / "scenarios" / f"{name}.toml")


def run(name, kind, diagnostics=None, link_changes=None, dt=None, figure=None, **spec_override):
    """One closed-loop run through the same API as ``flexlink simulate`` (``run_scenario``), with
    the study's variations: the controller, link changes, the step, design overrides."""
    sc = scenario(name)
    if link_changes:
        sc.arm = sc.arm.with_links(**link_changes)
    if dt:
        sc.simulation.dt = dt
    sc.input = dict(sc.input, controller=kind)
    print(f"  {name} {kind} {link_changes or ''} {sorted(spec_override)} ...", file=sys.stderr, flush=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = run_scenario(sc, "c", say=lambda m: None, spec_overrides=spec_override, diagnostics=diagnostics)
    if figure:
        tmp = Path(tempfile.mkdtemp())
        r.write(tmp)
        shutil.copy(tmp / "tracking.png", FIG / figure)
    return sc, dict(r.summary)


def safe_run(*a, **kw):
    try:
        return run(*a, **kw)[1]
    except (FloatingPointError, ScenarioError, DesignError) as exc:
        return {"error": str(exc).split(";")[0]}


def g(v):
    return ", ".join(f"{x:.3g}" for x in np.atleast_1d(v))


def ratio(ours, thesis):
    return ", ".join(f"{a / b:.2f}" for a, b in zip(np.atleast_1d(ours), np.atleast_1d(thesis)))


def fast_spec(sc):
    """The scenario's own fast design, as overrides for run()."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = parse_controller_input(sc.input, sc.arm)
    return dict(fast_design=s.fast_design, poles=s.poles, observer_poles=s.observer_poles,
                observer_placement=s.observer_placement)


def design_label(spec):
    if spec["fast_design"] == "poles":
        return f"thesis poles, observer {spec['observer_placement']}"
    return "LQR"


def linearized_max_real(name, link_changes, spec_over):
    """Largest real part (1/s) of the closed loop linearized at rest (plant + observer + fast feedback)."""
    import casadi as ca
    sc = scenario(name)
    if link_changes:
        sc.arm = sc.arm.with_links(**link_changes)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        spec = parse_controller_input(sc.input, sc.arm)
    for k, v in spec_over.items():
        setattr(spec, k, v)
    des = design(sc.arm, spec)
    rhs, _, nx = build_closed_loop(sc.arm, spec, des, Topology(sc.arm.modes, bool(sc.arm.gravity), sc.arm.stiffening).name)
    X = ca.SX.sym("X", nx)
    J = ca.Function("J", [X], [ca.jacobian(rhs(X, 0.0, parameter_vector(sc.arm), np.zeros(rhs.size1_in(3))), X)])
    return float(np.linalg.eigvals(np.array(J(np.zeros(nx)))).real.max())


def main():
    FIG.mkdir(parents=True, exist_ok=True)
    out = ["# Thesis Chapters 4-6: integral-manifold controller (IMC) against the rigid-link controller (RLC)", "",
           "Made by `reports/reproduce_ch4_ch6.py`: the closed loop (plant, slow law, "
           "observer, fast feedback) runs in CasADi-generated C, RK4. Errors are of the chord-angle outputs "
           "`r = theta + W Lambda` (rad); DADP is the distance of the actual end effector from the rigid "
           "kinematics of `r_d` (m). Mode families: `slewing` = eigenfunctions of each link pinned at its hub "
           "inertia with its tip load, relative to the hub tangent (the thesis's, its section 3.2); `clamped-mass` "
           "= the link clamped at the hub with its tip load. Observer placement: with two or more measured modal "
           "amplitudes the observer gain is not fixed by its poles; `modal` places one pole pair per mode of "
           "`(J_LL)_0 K_LL` (the slower pair on the slower mode), `yt` is scipy's `place_poles` (Yang-Tits).", ""]

    # ================================================================== ch4
    sc4 = scenario("ch4_ex1")
    sp4 = fast_spec(sc4)
    yt4 = dict(sp4, observer_placement="yt")
    variants4 = [("scenario: slewing", None, sp4, True),
                 ("slewing", None, yt4, False),
                 ("clamped-mass", {"mode_family": "clamped-mass"}, sp4, False),
                 ("clamped-mass", {"mode_family": "clamped-mass"}, yt4, False)]
    out += ["## Chapter 4, Table 4-1: single link, max abs(r - r_d) (rad)", "",
            "| case | modes | fast design | RLC ours | RLC thesis | RLC ratio | IMC ours | IMC thesis | IMC ratio "
            "| IMC NMSE | IMC max DADP | eps |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    ch4 = {}
    for name in ("ch4_ex1", "ch4_ex2"):
        ref = scenario(name).raw["reference"]
        rows = [(lab, lc, sp, fig) for lab, lc, sp, fig in variants4]
        rows.append(("variant file: clamped-mass", None, None, False))
        for lab, lc, sp, fig in rows:
            case = name if sp is not None else f"{name}_clamped_mass_lqr"
            res = {}
            for kind in KINDS:
                res[kind] = safe_run(case, kind, link_changes=lc, figure=f"{name}_{kind}.png" if fig else None,
                                     **(sp or {}))
            ch4[name, lab, design_label(sp) if sp else "LQR"] = res
            dl = design_label(sp) if sp else "LQR (Q = I, R = 0.01 I), observer 2x"
            if "error" in res["rlc"] or "error" in res["imc"]:
                msg = res["rlc"].get("error") or res["imc"].get("error")
                out.append(f"| {name} | {lab} | {dl} | diverged: {msg} | {ref['max_abs_error_rlc']} | | "
                           f"| {ref['max_abs_error_imc']} | | | | |")
                continue
            out.append(f"| {name} | {lab} | {dl} | {g(res['rlc']['max_abs_error'])} | {ref['max_abs_error_rlc']} "
                       f"| {ratio(res['rlc']['max_abs_error'], ref['max_abs_error_rlc'])} "
                       f"| {g(res['imc']['max_abs_error'])} | {ref['max_abs_error_imc']} "
                       f"| {ratio(res['imc']['max_abs_error'], ref['max_abs_error_imc'])} | {res['imc']['nmse']:.3g} "
                       f"| {res['imc']['max_dadp']:.3g} | {res['imc']['epsilon']:.4f} |")
    f_sl = frequencies(sc4.arm)["free_hz"]
    f_cm = frequencies(sc4.arm.with_links(mode_family="clamped-mass"))["free_hz"]
    thesis_ratio = abs(sp4["poles"][2].imag / sp4["poles"][0].imag)
    out += ["", f"The thesis's fast poles {g(sp4['poles'][[0, 2]])} (and their conjugates) sit at the frequency ratio "
            f"{thesis_ratio:.3g}. The joint-free frequencies of the two-mode model are {g(f_sl)} Hz on slewing modes "
            f"(ratio {f_sl[1] / f_sl[0]:.4g}) and {g(f_cm)} Hz on clamped-mass modes (ratio {f_cm[1] / f_cm[0]:.4g}).", ""]
    lin = ["| case | modes | observer | largest real part of the linearized closed loop at rest (1/s) |",
           "|---|---|---|---|"]
    for lab, lc, sp, _ in variants4:
        lin.append(f"| ch4_ex1 | {lab.replace('scenario: ', '')} | {sp['observer_placement']} "
                   f"| {linearized_max_real('ch4_ex1', lc, sp):+.3g} |")
    out += lin + [""]
    s_ok = ch4["ch4_ex1", "scenario: slewing", design_label(sp4)]
    cm_yt = ch4["ch4_ex1", "clamped-mass", design_label(yt4)]
    cm_md = ch4["ch4_ex1", "clamped-mass", design_label(sp4)]
    notes = []
    if "error" not in s_ok["imc"]:
        e_imc = [abs(ch4[n, "scenario: slewing", design_label(sp4)]["imc"]["max_abs_error"][0]
                     / scenario(n).raw["reference"]["max_abs_error_imc"] - 1) for n in ("ch4_ex1", "ch4_ex2")]
        e_rlc = [abs(ch4[n, "scenario: slewing", design_label(sp4)]["rlc"]["max_abs_error"][0]
                     / scenario(n).raw["reference"]["max_abs_error_rlc"] - 1) for n in ("ch4_ex1", "ch4_ex2")]
        notes.append(f"- With the thesis's own shapes and pole sets, Table 4-1 is reproduced: IMC within "
                     f"{100 * max(e_imc):.0f}%, RLC within {100 * max(e_rlc):.1f}% in both examples.")
    if "error" in cm_yt["imc"] and "error" not in cm_md["imc"]:
        rr = [cm_md[k]["max_abs_error"][0] / scenario("ch4_ex1").raw["reference"][f"max_abs_error_{k}"] for k in KINDS]
        notes.append("- On clamped-mass modes the same poles with scipy's observer placement diverge, while the "
                     f"per-mode placement of the same observer poles is stable (RLC {rr[0]:.2f}x, IMC {rr[1]:.2f}x the "
                     "thesis's Ex1 errors): the instability comes from that placement on that family, not from the "
                     "thesis's pole sets.")
    out += ["What the Chapter 4 rows show:", "", *notes, ""]

    # ================================================================== ch5
    sc5 = scenario("ch5")
    sp5 = fast_spec(sc5)
    ref5 = sc5.raw["reference"]
    variants5 = [("scenario: slewing", None, sp5, True),
                 ("slewing", None, dict(sp5, observer_placement="yt"), False),
                 ("clamped-mass", {"mode_family": "clamped-mass"}, sp5, False),
                 ("clamped-mass", {"mode_family": "clamped-mass"}, dict(sp5, observer_placement="yt"), False),
                 ("variant file: clamped-mass", None, None, False)]
    out += ["## Chapter 5, Table 5-1: rigid shoulder link, flexible elbow link", "",
            "| modes | fast design | RLC e1, e2 (ours) | thesis | ratio | RLC NMSE (thesis "
            f"{ref5['rlc_nmse']}) | RLC DADP (thesis {ref5['rlc_dadp']}) | IMC e1, e2 (ours) | thesis | ratio "
            f"| IMC DADP (thesis {ref5['imc_dadp']}) |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    ch5 = {}
    for lab, lc, sp, fig in variants5:
        case = "ch5" if sp is not None else "ch5_clamped_mass_lqr"
        res = {kind: safe_run(case, kind, link_changes=lc, figure=f"ch5_{kind}.png" if fig else None, **(sp or {}))
               for kind in KINDS}
        dl = design_label(sp) if sp else "LQR (Q = I, R = 100 I), observer 2x"
        ch5[lab, dl] = res
        if "error" in res["rlc"] or "error" in res["imc"]:
            out.append(f"| {lab} | {dl} | diverged: {res['rlc'].get('error') or res['imc'].get('error')} | | | | | | | | |")
            continue
        r, i = res["rlc"], res["imc"]
        out.append(f"| {lab} | {dl} | {g(r['max_abs_error'])} | {g(ref5['rlc'])} | {ratio(r['max_abs_error'], ref5['rlc'])} "
                   f"| {r['nmse']:.3g} | {r['max_dadp']:.3g} | {g(i['max_abs_error'])} | {g(ref5['imc'])} "
                   f"| {ratio(i['max_abs_error'], ref5['imc'])} | {i['max_dadp']:.3g} |")
    s5 = ch5["scenario: slewing", design_label(sp5)]
    y5 = ch5["slewing", design_label(dict(sp5, observer_placement="yt"))]
    notes = []
    if "error" not in s5["imc"] and "error" not in s5["rlc"]:
        rr = np.concatenate([np.array(s5[k]["max_abs_error"]) / ref5[k] for k in KINDS])
        notes.append(f"- The scenario (slewing modes, the thesis's poles, per-mode observer) gives max errors "
                     f"{rr.min():.2f} ... {rr.max():.2f} times Table 5-1's"
                     + (", within a factor 2." if rr.min() > 0.5 and rr.max() < 2 else "."))
        if "error" not in y5["imc"]:
            sw = np.concatenate([np.array(s5[k]["max_abs_error"]) / np.array(y5[k]["max_abs_error"]) for k in KINDS])
            notes.append(f"- The observer placement alone changes the errors by a factor {sw.min():.2f} ... {sw.max():.2f} "
                         "(per-mode against scipy's, same poles); the thesis does not state its placement. We use the "
                         "per-mode placement: it is defined by the poles and the modes alone and it is stable on both "
                         "families.")
        dr = s5["rlc"]["max_dadp"] / ref5["rlc_dadp"]
        di = s5["imc"]["max_dadp"] / ref5["imc_dadp"]
        notes.append(f"- Max DADP: RLC {dr:.2f}x, IMC {di:.2f}x the thesis's (the thesis's IMC value is our reading "
                     "of a garbled table entry).")
    out += ["", "What the Chapter 5 rows show:", "", *notes, ""]

    # ================================================================== ch6
    conventions = [("slewing", "own"), ("clamped-mass", "own"), ("slewing", "distal"), ("clamped-mass", "distal")]
    tfs = (3, 4, 5, 6)
    ch6 = {}
    for fam, tl in conventions:
        for tf in tfs:
            name = f"ch6_tf{tf}"
            sc = scenario(name)
            base = sc.arm.links[0]
            scen = (fam, tl) == (base.mode_family, base.mode_tip_load)
            for kind in KINDS:
                ch6[fam, tl, tf, kind] = safe_run(name, kind, link_changes={"mode_family": fam, "mode_tip_load": tl},
                                                  figure=f"{name}_{kind}.png" if scen else None)
    sc6 = scenario("ch6_tf3")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s6 = parse_controller_input(sc6.input, sc6.arm)
    fam0, tl0 = sc6.arm.links[0].mode_family, sc6.arm.links[0].mode_tip_load
    out += ["## Chapter 6, Table 6-2: two flexible links (De Luca-Siciliano arm)", "",
            f"Scenarios `ch6_tf{{3,4,5,6}}.toml`: {fam0} modes, tip load `{tl0}`, fast gains by a true LQR "
            f"(`K = R^-1 B' P`) with Q = {s6.q_weight:g} x I, R = {s6.r_weight:g} x I, observer poles "
            f"{s6.observer_factor:g}x the controller's, scheduled over the elbow angle ({s6.schedule_points} points).", "",
            "| t_f (s) | controller | e1, e2, NMSE, DADP (ours) | thesis | ratio |", "|---|---|---|---|---|"]
    for tf in tfs:
        ref = scenario(f"ch6_tf{tf}").raw["reference"]
        for kind in KINDS:
            m = ch6[fam0, tl0, tf, kind]
            if "error" in m:
                out.append(f"| {tf} | {kind} | diverged: {m['error']} | {g(ref[kind])} | |")
                continue
            ours = [*m["max_abs_error"], m["nmse"], m["max_dadp"]]
            out.append(f"| {tf} | {kind.upper()} | {g(ours)} | {g(ref[kind])} | {ratio(ours, ref[kind])} |")
    # which convention fits best
    tol = {"rlc": 0.15, "imc": 0.50}  # the tolerances tests/test_slewing.py holds the scenario to
    fit = ["| modes | tip load | worst abs(RLC ratio - 1) | worst abs(IMC ratio - 1) | rms log10 ratio RLC | rms log10 ratio IMC "
           f"| within {100 * tol['rlc']:.0f}% (RLC) and {100 * tol['imc']:.0f}% (IMC) at every t_f |",
           "|---|---|---|---|---|---|---|"]
    score, worst_all = {}, {}
    for fam, tl in conventions:
        worst, rms = {}, {}
        for kind in KINDS:
            logs, w = [], 0.0
            for tf in tfs:
                m = ch6[fam, tl, tf, kind]
                if "error" in m:
                    w = np.inf
                    continue
                rr = np.array(m["max_abs_error"]) / scenario(f"ch6_tf{tf}").raw["reference"][kind][:2]
                logs += list(np.log10(rr))
                w = max(w, float(np.abs(rr - 1).max()))
            worst[kind], rms[kind] = w, float(np.sqrt(np.mean(np.square(logs)))) if logs else np.inf
        score[fam, tl], worst_all[fam, tl] = rms, worst
        ok = all(worst[k] < tol[k] for k in KINDS)
        fit.append(f"| {fam} | {tl} | {100 * worst['rlc']:.0f}% | {100 * worst['imc']:.0f}% | {rms['rlc']:.3f} "
                   f"| {rms['imc']:.3f} | {'yes' if ok else 'no'} |")
    passing = [k for k in conventions if all(worst_all[k][c] < tol[c] for c in KINDS)]
    best = {kind: min(score, key=lambda k: score[k][kind]) for kind in KINDS}
    text = (f"The RLC errors, which are the links' quasi-static deflections and so the most direct test of the "
            f"model, fit best with {best['rlc'][0]} modes and the `{best['rlc'][1]}` tip load; the IMC errors (O(eps^3), "
            f"eps = {ch6[fam0, tl0, 3, 'imc'].get('epsilon', float('nan')):.3f}) with {best['imc'][0]} / `{best['imc'][1]}`. ")
    if passing:
        text += ("Within the tolerances at every t_f: " + ", ".join(f"{f} / `{t}`" for f, t in passing) + ". ")
    own = [k for k in conventions if k[1] == "own"]
    d_own = max(abs(score[own[0]][k] - score[own[1]][k]) for k in KINDS)
    if d_own < 0.005:
        text += (f"The two families with the own tip body differ by less than {d_own:.1e} in either score: with "
                 "hubs of 0.1 kg m^2 the slewing shapes are close to clamped ones, so Table 6-2 tells the tip-load "
                 "conventions apart, not the families. ")
    if (fam0, tl0) in passing:
        text += f"The scenarios use {fam0} / `{tl0}` (the thesis's family, and a convention that meets both tolerances)."
    out += ["", "### Which mode family and tip-load convention fits Table 6-2", "",
            "Max errors e1, e2 at all four t_f, same LQR design, the four conventions:", "", *fit, "", text, ""]
    # the R weight: the earlier R = 0.01 reading against the true LQR
    old = {kind: safe_run("ch6_tf3", kind, r_weight=0.01) for kind in KINDS}
    ref3 = scenario("ch6_tf3").raw["reference"]
    cells = []
    for kind in KINDS:
        m = old[kind]
        cells.append(f"{kind.upper()} {g(m['max_abs_error'])} ({ratio(m['max_abs_error'], ref3[kind][:2])} x thesis)"
                     if "error" not in m else f"{kind.upper()} diverged")
    out += [f"With R = 0.01 I instead (a stiff fast loop) at t_f = 3 s: {'; '.join(cells)}.", ""]
    out += ["Plots: `reports/figures/<case>_{imc,rlc}.png` (the scenario rows).", ""]
    write_report("ch4_ch6.md", "\n".join(out), TOLERANCES)
    print("\n".join(out))


if __name__ == "__main__":
    main()
