"""Fault injection: formulas that must not run, limits, --out, atomic outputs, Ctrl-C, a cache that heals.

Each test provokes one fault of issue "safe on any input" and checks the one-line message, the exit
code and what is left on disk.
"""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import ROOT

PY = sys.executable

SMALL = """
name = "small"
[arm]
[[arm.link]]
length = 0.5
mass_per_length = 0.2
EI = 2.0
modes = 1
tip_mass = 0.1
[input]
type = "bang_bang"
amplitude = [0.2]
switch = [0.01]
stop = [0.02]
[simulation]
t_final = {t_final}
dt = 1e-3
output_dt = {output_dt}
"""


def cli(*args, env=None, timeout=300, cwd=ROOT):
    e = dict(os.environ, **(env or {}))
    return subprocess.run([PY, "-m", "flexlink", *map(str, args)], capture_output=True, text=True, cwd=cwd,
                          env=e, timeout=timeout)


def one_line(p):
    lines = [ln for ln in p.stderr.strip().splitlines() if not ln.startswith("flexlink: compiling")]
    assert len(lines) == 1 and lines[0].startswith("flexlink: "), p.stderr
    assert "Traceback" not in p.stderr
    return lines[0]


def scenario(tmp_path, text, name="s.toml"):
    f = tmp_path / name
    f.write_text(text)
    return f


# ------------------------------------------------------------------------------- code execution
PROBE_SHAPES = [
    "__import__('os').system('touch {m}')*0 + x**2",
    "x**2 + 0*__import__('pathlib').Path('{m}').touch()",
    "open('{m}', 'w') and x**2",
    "(lambda: __import__('os').system('touch {m}'))()",
    "x.__class__.__mro__[-1].__subclasses__()",
    "exec(\"open('{m}','w')\")",
    "Symbol('x')**2",
    "x**2 if 1 else 0",
]


@pytest.mark.parametrize("probe", PROBE_SHAPES)
def test_user_shape_injection_never_runs(tmp_path, probe):
    from flexlink.runtime.app.cli import main
    marker = tmp_path / "RAN"
    text = SMALL.format(t_final=0.02, output_dt=0.01).replace(
        "modes = 1", f'modes = 1\nmode_family = "user"\nshapes = [{json.dumps(probe.format(m=marker))}]')
    code = main(["frequencies", str(scenario(tmp_path, text))])
    assert code == 2
    assert not marker.exists()


@pytest.mark.parametrize("shape, says", [
    ("1/x", "not finite at x = 0"), ("sqrt(x)", "phi' is not finite"), ("x**2 + 1", "not clamped"),
    ("sin(x)", "not clamped"), ("x**2 + y", "unknown name 'y'"), ("x**x", "exponent must be a constant"),
    ("9**9**9", "exponent"), ("x**2 / 0", "singular"), ("0*x", "identically zero"),
    ("(" * 400 + "x" + ")" * 400, "characters"), ("1e400 * x**2", "not finite"), ("", "empty")])
def test_bad_shapes_name_the_field(tmp_path, shape, says):
    text = SMALL.format(t_final=0.02, output_dt=0.01).replace(
        "modes = 1", f'modes = 1\nmode_family = "user"\nshapes = [{json.dumps(shape)}]')
    from flexlink.runtime.scenario.parse import ScenarioError, load_scenario
    with pytest.raises(ScenarioError, match=r"^arm\.link\[1\]\.shapes\[1\]: ") as exc:
        load_scenario(scenario(tmp_path, text))
    assert says in str(exc.value)


def test_whitelisted_shapes_match_the_usual_ones():
    """The whitelist parser gives the same shape functions sympify gave (for trusted text)."""
    import numpy as np
    import sympy as sp

    from flexlink.runtime.model.modes import user_modes
    texts = ["(x/L)**2", "x**2*(3*L - x)", "1 - cos(pi*x/(2*L))", "sinh(x)**2 * exp(-x)"]
    m = user_modes(0.7, texts)
    xv = np.linspace(0, 0.7, 9)
    x, L = sp.symbols("x L")
    for j, t in enumerate(texts):
        e = sp.sympify(t, locals={"x": x, "L": L}).subs(L, 0.7)  # test only: trusted literal text
        ref = sp.lambdify(x, sp.diff(e, x, 2) / e.subs(x, 0.7), "numpy")(xv)
        assert np.allclose(m(xv, 2)[j], ref, rtol=1e-12, atol=1e-12)


