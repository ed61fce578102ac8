"""`make bench`: writes bench/RESULTS.md. Every ratio is against the numeric path, measured in the same run.

Tables: (1) per-evaluation cost of M and of forward dynamics on the ch2 arm (r = 2, n = 2) for every
evaluation path; (2) whole simulations through the C loop against the numeric path; (3) scaling over
topologies (bench/scaling.py, run in a subprocess with a private cache); the closed loop against the plant
alone; verify-fe against one standalone FE run (bench/verify_fe.py, in a subprocess); one state per call
through the old per-call conversions against the preallocated buffers; the emission with M and F CSE'd once and the split compile units
(bench/emission.py, bench/compile_units.py, in subprocesses).
"""
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from flexlink.runtime.backends.compiled import CompiledModel  # noqa: E402
from flexlink.runtime.model.numeric import NumericModel  # noqa: E402
from flexlink.runtime.scenario.parse import load_scenario  # noqa: E402
from flexlink.runtime.sim.simulate import open_loop_input, run_open_loop, run_open_loop_compiled  # noqa: E402


def per_call(fn, min_time=0.3):
    """Best-of-3 mean time of ``fn()`` over enough repetitions to fill ``min_time``."""
    fn()
    reps, t = 1, 0.0
    while True:
        t0 = time.perf_counter()
        for _ in range(reps):
            fn()
        t = time.perf_counter() - t0
        if t > min_time / 3:
            break
        reps *= 4
    best = t
    for _ in range(2):
        t0 = time.perf_counter()
        for _ in range(reps):
            fn()
        best = min(best, time.perf_counter() - t0)
    return best / reps


def evaluation_table(sc):
    from flexlink.codegen.chain import Topology
    from flexlink.codegen.evaluate import lambdify_model
    from flexlink.codegen.generate import derive
    from flexlink.runtime.backends.casadi_backend import CasadiCompiled, casadi_functions

    arm = sc.arm
    nm, cm = NumericModel(arm), CompiledModel(arm)
    lib = cm.lib
    nq, r = arm.nq, arm.r
    rng = np.random.default_rng(0)
    q, qd, u = rng.normal(size=nq) * [1, 1, .01, .01, .01, .01], rng.normal(size=nq), rng.normal(size=r)
    p = cm.p
    N = 10000
    Q = np.ascontiguousarray(rng.normal(size=(N, nq)) * 0.01)
    QD, U = np.ascontiguousarray(rng.normal(size=(N, nq))), np.ascontiguousarray(rng.normal(size=(N, r)))
    out_M, out_a = np.empty(nq * nq), np.empty(nq)
    P = lib.ptr
    pq, pqd, pu, pp, pM, pa = P(q), P(qd), P(u), P(p), P(out_M), P(out_a)
    fM, ffd = lib.fn("mass_matrix"), lib.fn("forward_dynamics")
    cas = casadi_functions(lib.topology.name)
    gM, gfd = CasadiCompiled(lib.topology.name, "mass_matrix"), CasadiCompiled(lib.topology.name, "forward_dynamics")
    lam = lambdify_model(derive(Topology(arm.modes, False)), which=("M", "F", "K"))
    Kq, B = nm.Kq, nm.B

    def lambdify_fd():
        M = lam["M"](q, qd, p)
        F = lam["F"](q, qd, p).ravel()
        return np.linalg.solve(M, B @ u - F - Kq @ q)

    rows = {
        "generated C via cffi, single call": (lambda: fM(pq, pqd, pp, pM), lambda: ffd(pq, pqd, pu, pp, pa)),
        "generated C, CompiledModel (numpy in/out), single": (lambda: cm.mass_matrix(q), lambda: cm.forward_dynamics(q, qd, u)),
        "generated C, batched over 10 000 (per state)": (lambda: cm.mass_matrix(Q), lambda: cm.forward_dynamics(Q, QD, U)),
        "CasADi SX Function call": (lambda: cas["mass_matrix"](q, qd, p), lambda: cas["forward_dynamics"](q, qd, u, p)),
        "CasADi-generated C via cffi": (lambda: gM(q, qd, p), lambda: gfd(q, qd, u, p)),
        "sympy lambdify (CSE)": (lambda: lam["M"](q, qd, p), lambdify_fd),
        "numeric path, single": (lambda: nm.mass_matrix(q), lambda: nm.forward_dynamics(q, qd, u)),
        "numeric path, batched over 10 000 (per state)": (lambda: nm.mass_matrix(Q), lambda: nm.forward_dynamics(Q, QD, U)),
    }
    res = {}
    for name, (fm, ff) in rows.items():
        div = N if "batched" in name else 1
        res[name] = (per_call(fm) / div, per_call(ff) / div)
        print(f"  {name}: {res[name][0] * 1e9:.0f} ns, {res[name][1] * 1e9:.0f} ns", file=sys.stderr, flush=True)
    ref = res["numeric path, single"]
    lines = [f"### Per evaluation, ch2 arm (r = 2, n = 2, nq = {nq}), model `{lib.topology.name}`\n",
             "| path | M (ns) | M: numeric single / this | forward dynamics (ns) | fwd dyn: numeric single / this |",
             "|---|---|---|---|---|"]
    for name, (tm, tf) in res.items():
        lines.append(f"| {name} | {tm * 1e9:,.0f} | {ref[0] / tm:,.0f}x | {tf * 1e9:,.0f} | {ref[1] / tf:,.0f}x |")
    return "\n".join(lines) + "\n", res


