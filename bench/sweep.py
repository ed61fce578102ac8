"""`flexlink sweep` throughput, all in the same run: (1) 1000 cases of thesis ch2 Example 3 (a
10 x 10 x 10 grid over the payload, link 1's EI and the motion time, 0.5 s runs) and (2) a
simulation-dominated Monte Carlo (200 cases of 5 s runs of the same arm, perturbing link 1's EI and
the initial joint angles), each as a plain serial loop (parse the modified scenario, run it with the
function `simulate` uses), on a LocalCluster of 1 and of 2 worker processes (`--batch off`), and on
the batched path (`--batch auto`: one threaded C call in this process) with 1 and 2 threads.
Writes bench/SWEEP.md.

    PYTHONPATH=$PWD .venv/bin/python bench/sweep.py [--cases-per-axis 10] [--samples 200] [--rounds 2]

The Dask numbers are the time from submitting the first chunk to the last result ("run"); the
batched path's "run" is from the checked cases to the table (parsing every case, the C call, the
outputs); "total" adds validating every override (client side) and starting/stopping the cluster.
"C call" is the batched path's C runs alone.  Every path runs the same compiled model (warm: one
case is run first in this process; each Dask worker loads it in its first case).
"""
import argparse
import os
import platform
import sys
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
# one BLAS thread here too, as in the sweep's workers: the same configuration on both sides (with
# OpenBLAS's default two threads the serial loop was 5x slower on this loaded machine)
for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"

import numpy as np  # noqa: E402

from flexlink.runtime.scenario.parse import parse_scenario  # noqa: E402
from flexlink.runtime.scenario.run import run_scenario  # noqa: E402
from flexlink.runtime.scenario.sweep import check_case, run_sweep  # noqa: E402
from flexlink.runtime.studies import cases  # noqa: E402

HOWS = [("plain serial loop (this process)", "serial", 1), ("LocalCluster, 1 worker", "dask", 1),
        ("LocalCluster, 2 workers", "dask", 2), ("batched C call, 1 thread", "batch", 1),
        ("batched C call, 2 threads", "batch", 2),
        ("LocalCluster, 2 workers, each chunk one batched call", "dask_batched", 2)]


def _one(how, n, raw, name, raws, kw):
    """(run s, total s, C call s or None, deviation indices) of one way of running the study."""
    if how == "serial":
        t0 = time.perf_counter()
        dev = [run_scenario(parse_scenario(c, name), "auto", say=lambda m: None).summary["deviation_index"]
               for c in raws]
        t = time.perf_counter() - t0
        return t, t, None, np.array(dev)
    t0 = time.perf_counter()
    if how in ("dask", "dask_batched"):
        res = run_sweep(raw, workers=n, batch="off" if how == "dask" else "auto", **kw)
        assert res.meta["execution"] == "dask" and res.meta["workers"] == n
    else:
        os.environ["FLEXLINK_THREADS"] = str(n)  # the threads of the CompiledModel each case selects
        try:
            res = run_sweep(raw, **kw)
        finally:
            del os.environ["FLEXLINK_THREADS"]
        assert res.meta["execution"] == "batched threads" and res.meta["threads"] == n
    t_total = time.perf_counter() - t0
    assert res.meta["failed"] == 0
    return res.meta["wall_time_s"], t_total, res.meta.get("batch_call_s"), res.frame["deviation_index"].to_numpy()


