"""Fuzzing every command and every scenario section with mutated scenario files (seeded generator).

Each case takes one of a few small valid scenarios, applies one to three mutations (a value replaced
by an extreme or ill-typed one, a key deleted or added, a formula replaced by an injection probe,
the raw text truncated / re-encoded / nested deeply / given a huge integer) and runs a command on it.
What must hold, for every case:

* no traceback and no "internal error" line (every failure is one ``flexlink:`` line);
* exit 0, 1 (a run that failed) or 2 (bad input) only, and never 0 for a mutation that makes the file
  invalid by construction (unknown key, NaN/inf, wrong type, a non-positive length, broken TOML ...);
* no case outlives its timeout (a hang);
* no injection probe ever runs (each would create a marker file).

CI runs a bounded sample; ``FLEXLINK_FUZZ_CASES=1000`` (or more) runs that many cases of each kind
locally and prints the counts.
"""
from __future__ import annotations

import contextlib
import io
import json
import math
import os
import random
import re
import signal
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import ROOT

CASES = int(os.environ.get("FLEXLINK_FUZZ_CASES", "0") or 0)
N_PARSER = CASES or 200
N_CLI = CASES or 40
N_SUBPROCESS = (CASES // 10) if CASES else 4  # each ~6 s (a fresh interpreter); the in-process run covers more
N_HYPOTHESIS = CASES or 15  # examples of the argument fuzz (hypothesis, derandomized)
CASE_TIMEOUT = 60  # seconds; a valid mutated run is small (t_final <= 0.05 s of a 1-2 link arm)

OPEN_SINGLE = """
name = "fuzz_single"
[arm]
gravity = 9.81
hub_inertia = 1e-3
[[arm.link]]
length = 0.5
mass_per_length = 0.2
EI = 2.0
modes = 2
tip_mass = 0.1
tip_inertia = 1e-4
damping_ratio = 0.01
[input]
type = "bang_bang"
amplitude = [0.2]
switch = [0.01]
stop = [0.02]
[simulation]
t_final = 0.05
integrator = "rk4"
dt = 1e-3
output_dt = 1e-2
"""

OPEN_DOUBLE = """
[arm]
hub_inertia = 1.2e-4
[[arm.link]]
length = 0.5
mass_per_length = 0.2
EI = 1.0
modes = 1
tip_mass = 1.0
[[arm.link]]
length = 0.5
mass_per_length = 0.2
EI = 1.0
modes = 1
tip_mass = 0.1
[input]
type = "rigid_inverse_dynamics"
path = "quintic"
final = [0.5, 0.3]
duration = 0.04
[simulation]
t_final = 0.05
dt = 1e-3
initial_q = [0.0, 0.1, 0.0, 0.0]
"""

USER_SHAPES = """
[arm]
model = "linear"
[[arm.link]]
length = 0.8
mass_per_length = 1.0
EI = 5.0
modes = 2
mode_family = "user"
shapes = ["(x/L)**2", "(x/L)**3 - 0.5*(x/L)**2"]
[input]
type = "table"
t = [0.0, 0.02, 0.05]
tau = [[0.0], [0.1], [0.0]]
[simulation]
t_final = 0.05
integrator = "adaptive"
rtol = 1e-6
atol = 1e-9
"""

OPTIMIZE = """
name = "fuzz_optimize"
[arm]
hub_inertia = 1e-3
[[arm.link]]
length = 0.5
mass_per_length = 0.5
EI = 5.0
modes = 1
tip_mass = 0.2
[optimize]
objective = "effort"
final = [0.3]
duration = 0.3
intervals = 2
substeps = 8  # h |s| = 2.4 for its 128 rad/s mode (within RK4_MARGIN)
torque_limit = [5.0]
max_iter = 3
compile = "none"
coast_time = 0.05
"""

IMC = (ROOT / "scenarios" / "ch5.toml").read_text()
REDEFINITION = (ROOT / "scenarios" / "ch3_ex2.toml").read_text()
BASES = {"open_single": OPEN_SINGLE, "open_double": OPEN_DOUBLE, "user_shapes": USER_SHAPES,
         "imc": IMC, "redefinition": REDEFINITION, "optimize": OPTIMIZE}
# open-loop bases are cheap enough to simulate; the controller bases are validated by every command
SIMULATE_BASES = ("open_single", "open_double", "user_shapes")

PROBES = [
    "__import__('os').system('touch {m}')",
    "__import__('os').system('touch {m}')*0 + x**2",
    "open('{m}', 'w').write('x')",
    "exec(\"open('{m}','w')\")",
    "eval(\"__import__('pathlib').Path('{m}').touch()\")",
    "x.__class__.__mro__[-1].__subclasses__()",
    "(lambda: __import__('os').system('touch {m}'))()",
    "Symbol('x').__class__",
    "x**2 if __import__('os').system('touch {m}') else x**2",
    "getattr(__builtins__, 'open')('{m}', 'w')",
    "[c for c in ().__class__.__base__.__subclasses__()]",
    "Function('f')(x)",
]

EXTREME = [0, -1, -1e-300, 1e-300, 1e-9, 1e9, 1e308, -1e308, math.nan, math.inf, -math.inf, 5000, 2**62,
           0.5, 3, 1e-5, 50]
WRONG_TYPES = ["rk4", "", "x**2", True, [], [1.0, 2.0, 3.0, 4.0, 5.0], {"a": 1}, ["rk4"]]


# ------------------------------------------------------------------------------------- TOML text
def _toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # JSON string escapes are valid TOML basic-string escapes
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{json.dumps(k)} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(type(v))


def _is_table_array(v):
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def to_toml(d: dict, prefix: str = "") -> str:
    """A TOML text of ``d``: scalars first, then sub-tables ``[a.b]`` and arrays of tables ``[[a.b]]``."""
    out = [f"{json.dumps(k)} = {_toml_value(v)}" for k, v in d.items()
           if not isinstance(v, dict) and not _is_table_array(v)]
    for k, v in d.items():
        name = f"{prefix}.{json.dumps(k)}" if prefix else json.dumps(k)
        if isinstance(v, dict):
            out.append(f"[{name}]")
            out.append(to_toml(v, name))
        elif _is_table_array(v):
            for item in v:
                out.append(f"[[{name}]]")
                out.append(to_toml(item, name))
    return "\n".join(out) + "\n"


# ------------------------------------------------------------------------------------- mutations
def _leaves(d, path=()):
    """Every (path, value) of a parsed scenario, tables and list items included."""
    if isinstance(d, dict):
        for k, v in d.items():
            yield path + (k,), v
            yield from _leaves(v, path + (k,))
    elif isinstance(d, list):
        for i, v in enumerate(d):
            yield path + (i,), v
            yield from _leaves(v, path + (i,))


def _get_parent(d, path):
    for k in path[:-1]:
        d = d[k]
    return d


UNCHECKED = {"description", "reference"}  # free text, never read by the program


def mutate(rng: random.Random, raw: dict, marker: str):
    """Mutate ``raw`` in place; returns (description, invalid-by-construction, the key path it changed)."""
    leaves = [(p, v) for p, v in _leaves(raw) if p[0] not in UNCHECKED]
    path, value = rng.choice(leaves)
    parent = _get_parent(raw, path)
    kind = rng.random()
    is_num = isinstance(value, (int, float)) and not isinstance(value, bool)
    if kind < 0.1 and isinstance(parent, dict):
        del parent[path[-1]]
        return f"delete {path}", False, path
    if kind < 0.2 and isinstance(parent, dict):
        key = "bogus_key_" + str(rng.randrange(100))
        parent[key] = 1.0
        return f"unknown key beside {path}", True, path[:-1] + (key,)
    if kind < 0.3 and isinstance(value, dict):
        value["bogus_key"] = "x"
        return f"unknown key in {path}", True, path + ("bogus_key",)
    if kind < 0.45 and isinstance(value, str):
        parent[path[-1]] = rng.choice(PROBES).format(m=marker)
        return f"probe at {path}", path[-1] not in ("name",) and path[0] != "name", path
    if is_num and rng.random() < 0.45:  # a plausible change: the run should go through or fail cleanly
        new = type(value)(value * rng.choice([0.5, 0.9, 1.1, 2.0, 10.0])) if value else rng.choice([0.1, 1])
        parent[path[-1]] = new
        return f"{path} = {new!r} (scaled)", False, path
    if is_num:
        new = rng.choice(EXTREME + WRONG_TYPES)
        parent[path[-1]] = new
        bad = (isinstance(new, (str, bool, list, dict))
               or (isinstance(new, float) and not math.isfinite(new)))
        # a list replacing a number: some fields accept a scalar or a list of one per joint
        if isinstance(new, list) and len(new) in (0, 5):
            bad = bad and path[-1] not in ("shapes",)
        positive = path[-1] in ("length", "mass_per_length", "EI", "dt", "t_final", "rtol", "atol",
                                "output_dt", "duration")
        if positive and not isinstance(new, (str, bool, list, dict)) and new <= 0:
            bad = True
        return f"{path} = {new!r}", bad, path
    if isinstance(value, str):
        new = rng.choice(EXTREME + WRONG_TYPES + ["x**2", "1/x", "sqrt(x)", "log(x)", "x**2+1",
                                                 "((((x))))" * 60, "9**9**9", "x**(10**10)"])
        parent[path[-1]] = new
        bad = not isinstance(new, str) and path[-1] not in ("name",)
        return f"{path} = {new!r}", bad, path
    if isinstance(value, list):
        if value and rng.random() < 0.5:
            value.append(value[-1])
            return f"longer list {path}", False, path
        parent[path[-1]] = rng.choice([[], [math.nan], "not a list", [[1.0]] * 3])
        return f"{path} replaced", False, path
    parent[path[-1]] = rng.choice(EXTREME + WRONG_TYPES)
    return f"{path} replaced by a scalar", isinstance(value, dict), path


def raw_text_case(rng: random.Random, text: str):
    """A mutation of the raw bytes; returns (bytes, description, invalid)."""
    k = rng.randrange(6)
    if k == 0:
        return text.encode("utf-16"), "utf-16 text", True
    if k == 1:
        b = bytearray(text.encode())
        for _ in range(rng.randrange(1, 4)):
            b[rng.randrange(len(b))] = rng.randrange(128, 256)
        return bytes(b), "non-UTF-8 bytes", True
    if k == 2:
        return text.encode()[: rng.randrange(len(text))], "truncated", False
    if k == 3:
        depth = rng.choice([100, 1000, 5000])
        return (text + f"\n[extra]\nx = {'[' * depth}{']' * depth}\n").encode(), f"nesting {depth}", True
    if k == 4:
        if rng.random() < 0.5 and "modes = " in text:
            return re.sub(r"modes = \d+", "modes = " + "9" * rng.choice([20, 400]), text, count=1).encode(), \
                "huge integer modes", True
        return text.replace("[simulation]", "[simulation]\nt_final = " + "9" * 400, 1).encode(), \
            "huge integer", True
    return (text + "\n" + text).encode(), "duplicated tables", True


def make_case(seed: int, marker: str):
    """(base name, file bytes, description, invalid-by-construction) of case ``seed``."""
    rng = random.Random(seed)
    base = rng.choice(list(BASES))
    text = BASES[base]
    if rng.random() < 0.15:
        data, desc, bad = raw_text_case(rng, text)
        return base, data, desc, bad
    raw = tomllib.loads(text)
    descs, bad = [], []  # bad: the key paths whose change makes the file invalid
    if rng.random() < 0.1:  # a user-family link whose shape is a probe
        raw["arm"]["link"][0].update(mode_family="user", modes=1, shapes=[rng.choice(PROBES).format(m=marker)])
        descs.append("user-shape probe")
        bad.append(("arm", "link", 0, "shapes"))
    for _ in range(rng.choice([1, 1, 2, 3])):
        d, b, touched = mutate(rng, raw, marker)
        descs.append(d)
        # a later change of the same key or of a table holding it undoes an earlier invalid change
        bad = [p for p in bad if p[:len(touched)] != touched and touched[:len(p)] != p]
        if b:
            bad.append(touched)
    try:
        return base, to_toml(raw).encode(), "; ".join(descs), bool(bad)
    except TypeError:
        return base, text.encode(), "unserializable mutation (base file)", False


# ------------------------------------------------------------------------------------- running
class _Timeout(Exception):
    pass


@contextlib.contextmanager
def _deadline(seconds):
    def fire(*_):
        raise _Timeout()
    old = signal.signal(signal.SIGALRM, fire)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


COMMANDS = ("simulate", "frequencies", "zeros", "design", "verify-fe", "optimize", "sweep")


def _numeric_paths(raw, prefix=""):
    """Dotted sweep paths (1-based list indices) of the numbers in a scenario dict."""
    out = []
    items = raw.items() if isinstance(raw, dict) else enumerate(raw, 1) if isinstance(raw, list) else ()
    for k, v in items:
        path = f"{prefix}{k}"
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            out.append((path, v))
        elif isinstance(v, (dict, list)):
            out += _numeric_paths(v, path + ".")
    return out


def _vary_args(rng, base):
    """``--vary`` / ``--perturb`` arguments of a sweep of ``base``: mostly plausible, some broken."""
    raw = tomllib.loads(BASES[base])
    paths = [(p, v) for p, v in _numeric_paths(raw) if p.split(".")[0] in ("arm", "input")] or [("arm.link.1.EI", 1.0)]
    path, v = rng.choice(paths)
    k = rng.random()
    if k < 0.5:
        return ["--vary", f"{path}={v * 0.9!r},{v * 1.1!r}" if v else f"{path}=0,1"]
    if k < 0.7:
        return ["--samples", str(rng.choice([1, 2])), "--perturb", f"{path}=normal:0.05"]
    return ["--vary", rng.choice([f"{path}=1:2:99999999999", f"{path}", "=1,2", f"{path}=1:2:0", f"{path}=a:b:3",
                                  f"{path}=1,,2", "arm.link.9.EI=1,2", f"{path}=[1,2", f"{path}=1:2:2:2"])]


def _commands(base, rng, path, out, scheduler=None):
    """One command line for a case: every command of the CLI, with the arguments a user would give.

    The expensive runs are reserved for the bases they are cheap on: ``simulate``, ``sweep`` and a
    real ``verify-fe`` for the open-loop bases (t_final 0.05 s), ``optimize`` for the tiny plan
    (2 intervals, 3 iterations); on the other bases these commands still run and must refuse cleanly
    (no [optimize] table, a closed-loop scenario...)."""
    p = str(path)
    cmds = [["frequencies", p], ["frequencies", p, "--json"], ["zeros", p, "--json"], ["design", p],
            ["design", p, "--json"], ["optimize", p, "--out", str(out), "--quiet"],
            ["verify-fe", p, "--out", "", "--elements", "2"]]  # refused up front (empty --out)
    if base in SIMULATE_BASES:
        cmds += [["simulate", p, "--out", str(out), "--backend", rng.choice(["c", "auto", "numeric"])]] * 3
        cmds += [["verify-fe", p, "--out", str(out), "--elements", "2"]]
        if scheduler:
            cmds += [["sweep", p, *_vary_args(rng, base), "--scheduler", scheduler, "--out", str(out)]] * 2
    elif base == "optimize":
        cmds += [["optimize", p, "--out", str(out), "--quiet"]] * 3
    return rng.choice(cmds)


# (command or None for every command, extra arguments, invalid by construction)
ARG_MUTATIONS = [
    (None, ["--no-such-flag"], True), (None, ["--allow-large"], False), (None, ["extra_positional"], True),
    ("simulate", ["--backend", "fortran"], True), ("simulate", ["--backend", "numeric"], False),
    ("verify-fe", ["--elements", "0"], True), ("verify-fe", ["--elements", "-3"], True),
    ("verify-fe", ["--elements", "1000000"], True), ("verify-fe", ["--elements", "two"], True),
    ("sweep", ["--samples", "0"], True), ("sweep", ["--samples", "-1"], True), ("sweep", ["--samples", "x"], True),
    ("sweep", ["--samples", "99999999999999"], True), ("sweep", ["--seed", "-1"], True),
    ("sweep", ["--chunk-size", "0"], True), ("sweep", ["--workers", "0"], True),
    ("sweep", ["--workers", "1000000"], True), ("sweep", ["--perturb", "arm.link.1.EI=cauchy:1"], True),
    ("sweep", ["--perturb", "arm.link.1.EI=normal:-1"], True), ("sweep", ["--vary", "arm.link.1.EI=1:2:99999999999"], True),
    ("sweep", ["--seed", "12345678901234567890"], False), ("optimize", ["--quiet"], False),
    ("frequencies", ["--json"], False), ("design", ["--json"], False), ("zeros", ["--json"], False),
]
OUT_MUTATIONS = ["", "/proc/flexlink-fuzz-out", "{file}/sub", "{file}", "{long}"]


def mutate_args(rng, argv, tmp_path):
    """Append or change command-line arguments; returns (argv, description, invalid-by-construction)."""
    argv = list(argv)
    k = rng.random()
    if k < 0.55:
        fitting = [m for m in ARG_MUTATIONS if m[0] in (None, argv[0])]
        _, extra, bad = rng.choice(fitting)
        return argv + extra, " ".join(extra), bad
    if k < 0.8 and "--out" in argv:
        i = argv.index("--out") + 1
        f = tmp_path / "a_file"
        f.write_text("x")
        argv[i] = rng.choice(OUT_MUTATIONS).format(file=f, long=tmp_path / ("n" * 300))
        return argv, f"--out {argv[i][:40]!r}", True
    if k < 0.9:
        argv[1] = str(tmp_path / "no_such_file.toml")
        return argv, "missing scenario", True
    argv[1] = str(tmp_path)
    return argv, "scenario is a directory", True


class Stats:
    def __init__(self):
        self.counts = {"cases": 0, "exit0": 0, "exit1": 0, "exit2": 0, "tracebacks": 0, "hangs": 0,
                       "exit0_on_invalid": 0, "probes_executed": 0, "other_exit": 0}
        self.failures = []
        self.failed_runs = []  # exit 1: runs that failed cleanly (shown with the local counts)

    def record(self, desc, code, err, invalid, marker: Path, hung=False):
        c = self.counts
        c["cases"] += 1
        if hung:
            c["hangs"] += 1
            self.failures.append(("hang", desc))
            return
        c[f"exit{code}" if code in (0, 1, 2) else "other_exit"] += 1
        if code == 1:
            self.failed_runs.append((desc, err.strip().splitlines()[-1:] if err.strip() else ""))
        if "Traceback" in err or "internal error" in err:
            c["tracebacks"] += 1
            self.failures.append(("traceback", desc, err[-800:]))
        if code == 0 and invalid:
            c["exit0_on_invalid"] += 1
            self.failures.append(("exit 0 on invalid input", desc))
        if code not in (0, 1, 2):
            self.failures.append((f"exit {code}", desc, err[-400:]))
        if code != 0 and code in (1, 2) and len([ln for ln in err.strip().splitlines()
                                                 if ln.startswith("flexlink: ") and "warning" not in ln]) < 1:
            self.failures.append(("no one-line message", desc, err[-400:]))
        if marker.exists():
            c["probes_executed"] += 1
            self.failures.append(("probe executed", desc))
            marker.unlink()

    def check(self, label):
        if CASES:
            print(f"\nfuzz {label}: {json.dumps(self.counts)}")
            for desc, line in self.failed_runs[:20]:
                print(f"  exit 1: {desc}: {line}")
            report = os.environ.get("FLEXLINK_FUZZ_REPORT")
            if report:
                with open(report, "a") as fh:
                    fh.write(json.dumps({"suite": label, **self.counts}) + "\n")
        assert not self.failures, "\n".join(map(str, self.failures[:40]))


@pytest.mark.slow
def test_parser_fuzz(tmp_path):
    """The scenario parser and whole-file validation (what every command runs first)."""
    from flexlink.runtime.scenario.guards import load_checked
    from flexlink.runtime.scenario.parse import ScenarioError

    marker = tmp_path / "PROBE_RAN"
    stats = Stats()
    for seed in range(N_PARSER):
        base, data, desc, invalid = make_case(seed, str(marker))
        f = tmp_path / "case.toml"
        f.write_bytes(data)
        err, code = "", 0
        try:
            with _deadline(CASE_TIMEOUT), contextlib.redirect_stderr(io.StringIO()):
                load_checked(f)
        except ScenarioError as exc:
            code, err = 2, f"flexlink: {exc}"
            assert "\n" not in str(exc), desc
        except _Timeout:
            stats.record(desc, None, "", invalid, marker, hung=True)
            continue
        except Exception as exc:  # anything else escaping the parser is a defect
            import traceback
            code, err = 1, "Traceback\n" + "".join(traceback.format_exception(exc))
        stats.record(f"[{seed} {base}] {desc}", code, err, invalid, marker)
    stats.check("parser")


class _Scheduler:
    """One local Dask cluster (one worker process) for every sweep case of the fuzz, started on first use."""

    def __init__(self):
        self.cluster = None

    def address(self):
        if self.cluster is None:
            from distributed import Client

            from flexlink.runtime.studies.execute import local_cluster
            self.cluster = local_cluster(1)
            with Client(self.cluster) as c:  # the worker's imports once, outside any case's time limit
                c.run(lambda: __import__("flexlink.runtime.scenario.run"))
        return self.cluster.scheduler_address

    def close(self):
        if self.cluster is not None:
            self.cluster.close()
            self.cluster = None


@pytest.fixture(scope="module")
def scheduler():
    pytest.importorskip("distributed")
    s = _Scheduler()
    yield s
    s.close()


def _run_in_process(argv):
    from flexlink.runtime.app.cli import main
    out, err = io.StringIO(), io.StringIO()
    with _deadline(CASE_TIMEOUT), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse
            code = exc.code
    if "internal error: _Timeout" in err.getvalue():  # the alarm, caught and mapped by run_guarded: a hang
        raise _Timeout()
    return code, err.getvalue()


def _fuzz_case(tmp_path, seed, scheduler, stats, marker, arg_rate=0.3):
    """Case ``seed``: a mutated file, a command of the CLI, sometimes mutated arguments; recorded."""
    base, data, desc, invalid = make_case(seed, str(marker))
    f = tmp_path / "case.toml"
    f.write_bytes(data)
    rng = random.Random(seed)
    argv = _commands(base, rng, f, tmp_path / f"out{seed % 3}", scheduler.address() if rng.random() < 0.5 else None)
    if rng.random() < arg_rate:
        argv, adesc, abad = mutate_args(rng, argv, tmp_path)
        desc, invalid = f"{desc}; args {adesc}", invalid or abad
    label = f"[{seed} {base}] {' '.join(a if len(a) < 60 else a[:20] + '...' for a in argv[:1] + argv[2:])} {desc}"
    try:
        code, err = _run_in_process(argv)
    except _Timeout:
        stats.record(label, None, "", invalid, marker, hung=True)
        return argv[0]
    stats.record(label, code, err, invalid, marker)
    return argv[0]


@pytest.mark.slow
def test_cli_fuzz_in_process(tmp_path, scheduler):
    """Every command through ``flexlink.runtime.app.cli.main``, in this process (per-case alarm as the hang
    check); the CI sample reaches every command (asserted)."""
    marker = tmp_path / "PROBE_RAN"
    stats = Stats()
    seen = set()
    for seed in range(10_000, 10_000 + N_CLI):
        seen.add(_fuzz_case(tmp_path, seed, scheduler, stats, marker))
    stats.check("cli-in-process")
    assert seen == set(COMMANDS), f"the sample missed {sorted(set(COMMANDS) - seen)}"


@pytest.mark.slow
@settings(max_examples=N_HYPOTHESIS, derandomize=True, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(seed=st.integers(min_value=0, max_value=10**9), mutation=st.sampled_from(ARG_MUTATIONS),
       command=st.sampled_from(COMMANDS), base=st.sampled_from(sorted(BASES)))
def test_cli_argument_fuzz(tmp_path_factory, scheduler, seed, mutation, command, base):
    """Arguments of every command (hypothesis, derandomized: the same examples in every run): a valid
    or mutated base file, an argument change; exit 0/1/2 with one ``flexlink:`` line, 0 never on an
    argument that is invalid by construction."""
    tmp_path = tmp_path_factory.mktemp("args")
    marker = tmp_path / "PROBE_RAN"
    stats = Stats()
    rng = random.Random(seed)
    f = tmp_path / "case.toml"
    # the costly runs only on the bases they are cheap on (as in _commands): simulate, sweep and a real
    # verify-fe on the open-loop bases, optimize's plan on the tiny one
    if command in ("simulate", "sweep", "verify-fe") and base not in SIMULATE_BASES:
        base = SIMULATE_BASES[seed % len(SIMULATE_BASES)]
    if rng.random() < 0.5:
        f.write_text(BASES[base])
        invalid = False
        desc = "base file"
    else:  # a mutated file of a base that suits the command (the first of the seeds after this one)
        costly = command in ("simulate", "sweep", "verify-fe")
        for k in range(100):
            b, data, desc, invalid = make_case(seed + 1_000_003 * k, str(marker))
            if not costly or b in SIMULATE_BASES:
                break
        base = b
        f.write_bytes(data)
    cmd, extra, bad = mutation
    argv = [c for c in [_commands(base, random.Random(seed + k), f, tmp_path / "o",
                                  scheduler.address() if command == "sweep" else None) for k in range(40)]
            if c[0] == command][:1]
    if not argv:  # the command is reserved for other bases (simulate on a controller...): its plain form
        argv = [[command, str(f)] + (["--out", str(tmp_path / "o")] if command in ("simulate", "optimize", "sweep",
                                                                                  "verify-fe") else [])
                + (["--vary", "arm.link.1.EI=1,2", "--scheduler", scheduler.address()] if command == "sweep" else [])]
    argv = argv[0]
    if cmd in (None, command):
        argv, invalid, desc = argv + extra, invalid or bad, f"{desc}; args {' '.join(extra)}"
    else:
        argv, adesc, abad = mutate_args(rng, argv, tmp_path)
        desc, invalid = f"{desc}; args {adesc}", invalid or abad
    try:
        code, err = _run_in_process(argv)
    except _Timeout:
        stats.record(f"{argv} {desc}", None, "", invalid, marker, hung=True)
    else:
        stats.record(f"[{seed} {base}] {argv[0]} {' '.join(argv[2:])[:200]} {desc}", code, err, invalid, marker)
    stats.check("cli-arguments")


@pytest.mark.slow
def test_cli_fuzz_subprocess(tmp_path):
    """A sample through the real entry point (``python -m flexlink``), each with a timeout."""
    marker = tmp_path / "PROBE_RAN"
    stats = Stats()
    for seed in range(20_000, 20_000 + N_SUBPROCESS):
        base, data, desc, invalid = make_case(seed, str(marker))
        f = tmp_path / "case.toml"
        f.write_bytes(data)
        rng = random.Random(seed)
        argv = _commands(base, rng, f, tmp_path / "out")
        if rng.random() < 0.3:
            argv, adesc, abad = mutate_args(rng, argv, tmp_path)
            desc, invalid = f"{desc}; args {adesc}", invalid or abad
        try:
            p = subprocess.run([sys.executable, "-m", "flexlink", *argv], capture_output=True, text=True,
                               cwd=ROOT, timeout=CASE_TIMEOUT + 30)
        except subprocess.TimeoutExpired:
            stats.record(desc, None, "", invalid, marker, hung=True)
            continue
        stats.record(f"[{seed} {base}] {argv[0]} {desc}", p.returncode, p.stderr, invalid, marker)
    stats.check("cli-subprocess")


@pytest.mark.parametrize("text", [
    "[model]\nmodes = [1, 2]\nlinks = 'x'\n", "\xff\xfe", "modes = " + "[" * 3000 + "]" * 3000, "",
    "[model]\nlinks = 99999999999999999999999\n"])
def test_generate_refuses_bad_model_files(tmp_path, text):
    """``generate`` on broken model files: one line, exit 2, nothing written (``--check`` writes nothing)."""
    f = tmp_path / "bad_model.toml"
    f.write_bytes(text.encode("utf-8", "surrogateescape") if text != "\xff\xfe" else b"\xff\xfe")
    p = subprocess.run([sys.executable, "-m", "flexlink", "generate", str(f), "--check"], capture_output=True,
                       text=True, cwd=ROOT, timeout=120)
    assert p.returncode == 2, p.stderr
    assert "Traceback" not in p.stderr and p.stderr.startswith("flexlink"), p.stderr
