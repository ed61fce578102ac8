"""Scaling over topologies: derivation, C generation, compile, op count, in-C forward dynamics.

Every case is measured cold, in a private cache: the symbolic derivation (SFLMB -> NOC chain ->
relative form), the emission (CSE + templates, including the rigid counterpart), the cffi/gcc build,
and the time of one forward-dynamics evaluation inside C (a batched call over 20 000 states, divided).
Prints a Markdown table; `make bench` puts it in bench/RESULTS.md.
"""
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ["FLEXLINK_CACHE"] = tempfile.mkdtemp(prefix="flexlink-bench-")

import numpy as np  # noqa: E402

from codegen.chain import Topology  # noqa: E402
from codegen.generate import derive, model_hash, render_model  # noqa: E402
from runtime.backends.build import build_extension  # noqa: E402
from runtime.backends.compiled import runtime_sources  # noqa: E402
from runtime.model.parameters import parameter_vector  # noqa: E402

CASES = [(1,), (2,), (1, 1), (2, 2), (2, 2, 2), (2, 2, 2, 2)]  # (r, n) = (1,1) (1,2) (2,1) (2,2) (3,2) (4,2)


def measure(modes):
    topo = Topology(modes, False)
    t0 = time.perf_counter()
    model = derive(topo)
    t1 = time.perf_counter()
    texts = render_model(topo, model, model_hash(topo), f"bench {topo.name}")
    t2 = time.perf_counter()
    name = topo.name.replace("-", "_")
    sources, cdef, stub = runtime_sources(name, texts[f"{name}.h"], texts[f"{name}.c"], texts[f"{name}.cdef"])
    mod = build_extension(name, sources, cdef, stub)
    t3 = time.perf_counter()
    header = texts[f"{name}.h"]
    ops = {line.split(":")[0].strip(" *"): int(line.split(":")[1]) for line in header.splitlines()
           if line.startswith(" *   ") and ":" in line and line.split(":")[1].strip().isdigit()}
    from runtime.model.arm import Arm, Link
    arm = Arm([Link(0.5, 0.78, 166.7, n, tip_mass=0.5, tip_inertia=1e-3) for n in modes], hub_inertia=1e-3)
    n_states = 20000
    rng = np.random.default_rng(0)
    q = np.ascontiguousarray(rng.normal(size=(n_states, arm.nq)) * 0.01)
    qd = np.ascontiguousarray(rng.normal(size=(n_states, arm.nq)))
    u = np.ascontiguousarray(rng.normal(size=(n_states, arm.r)))
    p = np.ascontiguousarray(parameter_vector(arm))
    out = np.empty((n_states, arm.nq))
    ffi, f = mod.ffi, getattr(mod.lib, f"{name}_forward_dynamics_batch")
    ptr = lambda a: ffi.cast("double *", ffi.from_buffer(a))
    args = (n_states, ptr(q), ptr(qd), ptr(u), ptr(p), 0, ptr(out))
    f(*args)
    best = min(_timed(f, args) for _ in range(5)) / n_states
    return dict(r=len(modes), modes="-".join(map(str, modes)), nq=arm.nq, derive=t1 - t0, emit=t2 - t1,
                compile=t3 - t2, ops=ops["terms"], ops_M=ops["mass_matrix"], ops_F=ops["bias"],
                size_kb=len(texts[f"{name}.c"]) / 1024, ns=best * 1e9)


def _timed(f, args):
    t = time.perf_counter()
    f(*args)
    return time.perf_counter() - t


def main():
    rows = []
    for modes in CASES:
        print(f"  scaling: modes {modes} ...", file=sys.stderr, flush=True)
        rows.append(measure(modes))
        print(f"    {rows[-1]}", file=sys.stderr, flush=True)
    print("| r | modes | nq | derive (s) | emit C + CasADi (s) | compile (s) | C source (KiB) | ops M | ops F "
          "| ops M + (Bu - F - Kq) | forward dynamics in C (ns) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for w in rows:
        print(f"| {w['r']} | {w['modes']} | {w['nq']} | {w['derive']:.2f} | {w['emit']:.2f} | {w['compile']:.2f} "
              f"| {w['size_kb']:.0f} | {w['ops_M']} | {w['ops_F']} | {w['ops']} | {w['ns']:.0f} |")


if __name__ == "__main__":
    main()
