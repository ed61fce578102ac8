"""``flexlink sweep``: parameter grids and Monte-Carlo runs of one scenario on Dask.

Every case is the scenario's TOML table with a few values replaced (``arm.link.2.tip_mass``: dotted
path, 1-based index into arrays of tables and lists), parsed and validated exactly as ``simulate``
parses a file, and run by the same function (``flexlink.runtime.app.run.run_scenario``).  Cases travel to the
workers as plain dicts in chunks (one Dask task per chunk, so task overhead stays small); each worker
process builds or loads the compiled models itself from the shared, content-keyed build cache, so no
compiled (cffi) object is ever pickled.  A case that fails is recorded with its message; the others
finish.

    df = sweep("scenarios/ch2_ex3.toml", vary={"arm.link.2.tip_mass": "0.5:2.5:5"})
    df = sweep(raw_dict, perturb={"arm.link.1.EI": "normal:0.1"}, samples=200, seed=1, client=client)
"""

from __future__ import annotations

import itertools
import json
import math
import os
import sys
import time
import warnings
from collections.abc import Sequence
from copy import deepcopy
from pathlib import Path
from typing import Any

import numpy as np

from ..model.limits import check_size
from .scenario import ScenarioError, parse_scenario, tomllib

__all__ = [
    "SweepResult",
    "apply_override",
    "cases",
    "cli_sweep",
    "get_path",
    "parse_perturb",
    "parse_vary",
    "sweep",
    "write_sweep",
]

# bookkeeping fields of a run's summary that are not results (left out of the plots, kept in the table)
BOOKKEEPING = {"wall_time_s", "steps", "final_time", "trajectory_end", "case"}


# ------------------------------------------------------------------------------------------ paths


def _split(path: str) -> list[str]:
    parts = path.split(".")
    if not path or any(p == "" for p in parts):
        raise ScenarioError(f"{path!r}: not a dotted scenario path (e.g. arm.link.2.tip_mass)")
    return parts


def _index(path: str, where: str, seg: str, seq: list) -> int:
    try:
        i = int(seg)
    except ValueError:
        raise ScenarioError(f"{path}: {where} is a list, so a 1-based index must follow it, got {seg!r}") from None
    if not 1 <= i <= len(seq):
        raise ScenarioError(f"{path}: {where} has {len(seq)} entries, index {i} is out of range (1-based)")
    return i - 1


def get_path(raw: dict, path: str):
    """The value at ``path`` in the raw scenario dict (``ScenarioError`` naming the path if absent)."""
    node: Any = raw
    done = []
    for seg in _split(path):
        where = ".".join(done) or "scenario"
        if isinstance(node, list):
            node = node[_index(path, where, seg, node)]
        elif isinstance(node, dict):
            if seg not in node:
                raise ScenarioError(f"{path}: the scenario has no {'.'.join(done + [seg])}")
            node = node[seg]
        else:
            raise ScenarioError(f"{path}: {where} is a value, not a table")
        done.append(seg)
    return node


def apply_override(raw: dict, path: str, value) -> dict:
    """A copy of ``raw`` with ``path`` set to ``value`` (missing tables are created; the scenario
    parser then decides whether the key is allowed)."""
    out = deepcopy(raw)
    node: Any = out
    segs = _split(path)
    done = []
    for k, seg in enumerate(segs):
        last = k == len(segs) - 1
        where = ".".join(done) or "scenario"
        if isinstance(node, list):
            i = _index(path, where, seg, node)
            if last:
                node[i] = value
            else:
                node = node[i]
        elif isinstance(node, dict):
            if last:
                node[seg] = value
            else:
                if seg not in node:
                    node[seg] = {}
                node = node[seg]
        else:
            raise ScenarioError(f"{path}: {where} is a value, not a table")
        done.append(seg)
    return out


# ----------------------------------------------------------------------------------- specifications


