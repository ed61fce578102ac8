"""Forward dynamics per state: the recursive path (articulated-body recursion, O(r)) against the
symbolic (r <= 2) and scalable ("noc") paths and Pinocchio's rigid articulated-body algorithm on the
same number of joints, all in one run.

Arms: r = 2, 6, 10, 20 identical links (0.5 m, 0.78 kg/m, EI 166.7 N m^2, a 0.5 kg tip body), 2 modes
per link, no gravity; Pinocchio: the rigid chain of r revolute joints (the same lengths, masses and
tip bodies as point-mass-plus-rod inertias), no gravity.

Times are CPU time of the process (best of 5 repetitions), per state:
* batched: one call over 20 000 states, in C (flexlink's forward_dynamics_batch; Pinocchio's
  abaInParallel with one thread), divided by the number of states;
* one call: a single state from Python (CompiledModel.forward_dynamics; pinocchio.aba), call overhead
  included.
Agreement: the largest relative difference of q'' per state (max-norm) against the scalable path and
against the symbolic path where it is built, over 2 000 states (a difference of two solves: it grows
with cond(M)); and the recursion's backward error in the scalable path's M q'' = b,
max |M q'' - b| / (|M| |q''| + |b|) over 200 states, which does not.

    python bench/recursive.py            # prints the section and writes it into bench/RESULTS.md
    python bench/recursive.py small      # r <= 2: symbolic / scalable / recursive, the automatic choice
    python bench/recursive.py threads    # a batch of 10^4 states on 1 and 2 threads

`small` (its own section): the ch2 Ex3 arm at r = 1, 2 with 1..3 modes per link, without and with
geometric stiffening, forward dynamics per state and RK4 step in C on each path, all in one run: the
measurements behind ``choose_assembly``'s rule.  `threads` (its own section): wall time of one batched
call on 1 and 2 threads in the same run, and whether the results are bit-identical.
"""

import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402
from _sections import write_section  # noqa: E402

from flexlink.runtime.backends.compiled import CompiledModel  # noqa: E402
from flexlink.runtime.model.arm import Arm, Link  # noqa: E402

HEADER = "### Recursive forward dynamics (bench/recursive.py)"
LINKS = (2, 6, 10, 20)
MODES = 2
N_TIME, N_AGREE, REPS = 20000, 2000, 5
L, RHO, EI, MT = 0.5, 0.78, 166.7, 0.5


def _arm(r, modes=MODES, stiffening=False):
    return Arm(
        [Link(L, RHO, EI, modes, tip_mass=MT, tip_inertia=1e-3, geometric_stiffening=stiffening) for _ in range(r)],
        hub_inertia=1e-3,
    )


def _states(arm, n, seed=0):
    rng = np.random.default_rng(seed)
    # modal amplitudes in m (the truncated stiffened M is definite only near 0: 0.1 mm there)
    q = rng.normal(size=(n, arm.nq)) * (1e-4 if any(arm.stiffening) else 0.01)
    q[:, : arm.r] = rng.normal(size=(n, arm.r))
    return (
        np.ascontiguousarray(q),
        np.ascontiguousarray(rng.normal(size=(n, arm.nq))),
        np.ascontiguousarray(rng.normal(size=(n, arm.r))),
    )


def _best(f):
    best = np.inf
    for _ in range(REPS):
        t = time.process_time()
        f()
        best = min(best, time.process_time() - t)
    return best


def _once(f):
    t = time.process_time()
    f()
    return time.process_time() - t


def flexlink_timers(cm, arm):
    """Two timers (each one repetition, µs per state): the batched C call and one call from Python."""
    q, qd, u = _states(arm, N_TIME)
    lib = cm.lib
    out = np.empty_like(q)
    f = lib.fn("forward_dynamics_batch")
    args = (q.shape[0], lib.ptr(q), lib.ptr(qd), lib.ptr(u), lib.ptr(cm.p), 0, lib.ptr(out))
    assert f(*args) == 0  # every state solved
    q1, qd1, u1 = q[0].copy(), qd[0].copy(), u[0].copy()
    k = 20000

    def single():
        for _ in range(k):
            cm.forward_dynamics(q1, qd1, u1)

    def batched():
        return _once(lambda: f(*args)) / N_TIME * 1e6

    batched.arrays = (q, qd, u, out)  # the arrays behind the pointers in args live as long as the timer
    return batched, lambda: _once(single) / k * 1e6


