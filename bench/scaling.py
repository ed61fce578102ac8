"""Scaling over topologies: the symbolic full-chain path against the scalable path (one-link kernels,
the chain assembled in C), cold builds, op counts, in-C forward dynamics and agreement, in one run.

Every case is built cold, in a private cache: for the symbolic path the derivation (SFLMB -> NOC
chain -> relative form), the emission (CSE + templates, including the rigid counterpart) and the
cffi/gcc build; for the scalable path the one-link kernels' derivation and emission and the build.
The forward dynamics is timed inside C (a batched call over 20 000 states, best of 5, divided; CPU
time of the process, which on a busy machine is less inflated than wall time; build times are wall
times and are inflated by other load, printed with the load average).
Agreement: the largest relative difference of the forward dynamics over 2 000 states (scalable
against symbolic where both were built in this run; against the brute-force Lagrangian for r = 4,
through lambdify, which takes minutes to derive).

    python bench/scaling.py                  # the default grid (minutes: the symbolic r = 4 build)
    python bench/scaling.py --quick          # symbolic up to r = 3, scalable up to r = 6
Prints Markdown; `make bench` puts it in bench/RESULTS.md.
"""
import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ["FLEXLINK_CACHE"] = tempfile.mkdtemp(prefix="flexlink-bench-")

import numpy as np  # noqa: E402

from flexlink.codegen.chain import Topology  # noqa: E402
from flexlink.codegen.generate import derive, model_hash, render_model, render_noc_model  # noqa: E402
from flexlink.runtime.backends.build import build_extension  # noqa: E402
from flexlink.runtime.backends.compiled import AUTO_SYMBOLIC_LINKS, runtime_sources  # noqa: E402
from flexlink.runtime.model.parameters import parameter_vector  # noqa: E402

SYMBOLIC = [(1,), (2,), (1, 1), (2, 2), (2, 2, 2), (2, 2, 2, 2)]
SCALABLE = [(1,), (2,), (1, 1), (2, 2)] + [(2,) * r for r in range(3, 11)]


def _arm(modes):
    from flexlink.runtime.model.arm import Arm, Link
    return Arm([Link(0.5, 0.78, 166.7, n, tip_mass=0.5, tip_inertia=1e-3) for n in modes], hub_inertia=1e-3)


def build(modes, path, relative_angles=True):
    topo = Topology(modes, False)
    name = topo.name.replace("-", "_")
    t0 = time.perf_counter()
    if path == "symbolic":
        model = derive(topo)
        t1 = time.perf_counter()
        texts = render_model(topo, model, model_hash(topo), f"bench {topo.name}", relative_angles=relative_angles)
    else:
        t1 = t0
        texts = render_noc_model(topo, model_hash(topo, assembly="noc"), f"bench {topo.name}")
    t2 = time.perf_counter()
    sources, cdef, stub = runtime_sources(name, texts[f"{name}.h"], texts[f"{name}.c"], texts[f"{name}.cdef"])
    mod = build_extension(f"{name}_{path}{'' if relative_angles else '_abs'}", sources, cdef, stub)
    t3 = time.perf_counter()
    header = texts[f"{name}.h"]
    ops = {line.split(":")[0].strip(" *"): int(line.split(":")[1]) for line in header.splitlines()
           if line.startswith(" *   ") and ":" in line and line.split(":")[1].strip().isdigit()}
    return dict(mod=mod, name=name, derive=t1 - t0, emit=t2 - t1, compile=t3 - t2, total=t3 - t0, ops=ops,
                size_kb=len(texts[f"{name}.c"]) / 1024)


def states(arm, n, seed=0):
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(n, arm.nq)) * 0.01
    q[:, :arm.r] = rng.normal(size=(n, arm.r))
    return (np.ascontiguousarray(q), np.ascontiguousarray(rng.normal(size=(n, arm.nq))),
            np.ascontiguousarray(rng.normal(size=(n, arm.r))))


def forward(b, arm, q, qd, u):
    mod = b["mod"]
    p = np.ascontiguousarray(parameter_vector(arm))
    out = np.empty_like(q)
    ffi, f = mod.ffi, getattr(mod.lib, f"{b['name']}_forward_dynamics_batch")
    ptr = lambda a: ffi.cast("double *", ffi.from_buffer(a))  # noqa: E731
    args = (q.shape[0], ptr(q), ptr(qd), ptr(u), ptr(p), 0, ptr(out))
    f(*args)
    return out, (args, p), f  # the pointers are only valid while the arrays live: keep p with them


def ns_per_call(b, arm, n_states=20000):
    q, qd, u = states(arm, n_states)
    out, (args, keep), f = forward(b, arm, q, qd, u)  # out and keep must outlive the calls below
    best = np.inf
    for _rep in range(5):  # CPU time of the call: the same as wall time on an idle machine, robust on a busy one
        t = time.process_time()
        f(*args)
        best = min(best, time.process_time() - t)
    del out, keep
    return best / n_states * 1e9


def rel(a, b):
    return float(np.abs(a - b).max() / np.abs(b).max())