def _split_top(text: str) -> list[str]:
    """Split on commas outside brackets and quotes."""
    out, depth, quote, cur = [], 0, None, ""
    for ch in text:
        if quote:
            quote = None if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch == "[":
            depth += 1
        elif ch == "]":
            depth -= 1
        elif ch == "," and depth == 0:
            out.append(cur)
            cur = ""
            continue
        cur += ch
    out.append(cur)
    return [s.strip() for s in out]


def _value(token: str):
    """A TOML value (number, boolean, string, array); a bare word is a string. Never evaluated."""
    try:
        return tomllib.loads(f"v = {token}")["v"]
    except tomllib.TOMLDecodeError:
        return token


def parse_vary(spec) -> tuple[str, list]:
    """``"PATH=START:STOP:COUNT"`` (COUNT evenly spaced values, ends included) or ``"PATH=v1,v2,..."``;
    or ``(path, values)`` from Python, values a list or one of those strings."""
    if isinstance(spec, str):
        if "=" not in spec:
            raise ScenarioError(f"--vary {spec}: expected PATH=START:STOP:COUNT or PATH=v1,v2,...")
        path, text = (s.strip() for s in spec.split("=", 1))
    else:
        path, text = spec
    _split(path)
    if not isinstance(text, str):
        values = [v.item() if isinstance(v, np.generic) else v for v in np.atleast_1d(np.asarray(text, dtype=object))]
        if not values:
            raise ScenarioError(f"--vary {path}: no values")
        return path, values
    if text.count(":") == 2 and "[" not in text and '"' not in text:
        a, b, n = (_value(s.strip()) for s in text.split(":"))
        if not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in (a, b)):
            raise ScenarioError(f"--vary {path}={text}: START and STOP must be numbers")
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ScenarioError(f"--vary {path}={text}: COUNT must be a whole number >= 1")
        check_size(f"--vary {path}", "sweep_cases", n, "the cases of this --vary (its COUNT)")  # before linspace
        vals = np.linspace(a, b, n) if n > 1 else np.array([a], dtype=float)
        if isinstance(a, int) and isinstance(b, int) and np.all(vals == np.round(vals)):
            return path, [int(v) for v in np.round(vals)]
        return path, [float(v) for v in vals]
    values = [_value(s) for s in _split_top(text)]
    if any(v == "" for v in values):
        raise ScenarioError(f"--vary {path}={text}: empty value")
    return path, values


def parse_perturb(spec) -> tuple[str, str, float]:
    """``"PATH=normal:REL_SD"`` (value x (1 + REL_SD z), z standard normal) or
    ``"PATH=uniform:REL_HALFWIDTH"`` (value x (1 + h u), u uniform on [-1, 1])."""
    if isinstance(spec, str):
        if "=" not in spec:
            raise ScenarioError(f"--perturb {spec}: expected PATH=normal:REL_SD or PATH=uniform:REL_HALFWIDTH")
        path, text = (s.strip() for s in spec.split("=", 1))
    else:
        path, text = spec
    _split(path)
    if isinstance(text, str):
        if ":" not in text:
            raise ScenarioError(f"--perturb {path}={text}: expected normal:REL_SD or uniform:REL_HALFWIDTH")
        dist, rel = text.split(":", 1)
        rel = _value(rel.strip())
    else:
        dist, rel = text
    dist = str(dist).strip()
    if dist not in ("normal", "uniform"):
        raise ScenarioError(f"--perturb {path}: distribution must be 'normal' or 'uniform', got {dist!r}")
    if isinstance(rel, bool) or not isinstance(rel, (int, float)) or not math.isfinite(rel) or rel < 0:
        raise ScenarioError(f"--perturb {path}: the relative spread must be a number >= 0, got {rel!r}")
    return path, dist, float(rel)


# --------------------------------------------------------------------------------------- the cases


def _check_case(raw: dict, name: str):
    """The validation ``simulate`` applies before it runs (the whole file, controllers included)."""
    from .guards import validate_input

    sc = parse_scenario(raw, name)
    validate_input(sc)
    return sc


