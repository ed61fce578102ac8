"""Thesis Chapter 2 / Chapter 3 model cases beside the thesis's numbers -> reports/ch2_ch3.md.

Runs scenarios/ch2_ex1.toml, ch2_ex3.toml, ch2_ex3_ocr_ei.toml (numeric path), the ch3 Ex2 zeros
and the Appendix 2.VI frequencies; every number and result-dependent sentence is computed here, the
thesis's numbers come from the scenario files' `reference` tables.
"""
import re
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "reports"))

from _report import write_report  # noqa: E402

from flexlink.runtime.model.analysis import (frequencies, linear_second_order, linear_state_space, rosenbrock_zeros,  # noqa: E402
                              transmission_zeros)
from flexlink.runtime.model.arm import Arm  # noqa: E402
from flexlink.runtime.control.inversion import closed_loop_matrix  # noqa: E402
from flexlink.runtime.scenario.controllers import parse_redefinition_input  # noqa: E402
from flexlink.runtime.model.modes import beam_fe_frequencies  # noqa: E402
from flexlink.runtime.app.errors import RunError  # noqa: E402
from flexlink.runtime.scenario.run import run_scenario  # noqa: E402
from flexlink.runtime.scenario.parse import ScenarioError, load_scenario  # noqa: E402
from flexlink.runtime.sim.simulate import deviation_index  # noqa: E402

# every number is compared to one unit in its last printed digit (reports/_report.py)
TOLERANCES = []


def run(name, **override):
    """The scenario on the numeric path through the run API ``flexlink simulate`` uses (its checks,
    its errors), with the study's simulation settings."""
    sc = load_scenario(ROOT / "scenarios" / f"{name}.toml")
    s = sc.simulation
    for k, v in override.items():
        setattr(s, k, v)
    return sc, run_scenario(sc, "numeric", say=lambda m: None).result


def failure(exc):
    """A failed run's row text: what stopped it and when (from the project's one-line message)."""
    msg = str(exc)
    when = re.search(r"at t = ([-+0-9.e]+) s", msg)
    kind = ("left the model's range" if "left its range" in msg else "blew up" if "blew up" in msg
            else "refused" if isinstance(exc, ScenarioError) else "failed")
    return kind + (f" at t = {float(when.group(1)):.3f} s" if when else "")