# ------------------------------------------------------------------------------- limits and hangs
@pytest.mark.parametrize("change, field, number", [
    (("t_final = 0.02", "t_final = 1e4"), "simulation.dt", "10,000,000"),
    (("dt = 1e-3", "dt = 1e-9"), "simulation.dt", "20,000,000"),
    (("output_dt = 0.01", "output_dt = 1e-9"), "simulation.output_dt", "20,000,001"),
    (("modes = 1", "modes = 50"), "arm.link[1].modes", "50"),
])
def test_limits_refused_up_front_with_the_number(tmp_path, capsys, change, field, number):
    from flexlink.runtime.app.cli import main
    text = SMALL.format(t_final=0.02, output_dt=0.01).replace(*change)
    code = main(["simulate", str(scenario(tmp_path, text)), "--out", str(tmp_path / "o"), "--backend", "numeric"])
    line = capsys.readouterr().err.strip()
    assert code == 2 and "\n" not in line and line.startswith(f"flexlink: {field}: ") and number in line, line
    assert "--allow-large" in line
    assert not (tmp_path / "o").exists()


def test_allow_large_lifts_a_size_limit(tmp_path):
    from flexlink.runtime.model.limits import LIMITS, set_allow_large
    from flexlink.runtime.scenario.parse import LimitError, load_scenario
    f = scenario(tmp_path, SMALL.format(t_final=0.02, output_dt=0.01).replace("modes = 1", "modes = 9"))
    assert LIMITS["modes_per_link"].value == 8
    with pytest.raises(LimitError):
        load_scenario(f)
    try:
        set_allow_large(True)
        assert load_scenario(f).arm.modes == (9,)
    finally:
        set_allow_large(False)


@pytest.mark.parametrize("link", ["tip_mass = 1e6\ntip_inertia = 1e6", "length = 1e-3\nmass_per_length = 1e-6",
                                  "EI = 1e12\nmass_per_length = 1e-6\nlength = 1e-3"])
def test_extreme_links_finish_quickly_with_a_field(tmp_path, link):
    """Extreme but in-range links: the root search is bounded; either frequencies or a field message."""
    text = SMALL.format(t_final=0.02, output_dt=0.01)
    lines = [ln for ln in text.splitlines() if not any(ln.startswith(k.split(" =")[0] + " =")
                                                        for k in link.splitlines())]
    text = "\n".join(lines).replace("modes = 1", "modes = 3\n" + link)
    p = cli("frequencies", scenario(tmp_path, text), timeout=120)
    assert p.returncode in (0, 2), p.stderr
    if p.returncode:
        assert one_line(p).startswith("flexlink: arm.link[1]")


def test_rk4_step_against_the_fastest_mode_up_front(tmp_path):
    text = SMALL.format(t_final=0.2, output_dt=0.01).replace("EI = 2.0", "EI = 2000.0").replace(
        "modes = 1", "modes = 3")
    p = cli("simulate", scenario(tmp_path, text), "--out", tmp_path / "o", "--backend", "numeric")
    line = one_line(p)
    assert p.returncode == 2 and line.startswith("flexlink: simulation.dt: ") and "adaptive" in line
    assert not (tmp_path / "o").exists()