def _load(scenario) -> tuple[dict, str]:
    if isinstance(scenario, dict):
        return deepcopy(scenario), str(scenario.get("name", "scenario"))
    from .guards import load_checked

    sc = load_checked(scenario)  # the loader every command reads its file with (size limit, UTF-8, TOML)
    return deepcopy(sc.raw), sc.name


def cases(
    raw: dict, name: str, vary: Sequence = (), perturb: Sequence = (), samples: int | None = None, seed: int = 0
) -> tuple[list[dict], list[dict[str, Any]]]:
    """The case dicts and, for each, its varied values ``{PATH: value}``: the full grid of ``vary``,
    crossed with ``samples`` Monte-Carlo draws of ``perturb`` (the same draws for every grid point, so
    grid points are compared on common samples).  Each override is checked on its own against the
    scenario parser first, so a bad PATH or value is reported by name before anything runs."""
    if samples is not None and (isinstance(samples, bool) or not isinstance(samples, int) or samples < 1):
        raise ScenarioError(f"--samples: must be a whole number >= 1, got {samples!r}")
    if samples is not None:
        check_size("--samples", "sweep_cases", samples, "the Monte-Carlo cases (--samples)")
    vary = [parse_vary(v) for v in vary]
    perturb = [parse_perturb(p) for p in perturb]
    # the grid's size before any case is built: the product of the --vary counts times --samples
    n_cases = math.prod(len(vals) for _, vals in vary) * (samples or 1)
    check_size(
        "--vary" if vary else "--samples",
        "sweep_cases",
        n_cases,
        "the cases of the sweep (the product of the --vary counts" + (", times --samples)" if samples else ")"),
    )
    # each case is a copy of the scenario's table: bound the copies' memory as the outputs' is
    check_size(
        "--vary" if vary else "--samples",
        "memory_bytes",
        n_cases * (len(json.dumps(raw, default=str)) + 1000),
        "the estimated memory of the sweep's case tables (bytes)",
    )
    paths = [v[0] for v in vary] + [p[0] for p in perturb]
    dup = sorted({p for p in paths if paths.count(p) > 1})
    if dup:
        raise ScenarioError(f"{dup[0]}: given more than once")
    if perturb and not samples:
        raise ScenarioError("--perturb: needs --samples N (N >= 1)")
    if samples and not perturb:
        raise ScenarioError("--samples: needs at least one --perturb PATH=normal:REL_SD")
    if not vary and not perturb:
        raise ScenarioError("sweep: nothing to vary (give --vary PATH=... or --samples N --perturb PATH=...)")
    _check_case(raw, name)  # the scenario itself

    def check(path, value, flag):
        try:
            _check_case(apply_override(raw, path, value), name)
        except ScenarioError as exc:
            raise ScenarioError(f"{flag} {path}={value!r}: {exc}") from None

    for path, values in vary:
        for v in values:
            check(path, v, "--vary")
    draws = {}
    if perturb:
        rng = np.random.default_rng(seed)
        for path, dist, rel in perturb:
            base = get_path(raw, path)
            if isinstance(base, bool) or not isinstance(base, (int, float)):
                raise ScenarioError(f"--perturb {path}: the scenario's value must be a number, got {base!r}")
            u = rng.standard_normal(samples) if dist == "normal" else rng.uniform(-1.0, 1.0, samples)
            draws[path] = [float(base * (1.0 + rel * x)) for x in u]
            for v in draws[path]:
                check(path, v, "--perturb")
    grid = list(itertools.product(*[vals for _, vals in vary])) or [()]
    raws, labels = [], []
    for point in grid:
        for k in range(samples or 1):
            lab = {path: v for (path, _), v in zip(vary, point)}
            if perturb:
                lab["sample"] = k + 1
                lab.update({path: draws[path][k] for path, _, _ in perturb})
            case = raw
            for path, v in lab.items():
                if path != "sample":
                    case = apply_override(case, path, v)
            raws.append(case)
            labels.append(lab)
    return raws, labels


# ------------------------------------------------------------------------------------------ running


