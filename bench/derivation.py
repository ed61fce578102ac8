"""Derivation time and expression size per topology (issue 2's scaling table).

Measures, in one run: the symbolic derivation (SFLMB -> chain by NOC -> relative form) without the
disk cache, the time to load it back from the cache, and the op count after CSE of M and F.
Writes a Markdown table to stdout; `make bench` appends it to bench/RESULTS.md.
"""
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import sympy as sp  # noqa: E402

from codegen.chain import Topology  # noqa: E402
from codegen.generate import derive  # noqa: E402

CASES = [(2,), (1, 1), (2, 2), (2, 2, 2)]  # (r, n) = (1,2), (2,1), (2,2), (3,2)


def ops_after_cse(exprs):
    temps, reduced = sp.cse(exprs, optimizations="basic")
    return sum(sp.count_ops(e) for _, e in temps) + sum(sp.count_ops(e) for e in reduced)


def main():
    os.environ["FLEXLINK_CACHE"] = tempfile.mkdtemp()
    rows = []
    for modes in CASES:
        topo = Topology(modes, False)
        t0 = time.perf_counter()
        model = derive(topo)
        t1 = time.perf_counter()
        derive(topo)
        t2 = time.perf_counter()
        nq = len(model.q)
        m_ops = ops_after_cse([model.M[i, j] for i in range(nq) for j in range(i, nq)])
        f_ops = ops_after_cse(list(model.F))
        rows.append((len(modes), "-".join(map(str, modes)), nq, t1 - t0, t2 - t1, m_ops, f_ops))
        print(f"  (r, n) = ({len(modes)}, {modes}): {t1 - t0:.2f} s", file=sys.stderr)
    print(f"### Symbolic derivation ({time.strftime('%Y-%m-%d')}, {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} cores, Python {platform.python_version()}, sympy {sp.__version__})\n")
    print("| r | modes | nq | derive (s) | cached load (s) | ops M (CSE) | ops F (CSE) |")
    print("|---|---|---|---|---|---|---|")
    for r, n, nq, td, tc, mo, fo in rows:
        print(f"| {r} | {n} | {nq} | {td:.2f} | {tc:.3f} | {mo} | {fo} |")


if __name__ == "__main__":
    main()