def test_blowup_message_names_time_coordinates_and_step():
    """A run that blows up (the up-front check bypassed): the C path says what happened."""
    import numpy as np

    from flexlink.runtime.backends.compiled import SimulationError
    from flexlink.runtime.backends.select import select
    from flexlink.runtime.scenario.guards import load_checked
    from flexlink.runtime.sim.simulate import run_open_loop_compiled
    import tempfile
    with tempfile.TemporaryDirectory() as d:
        f = Path(d) / "s.toml"
        f.write_text(SMALL.format(t_final=0.5, output_dt=0.01).replace("EI = 2.0", "EI = 2000.0").replace(
            "modes = 1", "modes = 3"))
        sc = load_checked(f)
    model = select(sc.arm, "auto").compiled
    if model is None:
        pytest.skip("no C compiler")
    s = sc.simulation
    with pytest.raises(SimulationError) as exc:
        run_open_loop_compiled(model, sc.input, s.t_final, None, None, "rk4", 5e-3, s.rtol, s.atol, 0.01, [0.01, 0.02])
    msg = str(exc.value)
    assert "blew up at t = " in msg and "dt = 0.005 s against the fastest mode" in msg, msg
    assert "adaptive" in msg and ("lam_1_" in msg or "non-finite:" in msg), msg
    assert np.isfinite(float(msg.split("t = ")[1].split(" s")[0]))


# ------------------------------------------------------------------------------- one-line errors
@pytest.mark.parametrize("data, says", [
    (b"\xff\xfe[arm]\n", "not UTF-8"),
    (("[arm]\nx = " + "[" * 5000 + "]" * 5000).encode(), "nests"),
    (SMALL.format(t_final=0.02, output_dt=0.01).replace("t_final = 0.02", "t_final = " + "9" * 400).encode(),
     "simulation.t_final"),
    (SMALL.format(t_final=0.02, output_dt=0.01).replace('dt = 1e-3', 'dt = 1e-3\nintegrator = ["rk4"]').encode(),
     "simulation.integrator"),
    (SMALL.format(t_final=0.02, output_dt=0.01).replace('dt = 1e-3', 'dt = 1e-3\nrtol = 1e-300').encode(),
     "simulation.rtol"),
])
def test_bad_files_one_line_exit_2(tmp_path, data, says):
    from flexlink.runtime.app.cli import main
    f = tmp_path / "s.toml"
    f.write_bytes(data)
    import contextlib
    import io
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        assert main(["frequencies", str(f)]) == 2
    assert err.getvalue().count("\n") == 1 and says in err.getvalue(), err.getvalue()


def test_generate_missing_file(tmp_path):
    p = cli("generate", tmp_path / "missing.toml")
    assert p.returncode == 2 and "no such model file" in one_line(p)


def test_frequencies_and_zeros_validate_input(tmp_path):
    base = (ROOT / "scenarios" / "ch3_ex2.toml").read_text()
    bad = base.replace('controller = "output_redefinition"', 'controller = "lqg"')
    for cmd in ("frequencies", "zeros"):
        p = cli(cmd, scenario(tmp_path, bad))
        assert p.returncode == 2 and "input.controller" in one_line(p)
    bad = base.replace("kp = 15.0", "kp = nan")
    p = cli("zeros", scenario(tmp_path, bad))
    assert p.returncode == 2 and "input.gains.kp" in one_line(p)


def test_internal_error_is_named_and_debug_shows_traceback(monkeypatch, capsys):
    from flexlink.runtime.app import errors
    def boom(args):
        raise KeyError("oops")
    assert errors.run_guarded(boom, None) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "internal error: KeyError" in err and "report" in err
    monkeypatch.setenv("FLEXLINK_DEBUG", "1")
    assert errors.run_guarded(boom, None) == 1
    assert "Traceback" in capsys.readouterr().err