def flatten_summary(summary: dict) -> dict[str, Any]:
    """Scalars of a run's summary; lists expand as ``name_1, name_2`` (nested: ``name_1_2``)."""
    out: dict[str, Any] = {}

    def put(key, v):
        if isinstance(v, (list, tuple)):
            for i, x in enumerate(v, 1):
                put(f"{key}_{i}", x)
        elif isinstance(v, dict):
            for k2, x in v.items():
                put(f"{key}_{k2}", x)
        elif isinstance(v, np.generic):
            out[key] = v.item()
        else:
            out[key] = v

    for k, v in summary.items():
        put(k, v)
    return out


def run_chunk(chunk: list[tuple[int, dict, str]], backend: str = "auto") -> list[dict[str, Any]]:
    """Worker side: run each ``(case number, raw scenario dict, name)``; one row per case."""
    from ..backends.select import BackendUnavailable
    from .errors import RunError, UsageError
    from .run import run_scenario

    rows = []
    for index, raw, name in chunk:
        row: dict[str, Any] = {"case": index}
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                sc = parse_scenario(raw, name)
                summary = run_scenario(sc, backend, None, say=lambda m: None).summary
            row.update(flatten_summary(summary))
            row.update(status="ok", message="")
        except (ScenarioError, UsageError, BackendUnavailable, RunError, FloatingPointError) as exc:
            row.update(status="failed", message=str(exc))
        except Exception as exc:  # noqa: BLE001 -- recorded, the sweep goes on
            row.update(status="failed", message=f"{type(exc).__name__}: {exc}")
        rows.append(row)
    return rows


def _repo_root() -> str:
    return str(Path(__file__).resolve().parents[2])


def local_cluster(workers: int | None = None):
    """A ``LocalCluster`` of single-threaded worker processes with this package importable."""
    from distributed import LocalCluster

    n = workers or os.cpu_count() or 1
    env = {
        "PYTHONPATH": os.pathsep.join(p for p in (_repo_root(), os.environ.get("PYTHONPATH", "")) if p),
        "OMP_NUM_THREADS": "1",
        "OPENBLAS_NUM_THREADS": "1",
        "MKL_NUM_THREADS": "1",
    }
    return LocalCluster(
        n_workers=n,
        threads_per_worker=1,
        processes=True,
        dashboard_address=":0",
        scheduler_kwargs={"dashboard": False},
        env=env,
        silence_logs=40,
    )


class _Bar:
    def __init__(self, total: int, stream=None):
        self.total, self.done, self.stream = total, 0, stream or sys.stderr
        self.tty = getattr(self.stream, "isatty", lambda: False)()
        self.last = -1
        self.t0 = time.perf_counter()

    def update(self, n: int, failed: int):
        self.done += n
        frac = self.done / max(self.total, 1)
        tenth = int(frac * 10)
        if not self.tty and tenth == self.last and self.done < self.total:
            return
        self.last = tenth
        width = 30
        bar = "#" * int(frac * width) + "-" * (width - int(frac * width))
        el = time.perf_counter() - self.t0
        line = f"sweep [{bar}] {self.done}/{self.total} cases, {failed} failed, {el:.1f} s"
        self.stream.write(("\r" + line) if self.tty else line + "\n")
        if self.tty and self.done >= self.total:
            self.stream.write("\n")
        self.stream.flush()


class SweepResult:
    """``frame`` (pandas DataFrame, one row per case) and ``meta`` (what summary.json holds)."""

    def __init__(self, frame, meta):
        self.frame, self.meta = frame, meta


