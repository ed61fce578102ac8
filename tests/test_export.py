"""The exported controller (`flexlink export-controller`) and the sampled-data loop that runs it.

- the exported sources compile with -std=c99 -Wall -Wextra -pedantic -Werror and reference no
  allocator and nothing but libm;
- the sampled-data simulation compiles exactly the exported files, and the host replay program fed
  the simulation's measurements returns the simulation's torques bit for bit (both -ffp-contract=off);
- the exported software-in-the-loop program on the arm's generated plant C follows the simulation;
- the zero-order hold and the one-sample delay apply the step's torques as documented, and the
  noise and the quantisation reach the controller's measurements;
- the return codes for a non-finite measurement and a schedule left;
- ch6 t_f = 4 IMC at 1 kHz tracks within 1.5x of the continuous loop's largest error;
- bad input: one line, exit 2, nothing written.
"""
import copy
import shutil
import subprocess

import numpy as np
import pytest

from conftest import ROOT

SCEN = ROOT / "scenarios" / "ch6_tf4.toml"
TS = 1e-3
pytestmark = pytest.mark.skipif(shutil.which("gcc") is None or shutil.which("nm") is None or
                                shutil.which("make") is None, reason="needs gcc, nm and make")
# libm functions the generated law and the step may call (gcc turns sin + cos of one angle into sincos)
LIBM = {"sin", "cos", "sincos", "tan", "sqrt", "fabs", "fmin", "fmax", "pow", "exp", "log", "atan2", "asin",
        "acos", "atan", "sinh", "cosh", "tanh", "floor", "ceil", "fmod", "round", "copysign", "hypot"}
ALLOCATORS = {"malloc", "calloc", "realloc", "free", "aligned_alloc", "posix_memalign"}


def _scenario(t_final, **inp):
    from flexlink.runtime.scenario.guards import load_checked
    sc = load_checked(SCEN)
    sc = copy.deepcopy(sc)
    sc.simulation.t_final = t_final
    sc.input.update(inp)
    return sc


def _quiet(_msg):
    pass


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    from flexlink.runtime.app.export_controller import export_controller
    out = tmp_path_factory.mktemp("export") / "ctrl"
    summary = export_controller(_scenario(10.0), out, TS)
    return out, summary


@pytest.fixture(scope="module")
def sampled():
    """ch6 t_f = 4, IMC at 1 kHz, over the first second (1001 samples)."""
    from flexlink.runtime.scenario.run import run_scenario
    return run_scenario(_scenario(1.0, sample_time=TS), "c", say=_quiet)


@pytest.mark.slow  # with the export fixture: ~8 s
def test_exported_sources_compile_strict_without_allocator(exported, tmp_path):
    out, summary = exported
    assert summary["ny"] == 6 and summary["nu"] == 2 and summary["state_size"] == 4
    header = (out / "include" / "flexlink_controller.h").read_text()
    for needle in ("#define FLX_CTRL_NY 6", "#define FLX_CTRL_NU 2", "#define FLX_CTRL_TS", "} flx_ctrl_state;",
                   "void flx_ctrl_init(flx_ctrl_state *s);",
                   "int flx_ctrl_step(flx_ctrl_state *s, const double *y, double *u);"):
        assert needle in header
    objs, defined, undefined = [], set(), set()
    for src in sorted((out / "src").glob("*.c")):
        obj = tmp_path / (src.stem + ".o")
        p = subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror", "-O2",
                            "-I", str(out / "include"), "-c", str(src), "-o", str(obj)], capture_output=True, text=True)
        assert p.returncode == 0 and not p.stderr, p.stderr
        objs.append(obj)
    for obj in objs:
        syms = subprocess.run(["nm", str(obj)], capture_output=True, text=True, check=True).stdout.split("\n")
        for line in syms:
            parts = line.split()
            if len(parts) == 2 and parts[0] == "U":
                undefined.add(parts[1])
            elif len(parts) == 3 and parts[1] in "TtDdRrBb":
                defined.add(parts[2])
    external = undefined - defined
    assert not external & ALLOCATORS
    assert external <= LIBM, external - LIBM
    assert "flx_ctrl_step" in defined and "flx_ctrl_init" in defined