def _single_calls_before(cm):
    """``CompiledModel.forward_dynamics`` / ``state_derivative`` on one state as they were before the
    preallocated buffers and pre-cast pointers (the same code, kept here for the before rows): a dict of buffers, slice assignments, five C
    arguments, the output sliced, copied and reshaped."""
    ffi, nq = cm.lib.ffi, cm.nq
    bufs = {k: np.zeros(n) for k, n in (("x", 2 * nq), ("u", cm.r), ("out", 2 * nq))}
    ptr = {k: ffi.cast("double *", ffi.from_buffer(b)) for k, b in bufs.items()}
    ptr["p"] = ffi.cast("double *", ffi.from_buffer(cm.p))
    ptr["qd"] = ptr["x"] + nq
    one = (bufs, ptr, cm.lib.fn("state_derivative"), cm.lib.fn("forward_dynamics"))

    def forward_dynamics(q, qd, tau, p=None):
        if p is None and type(q) is np.ndarray and type(qd) is np.ndarray and q.shape == qd.shape == (cm.nq,):
            bufs, ptr, _, fd = one
            nq = cm.nq
            bufs["x"][:nq] = q
            bufs["x"][nq:] = qd
            bufs["u"][:] = tau
            if fd(ptr["x"], ptr["qd"], ptr["u"], ptr["p"], ptr["out"]):
                raise RuntimeError("forward dynamics: the mass matrix of row 0 is not positive definite")
            return bufs["out"][:nq].copy()[None, :]
        raise NotImplementedError

    def state_derivative(x, u):
        bufs, ptr, fx, _ = one
        bufs["x"][:] = x
        bufs["u"][:] = u
        if fx(ptr["x"], ptr["u"], ptr["p"], ptr["out"]):
            raise RuntimeError("state_derivative: the mass matrix is not positive definite")
        return bufs["out"].copy()

    return forward_dynamics, state_derivative