def run_sweep(
    scenario,
    vary: Sequence = (),
    perturb: Sequence = (),
    samples: int | None = None,
    seed: int = 0,
    client=None,
    scheduler: str | None = None,
    workers: int | None = None,
    backend: str = "auto",
    chunk_size: int | None = None,
    progress: bool = False,
) -> SweepResult:
    """Validate all cases, run them on Dask, return the table and the run's metadata."""
    import pandas as pd
    from distributed import Client, as_completed

    if isinstance(vary, dict):
        vary = list(vary.items())
    if isinstance(perturb, dict):
        perturb = list(perturb.items())
    if chunk_size is not None and (isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size < 1):
        raise ScenarioError(f"--chunk-size: must be a whole number >= 1, got {chunk_size!r}")
    raw, name = _load(scenario)
    raws, labels = cases(raw, name, vary, perturb, samples, seed)
    n = len(raws)
    cluster = own_client = None
    t_start = time.perf_counter()
    if client is None:
        if scheduler:
            client = own_client = Client(scheduler)
        else:
            cluster = local_cluster(workers)
            client = own_client = Client(cluster)
    futures = []
    try:
        n_workers = len(client.nthreads())
        cs = chunk_size or max(1, min(100, math.ceil(n / (4 * max(n_workers, 1)))))
        chunks = [[(i, raws[i], name) for i in range(a, min(a + cs, n))] for a in range(0, n, cs)]
        t_run = time.perf_counter()
        futures = [client.submit(run_chunk, ch, backend, pure=False) for ch in chunks]
        bar = _Bar(n) if progress else None
        rows: list[dict[str, Any]] = []
        failed = 0
        for fut in as_completed(futures):
            part = fut.result()
            rows.extend(part)
            failed += sum(r["status"] != "ok" for r in part)
            if bar:
                bar.update(len(part), failed)
        wall = time.perf_counter() - t_run
        address = client.scheduler.address
        n_workers = len(client.nthreads())
    except BaseException:
        if futures:
            client.cancel(futures)
        raise
    finally:
        if own_client is not None:
            own_client.close()
        if cluster is not None:
            cluster.close()
    rows.sort(key=lambda r: r["case"])
    table = []
    for lab, row in zip(labels, rows):
        rec = {"case": row["case"] + 1, **lab}
        rec.update({k: v for k, v in row.items() if k not in ("case", "status", "message") and k not in lab})
        rec["status"], rec["message"] = row["status"], row["message"]
        table.append(rec)
    frame = pd.DataFrame(table)
    meta = {
        "scenario": name,
        "kind": "monte_carlo" if perturb else "grid",
        "cases": n,
        "failed": failed,
        "wall_time_s": wall,
        "total_time_s": time.perf_counter() - t_start,
        "scheduler": address,
        "workers": n_workers,
        "chunks": len(chunks),
        "chunk_size": cs,
        "vary": {p: v for p, v in (parse_vary(x) for x in vary)},
        "perturb": {p: f"{d}:{r:g}" for p, d, r in (parse_perturb(x) for x in perturb)},
        "samples": samples,
        "seed": seed if perturb else None,
        "backend": backend,
    }
    frame.attrs["summary"] = meta
    return SweepResult(frame, meta)


def sweep(
    scenario,
    vary=None,
    perturb=None,
    samples: int | None = None,
    seed: int = 0,
    client=None,
    scheduler: str | None = None,
    workers: int | None = None,
    backend: str = "auto",
    chunk_size: int | None = None,
    progress: bool = False,
    out=None,
):
    """Run a grid (``vary={PATH: values | "START:STOP:COUNT" | "v1,v2"}``) and/or a Monte-Carlo set
    (``perturb={PATH: "normal:0.1" | "uniform:0.2"}``, ``samples``, ``seed``) of ``scenario`` (a file or
    a raw scenario dict) on ``client`` (default: a LocalCluster of ``workers`` processes, or the
    cluster at ``scheduler``).  Returns a pandas DataFrame, one row per case (``.attrs["summary"]``
    holds the sweep's summary); with ``out`` it also writes the output directory."""
    res = run_sweep(
        scenario, vary or (), perturb or (), samples, seed, client, scheduler, workers, backend, chunk_size, progress
    )
    if out is not None:
        write_sweep(out, res)
    return res.frame


# ------------------------------------------------------------------------------------------ outputs