def test_replay_equals_the_sampled_simulation_bit_for_bit(exported, sampled, tmp_path):
    from flexlink.runtime.scenario.output import write_samples
    out, _ = exported
    log = sampled.detail.samples
    assert log.t.size == 1001 and np.all(log.status == 0)
    # what the simulator compiled is what was exported: same files, same text
    files = {p.relative_to(out).as_posix(): p.read_text() for p in out.rglob("*") if p.is_file()
             and p.parts[-2] in ("src", "include")}
    assert len(files) == 3
    assert log.sources == files
    host = tmp_path / "ctrl"
    shutil.copytree(out, host)
    p = subprocess.run(["make", "-s", "replay"], cwd=host / "host", capture_output=True, text=True)
    assert p.returncode == 0, p.stdout + p.stderr
    write_samples(tmp_path / "samples.csv", log, 2)
    rows = (tmp_path / "samples.csv").read_text().splitlines()
    (tmp_path / "y.csv").write_text("\n".join(",".join(r.split(",")[1:7]) for r in rows) + "\n")
    p = subprocess.run([str(host / "host" / "replay"), str(tmp_path / "y.csv")], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    got = np.array([[float(v) for v in line.split(",")] for line in p.stdout.splitlines()[1:]])
    assert got.shape == (1001, 3)
    # bit for bit: the same sources, the same flags (-ffp-contract=off), %.17g round-trips a double
    assert np.array_equal(got[:, :2], log.u)
    assert np.array_equal(got[:, 2], log.status)
    assert np.abs(log.u).max() > 1e-3  # the path is under way: the torques are not trivially zero


@pytest.mark.slow  # compiles the arm's generated plant C
def test_software_in_the_loop_on_the_generated_plant(exported, sampled, tmp_path):
    """host/sil closes the loop on the arm's generated plant C: the same equations as the simulator's
    CasADi plant, evaluated in another order (a Cholesky solve against an LDL^T one), so the two
    trajectories differ by rounding only: per RK4 step about cond(M) eps relative (cond(M) < 100 on
    this arm), carried through a stable loop over N = 1000 samples x 10 steps: N cond(M) eps |q|
    <= 1e4 x 100 x 1.1e-16 x 1 rad ~ 1e-10 rad."""
    out, _ = exported
    host = tmp_path / "ctrl"
    shutil.copytree(out, host)
    # the plant at -O1 (a third of -O2's compile time; the same IEEE arithmetic without fast-math)
    p = subprocess.run(["make", "-s", "sil", "PLANT_CFLAGS=-std=c99 -O1 -ffp-contract=off -Iplant"], cwd=host / "host",
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stdout + p.stderr
    p = subprocess.run([str(host / "host" / "sil")], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    lines = p.stdout.splitlines()
    assert len(lines) == 1 + 10001   # t = 0, 1 ms, ..., the scenario's t_final = 10 s
    a = np.array([[float(v) for v in line.split(",")] for line in lines[1:1002]])
    run, log = sampled.detail, sampled.detail.samples
    assert np.array_equal(a[:, 0], log.t)
    assert np.abs(a[:, 1:5] - run.q).max() <= 1e-10
    assert np.abs(a[:, 9:11] - log.u).max() <= 1e-10
    assert np.all(a[:, 11] == 0)


def test_zero_order_hold_delay_noise_and_quantisation(sampled):
    from flexlink.runtime.scenario.run import run_scenario
    run, log = sampled.detail, sampled.detail.samples
    # output rows every 1 ms = every sample: the torque applied over [t_k, t_k+1) is the step's u_k
    assert np.array_equal(run.tau, log.u)
    # one sample of delay, with noise and quantisation of the measurements
    res_th, res_lam = 2 * np.pi / 2**16, 1e-5   # a 16-bit encoder; a strain-gauge channel's step
    noise = {"theta": 1e-4, "dtheta": 1e-3, "lambda": 1e-5, "seed": 3, "theta_resolution": res_th,
             "lambda_resolution": res_lam}
    late = run_scenario(_scenario(0.3, sample_time=TS, delay_samples=1, noise=noise), "c", say=_quiet).detail
    assert np.array_equal(late.tau[0], np.zeros(2))
    assert np.array_equal(late.tau[1:], late.samples.u[:-1])
    y = late.samples.y
    for cols, res in ((slice(0, 2), res_th), (slice(4, 6), res_lam)):
        k = y[:, cols] / res
        # a multiple of res: y = fl(res n) and y / res = n (1 + d), |d| <= 2 eps (two roundings), so
        # |k - n| <= 2 |n| 2^-52 with |n| < 2^15 here (angles < 3 rad, amplitudes < 0.3 m): bound 2^20 2^-52
        assert np.all(np.abs(k - np.round(k)) <= 2**20 * 2**-52)
        assert np.unique(np.round(k)).size > 3   # the noise moves the readings over several steps
    k = y[1:, 2:4] / res_th   # the rates are noisy but not quantised
    assert np.any(np.abs(k - np.round(k)) > 1e-3)
    assert np.std(y[:, 2]) > 5e-4


def test_return_codes(sampled):
    from flexlink.runtime.control import export as ex
    step = ex.CompiledStep(sampled.detail.samples.plan)   # the simulation's compiled step, a fresh state
    step.init()
    code, u = step.step(np.zeros(6))
    assert code == 0 and np.all(np.isfinite(u)) and step.state.k == 1
    zh = step.zh()
    y = np.zeros(6)
    y[3] = np.nan
    code, u = step.step(y)
    assert code == 2 and np.array_equal(u, np.zeros(2)) and step.state.k == 1 and np.array_equal(step.zh(), zh)
    y = np.zeros(6)
    y[1] = 2.0  # the scheduled joint (2) beyond the table's 1.134 rad
    code, u = step.step(y)
    assert code == 1 and np.all(np.isfinite(u)) and np.abs(u).max() > 0 and step.state.k == 2


@pytest.mark.slow
def test_ch6_imc_at_1khz_tracks_within_1_5x_of_the_continuous_loop():
    """The move takes 4 s; 5 s covers it and the settling (the 10 s run is in reports/sampled.md)."""
    from flexlink.runtime.scenario.run import run_scenario
    cont = run_scenario(_scenario(5.0), "c", say=_quiet).summary
    samp = run_scenario(_scenario(5.0, sample_time=TS), "c", say=_quiet).summary
    assert max(samp["max_abs_error"]) <= 1.5 * max(cont["max_abs_error"])
    assert samp["max_dadp"] <= 1.5 * cont["max_dadp"]


@pytest.mark.slow  # six scenario loads: ~7 s on the loaded machine
def test_bad_input_is_one_line_exit_2_nothing_written(tmp_path, capsys):
    from flexlink.runtime.scenario.guards import load_checked
    from flexlink.runtime.scenario.parse import ScenarioError
    text = SCEN.read_text()
    cases = {"sample_time = 1.5e-4": "input.sample_time: must be a whole multiple of simulation.dt",
             "sample_time = 1e-3\ndelay_samples = 2": "input.delay_samples: must be 0 or 1",
             "delay_samples = 1": "input.delay_samples: needs input.sample_time",
             "sample_time = -1e-3": "input.sample_time",
             "[input.noise]\ntheta_resolution = 1e-3": "input.noise.theta_resolution: quantisation needs"}
    for i, (extra, msg) in enumerate(cases.items()):
        path = tmp_path / f"bad{i}.toml"
        path.write_text(text.replace('controller = "imc"\n', f'controller = "imc"\n{extra}\n'))
        with pytest.raises(ScenarioError, match=msg.replace(".", r"\.")):
            load_checked(path)
    from flexlink.runtime.app.cli import main
    assert main(["simulate", str(tmp_path / "bad0.toml"), "--out", str(tmp_path / "o0")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("flexlink: input.sample_time: must be a whole multiple")
    assert not (tmp_path / "o0").exists()
    from flexlink.runtime.app.errors import EXIT_INPUT, exit_code
    from flexlink.runtime.app.export_controller import export_controller
    with pytest.raises(ScenarioError) as exc:  # output redefinition: not exportable
        export_controller(load_checked(ROOT / "scenarios" / "ch3_ex1.toml"), tmp_path / "o1", TS)
    assert exit_code(exc.value) == (EXIT_INPUT, "input.controller: export-controller exports 'imc' and 'rlc', "
                                                "got 'output_redefinition'")
    assert not (tmp_path / "o1").exists()


@pytest.mark.slow  # the inversion's design and a 3 s run: ~6 s
def test_output_redefinition_sampled_data_holds_its_torque():
    """The output-redefinition law (Python, not exported) sampled at 1 kHz on ch3 Ex1: the torque is
    constant over each sample and changes at the samples."""
    from flexlink.runtime.scenario.guards import load_checked
    from flexlink.runtime.scenario.run import run_scenario
    sc = load_checked(ROOT / "scenarios" / "ch3_ex1.toml")
    sc.simulation.t_final, sc.simulation.output_dt = 3.0, sc.simulation.dt   # dt = 0.5 ms: two rows per sample
    sc.input = dict(sc.input, sample_time=1e-3)
    samp = run_scenario(sc, "auto", say=_quiet)
    tau = samp.result.tau[:, 0]
    assert np.array_equal(tau[0:-1:2], tau[1::2])          # held over [t_k, t_k + 1 ms)
    assert not np.array_equal(tau[1:-1:2], tau[2::2])      # and changed at the samples
    assert samp.summary["sample_time"] == 1e-3 and samp.summary["delay_samples"] == 0
