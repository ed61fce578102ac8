"""Compile time of a symbolic model as one translation unit against its split compile units built in
parallel, in one run, each build cold in a private cache.

    python bench/compile_units.py                    # r3_n2-2-2 (emission from the derivation cache: minutes)
    python bench/compile_units.py --modes 2,2 --repeat 3
Wall time of ``build_extension`` (gcc for the units, cffi's stub and the link) and the compilers' CPU
time (children of this process); the load average is printed, since other work on the machine
takes cores from the parallel build.  Prints Markdown.
"""
import argparse
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ["FLEXLINK_CACHE"] = tempfile.mkdtemp(prefix="flexlink-units-")

from flexlink.codegen.chain import Topology  # noqa: E402
from flexlink.codegen.generate import derive, model_hash, render_model  # noqa: E402
from flexlink.runtime.backends.build import build_extension  # noqa: E402
from flexlink.runtime.backends.compiled import runtime_sources  # noqa: E402


def children_cpu():
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--modes", default="2,2,2")
    ap.add_argument("--repeat", type=int, default=2)
    a = ap.parse_args()
    topo = Topology(tuple(int(x) for x in a.modes.split(",")), False)
    name = topo.name.replace("-", "_")
    t0 = time.perf_counter()
    texts = render_model(topo, derive(topo), model_hash(topo), "bench")
    emit = time.perf_counter() - t0
    res = {1: [], None: []}
    for rep in range(a.repeat):
        for units in (1, None):  # alternating: one unit, then the header's split
            sources, cdef, stub = runtime_sources(name, texts[f"{name}.h"], texts[f"{name}.c"], texts[f"{name}.cdef"],
                                                  units=units)
            n = sum(1 for s in sources if s.endswith(".c"))
            c0, t0 = children_cpu(), time.perf_counter()
            build_extension(f"{name}_u{n}_{rep}", sources, cdef, stub)  # a new label: always a cold build
            res[units].append((time.perf_counter() - t0, children_cpu() - c0, n, os.getloadavg()[0]))
            print(f"  {topo.name}, {n} unit(s): {res[units][-1][0]:.1f} s", file=sys.stderr, flush=True)
    print(f"Compile of `{topo.name}` (symbolic; emitted in {emit:.0f} s before this), "
          f"{time.strftime('%Y-%m-%d %H:%M')}, `python bench/compile_units.py --modes {a.modes} --repeat {a.repeat}`, "
          f"{os.cpu_count()} cores, alternating, best of {a.repeat}:\n")
    print("| build | units | wall (s), best | compiler CPU (s) | load average during |")
    print("|---|---|---|---|---|")
    for units, label in ((1, "one translation unit (before)"), (None, "split units, compiled in parallel (after)")):
        w, c, n, load = min(res[units])
        print(f"| {label} | {n} | {w:.1f} | {c:.1f} | {load:.1f} |")
    print(f"\nbefore / after: {min(res[1])[0] / min(res[None])[0]:.2f}x")


if __name__ == "__main__":
    main()