def single_call_table(sc):
    """One state per call (solve_ivp's way): the raw C call, and CompiledModel's forward_dynamics and
    state_derivative with per-call conversions and with preallocated buffers, interleaved, best of 3 each."""
    arm = sc.arm
    cm = CompiledModel(arm)
    nq, r = arm.nq, arm.r
    rng = np.random.default_rng(0)
    q, qd, u = rng.normal(size=nq) * 0.01, rng.normal(size=nq), rng.normal(size=r)
    x = np.concatenate([q, qd])
    fd_before, sd_before = _single_calls_before(cm)
    for a, b in ((fd_before(q, qd, u), cm.forward_dynamics(q, qd, u)), (sd_before(x, u), cm.state_derivative(x, u))):
        assert np.array_equal(a, b) and a.shape == b.shape  # the same C arithmetic, the same result
    P = cm.lib.ptr
    out = np.empty(nq)
    pq, pqd, pu, pp, pa = P(q), P(qd), P(u), P(cm.p), P(out)
    ffd = cm.lib.fn("forward_dynamics")
    rows = {"raw C forward_dynamics via cffi (pre-cast pointers)": lambda: ffd(pq, pqd, pu, pp, pa),
            "CompiledModel.forward_dynamics(q, qd, tau), before": lambda: fd_before(q, qd, u),
            "CompiledModel.forward_dynamics(q, qd, tau), after": lambda: cm.forward_dynamics(q, qd, u),
            "CompiledModel.state_derivative(x, u), before": lambda: sd_before(x, u),
            "CompiledModel.state_derivative(x, u), after": lambda: cm.state_derivative(x, u)}
    best = {k: float("inf") for k in rows}
    for _ in range(3):
        for k, f in rows.items():
            best[k] = min(best[k], per_call(f, 0.2))
    raw = best["raw C forward_dynamics via cffi (pre-cast pointers)"]
    lines = [f"### One state per call, ch2 arm (`{cm.lib.topology.name}`): Python overhead, "
             "before and after the preallocated buffers\n",
             "| call | ns | / raw C call |", "|---|---|---|"]
    for k, t in best.items():
        lines.append(f"| {k} | {t * 1e9:,.0f} | {t / raw:.2f} |")
        print(f"  {k}: {t * 1e9:.0f} ns", file=sys.stderr, flush=True)
    return "\n".join(lines) + "\n"


def simulation_table(sc, res):
    s = sc.simulation
    arm = sc.arm
    nm, cm = NumericModel(arm), CompiledModel(arm)
    tau, breaks = open_loop_input(sc.input, arm)
    lines = ["### Whole simulations (RK4, dt = 0.8 ms, outputs every step)\n",
             "| run | steps | numeric path (s) | C loop (s) | numeric / C | C per RK4 step (us) | C per right-hand side (ns) |",
             "|---|---|---|---|---|---|---|"]
    per_rhs = None
    for label, t_final, inp in (("ch2 Ex3, 0.5 s (rigid inverse-dynamics torques)", s.t_final, sc.input),
                                ("ch2 Ex3 arm, 10 s (torques, then holding torque)", 10.0, sc.input),
                                ("ch2 Ex3 arm, 10 s free vibration (zero input)", 10.0, {"type": "zero"})):
        x0 = np.zeros(2 * arm.nq)
        if inp["type"] == "zero":  # first mode of each link deflected 5 mm at the tip
            x0[[arm.r + sum(arm.modes[:i]) for i in range(arm.r)]] = 0.005
        f, br = open_loop_input(inp, arm)
        tc = min(run_open_loop_compiled(cm, inp, t_final, x0[:arm.nq], x0[arm.nq:], "rk4", s.dt,
                                        output_dt=s.output_dt, breakpoints=br).wall_time_s for _ in range(3))
        rn = run_open_loop(nm, f, t_final, x0[:arm.nq], x0[arm.nq:], "rk4", s.dt, output_dt=s.output_dt,
                           breakpoints=br)
        steps = rn.steps
        if inp["type"] == "zero":
            per_rhs = tc / (4 * steps)
        lines.append(f"| {label} | {steps} | {rn.wall_time_s:.2f} | {tc:.4f} | {rn.wall_time_s / tc:,.0f}x "
                     f"| {tc / steps * 1e6:.2f} | {tc / (4 * steps) * 1e9:.0f} |")
        print(f"  {label}: numeric {rn.wall_time_s:.2f} s, C {tc:.4f} s", file=sys.stderr, flush=True)
    batched = res["generated C, batched over 10 000 (per state)"][1]
    lines.append("")
    lines.append(f"In-C forward dynamics per evaluation (free-vibration loop, includes the RK4 update and "
                 f"output sampling): {per_rhs * 1e9:.0f} ns; batched over 10 000 states: {batched * 1e9:.0f} ns "
                 f"per state, {batched / per_rhs:.2f}x the in-loop figure.")
    return "\n".join(lines) + "\n"


