"""The spin-up beam with and without geometric stiffening, against the FE model -> reports/spin_up.md
and reports/figures/spin_up_*.png; plus the gravity pre-stress of a hanging and an upright link.

Every number and sentence of the report is produced here."""
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "reports"))

from _report import out_dir, write_report  # noqa: E402

OUT = out_dir()
# every number is compared to one unit in its last printed digit (reports/_report.py)
TOLERANCES: list = []

from flexlink.runtime.model.arm import Arm, Link  # noqa: E402
from flexlink.runtime.verify.fe_prescribed import cantilever_frequencies_gravity, simulate_fe_prescribed  # noqa: E402
from flexlink.runtime.model.numeric import NumericModel  # noqa: E402
from flexlink.runtime.sim.prescribed import SpinUp, held_joint_frequencies, run_prescribed, tip_deflections  # noqa: E402
from flexlink.runtime.scenario.parse import load_scenario  # noqa: E402

OMEGAS = (4.0, 6.0, 10.0)
T_FINAL = 20.0
OUT_DT = 0.02
FE_MESHES = ((8, 0.01), (16, 0.005), (32, 0.0025))


def say(msg):
    print(msg, file=sys.stderr, flush=True)


def main():
    sc = load_scenario(ROOT / "scenarios" / "spin_up.toml")
    base = sc.arm.links[0]
    T = sc.input["ramp_time"]
    t_out = np.round(np.arange(0.0, T_FINAL + 1e-9, OUT_DT), 10)
    figs = OUT / "figures"
    figs.mkdir(parents=True, exist_ok=True)
    figs.mkdir(parents=True, exist_ok=True)
    w1 = Arm([base]).link_frequencies(0)[0]

    out = ["# The spin-up beam: geometric stiffening against finite elements", "",
           f"Made by `reports/reproduce_spin_up.py`. Beam of "
           f"`scenarios/spin_up.toml`: L = {base.length:g} m, rho A = {base.mass_per_length:g} kg/m, "
           f"EI = {base.EI:g} N m^2, clamped to a hub whose angle is prescribed "
           f"(theta(t) = (W/T)[t^2/2 + (T/2 pi)^2 (cos(2 pi t/T) - 1)] for t <= T = {T:g} s, then W (t - T/2)); "
           f"first clamped bending frequency {w1:.3f} rad/s. Model: the assumed-mode plant with clamped-free modes, "
           "the hub joint driven exactly (`[input] type = \"prescribed_motion\"`), DOP853 (rtol 1e-8) on the "
           "numeric path. FE: geometrically exact 2D beams (Exudyn), the hub rotation imposed by a constraint, "
           "generalized-alpha (spectral radius 0.9). The quantity compared is the tip deflection in the hub frame "
           "(the tip's distance from the hub's tangent line; in the model w(L) = sum_j lam_1_j since phi_j(L) = 1).",
           ""]

    # ---------------------------------------------------------------- FE convergence
    say("FE runs ...")
    fe = {}
    out += ["## FE mesh and step", "", "| W (rad/s) | elements, dt | peak abs v (m) | max abs change vs the coarser run (m) |",
            "|---|---|---|---|"]
    for W in OMEGAS:
        prev = None
        for ne, dt in FE_MESHES:
            r = simulate_fe_prescribed(Arm([base]), SpinUp(W, T), T_FINAL, dt, ne, t_out)
            v = r["deflection"][:, 0]
            change = "" if prev is None else f"{np.abs(v - prev).max():.2e}"
            out.append(f"| {W:g} | {ne}, {dt:g} s | {np.abs(v).max():.4f} | {change} |")
            prev = v
        fe[W] = prev
    ne_f, dt_f = FE_MESHES[-1]
    out += ["", f"The comparisons below use the finest FE run ({ne_f} elements, dt = {dt_f:g} s).", ""]

    # ---------------------------------------------------------------- model with / without stiffening
    say("model runs ...")
    rows, runs = [], {}
    for W in OMEGAS:
        for n in (2, 3, 4):
            for gs in (True, False):
                if not gs and n != 3:
                    continue
                arm = Arm([Link(base.length, base.mass_per_length, base.EI, modes=n, mode_family="clamped-free",
                                geometric_stiffening=gs)])
                spec = {"joint": 1, "profile": "spin_up", "omega": W, "ramp_time": T}
                t0 = time.perf_counter()
                pr = run_prescribed(NumericModel(arm), arm, spec, T_FINAL, method="adaptive", output_dt=OUT_DT)
                wall = time.perf_counter() - t0
                v = tip_deflections(arm, pr.result.q)[:, 0]
                runs[W, n, gs] = (pr, v)
                peak_fe = np.abs(fe[W]).max()
                k = pr.result.t.size
                if pr.diverged:
                    rows.append((W, n, gs, f"diverged at t = {pr.t_diverged:.2f} s", "", "",
                                 f"{np.abs(pr.result.tau).max():.0f} (until then)", wall))
                else:
                    peak = np.abs(v).max()
                    rows.append((W, n, gs, f"{peak:.4f}", f"{100 * (peak - peak_fe) / peak_fe:+.2f} %",
                                 f"{100 * np.abs(v - fe[W][:k]).max() / peak_fe:.2f} %",
                                 f"{np.abs(pr.result.tau).max():.0f}", wall))
    out += ["## Tip deflection: model against FE", "",
            "| W (rad/s) | modes | stiffening | peak abs v (m) | peak vs FE | max abs (v - v_FE) / FE peak | max abs hub torque (N m) |",
            "|---|---|---|---|---|---|---|"]
    for W, n, gs, peak, dpk, dv, tau, wall in rows:
        out.append(f"| {W:g} | {n} | {'on' if gs else 'off'} | {peak} | {dpk} | {dv} | {tau} |")
    out += ["", "| W (rad/s) | FE peak abs v (m) | at t (s) | FE v at t = 20 s (m) |", "|---|---|---|---|"]
    for W in OMEGAS:
        k = int(np.argmax(np.abs(fe[W])))
        out.append(f"| {W:g} | {np.abs(fe[W]).max():.4f} | {t_out[k]:.2f} | {fe[W][-1]:+.4f} |")
    worst_pk = max(abs(float(r[4].rstrip(' %'))) for r in rows if r[2] and r[4])
    worst_v = max(float(r[5].rstrip(' %')) for r in rows if r[2] and r[5])
    div = [r for r in rows if not r[2]]
    out += ["", f"With stiffening, over W = {', '.join(f'{w:g}' for w in OMEGAS)} rad/s and 2-4 modes, the model's peak "
            f"is within {worst_pk:.2f} % of the FE peak and the whole v(t) within {worst_v:.2f} % of the FE peak "
            f"(the targets: 3 % and 5 %). The literature's peak at W = 6 rad/s is about 0.57 m; the FE gives "
            f"{np.abs(fe[6.0]).max():.3f} m. Without stiffening the model loses its bending stiffness to the "
            f"centrifugal softening (-W^2 Phi) once W exceeds {w1:.2f} rad/s: "
            + "; ".join(f"W = {r[0]:g}: {r[3]}" for r in div)
            + ". The run stops where a tip deflection exceeds the link length (`run_prescribed` returns the run up "
              "to there with `diverged` set; `flexlink simulate` fails with one line and writes nothing).", ""]

    # ---------------------------------------------------------------- figures
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(len(OMEGAS), 1, figsize=(9, 3.2 * len(OMEGAS)), sharex=True)
    for a, W in zip(ax, OMEGAS):
        a.plot(t_out, fe[W], "k", lw=2.2, alpha=0.5, label=f"FE ({ne_f} elements)")
        for n in (2, 3, 4):
            pr, v = runs[W, n, True]
            a.plot(pr.result.t, v, "--", lw=1, label=f"model, stiffening, {n} modes")
        pr, v = runs[W, 3, False]
        a.plot(pr.result.t, v, ":", color="r", label="model, no stiffening, 3 modes"
               + (f" (diverged at {pr.t_diverged:.1f} s)" if pr.diverged else ""))
        lim = 1.6 * np.abs(fe[W]).max()
        a.set_ylim(-lim, lim)
        a.set(ylabel="tip deflection (m)", title=f"W = {W:g} rad/s")
        a.grid(alpha=0.3)
        a.legend(fontsize=7, loc="upper right")
    ax[-1].set_xlabel("t (s)")
    fig.tight_layout()
    fig.savefig(figs / "spin_up_deflection.png", dpi=110)
    plt.close(fig)
    out += ["![tip deflection](figures/spin_up_deflection.png)", "",
            "(The no-stiffening curve leaves the plotted range before it stops.)", ""]
    fig, a = plt.subplots(figsize=(9, 3.5))
    for W in OMEGAS:
        pr, _ = runs[W, 3, True]
        a.plot(pr.result.t, pr.result.tau[:, 0], label=f"W = {W:g} rad/s")
    a.set(xlabel="t (s)", ylabel="hub torque tau_1 (N m)", title="driven joint's torque (model, stiffening, 3 modes)")
    a.grid(alpha=0.3)
    a.legend()
    fig.tight_layout()
    fig.savefig(figs / "spin_up_torque.png", dpi=110)
    plt.close(fig)
    out += ["![hub torque](figures/spin_up_torque.png)", ""]

    # ---------------------------------------------------------------- gravity pre-stress
    say("gravity pre-stress ...")
    g = 9.81
    out += ["## Gravity pre-stress: first frequency of the clamped link", "",
            f"The same link clamped at its hub, g = {g:g} m/s^2 (rho A g L^3 / EI = "
            f"{base.mass_per_length * g * base.length**3 / base.EI:.3f}), linearized about its static equilibrium "
            "(model: `flexlink.runtime.sim.prescribed.held_joint_frequencies`; FE: static solution, then the eigenvalues of "
            f"the linearization there). Clamped without gravity: {w1:.4f} rad/s.", "",
            "| configuration | model, no stiffening (rad/s) | model, stiffening, 2 / 3 / 4 modes (rad/s) | FE 16 / 32 elements (rad/s) | model (4 modes) vs FE 32 |",
            "|---|---|---|---|---|"]
    for name, ang in (("hanging", -np.pi / 2), ("upright", np.pi / 2)):
        off = held_joint_frequencies(NumericModel(Arm([Link(base.length, base.mass_per_length, base.EI, modes=3,
                                                             mode_family="clamped-free")], gravity=g)), [ang])[0][0]
        on = [held_joint_frequencies(NumericModel(Arm([Link(base.length, base.mass_per_length, base.EI, modes=n,
                                                            mode_family="clamped-free", geometric_stiffening=True)],
                                                       gravity=g)), [ang])[0][0] for n in (2, 3, 4)]
        f16, f32 = (cantilever_frequencies_gravity(base, g, ang, ne, 1)[0] for ne in (16, 32))
        out.append(f"| {name} | {off:.4f} | {' / '.join(f'{x:.4f}' for x in on)} | {f16:.4f} / {f32:.4f} "
                   f"| {100 * (on[-1] - f32) / f32:+.3f} % |")
    out += ["", "With stiffening the hanging link's first frequency rises and the upright one's falls, as the FE "
            "model's do; without it the assumed-mode model has no gravity pre-stress at all (the frequency stays "
            "at the clamped value in both positions).", ""]
    # ---------------------------------------------------------------- range of the second-order model
    arm = Arm([Link(base.length, base.mass_per_length, base.EI, modes=3, mode_family="clamped-free",
                    geometric_stiffening=True)])
    nm = NumericModel(arm)

    def min_eig(a):
        q = np.zeros(arm.nq)
        q[1] = a
        return np.linalg.eigvalsh(nm.mass_matrix(q)[0]).min()

    lo, hi = 0.0, 2.0 * base.length
    if min_eig(hi) < 0:
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if min_eig(mid) > 0 else (lo, mid)
        limit = f"up to a first-mode tip deflection of {lo:.2f} m ({100 * lo / base.length:.0f} % of L)"
    else:
        limit = f"beyond a first-mode tip deflection of {hi:.0f} m"
    q = np.zeros(arm.nq)
    q[1:] = [0.9, 0.05, -0.01]
    nm_off = NumericModel(Arm([Link(base.length, base.mass_per_length, base.EI, modes=3, mode_family="clamped-free")]))
    same_ff = np.array_equal(nm.mass_matrix(q)[0][1:, 1:], nm_off.mass_matrix(q)[0][1:, 1:])
    out += ["## Range of the model", "",
            "The foreshortening enters the energies to second order in the link's own modal coordinates (the "
            "order of the strain energy); the hub-row inertia loses lam' (Eg + mt L PsiL) lam (the dropped "
            "fourth-order terms would restore it), so the full mass matrix of a free hub is positive definite only "
            f"for moderate slopes: for this beam (3 modes, no hub inertia; a hub inertia widens the range) {limit}. The prescribed-motion runs solve with the modal "
            "block of the mass matrix only, which the stiffening leaves "
            + ("unchanged for a fixed base (checked at a deflected state: identical entries)" if same_ff else
               "changed (checked at a deflected state)")
            + f", so the spin-up peaks above ({np.abs(fe[OMEGAS[-1]]).max() / base.length * 100:.0f} % of L at most) "
            "are not limited by it; a free-hub run with deflections of that size would be.", ""]
    write_report("spin_up.md", "\n".join(out) + "\n", TOLERANCES)
    say("wrote reports/spin_up.md")


if __name__ == "__main__":
    main()