def pinocchio_timers(r):
    """Pinocchio's two timers, as ``flexlink_timers``: its batched ABA with one thread and one call."""
    import pinocchio as pin

    model = pin.Model()
    parent = 0
    m_rod = RHO * L
    for i in range(r):
        place = pin.SE3(np.eye(3), np.array([L if i else 0.0, 0.0, 0.0]))
        parent = model.addJoint(parent, pin.JointModelRZ(), place, f"j{i + 1}")
        # the rod (mass at L/2, m L^2 / 12 about it) and the tip body (point mass at L, its inertia)
        model.appendBodyToJoint(
            parent, pin.Inertia(m_rod, np.array([L / 2, 0, 0]), np.diag([1e-9, m_rod * L * L / 12, m_rod * L * L / 12])),
            pin.SE3.Identity()
        )
        model.appendBodyToJoint(
            parent, pin.Inertia(MT, np.array([L, 0, 0]), np.diag([1e-9, 1e-3, 1e-3])), pin.SE3.Identity()
        )
    model.gravity = pin.Motion.Zero()
    data = model.createData()
    rng = np.random.default_rng(0)
    Q, V, T = (np.asfortranarray(rng.normal(size=(r, N_TIME))) for _ in range(3))
    A = np.asfortranarray(np.zeros((r, N_TIME)))
    pool = pin.ModelPool(model, 1)
    pin.abaInParallel(1, pool, Q, V, T, A)
    # the batch is the same algorithm as one call: check a few columns
    for k in range(3):
        a = pin.aba(model, data, Q[:, k].copy(), V[:, k].copy(), T[:, k].copy())
        assert np.allclose(a, A[:, k], rtol=1e-10, atol=1e-12)
    q1, v1, t1 = Q[:, 0].copy(), V[:, 0].copy(), T[:, 0].copy()
    k = 20000

    def single():
        for _ in range(k):
            pin.aba(model, data, q1, v1, t1)

    return (lambda: _once(lambda: pin.abaInParallel(1, pool, Q, V, T, A)) / N_TIME * 1e6, lambda: _once(single) / k * 1e6)


def _rel(a, b):
    return float((np.abs(a - b).max(axis=1) / np.abs(b).max(axis=1)).max())