def bench(title, raw, name, kw, rounds, load):
    raws, _ = cases(raw, name, check_case, **kw)
    run_scenario(parse_scenario(raws[0], name), "auto", say=lambda m: None)  # warm: the model loaded
    best = {}
    serial = None
    for _ in range(rounds):  # interleaved rounds, best of each: the machine is shared
        for label, how, n in HOWS:
            t_run, t_tot, t_c, dev = _one(how, n, raw, name, raws, kw)
            if how == "serial":
                serial = dev
            same = None if how == "serial" else bool(np.array_equal(dev, serial))
            if t_run < best.get(label, (np.inf,))[0]:
                best[label] = (t_run, t_tot, t_c, same)
        load.append(os.getloadavg()[0])
    total = len(raws)
    lines = [f"### {title}: {total} cases", "",
             "| how | run (s) | cases/s (run) | total incl. validation + cluster (s) | C call (s) | same numbers as serial |",
             "|---|---|---|---|---|---|"]
    for label, _, _ in HOWS:
        t_run, t_tot, t_c, same = best[label]
        lines.append(f"| {label} | {t_run:.2f} | {total / t_run:.0f} | {t_tot:.2f} | "
                     f"{'-' if t_c is None else f'{t_c:.2f}'} | {'-' if same is None else ('yes' if same else 'NO')} |")
    b = {k: v[0] for k, v in best.items()}
    s, d2, b1, b2, db = (b[HOWS[i][0]] for i in (0, 2, 3, 4, 5))
    c1, c2 = best[HOWS[3][0]][2], best[HOWS[4][0]][2]
    lines += ["", f"Batched, 2 threads, over the serial loop (run): {s / b2:.2f}x; over 2 Dask workers: {d2 / b2:.2f}x; "
              f"2 threads over 1 (run): {b1 / b2:.2f}x, the C call alone: {c1 / c2:.2f}x. The C call is "
              f"{100 * c2 / b2:.0f}% of the batched run (2 threads); the rest is parsing the cases and their outputs. "
              f"2 Dask workers with batched chunks over the serial loop (run): {s / db:.2f}x; over 2 Dask workers "
              f"case by case: {d2 / db:.2f}x.", ""]
    print("\n".join(lines), flush=True)
    return lines


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases-per-axis", type=int, default=10)
    ap.add_argument("--samples", type=int, default=200)
    ap.add_argument("--rounds", type=int, default=2)
    a = ap.parse_args()
    n = a.cases_per_axis
    raw = tomllib.loads((ROOT / "scenarios" / "ch2_ex3.toml").read_text())
    load = []
    grid = {"vary": [("arm.link.2.tip_mass", f"0.5:2.5:{n}"), ("arm.link.1.EI", f"120.0:170.0:{n}"),
                     ("input.duration", f"0.4:0.6:{n}")]}
    out = bench("Grid: tip mass 0.5-2.5 kg x link 1 EI 120-170 N m^2 x motion time 0.4-0.6 s, 0.5 s runs (625 RK4 steps)", raw, "ch2_ex3", grid, a.rounds, load)
    mc_raw = tomllib.loads((ROOT / "scenarios" / "ch2_ex3.toml").read_text())
    mc_raw["simulation"]["t_final"] = 5.0
    mc_raw["simulation"]["initial_q"] = [0.1, -0.1, 0.0, 0.0, 0.0, 0.0]
    mc = {"perturb": [("arm.link.1.EI", "uniform:0.05"), ("simulation.initial_q.1", "normal:0.2"),
                      ("simulation.initial_q.2", "normal:0.2")], "samples": a.samples, "seed": 1}
    out += bench("Monte Carlo: EI and the initial joint angles, 5 s runs (6250 RK4 steps)", mc_raw, "ch2_ex3_mc", mc,
                 a.rounds, load)
    lines = ["## flexlink sweep: serial, Dask and the batched C path", "",
             f"`python bench/sweep.py` on {platform.machine()} with {os.cpu_count()} CPUs "
             f"(shared with other jobs: 1-minute load average {', '.join(f'{x:.1f}' for x in load)} after each round; "
             f"best of {a.rounds} interleaved rounds, every way of running in each round). The compiled 2-link, "
             "2+2-mode model of thesis ch2 Example 3; one BLAS thread per process everywhere (the serial loop too). "
             "Each case is parsed from its modified scenario (mode shapes, modal integrals, the rigid counterpart) "
             "on every path.", "",
             "Where the time goes: every path parses every case (the mode shapes need a beam FE eigenproblem per "
             "link, then modal integrals and the rigid counterpart) and checks RK4's step against the arm's fastest "
             "mode (a linearization) before it runs; that is the same work on every path and is what is left of "
             "the batched run besides the \"C call\" column. The batched path saves the per-case overhead of a run "
             "(the model hash, one C call and its Python around it per case) and deals the C runs out to the "
             "threads; it cannot win more than the C runs cost. A 2-thread speed-up needs a free second core: on "
             "this shared machine the other jobs often hold it (see the load), so compare the 1- and 2-thread rows "
             "with that in mind. Dask gains nothing here for the same reason and pays its task and transfer "
             "overhead.", "", *out]
    text = "\n".join(lines)
    print(text)
    (ROOT / "bench" / "SWEEP.md").write_text(text)


if __name__ == "__main__":
    main()
