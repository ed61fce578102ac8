"""Start-up of a warm `flexlink simulate scenarios/ch2_ex3.toml`: before and after, in one run.

BEFORE is a checkout of one or more other revisions (default: the merge base of HEAD and main;
``--base`` may be given several times), exported with `git archive` into a temporary directory;
AFTER is this working tree.  Each runs the same command in fresh interpreters (`PYTHONPATH` and the
working directory set to its tree, bytecode caching on), once to warm the compiled-model cache and
the bytecode caches, then seven times interleaved (before, after, after --no-plot, ...); the table
gives the best and the median of seven wall times and their ratios.  One `python -X importtime` run
of each says which heavy modules it loaded and their cumulative import time, and lists the largest
top-level imports of the last variant (what start-up still spends).  The floor rows time an
interpreter that only imports numpy, and numpy with scipy.optimize and scipy.linalg (what a run
needed before the mode roots and their check went to numpy).  The section goes into
bench/STARTUP.md; nothing is asserted.

    python bench/startup.py [--base REV ...] [--before DIR]
"""

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

from _sections import write_section  # noqa: E402

STARTUP = ROOT / "bench" / "STARTUP.md"
HEADER = "### Start-up of a warm `flexlink simulate scenarios/ch2_ex3.toml`"
SCENARIO = "scenarios/ch2_ex3.toml"
HEAVY = [
    "numpy",
    "scipy",
    "scipy.linalg",
    "scipy.optimize",
    "scipy.sparse",
    "scipy.spatial",
    "scipy.signal",
    "numpy.f2py",
    "sympy",
    "matplotlib",
    "flexlink.runtime.control",
    "casadi",
]
REPEAT = 7


def _export(rev: str, into: Path) -> Path:
    """``rev``'s tree (symbolic links kept) in ``into``."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev], check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    return into


def _cmd(tree: Path, out: Path, extra=(), importtime=False):
    return [sys.executable, *(["-X", "importtime"] if importtime else []), "-m", "flexlink", "simulate",
            SCENARIO, "--out", str(out), *extra]


def _env(tree: Path) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(tree)
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # an installed package has its bytecode compiled
    return env


def _wall(cmd, tree: Path) -> tuple:
    """``(wall time, CPU time: user + system)`` of one run of ``cmd`` (s)."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(cmd, cwd=tree, env=_env(tree), check=True, capture_output=True)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)


def _imports(cmd, tree: Path) -> dict:
    """``{module: cumulative import time (s)}`` of the heavy modules one run loaded, and ``"total"``:
    the sum over the top-level imports."""
    err = subprocess.run(cmd, cwd=tree, env=_env(tree), check=True, capture_output=True, text=True).stderr
    cumulative, total, top = {}, 0.0, []
    for line in err.splitlines():
        if not line.startswith("import time:") or "|" not in line:
            continue
        _, cum, name = line.split("|")
        try:
            us = int(cum)
        except ValueError:  # the header line
            continue
        depth = (len(name) - len(name.lstrip()) - 1) // 2  # " numpy" is top-level, "   numpy.core" not
        name = name.strip()
        if depth == 0:
            total += us / 1e6
            top.append((us / 1e6, name))
        for m in HEAVY:  # a package and its sub-modules: the largest cumulative (the outermost import)
            if name == m or name.startswith(m + "."):
                cumulative[m] = max(cumulative.get(m, 0.0), us / 1e6)
    return {"total": total, "top": sorted(top, reverse=True), **cumulative}


