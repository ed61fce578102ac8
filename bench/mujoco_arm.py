"""flexlink against MuJoCo on the ch2 Ex3 arm, both against the converged FE model (the `bench` and `fe` extras).

    python bench/mujoco_arm.py            # prints the Markdown section
    python bench/mujoco_arm.py --write    # and puts it in place of its section of bench/RESULTS.md

The reference: the FE model of `flexlink verify-fe` (Exudyn, geometrically exact 2D beams) at the
study's finest level, 32 elements per link and dt = 5e-5 s, driven by the scenario's torque (the rigid
inverse-dynamics quintic). Every run is compared with it by the largest end-effector distance over the
0.5 s move, sampled every 1 ms.

MuJoCo: each link a chain of rigid pieces joined by rotational springs (MJCF written here): ``P``
springs at the midpoints of ``P`` equal segments of length ``l = L / P`` (pieces of ``l/2, l, ..., l,
l/2``), stiffness ``EI / l``; each piece's mass and inertia those of its share of the beam; the hub
inertias and tip bodies welded at the joints and tips; the joint torques by motors on the root hinges,
held over each step (the torque at the step's midpoint); RK4 (`integrator="RK4"`). A grid of pieces and
steps; the cost is CPU time per step and per 1 ms of control (1 ms / step steps).

flexlink: the environment's step (FlexArmEnv / FlexArmVectorEnv: RK4 substeps of the compiled model,
the torque held over each 1 ms control period at its midpoint value), its cost per env-step in the
vector env's one C call over 1024 rows, and the scenario's own run (RK4 at its dt = 0.8 ms, the torque
evaluated inside each step).
"""
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from _sections import write_section  # noqa: E402

from flexlink.runtime.scenario.parse import load_scenario  # noqa: E402
from flexlink.runtime.backends.compiled import CompiledModel  # noqa: E402
from flexlink.runtime.sim.simulate import rigid_inverse_dynamics_torque, run_open_loop_compiled  # noqa: E402

HEADER = "### MuJoCo against flexlink, both against the FE model (bench/mujoco_arm.py)"
PERIOD = 1e-3


def mjcf(arm, pieces: int, dt: float) -> str:
    """The arm as rigid pieces and rotational springs (planar: hinges about z, no gravity, no contacts)."""
    def inertial(mass, com, izz):
        i = max(izz, 1e-12)
        return (f'<inertial pos="{com:.17g} 0 0" mass="{max(mass, 1e-12):.17g}" '
                f'diaginertia="{i:.17g} {i:.17g} {i:.17g}"/>')

    out = [f'<mujoco model="flexlink_arm"><option timestep="{dt:.17g}" integrator="RK4" gravity="0 0 0">'
           '<flag contact="disable"/></option><worldbody>']
    close = 0
    for i, lk in enumerate(arm.links):
        L, rho, P = lk.length, lk.mass_per_length, pieces
        seg = L / P
        lengths = [seg / 2] + [seg] * (P - 1) + [seg / 2]
        for k, s in enumerate(lengths):
            pos = 0.0 if k == 0 else lengths[k - 1]
            out.append(f'<body pos="{pos:.17g} 0 0">')
            close += 1
            if k == 0:
                out.append(f'<joint name="j{i + 1}" type="hinge" axis="0 0 1"/>')
                hub = lk.hub_inertia + (arm.hub_inertia if i == 0 else 0.0)
                if hub:
                    out.append(f'<body pos="0 0 0">{inertial(1e-12, 0.0, hub)}</body>')
            else:
                out.append(f'<joint type="hinge" axis="0 0 1" stiffness="{lk.EI / seg:.17g}"/>')
            out.append(inertial(rho * s, s / 2, rho * s ** 3 / 12))
        last = lengths[-1]
        if lk.tip_mass or lk.tip_inertia:
            out.append(f'<body pos="{last:.17g} 0 0">{inertial(lk.tip_mass, 0.0, lk.tip_inertia)}</body>')
        if i == arm.r - 1:
            out.append(f'<site name="ee" pos="{last:.17g} 0 0"/>')
        else:
            out.append(f'<body pos="{last:.17g} 0 0">')  # the next link's joint sits at this tip
            close += 1
            # the next link's first piece starts at this body's origin: lengths[k - 1] for k = 0 is 0
    out.append("</body>" * close)
    out.append("</worldbody><actuator>" + "".join(f'<motor joint="j{i + 1}" gear="1"/>' for i in range(arm.r))
               + "</actuator></mujoco>")
    return "".join(out)