def _metrics(frame, varied: Sequence[str]) -> list[str]:
    ok = frame[frame["status"] == "ok"]
    out = []
    for c in frame.columns:
        if c in varied or c in BOOKKEEPING or c in ("status", "message", "sample"):
            continue
        col = ok[c]
        if col.dtype.kind not in "fi" or col.dtype == bool:
            continue
        v = col.to_numpy(dtype=float)
        if v.size == 0 or not np.all(np.isfinite(v)) or np.ptp(v) == 0:
            continue
        out.append(c)
    return out


def _numeric(frame, c) -> bool:
    return frame[c].dtype.kind in "fi" and frame[c].dtype != bool


def plot_grid(directory: Path, frame, varied: Sequence[str]) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    metrics = _metrics(frame, varied)
    ok = frame[frame["status"] == "ok"]
    files = []
    for p in varied:
        if not metrics:
            break
        others = [q for q in varied if q != p]
        ncol = min(3, len(metrics))
        nrow = math.ceil(len(metrics) / ncol)
        fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 3.2 * nrow), squeeze=False)
        groups = list(ok.groupby(others)) if others else [((), ok)]
        for ax, m in zip(axes.flat, metrics):
            for key, g in groups[:12]:
                g = g.sort_values(p)
                lab = ", ".join(
                    f"{q}={v:.4g}" if isinstance(v, float) else f"{q}={v}"
                    for q, v in zip(others, key if isinstance(key, tuple) else (key,))
                )
                ax.plot(g[p].astype(str) if not _numeric(ok, p) else g[p], g[m], "o-", ms=3, label=lab or None)
            ax.set(xlabel=p, ylabel=m)
            ax.grid(alpha=0.3)
        for ax in list(axes.flat)[len(metrics) :]:
            ax.axis("off")
        if others and len(groups) <= 12:
            axes.flat[0].legend(fontsize=6)
        fig.suptitle(f"metrics against {p}" + (f" (one line per {', '.join(others)})" if others else ""))
        fig.tight_layout()
        fname = f"vs_{p.replace('.', '_')}.png"
        fig.savefig(directory / fname, dpi=100)
        plt.close(fig)
        files.append(fname)
    return files


def plot_monte_carlo(directory: Path, frame, varied: Sequence[str], perturbed: Sequence[str]) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    metrics = _metrics(frame, list(varied) + list(perturbed))
    ok = frame[frame["status"] == "ok"]
    files = []
    groups = list(ok.groupby(list(varied))) if varied else [((), ok)]
    label = lambda key: ", ".join(f"{q}={v}" for q, v in zip(varied, key if isinstance(key, tuple) else (key,)))
    if metrics:
        ncol = min(3, len(metrics))
        nrow = math.ceil(len(metrics) / ncol)
        fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 3.2 * nrow), squeeze=False)
        for ax, m in zip(axes.flat, metrics):
            lo, hi = ok[m].min(), ok[m].max()
            bins = np.linspace(lo, hi, 31)
            for key, g in groups[:6]:
                ax.hist(g[m], bins=bins, alpha=0.55, label=label(key) or None)
            ax.set(xlabel=m, ylabel="cases")
            ax.grid(alpha=0.3)
        for ax in list(axes.flat)[len(metrics) :]:
            ax.axis("off")
        if varied:
            axes.flat[0].legend(fontsize=7)
        fig.suptitle("Monte Carlo: distribution of each metric")
        fig.tight_layout()
        fig.savefig(directory / "histograms.png", dpi=100)
        plt.close(fig)
        files.append("histograms.png")
    ctl = "input.controller"
    if ctl in varied and {"imc", "rlc"} <= set(ok[ctl]) and metrics:
        others = [q for q in varied if q != ctl]
        keys = others + ["sample"]
        imc = ok[ok[ctl] == "imc"].set_index(keys)
        rlc = ok[ok[ctl] == "rlc"].set_index(keys)
        common = imc.index.intersection(rlc.index)
        cm = [m for m in metrics if m in imc.columns]
        ncol = min(3, len(cm))
        nrow = math.ceil(len(cm) / ncol)
        fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 3.6 * nrow), squeeze=False)
        for ax, m in zip(axes.flat, cm):
            x, y = rlc.loc[common, m], imc.loc[common, m]
            ax.scatter(x, y, s=6, alpha=0.6)
            lim = [min(x.min(), y.min()), max(x.max(), y.max())]
            ax.plot(lim, lim, "k--", lw=0.8, label="equal")
            ax.set(xlabel=f"RLC {m}", ylabel=f"IMC {m}")
            ax.grid(alpha=0.3)
        for ax in list(axes.flat)[len(cm) :]:
            ax.axis("off")
        fig.suptitle("IMC against RLC on the same sampled arms (below the dashed line: IMC smaller)")
        fig.tight_layout()
        fig.savefig(directory / "imc_vs_rlc.png", dpi=100)
        plt.close(fig)
        files.append("imc_vs_rlc.png")
    for p in perturbed:
        if not metrics:
            break
        ncol = min(3, len(metrics))
        nrow = math.ceil(len(metrics) / ncol)
        fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 3.2 * nrow), squeeze=False)
        for ax, m in zip(axes.flat, metrics):
            for key, g in groups[:6]:
                ax.scatter(g[p], g[m], s=5, alpha=0.6, label=label(key) or None)
            ax.set(xlabel=p, ylabel=m)
            ax.grid(alpha=0.3)
        for ax in list(axes.flat)[len(metrics) :]:
            ax.axis("off")
        if varied:
            axes.flat[0].legend(fontsize=7)
        fig.suptitle(f"metrics against the sampled {p}")
        fig.tight_layout()
        fname = f"vs_{p.replace('.', '_')}.png"
        fig.savefig(directory / fname, dpi=100)
        plt.close(fig)
        files.append(fname)
    return files