PHASES = """
import json, sys, time
t = [time.perf_counter()]
from flexlink.runtime.scenario.guards import load_checked
from flexlink.runtime.scenario.run import run_scenario
from flexlink.runtime.view.viewer import desired_end_effector, write_geometry
t.append(time.perf_counter())
sc = load_checked(sys.argv[1])
t.append(time.perf_counter())
run = run_scenario(sc, "auto", say=lambda msg: None)
t.append(time.perf_counter())
out = run._write_tables(sys.argv[2], plot=False)
t.append(time.perf_counter())
res = run.result
write_geometry(out, run.plant or sc.arm, res.t, res.q, res.ee, desired_end_effector(run))
t.append(time.perf_counter())
import matplotlib.figure
t.append(time.perf_counter())
run._write_tables(sys.argv[3], plot=True)
t.append(time.perf_counter())
print(json.dumps([b - a for a, b in zip(t, t[1:])]))
"""
PHASE_NAMES = [
    "imports (the CLI's modules, numpy)",
    "load and check the scenario (the arm: mode roots, FE check, modal integrals)",
    "the run (backend selection, loading the compiled model, 625 RK4 steps, checks)",
    "timeseries.csv and summary.json",
    "geometry.json",
    "import matplotlib.figure",
    "draw and save plot.png (with the tables again)",
]