def run_mujoco(arm, tau_fn, pieces: int, dt: float, t_final: float):
    """``(ee (n_out, 2) every PERIOD, cpu seconds per step)``, or ``(None, cost)`` when it blew up."""
    import mujoco
    # an unstable run is detected below from the warning counters: keep MuJoCo from printing each warning
    # and from writing MUJOCO_LOG.TXT into the working directory
    mujoco.set_mju_user_warning(lambda msg: None)
    model = mujoco.MjModel.from_xml_string(mjcf(arm, pieces, dt))
    data = mujoco.MjData(model)
    per = int(round(PERIOD / dt))
    steps = int(round(t_final / dt))
    tau = tau_fn((np.arange(steps) + 0.5) * dt)
    warn = data.warning

    def bad():
        return warn[mujoco.mjtWarning.mjWARN_BADQACC].number or warn[mujoco.mjtWarning.mjWARN_BADQVEL].number
    mujoco.mj_forward(model, data)
    ee = [data.site("ee").xpos[:2].copy()]
    t0 = time.thread_time()
    for k in range(steps):
        data.ctrl[:] = tau[k]
        mujoco.mj_step(model, data)
        if (k + 1) % per == 0:
            ee.append(data.site("ee").xpos[:2].copy())
            if bad():  # MuJoCo resets an unstable run and carries on: stop at its first warning
                return None, (time.thread_time() - t0) / (k + 1)
    cost = (time.thread_time() - t0) / steps
    ee = np.array(ee)
    if not np.all(np.isfinite(ee)) or bad():
        return None, cost
    return ee, cost