def _closed_loop_before(sc, spec, say):
    """The closed loop as it ran before its lean graph (LDL solves, parameter-only terms hoisted,
    gains by interval lookup, the loop in C), rebuilt as tests/loop_reference.py writes it:
    the SX right-hand side with general solves, the first joint angle kept, every schedule point in
    the gain interpolation and r_d inline, folded over one output sample and called from Python once
    per sample. Returns (wall time of the loop, steps, trajectory)."""
    sys.path.insert(0, str(ROOT / "tests"))
    from loop_reference import first_closed_loop, rk4_chunk

    from flexlink.runtime.backends.casadi_backend import CasadiCompiled
    from flexlink.runtime.control.imc import design, design_vector, plant_arm
    from flexlink.runtime.model.parameters import parameter_vector
    arm, sim = sc.arm, sc.simulation
    des = design(arm, spec)
    rhs, nx = first_closed_loop(arm, spec, des, "r2_n1-1")
    k = int(round(sim.output_dt / sim.dt))
    fn = CasadiCompiled(rk4_chunk(rhs, nx, k, sim.dt, "imc_chunk"))
    p = np.concatenate([parameter_vector(arm), design_vector(des), parameter_vector(plant_arm(arm, spec))])
    zeros = np.zeros((2 * arm.r + arm.nq - arm.r, k))
    n_out = int(round(sim.t_final / (k * sim.dt)))
    xt = np.zeros(nx + 1)
    traj = np.empty((n_out + 1, nx + 1))
    traj[0] = xt
    t0 = time.thread_time()
    for i in range(1, n_out + 1):
        xt = fn(xt, p, zeros)[0].ravel()
        traj[i] = xt
    return time.thread_time() - t0, n_out * k, traj


def _plant_cpu_time(cm, s, x0):
    """CPU time of the plant alone over the scenario's run: the C simulation call that
    ``run_open_loop_compiled`` times (free vibration, the same output times)."""
    from flexlink.runtime.sim.simulate import output_times
    t_out = output_times(s.t_final, s.dt, s.output_dt)
    t0 = time.thread_time()
    cm.simulate({"type": "zero"}, s.t_final, t_out, x0, "rk4", s.dt, 1e-8, 1e-10, [], None)
    return time.thread_time() - t0


