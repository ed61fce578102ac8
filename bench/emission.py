"""Emission with M and F CSE'd once against the per-function CSE before it, in one run.

For each topology: the derivation (from the on-disk cache after a first run; its time is printed
apart), then ``render_model`` (CSE + templates, C and CasADi) with ``shared_cse=False`` (every function
CSE'd on its own: M and F three times) and with ``shared_cse=True``, alternately, best of ``--repeat``;
and the op count of every function of the two emissions.  Times are the process's CPU time (the
emission is one Python thread; on a shared machine its wall time measures the other load too), the
wall time beside it.

    python bench/emission.py                # r2_n2-2 and r3_n2-2-2
    python bench/emission.py --repeat 1 --modes 2,2 --modes 2,2,2,2
Prints Markdown.
"""
import argparse
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from flexlink.codegen.chain import Topology  # noqa: E402
from flexlink.codegen.generate import derive, model_functions, model_hash, render_model  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--modes", action="append", help="modes per link, comma-separated (repeatable)")
    ap.add_argument("--repeat", type=int, default=2)
    a = ap.parse_args()
    cases = [tuple(int(x) for x in m.split(",")) for m in (a.modes or ["2,2", "2,2,2"])]
    print(f"Emission (CSE + templates, C and CasADi), {time.strftime('%Y-%m-%d %H:%M')}, "
          f"`python bench/emission.py{' ' + ' '.join(sys.argv[1:]) if sys.argv[1:] else ''}`, "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; best of {a.repeat}, alternating.\n")
    rows, ops_rows = [], []
    for modes in cases:
        topo = Topology(modes, False)
        t0 = time.perf_counter()
        model = derive(topo)
        rigid = derive(Topology((0,) * topo.r, False))
        td = time.perf_counter() - t0
        best = {False: (float("inf"),) * 2, True: (float("inf"),) * 2}
        texts = {}
        for _ in range(a.repeat):
            for shared in (False, True):
                c0, t0 = time.process_time(), time.perf_counter()
                texts[shared] = render_model(topo, model, model_hash(topo), "bench", rigid=rigid, shared_cse=shared)
                best[shared] = min(best[shared], (time.process_time() - c0, time.perf_counter() - t0))
                print(f"  {topo.name} shared_cse={shared}: CPU {best[shared][0]:.2f} s, wall {best[shared][1]:.2f} s",
                      file=sys.stderr, flush=True)
        name = topo.name.replace("-", "_")
        size = {k: len(v[f"{name}.c"]) / 1024 for k, v in texts.items()}
        (cb, wb), (ca, wa) = best[False], best[True]
        rows.append(f"| {topo.name} | {td:.1f} | {cb:.2f} ({wb:.1f}) | {ca:.2f} ({wa:.1f}) | "
                    f"{cb / ca:.2f}x | {size[False]:.0f} / {size[True]:.0f} |")
        fns = {shared: {f["name"]: f["ops"] for f in model_functions(topo, model, rigid, shared_cse=shared)}
               for shared in (False, True)}
        for fn in fns[True]:
            b, c = fns[False][fn], fns[True][fn]
            if b != c or fn in ("mass_matrix", "bias", "terms", "abs_mass_matrix", "abs_bias", "abs_terms"):
                ops_rows.append(f"| {topo.name} | {fn} | {b:,} | {c:,} | {c - b:+,} |")
    print("| model | derivation (s; from the cache when present) | emission, per-function CSE: CPU s (wall s) "
          "| emission, M and F CSE'd once: CPU s (wall s) | before / after (CPU) | C source (KiB, before / after) |")
    print("|---|---|---|---|---|---|")
    print("\n".join(rows))
    print("\nOp counts of the functions that share the CSE (every other function is emitted as before):\n")
    print("| model | function | ops before | ops after | change |")
    print("|---|---|---|---|---|")
    print("\n".join(ops_rows))


if __name__ == "__main__":
    main()