def main():
    """Every timer of the section is made first, then run once per round for REPS rounds (best of the
    rounds): the host's speed drifts over a run, and interleaving gives every path and arm the same
    stretches of it, so the ratios within the table hold although the absolute times move."""
    rows = []
    quiet = lambda msg: None  # noqa: E731
    timers = {}
    for r in LINKS:
        arm = _arm(r)
        paths = ["symbolic", "noc", "recursive"] if r <= 2 else ["noc", "recursive"]
        qa, qda, ua = _states(arm, N_AGREE, seed=1)
        fds, row = {}, {"r": r, "nq": arm.nq}
        for path in paths:
            print(f"  recursive bench: r = {r}, {path} ...", file=sys.stderr, flush=True)
            cm = CompiledModel(arm, assembly=path, say=quiet)
            assert cm.assembly == path
            if path == "noc":
                cm_noc = cm
            fds[path] = cm.forward_dynamics(qa, qda, ua)
            timers[(r, path)] = flexlink_timers(cm, arm)
        row["agree"] = "; ".join(f"{_rel(fds['recursive'], fds[p]):.1e} ({p})" for p in paths if p != "recursive")
        # the recursion's backward error in the scalable path's M q'' = b (independent of cond(M)), and cond(M)
        k = 200
        M, F = cm_noc.mass_matrix(qa[:k]), cm_noc.bias(qa[:k], qda[:k])
        b = ua[:k] @ cm_noc.B.T - F - qa[:k] @ cm_noc.Kq.T
        x = fds["recursive"][:k]
        res = np.abs(np.einsum("nij,nj->ni", M, x) - b).max(axis=1)
        scale = np.abs(M).sum(axis=2).max(axis=1) * np.abs(x).max(axis=1) + np.abs(b).max(axis=1)
        row["backward"] = float((res / scale).max())
        row["cond"] = float(np.median(np.linalg.cond(M)))
        print(f"  recursive bench: r = {r}, rigid recursive and Pinocchio ...", file=sys.stderr, flush=True)
        timers[(r, "rigid")] = flexlink_timers(CompiledModel(_arm(r, 0), assembly="recursive", say=quiet), _arm(r, 0))
        timers[(r, "pin")] = pinocchio_timers(r)
        rows.append(row)
    # geometric stiffening on the recursive path: its cost against the linear model's, same rounds
    for r in (2, 10):
        print(f"  recursive bench: r = {r}, geometric stiffening ...", file=sys.stderr, flush=True)
        arm = _arm(r, stiffening=True)
        timers[(r, "gs")] = flexlink_timers(CompiledModel(arm, assembly="recursive", say=quiet), arm)
    best = {key: [np.inf, np.inf] for key in timers}
    for rnd in range(REPS):
        print(f"  recursive bench: timing round {rnd + 1}/{REPS} ...", file=sys.stderr, flush=True)
        for key, pair in timers.items():
            for j, fn in enumerate(pair):
                best[key][j] = min(best[key][j], fn())
    for row in rows:
        for key in ("symbolic", "noc", "recursive", "rigid", "pin"):
            if (row["r"], key) in best:
                row[key] = tuple(best[(row["r"], key)])
        print(f"    {row}", file=sys.stderr, flush=True)
    gs_rows = [(r, best[(r, "gs")][0], best[(r, "recursive")][0]) for r in (2, 10)]
    by = {w["r"]: w for w in rows}
    rec = {r: by[r]["recursive"][0] for r in LINKS}
    import pinocchio

    lines = [
        HEADER,
        "",
        f"Forward dynamics per state, {MODES} modes per link (nq = 3 r), no gravity; µs of CPU time, best of "
        f"{REPS} rounds, each round timing every path and arm once (interleaved). *Batched*: one C call over {N_TIME} states (Pinocchio {pinocchio.__version__}: `abaInParallel` "
        "with one thread, its rigid chain of r revolute joints); *one call*: one state from Python "
        "(`CompiledModel.forward_dynamics`; `pinocchio.aba`), the binding's overhead included. "
        f"Load average at the end of the run: {os.getloadavg()[0]:.1f} (2 cores, shared).",
        "",
        "| r | nq | symbolic | scalable (noc) | recursive | recursive, one call | rigid recursive (0 modes) "
        "| Pinocchio rigid ABA | Pinocchio, one call | recursive q'' agrees with | backward error | median cond(M) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for w in rows:
        sym = f"{w['symbolic'][0]:.2f}" if "symbolic" in w else "—"
        lines.append(
            f"| {w['r']} | {w['nq']} | {sym} | {w['noc'][0]:.2f} | {w['recursive'][0]:.2f} | {w['recursive'][1]:.2f} "
            f"| {w['rigid'][0]:.2f} | {w['pin'][0]:.2f} | {w['pin'][1]:.2f} | {w['agree']} | {w['backward']:.1e} "
            f"| {w['cond']:.1e} |"
        )
    pin10 = by[10]["pin"]
    targets = [
        (f"r = 10 ≤ 3 µs: {rec[10]:.2f} µs", rec[10] <= 3.0),
        (f"r = 10 ≤ Pinocchio's rigid 10 joints, batched: {rec[10]:.2f} against {pin10[0]:.2f} µs", rec[10] <= pin10[0]),
        (
            f"r = 10 ≤ Pinocchio's rigid 10 joints, one call from Python: {by[10]['recursive'][1]:.2f} against "
            f"{pin10[1]:.2f} µs",
            by[10]["recursive"][1] <= pin10[1],
        ),
        (f"r = 6 ≤ 2 µs: {rec[6]:.2f} µs", rec[6] <= 2.0),
        (f"r = 20 ≤ 2.2 × r = 10: {rec[20] / rec[10]:.2f} ×", rec[20] <= 2.2 * rec[10]),
        (
            f"r = 2, the recursive path no slower than the symbolic path (`auto` keeps the symbolic one for two "
            f"links of two modes; the section below): {rec[2]:.2f} against {by[2]['symbolic'][0]:.2f} µs",
            rec[2] <= by[2]["symbolic"][0],
        ),
    ]
    lines += [
        "",
        "Geometric stiffening on the recursive path (the stiffened one-link kernels), batched, µs per state:",
        "",
        "| r | linear | stiffened | stiffened / linear |",
        "|---|---|---|---|",
    ]
    lines += [f"| {r} | {lin:.2f} | {t:.2f} | {t / lin:.2f} |" for r, t, lin in gs_rows]
    targets.append(
        (
            f"stiffening ≤ 1.5 × the linear model at r = 10: {gs_rows[1][1] / gs_rows[1][2]:.2f} ×",
            gs_rows[1][1] <= 1.5 * gs_rows[1][2],
        )
    )
    lines += ["", "Targets (issue 28), batched unless said:", ""]
    lines += [f"- {text}: **{'met' if ok else 'not met'}**" for text, ok in targets]
    section = "\n".join(lines) + "\n"
    print(section)
    write_section(HEADER, section)


# ---------------------------------------------------------------- small arms: the automatic choice
SMALL_HEADER = "### Automatic choice at r <= 2: symbolic against recursive (bench/recursive.py small)"
N_SMALL, K_STEPS, H_STEP = 10000, 4000, 1e-5


def _ch2_arm(r, modes, stiffening):
    """The ch2 Ex3 arm (scenarios/ch2_ex3.toml) with ``modes`` per link; for r = 1 its second link
    (the 2 kg payload) alone."""
    links = [
        Link(0.5, 0.78, 166.7, modes, tip_mass=0.01, tip_inertia=1.2e-4, geometric_stiffening=stiffening),
        Link(0.5, 0.78, 166.7, modes, tip_mass=2.0, tip_inertia=0.01, geometric_stiffening=stiffening),
    ]
    return Arm(links[2 - r :], hub_inertia=1.2e-4)


def rk4_step_time(cm, arm):
    """CPU µs per RK4 step in C: one row advanced ``K_STEPS`` steps of ``H_STEP`` in one
    ``rk4_hold_batch`` call (four forward dynamics and the state update per step), best of REPS."""
    x0 = np.zeros(2 * arm.nq)
    x0[: arm.r] = 0.3  # joint angles
    x0[arm.r : arm.nq] = 1e-5  # modal amplitudes, m
    u = np.full(arm.r, 0.1)
    x, status, _ = cm.rk4_hold(x0, u, H_STEP, K_STEPS)
    assert status[0] == 0 and np.all(np.isfinite(x))
    return _best(lambda: cm.rk4_hold(x0, u, H_STEP, K_STEPS)) / K_STEPS * 1e6


def small_main():
    from flexlink.runtime.backends.library import choose_assembly

    quiet = lambda msg: None  # noqa: E731
    rows = []
    for stiffening in (False, True):
        for r in (1, 2):
            for modes in (1, 2, 3):
                arm = _ch2_arm(r, modes, stiffening)
                print(f"  small bench: {arm.topology().name} ...", file=sys.stderr, flush=True)
                row = {"name": arm.topology().name, "nq": arm.nq, "chosen": choose_assembly(arm.topology())}
                q, qd, u = _states(arm, N_SMALL)
                if stiffening:  # 10 µm: the 2 kg payload's third stiffened mode loses definiteness at 0.1 mm
                    q[:, r:] *= 0.1
                for path in ("symbolic", "noc", "recursive"):
                    cm = CompiledModel(arm, assembly=path, say=quiet)
                    assert cm.assembly == path
                    lib = cm.lib
                    out = np.empty_like(q)
                    f = lib.fn("forward_dynamics_batch")
                    args = (q.shape[0], lib.ptr(q), lib.ptr(qd), lib.ptr(u), lib.ptr(cm.p), 0, lib.ptr(out))
                    assert f(*args) == 0
                    row[path] = (_best(lambda: f(*args)) / N_SMALL * 1e6, rk4_step_time(cm, arm))
                rows.append(row)
                print(f"    {row}", file=sys.stderr, flush=True)
    lines = [
        SMALL_HEADER,
        "",
        "The ch2 Ex3 arm (scenarios/ch2_ex3.toml; r = 1: its second link, the 2 kg payload, alone) with 1, 2 "
        "or 3 modes per link, without and with geometric stiffening, no gravity; µs of CPU time, best of "
        f"{REPS}, all in one run. *fd*: forward dynamics per state, one C call over {N_SMALL} states; *RK4 "
        f"step*: one state advanced {K_STEPS} RK4 steps in one C call (`rk4_hold_batch`), per step. "
        "*chosen*: the path `auto` takes (`choose_assembly`); the last columns are the chosen path's times "
        "over the symbolic path's (the path `auto` took for every r <= 2 before). "
        f"Load average at the end of the run: {os.getloadavg()[0]:.1f} (2 cores, shared).",
        "",
        "| model | nq | fd symbolic | fd scalable | fd recursive | RK4 step symbolic | RK4 step scalable "
        "| RK4 step recursive | symbolic / recursive (fd; RK4) | chosen | chosen / symbolic (fd; RK4) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for w in rows:
        s, n, c = w["symbolic"], w["noc"], w["recursive"]
        ch = w[w["chosen"]]
        lines.append(
            f"| {w['name']} | {w['nq']} | {s[0]:.3f} | {n[0]:.3f} | {c[0]:.3f} | {s[1]:.3f} | {n[1]:.3f} | {c[1]:.3f} "
            f"| {s[0] / c[0]:.2f}; {s[1] / c[1]:.2f} | {w['chosen']} | {ch[0] / s[0]:.2f}; {ch[1] / s[1]:.2f} |"
        )
    worst = [w for w in rows if w["name"].startswith("r2_") and not w["name"].startswith("r2_n1-")]
    ok = all(w[w["chosen"]][k] <= w["symbolic"][k] for w in worst for k in (0, 1))
    lines += [
        "",
        "Target (issue 28): at r = 2 the chosen path no slower than the symbolic path for 2 and 3 modes per "
        f"link, with and without stiffening (fd and RK4 step): **{'met' if ok else 'not met'}**",
    ]
    section = "\n".join(lines) + "\n\n"  # a blank line before the next section
    print(section)
    write_section(SMALL_HEADER, section)


# ---------------------------------------------------------------- many states on several threads
THREADS_HEADER = "### Batched forward dynamics on several threads (bench/recursive.py threads)"
N_THREADS_BATCH = 10000


PAIRS_SECONDS = 6.0  # wall time per model, size and call for the interleaved pairs


def _interleaved(one, two, seconds=PAIRS_SECONDS):
    """Ratios 1 thread / 2 threads from calls interleaved as 1, 2, 1 (the two one-thread calls averaged)
    for ``seconds`` of wall time: a machine whose speed drifts (a shared cloud host, a busy sibling
    hyperthread) slows both sides of a pair alike.  Returns (median ratio, 25%, 75%, pairs, the best
    one-thread and two-thread times)."""
    ratios, t1, t2 = [], [], []
    t_end = time.perf_counter() + seconds
    while time.perf_counter() < t_end or len(ratios) < 3:
        a = time.perf_counter()
        one()
        b = time.perf_counter()
        two()
        c = time.perf_counter()
        one()
        d = time.perf_counter()
        mean_one = (b - a + d - c) / 2
        ratios.append(mean_one / (c - b))
        t1.append(mean_one)
        t2.append(c - b)
    q = np.quantile(ratios, [0.5, 0.25, 0.75])
    return float(q[0]), float(q[1]), float(q[2]), len(ratios), min(t1), min(t2)


def _two_processes_ratio(n):
    """The machine's own parallel capacity on this kernel: the aggregate speed of TWO processes each running
    the one-thread batched forward dynamics (r = 10, n states) at the same time against ONE alone, nothing
    shared between them (2.0 on two free cores).  Each process times its calls for PAIRS_SECONDS, starting
    together; runs alone, together, alone, and the two alone runs are averaged."""
    import subprocess

    code = (
        "import sys, time, numpy as np\n"
        f"sys.path.insert(0, {str(Path(__file__).resolve().parent)!r}); sys.path.insert(0, {str(ROOT)!r})\n"
        "import recursive as R\n"
        "from flexlink.runtime.backends.compiled import CompiledModel\n"
        "arm = R._arm(10); n = int(sys.argv[1]); t0 = float(sys.argv[2])\n"
        "cm = CompiledModel(arm, assembly='recursive', say=lambda m: None, threads=1)\n"
        "q, qd, u = R._states(arm, n)\n"
        "while time.time() < t0: pass\n"
        "ts = []\n"
        f"while time.time() < t0 + {PAIRS_SECONDS}:\n"
        "    a = time.perf_counter(); cm.forward_dynamics(q, qd, u); ts.append(time.perf_counter() - a)\n"
        "print(np.median(ts[1:]) / n)\n"
    )

    def run(k):
        t0 = time.time() + 3.0  # after the processes' start-up
        ps = [subprocess.Popen([sys.executable, "-c", code, str(n), repr(t0)], stdout=subprocess.PIPE, text=True)
              for _ in range(k)]
        return [float(p.communicate()[0]) for p in ps]

    alone = run(1)[0]
    together = run(2)
    alone = (alone + run(1)[0]) / 2
    return sum(alone / t for t in together)


def threads_main():
    quiet = lambda msg: None  # noqa: E731
    rows = []
    cases = [(_ch2_arm(2, 2, False), "symbolic"), (_arm(10), "recursive"), (_arm(10, stiffening=True), "recursive")]
    for arm, path in cases:
        name = arm.topology().name
        cms = {nt: CompiledModel(arm, assembly=path, say=quiet, threads=nt) for nt in (1, 2)}
        for n in (N_THREADS_BATCH, 10 * N_THREADS_BATCH):
            print(f"  threads bench: {name} ({path}), {n} states ...", file=sys.stderr, flush=True)
            q, qd, u = _states(arm, n)
            x = np.concatenate([q, qd], axis=1)
            res = {nt: (cm.forward_dynamics(q, qd, u), cm.rk4_hold(x, u, H_STEP, 4)[0]) for nt, cm in cms.items()}
            same = all(np.array_equal(a, b) for a, b in zip(res[1], res[2]))
            fd = _interleaved(lambda: cms[1].forward_dynamics(q, qd, u), lambda: cms[2].forward_dynamics(q, qd, u))
            rk = _interleaved(lambda: cms[1].rk4_hold(x, u, H_STEP, 4), lambda: cms[2].rk4_hold(x, u, H_STEP, 4))
            rows.append((name, path, n, fd, rk, same))
    print("  threads bench: two processes at once (r = 10) ...", file=sys.stderr, flush=True)
    capacity = {n: _two_processes_ratio(n) for n in (N_THREADS_BATCH, 10 * N_THREADS_BATCH)}
    load = os.getloadavg()
    lines = [
        THREADS_HEADER,
        "",
        "One call over n states (`CompiledModel.forward_dynamics`; `rk4_hold`, 4 RK4 steps per state) on 1 and "
        "2 threads, the rows dealt out to the threads in blocks of 64. The calls are interleaved 1, 2, 1 "
        f"thread(s) for {PAIRS_SECONDS:g} s per model, size and call, and each pair gives the ratio of the "
        "one-thread time to the two-thread time: the table gives the median ratio, its quartiles, and the "
        "µs per state of the best call of each (per state and step for RK4). "
        f"Load average over 1, 5, 15 min at the end of the run: {load[0]:.1f}, {load[1]:.1f}, {load[2]:.1f} "
        f"on {os.cpu_count()} cores.",
        "",
        "| model | path | states | fd 1 / 2 threads, median (quartiles) | fd µs, 1 / 2 threads | RK4 1 / 2 threads, "
        "median (quartiles) | RK4 µs, 1 / 2 threads | pairs (fd, RK4) | bit-identical |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, path, n, fd, rk, same in rows:
        lines.append(
            f"| {name} | {path} | {n} | **{fd[0]:.2f}** ({fd[1]:.2f}-{fd[2]:.2f}) | {fd[4] / n * 1e6:.3f} / "
            f"{fd[5] / n * 1e6:.3f} | **{rk[0]:.2f}** ({rk[1]:.2f}-{rk[2]:.2f}) | {rk[4] / n / 4 * 1e6:.3f} / "
            f"{rk[5] / n / 4 * 1e6:.3f} | {fd[3]}, {rk[3]} | {'yes' if same else 'NO'} |"
        )
    lines += [
        "",
        "The machine's own ceiling, in the same run: two separate processes, each running the one-thread "
        "forward dynamics of the r = 10 arm at the same time, nothing shared, against one process alone "
        "(aggregate speed; 2.00 on two free cores): "
        + ", ".join(f"{capacity[n]:.2f} at {n} states" for n in capacity)
        + ". A thread ratio at that figure is as parallel as this machine lets any two jobs be.",
    ]
    section = "\n".join(lines) + "\n\n"  # a blank line before the next section
    print(section)
    write_section(THREADS_HEADER, section)


if __name__ == "__main__":
    {"small": small_main, "threads": threads_main}.get(sys.argv[1] if sys.argv[1:] else "", main)()