def write_sweep(out, res: SweepResult) -> Path:
    """``out/`` with results.csv, results.parquet, summary.json and the plots, written the way every
    command writes its ``--out`` (``outdir.atomic_output``: a temporary sibling renamed into place)."""
    from .outdir import atomic_output

    with atomic_output(out) as tmp:
        frame, meta = res.frame, dict(res.meta)
        frame.to_csv(tmp / "results.csv", index=False)
        frame.to_parquet(tmp / "results.parquet", index=False)
        varied = list(meta["vary"])
        perturbed = list(meta["perturb"])
        if meta["kind"] == "grid":
            plots = plot_grid(tmp, frame, varied)
        else:
            plots = plot_monte_carlo(tmp, frame, varied, perturbed)
        meta["plots"] = plots
        (tmp / "summary.json").write_text(json.dumps(meta, indent=2, default=str) + "\n")
    return Path(out)


# -------------------------------------------------------------------------------------------- CLI


def cli_sweep(args) -> int:
    """``flexlink sweep`` (see ``flexlink.runtime.cli``)."""
    if args.workers is not None and args.workers < 1:
        raise ScenarioError(f"--workers: must be >= 1, got {args.workers}")
    if args.workers is not None:
        check_size("--workers", "sweep_workers", args.workers)
    if args.seed < 0:
        raise ScenarioError(f"--seed: must be a whole number >= 0, got {args.seed}")
    if args.workers is not None and args.scheduler:
        raise ScenarioError("--workers: the size of an existing cluster (--scheduler) is the cluster's own")
    try:
        res = run_sweep(
            args.scenario,
            args.vary or (),
            args.perturb or (),
            args.samples,
            args.seed,
            scheduler=args.scheduler,
            workers=args.workers,
            backend=args.backend,
            chunk_size=args.chunk_size,
            progress=True,
        )
    except KeyboardInterrupt:
        print("flexlink: sweep interrupted; the pending cases were cancelled and the cluster closed", file=sys.stderr)
        return 130
    write_sweep(args.out, res)
    print(json.dumps({k: res.meta[k] for k in ("cases", "failed", "wall_time_s", "scheduler", "workers")}, indent=2))
    return 0