def flexlink_env_run(sc, cm, tau_fn, t_final: float):
    """The environment's integration: 1 ms periods, the torque held at its midpoint value, RK4 substeps."""
    from flexlink.runtime.envs import FlexArmTask
    task = FlexArmTask(sc, "reach", PERIOD, torque_limit=1.0)
    n = int(round(t_final / PERIOD))
    tau = tau_fn((np.arange(n) + 0.5) * PERIOD)
    x = np.zeros((1, 2 * cm.nq))
    ee = [cm.end_effector(x[:, :cm.nq], x[:, cm.nq:])[0][0]]
    for k in range(n):
        x, status, e = cm.rk4_hold(x, tau[k], task.h, task.substeps, end_effector=True)
        assert status[0] == 0
        ee.append(e[0, :2])
    # cost per env-step in one call over 1024 rows (the vector env's C call), CPU time
    X = np.zeros((1024, 2 * cm.nq))
    U = np.tile(tau[n // 3], (1024, 1))
    t0 = time.thread_time()
    reps = 20
    for _ in range(reps):
        cm.rk4_hold(X, U, task.h, task.substeps)
    cost = (time.thread_time() - t0) / (reps * 1024)
    return np.array(ee), cost, task


def main() -> str:
    from flexlink.runtime.verify.fe import simulate_fe
    from flexlink.runtime.verify.verify_fe import memo_torque

    sc = load_scenario(ROOT / "scenarios" / "ch2_ex3.toml")
    arm, inp = sc.arm, sc.input
    t_final = sc.simulation.t_final
    tau_fn, _ = rigid_inverse_dynamics_torque(arm, inp["initial"], inp["final"], inp["duration"], 5)
    t_out = np.arange(int(round(t_final / PERIOD)) + 1) * PERIOD
    print("  FE reference (32 elements per link, dt = 5e-5 s) ...", file=sys.stderr, flush=True)
    fe = simulate_fe(arm, memo_torque(tau_fn, 5e-5, t_final), t_final, 5e-5, 32, t_out)
    fe_ee = fe["ee"]

    def err(ee):
        return float(np.linalg.norm(ee - fe_ee, axis=1).max())

    from dataclasses import replace
    flex = []  # (label, env error, env cost per step, task, scenario-run error)
    for label, a in (("2 modes per link", arm),
                     ("2 modes per link, geometric stiffening", arm.with_links(geometric_stiffening=True))):
        s2 = replace(sc, arm=a)
        cm = CompiledModel(a)
        env_ee, env_cost, task = flexlink_env_run(s2, cm, tau_fn, t_final)
        run = run_open_loop_compiled(cm, inp, t_final, dt=sc.simulation.dt, output_dt=PERIOD)
        run_ee = np.stack([np.interp(t_out, run.t, run.ee[:, j]) for j in range(2)], axis=1)
        flex.append((label, err(env_ee), env_cost, task, err(run_ee)))

    rows = []
    for pieces in (2, 4, 8, 16):
        for dt in (2.5e-4, 1.25e-4, 6.25e-5):
            print(f"  MuJoCo: {pieces} pieces per link, dt = {dt:g} s ...", file=sys.stderr, flush=True)
            ee, cost = run_mujoco(arm, tau_fn, pieces, dt, t_final)
            rows.append((pieces, dt, None if ee is None else err(ee), cost))

    import mujoco
    out = [HEADER, "",
           f"ch2 Ex3 arm, the scenario's 0.5 s quintic move (rigid inverse-dynamics torques); the error is the "
           f"largest end-effector distance from the FE model (32 elements per link, dt = 5e-5 s; the study's "
           f"last refinement changed the end effector by 8e-6 m) over the move, sampled every 1 ms. MuJoCo "
           f"{mujoco.__version__}, RK4; costs in CPU time of one thread, {os.cpu_count()} shared cores.", "",
           "| model | step | end-effector error (m) | per step | per 1 ms of control | env-steps/s at 1 ms |",
           "|---|---|---|---|---|---|",
           ]
    for label, e_env, cost, task, e_run in flex:
        out.append(f"| flexlink, {label}: the environment's step ({task.substeps} RK4 substeps, torque held 1 ms; "
                   f"one C call over 1024 rows) | {task.h:g} s | {e_env:.2e} | {cost / task.substeps * 1e6:.2f} us | "
                   f"{cost * 1e6:.2f} us | {1 / cost:,.0f} |")
        out.append(f"| flexlink, {label}: the scenario's run (RK4, the torque inside each step) | "
                   f"{sc.simulation.dt:g} s | {e_run:.2e} | | | |")
    for pieces, dt, e, cost in rows:
        per_ms = cost * PERIOD / dt
        es = "blew up" if e is None else f"{e:.2e}"
        out.append(f"| MuJoCo, {pieces} pieces per link | {dt:g} s | {es} | {cost * 1e6:.2f} us | "
                   f"{per_ms * 1e6:.1f} us | {1 / per_ms:,.0f} |")
    out.append("")
    for label, e_env, cost, _, _ in flex:
        best = [(c * PERIOD / dt, p, dt, e) for p, dt, e, c in rows if e is not None and e <= e_env]
        if best:
            c, p, dt, e = min(best)
            out.append(f"- At the accuracy of flexlink's environment with {label} ({e_env:.2e} m) or better, the "
                       f"cheapest MuJoCo run of the grid is {p} pieces per link at dt = {dt:g} s ({e:.2e} m): "
                       f"{c * 1e6:.1f} us per 1 ms of control against flexlink's {cost * 1e6:.2f} us, "
                       f"{c / cost:.0f}x.")
        else:
            out.append(f"- No MuJoCo run of the grid reaches the accuracy of flexlink's environment with {label} "
                       f"({e_env:.2e} m).")
    out.append("")
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    if sys.argv[1:] not in ([], ["--write"]):
        sys.exit("usage: bench/mujoco_arm.py [--write]")
    s = main()
    print(s)
    if sys.argv[1:] == ["--write"]:
        write_section(HEADER, s)