def test_broken_pipe_is_quiet(tmp_path):
    f = scenario(tmp_path, SMALL.format(t_final=0.02, output_dt=0.01))
    code = ("import sys, flexlink.runtime.app.cli as c\n"
            "class W:\n"
            "    def write(self, s): raise BrokenPipeError(32, 'Broken pipe')\n"
            "    def flush(self): pass\n"
            "    def fileno(self): return 1\n"
            f"sys.stdout = W()\nsys.exit(c.main(['frequencies', {str(f)!r}]))\n")
    p = subprocess.run([PY, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert p.returncode == 141 and p.stderr == "", p.stderr


# ------------------------------------------------------------------------------- --out
def test_out_checked_before_any_work(tmp_path):
    f = scenario(tmp_path, SMALL.format(t_final=0.02, output_dt=0.01))
    (tmp_path / "afile").write_text("x")
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "thesis.tex").write_text("precious")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        for out, says in ((tmp_path / "afile", "not a directory"), ("", "empty path"),
                          (tmp_path / "mine", "other files"), (ro / "x", "cannot write")):
            if says == "cannot write" and os.geteuid() == 0:
                continue  # root writes anywhere
            p = cli("simulate", f, "--out", out, "--backend", "numeric")
            assert p.returncode == 2 and says in one_line(p) and "--out" in p.stderr
    finally:
        ro.chmod(0o700)
    assert (tmp_path / "mine" / "thesis.tex").read_text() == "precious"
    assert not any(p.name.startswith(".") and "tmp" in p.name for p in tmp_path.iterdir())


def test_rerun_replaces_the_previous_output_whole(tmp_path):
    from flexlink.runtime.app.cli import main
    f = scenario(tmp_path, SMALL.format(t_final=0.02, output_dt=0.01))
    out = tmp_path / "o"
    assert main(["simulate", str(f), "--out", str(out), "--backend", "numeric"]) == 0
    (out / "stale.txt").write_text("from an older version")  # a previous output (it has the marker)
    first = (out / "summary.json").read_text()
    f.write_text(SMALL.format(t_final=0.03, output_dt=0.01))
    assert main(["simulate", str(f), "--out", str(out), "--backend", "numeric"]) == 0
    assert (out / "summary.json").read_text() != first
    assert sorted(p.name for p in out.iterdir()) == [".flexlink-output", "geometry.json", "plot.png",
                                                      "summary.json", "timeseries.csv"]
    assert [p.name for p in tmp_path.iterdir() if "tmp-" in p.name or "old-" in p.name] == []


def _sigint_during_write(tmp_path, out):
    """Start a run, wait until its temporary output directory appears, then Ctrl-C."""
    f = scenario(tmp_path, SMALL.format(t_final=0.5, output_dt=1e-3), "long.toml")
    p = subprocess.Popen([PY, "-m", "flexlink", "simulate", str(f), "--out", str(out), "--backend", "numeric"],
                         cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.time() + 240
    while time.time() < deadline and p.poll() is None:
        if any(".tmp-" in q.name for q in out.parent.iterdir()):
            break
        time.sleep(0.01)
    p.send_signal(signal.SIGINT)
    err = p.communicate(timeout=120)[1]
    return p.returncode, err


def test_sigint_while_writing_leaves_no_output(tmp_path):
    out = tmp_path / "o"
    code, err = _sigint_during_write(tmp_path, out)
    assert code == 130 and err.strip().splitlines()[-1] == "flexlink: interrupted", err
    assert not out.exists()
    assert [q.name for q in tmp_path.iterdir() if ".tmp-" in q.name] == []


def test_sigint_while_writing_keeps_the_previous_output(tmp_path):
    from flexlink.runtime.app.cli import main
    out = tmp_path / "o"
    f = scenario(tmp_path, SMALL.format(t_final=0.02, output_dt=0.01))
    assert main(["simulate", str(f), "--out", str(out), "--backend", "numeric"]) == 0
    before = {q.name: q.read_bytes() for q in out.iterdir()}
    code, err = _sigint_during_write(tmp_path, out)
    assert code == 130, err
    assert {q.name: q.read_bytes() for q in out.iterdir()} == before
    assert [q.name for q in tmp_path.iterdir() if ".tmp-" in q.name] == []


def test_concurrent_runs_on_one_out_do_not_interleave(tmp_path):
    out = tmp_path / "o"
    procs = []
    for k, tf in enumerate((0.02, 0.04)):
        f = scenario(tmp_path, SMALL.format(t_final=tf, output_dt=0.01), f"s{k}.toml")
        procs.append(subprocess.Popen([PY, "-m", "flexlink", "simulate", str(f), "--out", str(out), "--backend",
                                       "numeric"], cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE))
    for p in procs:
        assert p.wait(timeout=300) == 0, p.stderr.read()
    s = json.loads((out / "summary.json").read_text())
    rows = (out / "timeseries.csv").read_text().strip().splitlines()
    assert len(rows) - 1 == round(s["final_time"] / 0.01) + 1  # csv and summary of the same run


# ------------------------------------------------------------------------------- the cache
TINY_C = {"tiny.c": '#include "tiny.h"\ndouble tiny_twice(double x) { return 2.0 * x; }\n',
          "tiny.h": "double tiny_twice(double x);\n"}


def _tiny(cache, extra=""):
    code = ("import json, sys\nfrom flexlink.runtime.backends.build import build_extension\n"
            f"m = build_extension('tiny{extra}', {TINY_C!r}, 'double tiny_twice(double x);', 'tiny.h', "
            "say=lambda s: print(s, file=sys.stderr))\nprint(m.lib.tiny_twice(21.0))\n")
    return subprocess.run([PY, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=300,
                          env=dict(os.environ, FLEXLINK_CACHE=str(cache)))


@pytest.mark.parametrize("damage", ["zero", "truncate", "corrupt", "foreign", "no_record"])
def test_broken_cache_entries_are_rebuilt(tmp_path, damage):
    cache = tmp_path / "cache"
    p = _tiny(cache)
    assert p.returncode == 0 and p.stdout.strip() == "42.0", p.stderr
    so = next((cache / "build").glob("_flexlink_tiny_*.so"))
    data = so.read_bytes()
    if damage == "zero":
        so.write_bytes(b"")
    elif damage == "truncate":
        so.write_bytes(data[: len(data) // 3])
    elif damage == "corrupt":
        so.write_bytes(data[:2000] + bytes(b ^ 0x5A for b in data[2000:6000]) + data[6000:])
    elif damage == "foreign":
        other = _tiny(tmp_path / "other", extra="_b")
        assert other.returncode == 0
        so.write_bytes(next((tmp_path / "other" / "build").glob("_flexlink_tiny_b_*.so")).read_bytes())
    else:
        next((cache / "build").glob("_flexlink_tiny_*.ok")).unlink()
    p = _tiny(cache)
    assert p.returncode == 0 and p.stdout.strip() == "42.0", p.stderr
    assert "compiling tiny" in p.stderr and "build record" in p.stderr  # it was rebuilt, not loaded
    assert _tiny(cache).stderr == ""  # and then it is a healthy entry


def test_unusable_cache_one_line_or_numeric_fallback(tmp_path):
    f = scenario(tmp_path, SMALL.format(t_final=0.02, output_dt=0.01))
    blocker = tmp_path / "cache_is_a_file"
    blocker.write_text("not a directory")
    env = {"FLEXLINK_CACHE": str(blocker)}
    p = cli("simulate", f, "--out", tmp_path / "o1", "--backend", "c", env=env)
    assert p.returncode == 2 and "compile cache" in one_line(p) and "FLEXLINK_CACHE" in p.stderr
    p = cli("simulate", f, "--out", tmp_path / "o2", "--backend", "auto", env=env)
    assert p.returncode == 0, p.stderr
    assert "compile cache" in p.stderr and "numeric" in p.stderr
    assert json.loads((tmp_path / "o2" / "summary.json").read_text())["backend"] == "numeric"


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only directories")
def test_read_only_cache(tmp_path):
    cache = tmp_path / "ro"
    cache.mkdir()
    cache.chmod(0o500)
    try:
        f = scenario(tmp_path, SMALL.format(t_final=0.02, output_dt=0.01))
        p = cli("simulate", f, "--out", tmp_path / "o", "--backend", "c", env={"FLEXLINK_CACHE": str(cache)})
        assert p.returncode == 2 and "compile cache" in one_line(p)
    finally:
        cache.chmod(0o700)


def test_no_compiler(tmp_path):
    f = scenario(tmp_path, SMALL.format(t_final=0.02, output_dt=0.01))
    env = {"CC": str(tmp_path / "no-such-cc")}
    p = cli("simulate", f, "--out", tmp_path / "o1", "--backend", "c", env=env)
    assert p.returncode == 2 and "no C compiler" in one_line(p)
    p = cli("simulate", f, "--out", tmp_path / "o2", env=env)
    assert p.returncode == 0 and "numeric" in p.stderr, p.stderr


def test_eight_concurrent_builders_derive_once(tmp_path):
    """Eight processes ask for the same new topology at once: one derivation, one compile, all load it."""
    cache = tmp_path / "cache"
    code = ("from flexlink.runtime.backends.compiled import load_library\n"
            "lib = load_library('r1_n1')\nprint(lib.nq, lib.model_hash)\n")
    env = dict(os.environ, FLEXLINK_CACHE=str(cache))
    procs = [subprocess.Popen([PY, "-c", code], cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True) for _ in range(8)]
    outs = [p.communicate(timeout=600) for p in procs]
    assert all(p.returncode == 0 for p in procs), [o[1][-500:] for o in outs]
    assert len({o[0] for o in outs}) == 1 and outs[0][0].split()[0] == "2"
    derived = sum("deriving it" in o[1] for o in outs)
    compiled = sum("compiling" in o[1] for o in outs)
    assert derived == 1, [o[1] for o in outs]
    assert compiled <= 1
    # a derivation that lost its MODEL_HASH (or any file) is derived again, not trusted
    d = next(q for q in (cache / "generated").iterdir() if q.is_dir() and q.name.startswith("r1_n1-"))
    (d / "MODEL_HASH").unlink()
    p = subprocess.run([PY, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0 and "deriving it" in p.stderr, p.stderr
    assert p.stdout == outs[0][0]


def test_docs_limits_table_is_the_code_s():
    from flexlink.runtime.model.limits import limits_table
    doc = (ROOT / "docs" / "limits.md").read_text()
    assert limits_table() in doc


def test_numpy_warnings_become_one_clear_line(capsys):
    import numpy as np

    from flexlink.runtime.app import errors

    def noisy(args):
        for _ in range(3):
            np.exp(np.array([1000.0]))  # overflow: a RuntimeWarning each time
        return 0
    with np.errstate(over="warn"):
        assert errors.run_guarded(noisy, None) == 0
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("flexlink: warning: numerical warning: overflow"), err


def test_verify_fe_elements_limit(tmp_path, capsys):
    from flexlink.runtime.app.cli import main
    f = scenario(tmp_path, SMALL.format(t_final=0.02, output_dt=0.01))
    assert main(["verify-fe", str(f), "--out", str(tmp_path / "o"), "--elements", "100000"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("flexlink: --elements: ") and "100,000" in err and "256" in err, err
    assert not (tmp_path / "o").exists()


def test_a_swallowed_ctrl_c_while_writing_still_aborts_the_output(tmp_path):
    """A SIGINT whose KeyboardInterrupt is lost inside the block (Python drops exceptions raised in an
    import lock's callback; here a bare except stands in for it) must still leave no output."""
    import signal

    from flexlink.runtime.app.outdir import atomic_output
    out = tmp_path / "o"
    # Python's own handler, as in a `flexlink` process started from a terminal.  A process started
    # as a background job of a non-interactive shell (`make test &`, some CI runners) inherits SIGINT
    # IGNORED, and Python then installs no handler (found: the "leaked" ignored SIGINT of an earlier
    # session's fresh-clone run was this, not a test; a per-test check over 160 tests saw no change)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            with atomic_output(out) as d:
                (d / "x.txt").write_text("partial")
                try:
                    signal.raise_signal(signal.SIGINT)
                except KeyboardInterrupt:
                    pass  # swallowed
    finally:
        signal.signal(signal.SIGINT, previous)
    assert not out.exists()
    assert [q.name for q in tmp_path.iterdir() if ".tmp-" in q.name] == []