def main():
    out = ["# Thesis Chapters 2 and 3: model cases beside the thesis", "",
           "Made by `reports/reproduce_ch2_ch3.py`; numeric path, RK4 at "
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
            except (RunError, ScenarioError, FloatingPointError) as exc:  # the project's errors: a row
                sc, dev, mx = load_scenario(ROOT / "scenarios" / f"{name}.toml"), "diverged", failure(exc)
            ref = sc.raw.get("reference", {})
            tm = ref.get("deviation_index_model", "")
            tf = ref.get("deviation_index_fea", ref.get("deviation_index_fea_10_elements", ""))
            out.append(f"| {name} | {sc.arm.links[0].EI:g} | {integ} | {dev} | {mx} | {tm} | {tf} |")
    rows_dev = {}
    for line in out:
        cells = [c.strip() for c in line.split("|")[1:-1]]
        if len(cells) == 7 and cells[0].startswith("ch2_"):
            rows_dev[cells[0], cells[2]] = cells
    out += ["", "## ch3 Example 2: transmission zeros (tip arc displacement / torque)", ""]
    sc2 = load_scenario(ROOT / "scenarios" / "ch3_ex2.toml")
    cm2 = load_scenario(ROOT / "scenarios" / "ch3_ex2_clamped_mass.toml")
    ref = [complex(a, b) for a, b in sc2.raw["reference"]["zeros"]]
    # the Rayleigh convention: omega_1 = the joint-free frequency (ours) or the clamped link's first one
    arm_c = cm2.arm
    w_free = 2 * np.pi * frequencies(arm_c)["free_hz"][0]
    w_link = arm_c.link_frequencies(0)[0]
    M, D, K, b = linear_second_order(arm_c)
    D_alt = D * (w_free / w_link)  # Rayleigh damping beta K with beta = 2 zeta / omega_1
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    A_alt = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ D_alt]])
    B_alt = np.concatenate([np.zeros(n), Minv @ b])[:, None]
    C_alt = np.concatenate([[arm_c.links[0].length], arm_c.integrals(0).phiL, np.zeros(n)])[None, :]
    cols = {"slewing (ch3_ex2.toml)": transmission_zeros(sc2.arm),
            "clamped-mass (ch3_ex2_clamped_mass.toml)": transmission_zeros(cm2.arm),
            "clamped-mass, omega_1 = clamped link's first frequency": rosenbrock_zeros(A_alt, B_alt, C_alt)}
    out += ["| thesis | " + " | ".join(cols) + " |", "|---|" + "---|" * len(cols)]
    worst = {k: 0.0 for k in cols}
    for r in ref:
        cells = []
        for k, z in cols.items():
            w = min(z, key=lambda w: abs(w - r))
            worst[k] = max(worst[k], abs(w - r) / abs(r))
            cells.append(f"{w.real:+.3f} {w.imag:+.3f}i ({abs(w - r) / abs(r):.2%})")
        out.append(f"| {r.real:+.2f} {r.imag:+.2f}i | " + " | ".join(cells) + " |")
    out += ["", "## Appendix 2.VI: free-hub link, first five natural frequencies (Hz)", ""]
    sc = load_scenario(ROOT / "scenarios" / "app2_6_frequencies.toml")
    lk = sc.arm.links[0]
    fe_ref = beam_fe_frequencies(lk.length, lk.mass_per_length, lk.EI, lk.tip_mass, lk.tip_inertia,
                                 n_elements=400, count=5, hub_inertia=sc.arm.hub_inertia) / (2 * np.pi)
    out += [f"Assumed modes of the `{lk.mode_family}` family (the scenario's), and two `slewing` modes (the "
            "free-hub link's own eigenfunctions).", "",
            f"| mode | converged FE (400 el.) | 10 Hermite el. | {lk.mode_family} n=2 | n=5 | n=8 | slewing n=2 |",
            "|---|---|---|---|---|---|---|"]
    fe10 = beam_fe_frequencies(lk.length, lk.mass_per_length, lk.EI, lk.tip_mass, lk.tip_inertia,
                               n_elements=10, count=5, hub_inertia=sc.arm.hub_inertia) / (2 * np.pi)
    cols = {}
    for n in (2, 5, 8):
        cols[n] = frequencies(sc.arm.with_links(modes=n))["free_hz"]
    cols["s"] = frequencies(sc.arm.with_links(modes=2, mode_family="slewing"))["free_hz"]
    for k in range(5):
        cells = [f"{cols[n][k]:.3f}" if k < len(cols[n]) else "-" for n in (2, 5, 8, "s")]
        out.append(f"| {k + 1} | {fe_ref[k]:.3f} | {fe10[k]:.3f} | " + " | ".join(cells) + " |")

    # ------------------------------------------------------------------ reading the gaps (computed)
    gaps = ["", "## Reading the gaps", ""]
    spec2 = parse_redefinition_input(sc2.input, sc2.arm)
    fast_of = lambda arm: float(np.min(np.linalg.eigvals(closed_loop_matrix(
        *linear_state_space(Arm(arm.links, 0.0, arm.hub_inertia, "linear"))[:2], spec2["kp"], spec2["kd"])).real))
    fast_sl, fast_cm = fast_of(sc2.arm), fast_of(cm2.arm)
    fast_th = min(a for a, _ in sc2.raw["reference"]["closed_loop_eigenvalues"])
    k_sl, k_cm, k_alt = list(worst)
    gaps.append(f"- **ch3 Ex2 zeros**: within {worst[k_sl]:.2%} on slewing modes and {worst[k_cm]:.2%} on clamped-mass "
                f"modes, with the Rayleigh factor `2 zeta / omega_1` taking `omega_1` as the arm's first joint-free "
                f"frequency ({w_free / (2 * np.pi):.2f} Hz on the clamped-mass variant). With the clamped link's first "
                f"frequency ({w_link / (2 * np.pi):.2f} Hz) the damping is {w_free / w_link:.0f}x larger and the zeros "
                f"are {worst[k_alt]:.0%} off. On slewing modes (the thesis's) the fastest closed-loop root with the "
                f"joint PD is {fast_sl:.1f} against the thesis's {fast_th:.1f}, on clamped-mass modes {fast_cm:.0f} "
                "(reports/ch3.md).")
    e1r, e1a = rows_dev.get(("ch2_ex1", "rk4")), rows_dev.get(("ch2_ex1", "adaptive"))
    sc1 = load_scenario(ROOT / "scenarios" / "ch2_ex1.toml")
    f12 = frequencies(sc1.arm)["links_hz"][0][1]
    wdt = 2 * np.pi * f12 * sc1.simulation.dt
    if e1r and e1a and e1r[3] != "diverged":
        gaps.append(f"- **ch2 Ex1** (bang-bang; our choice of amplitudes, the thesis prints none): deviation index "
                    f"{e1r[3]} (RK4) / {e1a[3]} (DOP853) against the thesis's {e1r[5]}; it depends on the amplitudes "
                    f"and on the window, so it is an order-of-magnitude check only. Link 1's second mode ({f12:.0f} Hz) "
                    f"has omega dt = {wdt:.2f} at the thesis's step, where RK4 is already dissipative; we report both.")
    e3r, e3a = rows_dev.get(("ch2_ex3", "rk4")), rows_dev.get(("ch2_ex3", "adaptive"))
    if e3r and e3a:
        sc3, res3 = run("ch2_ex3", t_final=1.5)
        Dd = res3.deviation
        win = {T: deviation_index(res3.t[res3.t <= T + 1e-12], Dd[res3.t <= T + 1e-12]) for T in (0.5, 1.0, 1.5)}
        gaps.append(f"- **ch2 Ex3** gives {e3r[3]} (RK4) / {e3a[3]} (DOP853) against the thesis's {e3r[5]} for the same "
                    f"torques. The index depends on the window of (2-55): continuing the same run, it is "
                    f"{win[1.0]:.3f} over 1.0 s and {win[1.5]:.3f} over 1.5 s ({win[0.5]:.3f} over the 0.5 s manoeuvre). "
                    "The SFLMB+NOC model equals an independent brute-force Lagrangian (tests), and reports/fe.md "
                    "compares it with a geometrically exact FE of the same arm.")
    eo = rows_dev.get(("ch2_ex3_ocr_ei", "adaptive"))
    eor = rows_dev.get(("ch2_ex3_ocr_ei", "rk4"))
    if eo and eor:
        if eo[3] == "diverged":
            gaps.append(f"- **The literal OCR EI ({eo[1]} N m^2)**: with the 2 kg payload on 0.5 m links the arm "
                        f"{eo[4]} with DOP853 (a tip deflection larger than its link, or a non-finite state) and "
                        f"{eor[4]} with RK4 at the thesis's step: it cannot be the thesis's arm.")
        else:
            gaps.append(f"- **The literal OCR EI ({eo[1]} N m^2)**: the 2 kg payload's deviation from the rigid "
                        f"shadow peaks at {float(eo[4]) / 1e3:.2f} m on 0.5 m links"
                        + (", and RK4 at the thesis's step diverges" if eor[3] == "diverged" else "")
                        + ": it cannot be the thesis's arm.")
    rel8 = max(abs(cols[8][k] / fe_ref[k] - 1) for k in range(5))
    rels = max(abs(cols["s"][k] / fe_ref[k] - 1) for k in range(2))
    # The reference is a 400-element FE eigenproblem: its stiffness matrix's condition number grows as
    # n^4 (~1e10 here), so its eigenvalues carry ~1e10 eps ~ 1e-6 of rounding, which differs between
    # CPUs (4.5e-06 on one, 3.4e-07 on another). Below that floor the agreement is shown as the floor.
    floor = 1e-5
    rels_text = f"within {rels:.1e}" if rels >= floor else f"to the reference's own accuracy (within {floor:g})"
    gaps.append(f"- **Appendix 2.VI**: with 8 {lk.mode_family} modes the free-hub frequencies match the converged FE "
                f"to {rel8:.2%} over the first five; two modes give the first within "
                f"{abs(cols[2][0] / fe_ref[0] - 1):.2%} and the second {cols[2][1] / fe_ref[1] - 1:+.0%} "
                f"(Ritz values are upper bounds). Two slewing modes give the first two {rels_text}: they are "
                "this link's exact eigenfunctions.")
    out += gaps
    text = "\n".join(out) + "\n"
    write_report("ch2_ch3.md", text, TOLERANCES)
    print(text)


if __name__ == "__main__":
    main()
