"""`flexlink sweep` throughput: 1000 cases of thesis ch2 Example 3 (a 10 x 10 x 10 grid over the
payload, link 1's EI and the motion time), cases per second on a LocalCluster of 1 and of 2 worker
processes against a plain serial loop (parse the modified scenario, run it with the function
`simulate` uses), all in the same run.  Writes bench/SWEEP.md.

    PYTHONPATH=$PWD .venv/bin/python bench/sweep.py [--cases-per-axis 10] [--rounds 2]

The Dask numbers are the time from submitting the first chunk to the last result ("run"); the
"total" column adds validating every override (client side) and starting/stopping the cluster.
The serial loop and every worker run the same compiled model (warm: one case is run first in each).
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

from flexlink.runtime.scenario.run import run_scenario  # noqa: E402
from flexlink.runtime.scenario.parse import parse_scenario  # noqa: E402
from flexlink.runtime.scenario.sweep import apply_override, check_case, run_sweep  # noqa: E402
from flexlink.runtime.studies import cases  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases-per-axis", type=int, default=10)
    ap.add_argument("--rounds", type=int, default=2)
    a = ap.parse_args()
    n = a.cases_per_axis
    raw = tomllib.loads((ROOT / "scenarios" / "ch2_ex3.toml").read_text())
    vary = [("arm.link.2.tip_mass", f"0.5:2.5:{n}"), ("arm.link.1.EI", f"120.0:200.0:{n}"),
            ("input.duration", f"0.4:0.6:{n}")]
    raws, labels = cases(raw, "ch2_ex3", check_case, vary)
    total = len(raws)

    # plain serial loop, warm (the first call loads the compiled model)
    run_scenario(parse_scenario(raws[0], "ch2_ex3"), "auto", say=lambda m: None)
    best = {}
    load = []
    for _ in range(a.rounds):  # interleaved rounds, best of each: the machine is shared
        t0 = time.perf_counter()
        serial = [run_scenario(parse_scenario(c, "ch2_ex3"), "auto", say=lambda m: None).summary["deviation_index"] for c in raws]
        t_serial = time.perf_counter() - t0
        if t_serial < best.get(0, (np.inf,))[0]:
            best[0] = (t_serial, t_serial, None)
        for workers in (1, 2):
            t0 = time.perf_counter()
            res = run_sweep(raw, vary, workers=workers)
            t_total = time.perf_counter() - t0
            df = res.frame
            assert res.meta["failed"] == 0 and res.meta["workers"] == workers
            # the same numbers as the serial loop, case by case
            same = bool(np.array_equal(df["deviation_index"].to_numpy(), np.array(serial)))
            if res.meta["wall_time_s"] < best.get(workers, (np.inf,))[0]:
                best[workers] = (res.meta["wall_time_s"], t_total, same)
        load.append(os.getloadavg()[0])
    rows = [("plain serial loop (this process)", 1, *best[0])]
    rows += [(f"LocalCluster, {w} worker{'s' if w > 1 else ''}", w, *best[w]) for w in (1, 2)]

    lines = [f"## flexlink sweep: {total} ch2 Example 3 cases", "",
             f"`python bench/sweep.py` on {platform.machine()} with {os.cpu_count()} CPUs "
             f"(shared with other jobs: 1-minute load average {', '.join(f'{x:.1f}' for x in load)} after each round; "
             f"best of {a.rounds} interleaved rounds). Grid: arm.link.2.tip_mass x arm.link.1.EI x "
             f"input.duration, {n} values each; each case is 625 RK4 steps of the compiled 2-link, 2+2-mode "
             "model plus parsing the scenario (mode shapes, modal integrals). One BLAS thread per process "
             "everywhere (the serial loop too).", "",
             "| how | workers | run (s) | cases/s (run) | total incl. validation + cluster (s) | same numbers as serial |",
             "|---|---|---|---|---|---|"]
    for how, w, t_run, t_tot, same in rows:
        lines.append(f"| {how} | {w} | {t_run:.2f} | {total / t_run:.0f} | {t_tot:.2f} | "
                     f"{'-' if same is None else ('yes' if same else 'NO')} |")
    lines += ["", f"Speed-up of 2 workers over 1 (run): {rows[1][2] / rows[2][2]:.2f}x; "
              f"2 workers over the serial loop: {rows[0][2] / rows[2][2]:.2f}x.", ""]
    text = "\n".join(lines)
    print(text)
    (ROOT / "bench" / "SWEEP.md").write_text(text)


if __name__ == "__main__":
    main()