def closed_loop_table():
    """ch6 (t_f = 3 s) IMC closed loop: the whole 10 s run at dt = 1e-4 in C, against the same loop on
    the numeric path (numpy plant + finite-difference law, RK4 in Python) and through CasADi's
    interpreter, both timed over a short window and compared per RK4 step; and the closed loop per
    step against the plant alone (the same arm in the C simulation loop, RK4 at the same dt, free
    vibration, output every 10 steps), before and after the lean graph, all in this run."""
    import warnings
    from flexlink.runtime.scenario.controllers import parse_controller_input
    from flexlink.runtime.control.imc import design, run_controller
    from flexlink.runtime.verify.imc_numpy import numeric_closed_loop
    sc = load_scenario(ROOT / "scenarios" / "ch6_tf3.toml")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        spec = parse_controller_input(sc.input, sc.arm)
    quiet = lambda m: None  # noqa: E731
    arm, s = sc.arm, sc.simulation
    steps_c = int(round(s.t_final / s.dt))
    run_controller(arm, spec, s, "r2_n1-1", "c", say=quiet)  # build once
    _closed_loop_before(sc, spec, quiet)  # build once
    cm = CompiledModel(arm)
    x0 = np.zeros(2 * arm.nq)
    x0[arm.r:arm.nq] = 0.005
    plant, after, before = [], [], []
    for _ in range(REPEATS):  # interleaved, best of REPEATS each
        plant.append(_plant_cpu_time(cm, s, x0))
        run = run_controller(arm, spec, s, "r2_n1-1", "c", say=quiet)
        after.append(run.cpu_time_s)
        wb, steps_b, traj_b = _closed_loop_before(sc, spec, quiet)
        before.append(wb)
    c, cb, pl = min(after), min(before), min(plant)
    # the two loops compute the same closed loop: largest difference of the 10 s state histories
    X_after = np.column_stack([run.q, run.qd, run.zhat])
    X_before = traj_b[:, :-1]
    rel = float((np.abs(X_after - X_before).max(axis=0) / np.maximum(np.abs(X_before).max(axis=0), 1e-300)).max())
    short = type(s)(**{**s.__dict__, "t_final": 0.05})
    interp = run_controller(arm, spec, short, "r2_n1-1", "numeric", say=quiet)
    des = design(arm, spec)
    f = numeric_closed_loop(arm, spec, des)
    dt, X, t = s.dt, np.zeros(2 * arm.nq + 2 * (arm.nq - arm.r)), 0.0
    n_num = 50
    t0 = time.thread_time()
    for _ in range(n_num):
        k1 = f(t, X); k2 = f(t + dt / 2, X + dt / 2 * k1); k3 = f(t + dt / 2, X + dt / 2 * k2)
        k4 = f(t + dt, X + dt * k3)
        X, t = X + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4), t + dt
    per_num = (time.thread_time() - t0) / n_num
    per_c, per_b, per_p = c / steps_c, cb / steps_b, pl / steps_c
    per_i = interp.cpu_time_s / interp.steps
    print(f"  closed loop: C {c:.3f} s (before {cb:.3f} s), plant alone {pl:.3f} s for {steps_c} steps; "
          f"numeric {per_num * 1e3:.2f} ms/step", file=sys.stderr)
    return "\n".join([
        "### Closed loop: ch6 IMC, 10 s at dt = 1e-4 s (RK4, 100 000 steps)\n",
        "| path | measured over | per RK4 step | whole 10 s run | numeric / this |", "|---|---|---|---|---|",
        f"| C: CasADi-generated law and path, hand-written RK4 driver (plant + law + observer) | 10 s | {per_c * 1e6:.2f} us | {c:.3f} s | {per_num / per_c:,.0f}x |",
        f"| the same loop through CasADi's interpreter | 0.05 s | {per_i * 1e6:.1f} us | {per_i * steps_c:.1f} s (extrapolated) | {per_num / per_i:,.0f}x |",
        f"| numeric path (numpy plant, finite-difference law, Python RK4) | {n_num} steps | {per_num * 1e3:.2f} ms "
        f"| {per_num * steps_c / 60:.0f} min (extrapolated) | 1x |", "",
        "Closed loop against the plant alone (the same arm, `r2_n1-1`, in the C simulation loop: RK4 at "
        f"dt = 1e-4 s, free vibration, output every 10 steps), whole 10 s runs, best of {REPEATS}, interleaved "
        f"(CPU time of the loop alone, `time.thread_time`; measured {time.strftime('%Y-%m-%d')}, load average "
        f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores at the end):\n",
        "| loop | per RK4 step | closed loop / plant alone |", "|---|---|---|",
        f"| plant alone (generated C) | {per_p * 1e6:.2f} us | 1 |",
        f"| closed loop before (one SX graph: general solves, the first joint angle's trigonometry, a "
        f"hat sum over all 14 schedule points, r_d four times per step; CasADi fold called once per output "
        f"sample) | {per_b * 1e6:.2f} us | {per_b / per_p:.2f} |",
        f"| closed loop now (LDL solves with one division per column, M and F at theta_1 = 0, parameter-only "
        f"terms once per run and divisions by them as products with their reciprocals, CSE; each total time "
        f"derivative and eps expansion one directional derivative; gains by interval lookup, r_d twice per "
        f"step, its polynomial once per duration; C driver, 100 samples per call, one translation unit) "
        f"| {per_c * 1e6:.2f} us | {per_c / per_p:.2f} |", "",
        f"The two closed loops' 10 s state histories agree to {rel:.1e} (largest difference over the largest "
        "value, per state, worst state): the same arithmetic, reordered.", ""])


REPEATS = 7   # interleaved repetitions of each whole 10 s loop in the closed-loop table (best of)
LOOP_HEADER = "### Closed loop: ch6 IMC"


