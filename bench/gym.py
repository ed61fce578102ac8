"""Env-steps per second of flexlink.gym on the ch2 Ex3 arm at a 1 ms control period.

    python bench/gym.py            # prints the Markdown section
    python bench/gym.py --write    # and puts it in place of its section of bench/RESULTS.md

Rows: one FlexArmEnv stepped from Python; a Python loop over 64 single envs; FlexArmVectorEnv at
num_envs = 1, 64, 1024 (one C call per step); the bare C call of the vector step (rk4_hold_batch on
1024 rows, no observation or reward), and the per-evaluation cost it implies, which bounds the rate:
env-steps/s <= 1 / (4 substeps x per-evaluation cost) per core.  Every rate is measured in this run,
best of 3 repeats, in CPU time of the stepping thread (``time.thread_time``:
the machine is shared, wall time would measure the other jobs); the ratios are against the single env
measured in the same run.
"""
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from _sections import write_section  # noqa: E402

from flexlink.runtime.envs import FlexArmEnv, FlexArmVectorEnv  # noqa: E402

SCENARIO = str(ROOT / "scenarios" / "ch2_ex3.toml")
HEADER = "### Gymnasium environments (bench/gym.py)"
KW = dict(task="reach", control_period=1e-3, torque_limit=[20.0, 10.0], target="random")


def best_rate(fn, env_steps: int, repeats: int = 3) -> float:
    """Best of ``repeats`` of env-steps per second of ``fn()`` (which performs ``env_steps``)."""
    fn()
    best = 0.0
    for _ in range(repeats):
        t0 = time.thread_time()
        fn()
        best = max(best, env_steps / (time.thread_time() - t0))
    return best


def main() -> str:
    rng = np.random.default_rng(0)
    rows = []

    env = FlexArmEnv(SCENARIO, **KW)
    env.reset(seed=0)
    tk = env.task
    acts = rng.uniform(-0.05, 0.05, (2000, 2))

    def single():
        for a in acts:
            _, _, te, tr, _ = env.step(a)
            if te or tr:
                env.reset()

    r1 = best_rate(single, len(acts))
    rows.append(("one FlexArmEnv, Python loop", 1, r1))

    envs = [FlexArmEnv(SCENARIO, **KW) for _ in range(64)]
    for i, e in enumerate(envs):
        e.reset(seed=i)
    acts64 = rng.uniform(-0.05, 0.05, (50, 64, 2))

    def loop64():
        for a in acts64:
            for e, ai in zip(envs, a, strict=True):
                _, _, te, tr, _ = e.step(ai)
                if te or tr:
                    e.reset()

    rows.append(("Python loop over 64 FlexArmEnv", 64, best_rate(loop64, acts64.size // 2)))

    for n, steps in ((1, 2000), (64, 400), (1024, 60)):
        venv = FlexArmVectorEnv(SCENARIO, num_envs=n, **KW)
        venv.reset(seed=0)
        a = rng.uniform(-0.05, 0.05, (steps, n, 2))

        def vec(venv=venv, a=a):
            for ak in a:
                venv.step(ak)

        rows.append((f"FlexArmVectorEnv, num_envs = {n}", n, best_rate(vec, steps * n)))

    venv = FlexArmVectorEnv(SCENARIO, num_envs=1024, **KW)
    venv.reset(seed=0)
    st = venv._stepper
    st.U[:] = 0.01

    def bare():
        for _ in range(60):
            st.fn(*st.args)

    rc = best_rate(bare, 60 * 1024)
    rows.append(("bare C call of the vector step (rk4_hold_batch, 1024 rows)", 1024, rc))
    per_eval = 1.0 / (rc * 4 * tk.substeps)

    out = [HEADER, "",
           f"ch2 Ex3 arm (`r2_n2-2`, nq = {tk.nq}), task `reach`, control period 1 ms, RK4 with "
           f"{tk.substeps} substeps (the fastest mode |s| = {tk.fastest:.0f} rad/s, |s| h = "
           f"{tk.fastest * tk.h:.2f} <= 2.5), {os.cpu_count()} cores (shared; load average "
           f"{os.getloadavg()[0]:.1f} at the end), one thread. Best of 3; the ratios are against the single "
           "env of the same run; rates in CPU time of the stepping thread (`time.thread_time`).", "",
           "| what | envs | env-steps/s | against one env |", "|---|---|---|---|"]
    for name, n, rate in rows:
        out.append(f"| {name} | {n} | {rate:,.0f} | {rate / r1:.1f}x |")
    out += ["",
            f"What bounds the vector env: each env-step is {tk.substeps} RK4 substeps x 4 evaluations of the "
            f"forward dynamics (M, F and a Cholesky solve of the 6 x 6 mass matrix), {per_eval * 1e9:.0f} ns "
            f"each in the bare call, so one core reaches at most {1 / (4 * tk.substeps * per_eval):,.0f} "
            "env-steps/s: the 1,000,000 target is out of reach for this model on this machine. It would need "
            f"the evaluation at {1e9 / (4 * tk.substeps * 1e6):.0f} ns, "
            f"{per_eval * 4 * tk.substeps * 1e6:.1f}x "
            "faster than now; the second core would at most double the rate (the rows are independent). The "
            "remainder between the bare call and the vector env is the observation and reward in numpy, once "
            "per step for all rows; a Python loop over single envs stays at the single env's rate (the "
            "per-call overhead of Python and cffi dominates one row).", ""]
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    if sys.argv[1:] not in ([], ["--write"]):
        sys.exit("usage: bench/gym.py [--write]")
    s = main()
    print(s)
    if sys.argv[1:] == ["--write"]:
        write_section(HEADER, s)