def brute_force_fd(modes, arm, q, qd, u):
    """Forward dynamics of the brute-force whole-chain Lagrangian (codegen/brute_force.py), lambdified."""
    import sympy as sp

    from flexlink.codegen.brute_force import brute_force_chain
    from flexlink.runtime.model.numeric import NumericModel
    b = brute_force_chain(Topology(modes, False))
    from flexlink.codegen.symbols import link_symbols, parameter_layout
    params = parameter_layout([link_symbols(i + 1, n) for i, n in enumerate(modes)])
    args = [*b.ZD, *b.ZDd, *params]
    fM, fF = (sp.lambdify(args, e, "numpy", cse=True) for e in (b.M_D, b.F_D))
    nm = NumericModel(arm)  # only for its q <-> Z_D map and K; the dynamics are the brute force's
    p = parameter_vector(arm)
    out = np.empty_like(q)
    for k in range(q.shape[0]):
        z, zd = nm.to_ZD(q[k:k + 1])[0], nm.to_ZD(qd[k:k + 1])[0]
        M = np.asarray(fM(*z, *zd, *p), float)
        F = np.asarray(fF(*z, *zd, *p), float).ravel()
        # relative coordinates: M = P' M^ P, F = P' F^ (no damping in this arm), K q, B = [I; 0]
        P = nm.P
        Mq, Fq = P.T @ M @ P, P.T @ F
        b_ = -Fq - nm.Kq @ q[k]
        b_[:arm.r] += u[k]
        out[k] = np.linalg.solve(Mq, b_)
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    sym_cases = [m for m in SYMBOLIC if not args.quick or len(m) <= 3]
    noc_cases = [m for m in SCALABLE if not args.quick or len(m) <= 6]
    rows, sym_fd = [], {}
    for modes in sym_cases:
        print(f"  scaling: symbolic {modes} ...", file=sys.stderr, flush=True)
        b = build(modes, "symbolic")
        arm = _arm(modes)
        q, qd, u = states(arm, 2000, seed=1)
        sym_fd[modes] = forward(b, arm, q, qd, u)[0]
        rows.append(dict(path="symbolic", modes=modes, nq=arm.nq, ns=ns_per_call(b, arm), agree="reference", **b))
        print(f"    {rows[-1]['total']:.1f} s, {rows[-1]['ns']:.0f} ns", file=sys.stderr, flush=True)
    # the symbolic emission before the rotation-invariant rewrite (every function in absolute angles)
    before = []
    for modes in [(2, 2)]:
        print(f"  scaling: symbolic {modes}, absolute-angle emission ...", file=sys.stderr, flush=True)
        b = build(modes, "symbolic", relative_angles=False)
        arm = _arm(modes)
        q, qd, u = states(arm, 2000, seed=1)
        agree = f"{rel(forward(b, arm, q, qd, u)[0], sym_fd[modes]):.1e} (relative-angle emission)" if modes in sym_fd else ""
        before.append(dict(path="symbolic, absolute angles", modes=modes, nq=arm.nq, ns=ns_per_call(b, arm),
                           agree=agree, **b))
    for modes in noc_cases:
        print(f"  scaling: scalable {modes} ...", file=sys.stderr, flush=True)
        b = build(modes, "noc")
        arm = _arm(modes)
        q, qd, u = states(arm, 2000, seed=1)
        fd = forward(b, arm, q, qd, u)[0]
        agree = []
        if modes in sym_fd:
            agree.append(f"{rel(fd, sym_fd[modes]):.1e} (symbolic)")
        if len(modes) == 4 and not args.quick:
            k = 200
            print("    brute-force Lagrangian of four links (minutes) ...", file=sys.stderr, flush=True)
            agree.append(f"{rel(fd[:k], brute_force_fd(modes, arm, q[:k], qd[:k], u[:k])):.1e} "
                         f"(brute force, {k} states)")
        agree = "; ".join(agree)
        rows.append(dict(path="scalable", modes=modes, nq=arm.nq, ns=ns_per_call(b, arm), agree=agree, **b))
        print(f"    {rows[-1]['total']:.1f} s, {rows[-1]['ns']:.0f} ns, {agree}", file=sys.stderr, flush=True)
    ns = {(w["path"], w["modes"]): w["ns"] for w in rows}
    print(f"Load average during the run: {os.getloadavg()[0]:.1f} at the end (2 cores; build times are wall times).\n")
    print(f"The automatic choice (`choose_assembly`) takes the symbolic path up to {AUTO_SYMBOLIC_LINKS} links. "
          "`symbolic / scalable` is the ratio of the two paths' forward-dynamics times in this run.\n")
    print("| path | r | modes | nq | derive (s) | emit (s) | compile (s) | build total (s) | C source (KiB) "
          "| ops M + (Bu - F - Kq) | forward dynamics in C (ns) | symbolic / scalable | forward dynamics agree to |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for w in before + rows:
        m = w["modes"]
        ratio = ns.get(("symbolic", m), np.nan) / ns.get(("scalable", m), np.nan) if w in rows else np.nan
        ops = w["ops"].get("terms", "")
        print(f"| {w['path']} | {len(m)} | {'-'.join(map(str, m))} | {w['nq']} | {w['derive']:.2f} | {w['emit']:.2f} "
              f"| {w['compile']:.2f} | {w['total']:.1f} | {w['size_kb']:.0f} | {ops} | {w['ns']:.0f} "
              f"| {'' if np.isnan(ratio) else f'{ratio:.2f}'} | {w['agree']} |")


if __name__ == "__main__":
    main()