def only_closed_loop():
    """``bench/run.py --only closed-loop``: rerun the closed-loop section alone and put it in place of the
    old one in bench/RESULTS.md. The old section's closed-loop rows other than "before" are kept below
    the new table, labelled as an earlier run's (they are not rerun)."""
    path = ROOT / "bench" / "RESULTS.md"
    text = path.read_text()
    start = text.index(LOOP_HEADER)
    end = text.index("\n### ", start + 1) + 1
    old = text[start:end]
    import re
    m = re.search(r"measured (20\d\d-\d\d-\d\d)", old)
    when = m.group(1) if m else text.split(" on ", 1)[1][:10]   # else the whole file's run date
    kept = [ln for ln in old.splitlines()
            if ln.startswith("| closed loop") and not ln.startswith("| closed loop before")]
    plant = [ln.split("|")[2].strip() for ln in old.splitlines() if ln.startswith("| plant alone")]
    clock = "CPU time" if "thread_time" in old else "wall time"
    label = (f"| closed loop, earlier run ({when}, {clock}; the ratio against that run's plant alone, "
             f"{plant[0]}): (")
    kept = [ln if ln.startswith("| closed loop, earlier") else
            ln.replace("| closed loop now (", label, 1).replace("| closed loop after (", label, 1) for ln in kept]
    new = closed_loop_table().rstrip("\n").split("\n")
    i = max(k for k, ln in enumerate(new) if ln.startswith("| closed loop before"))
    new[i + 1:i + 1] = kept
    section = "\n".join(new) + "\n\n" + (f"This section: `python bench/run.py --only closed-loop` on "
                                           f"{time.strftime('%Y-%m-%d')} (the other sections are from the "
                                           "run named at the top).\n\n")
    path.write_text(text[:start] + section + text[end:])
    print(section)


def main():
    if sys.argv[1:] == ["--only", "closed-loop"]:
        return only_closed_loop()
    if sys.argv[1:]:
        sys.exit("usage: bench/run.py [--only closed-loop]")
    sc = load_scenario(ROOT / "scenarios" / "ch2_ex3.toml")
    head = (f"# Benchmarks\n\nGenerated by `make bench` (bench/run.py) on {time.strftime('%Y-%m-%d')}: "
            f"{platform.machine()}, {os.cpu_count()} cores, {platform.processor() or 'cpu'}, Python "
            f"{platform.python_version()}, gcc flags from runtime/build.py. Every number below was measured "
            "in this one run; ratios are against the numeric path measured in the same run.\n\n")
    ev, res = evaluation_table(sc)
    ev += "\n" + single_call_table(sc)
    sim = simulation_table(sc, res)
    loop = closed_loop_table()
    print("  verify-fe against a standalone FE run ...", file=sys.stderr, flush=True)
    fe = subprocess.run([sys.executable, str(ROOT / "bench" / "verify_fe.py")], capture_output=True, text=True,
                        check=True).stdout
    print("  scaling table (cold derivation, emission and compile per topology) ...", file=sys.stderr, flush=True)
    scaling = subprocess.run([sys.executable, str(ROOT / "bench" / "scaling.py")], capture_output=True, text=True,
                             check=True).stdout
    print("  emission (M and F CSE'd once) and split compile units ...", file=sys.stderr, flush=True)
    emission = subprocess.run([sys.executable, str(ROOT / "bench" / "emission.py")], capture_output=True,
                              text=True, check=True).stdout
    units = subprocess.run([sys.executable, str(ROOT / "bench" / "compile_units.py")], capture_output=True,
                           text=True, check=True).stdout
    text = head + ev + "\n" + sim + "\n" + loop + "\n" + fe + "\n### Scaling over topologies (cold, private cache)\n\n" + scaling
    text += ("\n### Emission: M and F CSE'd once (bench/emission.py)\n\n" + emission
             + "\n### Compile units built in parallel (bench/compile_units.py)\n\n" + units)
    print("  Gymnasium environments (env-steps/s) ...", file=sys.stderr, flush=True)
    text += "\n" + subprocess.run([sys.executable, str(ROOT / "bench" / "gym.py")], capture_output=True, text=True,
                                   check=True).stdout
    import importlib.util
    if importlib.util.find_spec("mujoco") and importlib.util.find_spec("exudyn"):
        print("  MuJoCo against flexlink and the FE model ...", file=sys.stderr, flush=True)
        text += "\n" + subprocess.run([sys.executable, str(ROOT / "bench" / "mujoco_arm.py")], capture_output=True,
                                       text=True, check=True).stdout
    else:
        text += ("\n### MuJoCo against flexlink, both against the FE model (bench/mujoco_arm.py)\n\n"
                 "Not run: needs the bench and fe extras (pip install '.[bench,fe]').\n")
    (ROOT / "bench" / "RESULTS.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
