"""The exported controller's execution time per step: export ch6 t_f = 4 (IMC and RLC)
at 1 kHz, build the host bench with the exported Makefile (the flags of the simulator's build) and
run it; the stack use per function from -fstack-usage.  Prints a markdown table (bench/RESULTS.md
keeps the last one).

    python bench/export.py [--batches N]
"""
import argparse
import json
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def bench_kind(kind: str, batches: int) -> dict:
    from flexlink.runtime.app.export_controller import export_controller
    from flexlink.runtime.scenario.guards import load_checked
    sc = load_checked(ROOT / "scenarios" / "ch6_tf4.toml")
    sc.input = dict(sc.input, controller=kind)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "ctrl"
        export_controller(sc, out, 1e-3)
        host = out / "host"
        subprocess.run(["make", "-s", "bench"], cwd=host, check=True, capture_output=True)
        res = json.loads(subprocess.run([str(host / "bench"), str(batches)], check=True, capture_output=True,
                                        text=True).stdout)
        stack = subprocess.run(["make", "-s", "stack"], cwd=host, check=True, capture_output=True, text=True).stdout
    step_stack = next(int(line.split()[-2]) for line in stack.splitlines() if ":flx_ctrl_step" in line)
    law_stack = next(int(line.split()[-2]) for line in stack.splitlines() if ":flx_law\t" in line or
                     line.split(":")[-1].startswith("flx_law\t"))
    return {**res, "stack_step": step_stack, "stack_law": law_stack}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--batches", type=int, default=20000)
    a = ap.parse_args()
    rows = {k: bench_kind(k, a.batches) for k in ("imc", "rlc")}
    print(f"### Exported controller, ch6 t_f = 4 at 1 kHz ({platform.machine()}, bench/export.py, "
          f"{a.batches} batches of 100 steps)\n")
    print("| controller | ns per step, median | ns per step, max batch | stack: flx_ctrl_step + flx_law (bytes) |")
    print("|---|---|---|---|")
    for k, r in rows.items():
        print(f"| {k} | {r['ns_per_step_median']:.0f} | {r['ns_per_step_max']:.0f} | "
              f"{r['stack_step']} + {r['stack_law']} |")


if __name__ == "__main__":
    main()