def _phases(tree: Path, tmp: Path) -> list:
    """Seconds of each of PHASE_NAMES in one fresh interpreter (``after`` only: the app functions it
    calls are this tree's), and the whole process's wall time as the last entry."""
    a, b = tmp / "phase_a", tmp / "phase_b"
    a.mkdir(exist_ok=True)
    b.mkdir(exist_ok=True)
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", PHASES, SCENARIO, str(a), str(b)], cwd=tree, env=_env(tree),
                         check=True, capture_output=True, text=True).stdout
    return [*json.loads(out.strip().splitlines()[-1]), time.perf_counter() - t0]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", action="append", help="a BEFORE revision (default: git merge-base HEAD main)")
    ap.add_argument("--before", type=Path, help="an existing checkout to use as BEFORE instead")
    args = ap.parse_args()
    revs = args.base or [subprocess.run(["git", "-C", str(ROOT), "merge-base", "HEAD", "main"], check=True,
                                        capture_output=True, text=True).stdout.strip()]
    revs = [subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short=7", r], check=True,
                           capture_output=True, text=True).stdout.strip() for r in revs]
    with tempfile.TemporaryDirectory(prefix="flexlink-startup-") as tmp:
        tmp = Path(tmp)
        variants = {}
        if args.before is not None:
            revs = [f"{args.before}"]
            variants["before"] = (args.before.resolve(), ())
        else:
            for r in revs:
                (tmp / r).mkdir()
                variants[f"before {r}"] = (_export(r, tmp / r), ())
                if "--no-plot" in (tmp / r / "runtime" / "app" / "cli.py").read_text():  # the flag is newer
                    variants[f"before {r} --no-plot"] = (tmp / r, ("--no-plot",))
        first = next(iter(variants))
        variants["after"] = (ROOT, ())
        variants["after --no-plot"] = (ROOT, ("--no-plot",))
        outs = {name: tmp / ("out_" + name.replace(" ", "_").replace("--", "")) for name in variants}
        for name, (tree, extra) in variants.items():  # warm: the compiled model built and cached
            _wall(_cmd(tree, outs[name], extra), tree)
        same = {f: (outs[first] / f).read_bytes() == (outs["after"] / f).read_bytes()
                for f in ("timeseries.csv", "geometry.json")}
        summaries = [json.loads((outs[n] / "summary.json").read_text()) for n in (first, "after")]
        for s in summaries:
            s.pop("wall_time_s"), s.pop("model_hash")  # the machine's time; the codegen sources' hash
        same["summary.json (without wall_time_s, model_hash)"] = summaries[0] == summaries[1]
        walls = {name: [] for name in variants}
        floors = {"python -c 'import numpy'": [], "python -c 'import numpy, scipy.optimize, scipy.linalg'": []}
        for _ in range(REPEAT):
            for name, (tree, extra) in variants.items():
                walls[name].append(_wall(_cmd(tree, outs[name], extra), tree))
            walls_floor = [[sys.executable, "-c", "import numpy"],
                           [sys.executable, "-c", "import numpy, scipy.optimize, scipy.linalg"]]
            for key, cmd in zip(floors, walls_floor):
                floors[key].append(_wall(cmd, ROOT))
        imports = {name: _imports(_cmd(tree, outs[name], extra, importtime=True), tree)
                   for name, (tree, extra) in variants.items()}
        phases = [_phases(ROOT, tmp) for _ in range(REPEAT)]
    load = os.getloadavg()[0]
    best = {name: min(w for w, _ in v) for name, v in walls.items()}
    best['before'] = best[first]
    cpu = {name: min(c for _, c in v) for name, v in walls.items()}
    cpu['before'] = cpu[first]
    lines = [
        HEADER + "\n\n",
        f"Measured by `python bench/startup.py` on {time.strftime('%Y-%m-%d')}: {platform.machine()}, "
        f"{os.cpu_count()} cores ({platform.processor() or 'cpu'}), {platform.system()} {platform.release()}, "
        f"Python {platform.python_version()}; load average {load:.1f} at the end (a shared machine: the "
        "ratios, measured interleaved in the same run, are what carries over, the CPU time's more than the "
        "wall time's). BEFORE is "
        + ", ".join(f"`{r}`" for r in revs) + f" (the ratios are to `{first}`), AFTER this tree. Wall time of the whole command in a fresh interpreter (imports, "
        f"loading the scenario, the run, writing the outputs), warm compiled-model cache, best of {REPEAT}:\n\n",
        "| command | best wall time (s) | median wall (s) | best wall / first's | best CPU time (s) | "
        "CPU / first's |\n|---|---:|---:|---:|---:|---:|\n",
    ]
    for name, v in [*walls.items(), *((f"floor: {k}", f) for k, f in floors.items())]:
        w = min(x for x, _ in v)
        c = min(y for _, y in v)
        med = sorted(x for x, _ in v)[len(v) // 2]
        lines.append(f"| {name} | {w:.3f} | {med:.3f} | {w / best['before']:.2f} | {c:.3f} | "
                     f"{c / cpu['before']:.2f} |\n")
    lines.append("\n`python -X importtime`, one run each: the sum of the top-level imports and the cumulative "
                 "import time (s) of each heavy module it loaded (- : not loaded):\n\n")
    lines.append("| command | all imports | " + " | ".join(f"`{m}`" for m in HEAVY) + " |\n")
    lines.append("|---|---:|" + "---:|" * len(HEAVY) + "\n")
    for name, imp in imports.items():
        cells = [f"{imp[m]:.3f}" if m in imp else "-" for m in HEAVY]
        lines.append(f"| {name} | {imp['total']:.3f} | " + " | ".join(cells) + " |\n")
    for name in ("after --no-plot", "after"):
        lines.append(f"\nThe largest top-level imports of `{name}` (cumulative, s; their sum "
                     f"{imports[name]['total']:.3f}): "
                     + ", ".join(f"`{m}` {t:.3f}" for t, m in imports[name]["top"][:12]) + ".\n")
    med = {name: sorted(x for x, _ in v)[len(v) // 2] for name, v in walls.items()}
    figure = med["after"] - med["after --no-plot"]
    mpl = imports["after"].get("matplotlib", 0.0)
    lines.append(f"\nThe figure (`plot.png`) costs {figure:.3f} s of wall time (median with it less median "
                 f"without): matplotlib's import {mpl:.3f} s of it (under `-X importtime`), drawing and saving "
                 f"the rest, about {max(figure - mpl, 0.0):.3f} s.\n")
    lines.append(f"\nWhere AFTER's time goes: one fresh interpreter timing each phase in-process "
                 f"(`PHASES` in bench/startup.py; median of {REPEAT}, s):\n\n| phase | median (s) |\n|---|---:|\n")
    for i, name in enumerate([*PHASE_NAMES, "the whole process (interpreter start-up included)"]):
        lines.append(f"| {name} | {sorted(p[i] for p in phases)[len(phases) // 2]:.3f} |\n")
    lines.append("\nOutputs, before against after: "
                 + ", ".join(f"{k} {'byte-equal' if v else 'DIFFERENT'}" for k, v in same.items()) + ".\n")
    section = "".join(lines)
    if not STARTUP.exists():
        STARTUP.write_text("# Start-up time\n\nWritten by the scripts named in each section.\n")
    write_section(HEADER, section, STARTUP)
    print(section)


if __name__ == "__main__":
    main()
