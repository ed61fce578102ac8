"""``flexlink`` command line (INTERFACE.md).  Exit 0 on success, 2 on invalid input (one line)."""
from __future__ import annotations

import argparse
import json
import sys

import numpy as np

__all__ = ["main"]


class UsageError(Exception):
    pass


def _progress(label):
    if not sys.stderr.isatty():
        return None
    def show(frac):
        sys.stderr.write(f"\r{label}: {100 * frac:5.1f}%")
        if frac >= 1.0:
            sys.stderr.write("\n")
        sys.stderr.flush()
    return show


def _compiler_usable(requested: str, fallback: str) -> bool:
    """Whether to compile for ``--backend`` ``requested``: no compiler is an error for ``c`` and a note
    (saying ``fallback``) for ``auto``."""
    from .build import CompilerNotFound, require_compiler
    if requested == "numeric":
        return False
    try:
        require_compiler()
        return True
    except CompilerNotFound as exc:
        if requested == "c":
            raise UsageError(f"--backend c: {exc}")
        print(f"flexlink: {exc} {fallback}", file=sys.stderr)
        return False


def _compiled_model(arm, requested: str):
    """The compiled model for ``--backend c`` / ``auto``; ``None`` means use the numeric path."""
    from .build import BuildError
    from .compiled import CompiledModel

    if arm.model != "nonlinear":
        if requested == "c":
            raise UsageError("--backend c: the compiled backend has the nonlinear model only; "
                             f"arm.model = {arm.model!r} runs with --backend numeric")
        return None
    if not _compiler_usable(requested, "Using the numeric path."):
        return None
    try:
        return CompiledModel(arm, progress=lambda m: print(f"flexlink: {m}", file=sys.stderr, flush=True))
    except BuildError as exc:
        raise UsageError(f"--backend c: {exc}")


def cmd_simulate(args):
    from .numeric import NumericModel
    from .output import write_run
    from .scenario import load_scenario
    from .simulate import open_loop_input, run_open_loop, run_open_loop_compiled

    sc = load_scenario(args.scenario)
    if sc.input["type"] == "controller":
        return _simulate_controller(sc, args)
    if args.backend not in ("auto", "numeric", "c"):
        raise UsageError(f"--backend: must be 'c', 'numeric' or 'auto', got {args.backend!r}")
    s = sc.simulation
    compiled = None if args.backend == "numeric" else _compiled_model(sc.arm, args.backend)
    tau, breaks = open_loop_input(sc.input, sc.arm)
    if compiled is not None:
        backend = "c"
        res = run_open_loop_compiled(compiled, sc.input, s.t_final, s.initial_q, s.initial_qd, s.integrator,
                                     s.dt, s.rtol, s.atol, s.output_dt, breaks, _progress(sc.name))
    else:
        backend = "numeric"
        res = run_open_loop(NumericModel(sc.arm), tau, s.t_final, s.initial_q, s.initial_qd, s.integrator,
                            s.dt, s.rtol, s.atol, s.output_dt, breaks, _progress(sc.name))
    summary = res.summary()
    summary.update({"model_hash": model_hash(sc.arm), "backend": backend, "scenario": sc.name,
                    "integrator": s.integrator, "max_abs_torque": np.abs(res.tau).max(axis=0).tolist(),
                    "energy_final": float(res.energy[-1])})
    write_run(args.out, res, sc.arm.modes, summary, title=sc.name)
    print(json.dumps(summary, indent=2))
    return 0


def _simulate_controller(sc, args):
    from .output import write_redefinition_run
    from .redefinition_control import parse_redefinition_input, run_output_redefinition
    from .scenario import ScenarioError

    kind = sc.input.get("controller")
    if kind == "output_redefinition":
        if args.backend == "c" and sc.arm.model != "nonlinear":
            raise UsageError("--backend c: the compiled backend has the nonlinear model only; "
                             f"arm.model = {sc.arm.model!r} runs with --backend numeric")
        spec = parse_redefinition_input(sc.input, sc.arm)
        run = run_output_redefinition(sc.arm, spec, sc.simulation, _progress(sc.name), args.backend)
        summary = run.summary
        summary.update({"model_hash": model_hash(sc.arm), "backend": summary["plant"], "scenario": sc.name,
                        "integrator": sc.simulation.integrator})
        write_redefinition_run(args.out, run, sc.arm.modes, summary, title=sc.name)
        print(json.dumps(summary, indent=2))
        return 0
    if kind in ("imc", "rlc"):
        return _simulate_manifold_controller(sc, args, kind)
    if kind == "pd":
        raise ScenarioError("input.controller: 'pd' is not available in this version yet "
                            "(available: 'imc', 'rlc', 'output_redefinition')")
    raise ScenarioError(f"input.controller: must be 'imc', 'rlc', 'pd' or 'output_redefinition', got {kind!r}")


def _simulate_manifold_controller(sc, args, kind):
    from codegen.chain import Topology
    from .imc import controller_metrics, parse_controller_input, run_controller
    from .numeric import NumericModel
    from .output import write_controller_run
    from .simulate import SimulationResult

    spec = parse_controller_input(sc.input, sc.arm)
    backend = "c" if _compiler_usable(args.backend, "The closed loop runs through CasADi's interpreter.") \
        else "numeric"
    name = Topology(sc.arm.modes, bool(sc.arm.gravity)).name
    run = run_controller(sc.arm, spec, sc.simulation, name, backend, _progress(sc.name))
    nm = NumericModel(sc.arm)
    ee, ee_v = nm.end_effector(run.q, run.qd)
    res = SimulationResult(run.t, run.q, run.qd, run.tau, ee, ee_v, nm.shadow(run.q), nm.energy(run.q, run.qd),
                           run.steps, run.wall_time_s)
    summary = res.summary()
    summary.update(controller_metrics(run, sc.arm, ee))
    summary.update({"controller": kind, "model_hash": model_hash(sc.arm),
                    "backend": "c (CasADi-generated closed loop)" if backend == "c" else "casadi (interpreted)",
                    "scenario": sc.name, "integrator": "rk4", "trajectory_end": float(spec.path.duration),
                    "schedule_range_left": bool(np.any(run.q[:, spec.schedule_joint] < spec.schedule_range[0] - 1e-9)
                                                or np.any(run.q[:, spec.schedule_joint] > spec.schedule_range[1] + 1e-9))
                                           if spec.schedule_points > 1 else False})
    if summary["schedule_range_left"]:
        print(f"flexlink: warning: joint {spec.schedule_joint + 1} left the gain schedule's range "
              f"{list(spec.schedule_range)}; the gains were held at the table's ends", file=sys.stderr)
    write_controller_run(args.out, res, run, sc.arm.modes, summary, title=f"{sc.name} ({kind})")
    print(json.dumps(summary, indent=2))
    return 0


def model_hash(arm) -> str:
    """The hash of the generated model this topology uses (as in generated/<model>/MODEL_HASH)."""
    from codegen.chain import Topology
    from codegen.generate import model_hash as generated_hash
    return generated_hash(Topology(arm.modes, bool(arm.gravity)))


def cmd_frequencies(args):
    from .analysis import frequencies
    from .scenario import load_scenario

    sc = load_scenario(args.scenario)
    q0 = sc.simulation.initial_q
    f = frequencies(sc.arm, q0)
    if args.json:
        print(json.dumps(f))
        return 0
    print(f"natural frequencies (Hz) of {sc.name}")
    for i, row in enumerate(f["links_hz"]):
        lk = sc.arm.links[i]
        print(f"  link {i + 1} alone ({lk.mode_family}, tip load {lk.mode_tip_load}): "
              + (", ".join(f"{x:.4f}" for x in row) or "rigid"))
    print("  arm, joints locked: " + (", ".join(f"{x:.4f}" for x in f["locked_hz"]) or "-"))
    print("  arm, joints free:   " + (", ".join(f"{x:.4f}" for x in f["free_hz"]) or "-"))
    return 0


def cmd_zeros(args):
    from .analysis import transmission_zeros
    from .scenario import ScenarioError, load_scenario

    sc = load_scenario(args.scenario)
    if sc.arm.r != 1:
        raise ScenarioError(f"arm.link: zeros are for single-link scenarios, this arm has {sc.arm.r} links")
    z = transmission_zeros(sc.arm)
    if args.json:
        print(json.dumps({"zeros": [[float(w.real), float(w.imag)] for w in z]}))
        return 0
    print(f"transmission zeros of tip arc displacement / hub torque (linear model), {sc.name}:")
    for w in z:
        print(f"  {w.real:+12.5f} {w.imag:+12.5f}i")
    return 0


def cmd_generate(args):
    from codegen.generate import generate_main
    return generate_main(args.models, check=args.check, force=args.force)


def cmd_verify_fe(args):
    from .fe import FEUnavailable
    from .scenario import load_scenario
    from .verify_fe import verify

    sc = load_scenario(args.scenario)
    if args.elements is not None and args.elements < 1:
        raise UsageError(f"--elements: must be >= 1, got {args.elements}")
    try:
        summary = verify(sc, args.out, args.elements,
                         say=lambda m: print(f"flexlink: {m}", file=sys.stderr, flush=True))
    except FEUnavailable as exc:
        raise UsageError(f"verify-fe: {exc}")
    print(json.dumps({k: v for k, v in summary.items() if k != "convergence"}, indent=2))
    return 0


def cmd_optimize(args):
    from .optimize import parse_optimize, run_optimize
    from .scenario import load_scenario

    sc = load_scenario(args.scenario)
    spec = parse_optimize(sc.raw.get("optimize"), sc.arm)  # bad input: one line, exit 2, before any work
    if spec.compile == "c":
        _compiler_usable("c", "")
    summary = run_optimize(sc, args.out, say=lambda m: print(f"flexlink: {m}", file=sys.stderr, flush=True),
                           progress=not args.quiet)
    print(json.dumps({k: v for k, v in summary.items() if k != "definitions"}, indent=2))
    if not summary["success"]:
        print(f"flexlink: optimize: ipopt: {summary['status']} (best iterate written to {args.out})", file=sys.stderr)
        return 1
    return 0


def build_parser():
    p = argparse.ArgumentParser(prog="flexlink", description="flexible-link manipulator toolchain")
    sub = p.add_subparsers(dest="command", required=True)
    g = sub.add_parser("generate", help="regenerate generated/ from models/*.toml")
    g.add_argument("models", nargs="*")
    g.add_argument("--check", action="store_true", help="fail if generated/ is stale; write nothing")
    g.add_argument("--force", action="store_true", help="re-emit models whose hash is unchanged")
    g.set_defaults(func=cmd_generate)
    s = sub.add_parser("simulate", help="run one scenario")
    s.add_argument("scenario")
    s.add_argument("--out", required=True)
    s.add_argument("--backend", default="auto", help="c (compiled), numeric, or auto (default: c when a C compiler is present and the model is nonlinear)")
    s.set_defaults(func=cmd_simulate)
    f = sub.add_parser("frequencies", help="natural frequencies of the scenario's arm")
    f.add_argument("scenario")
    f.add_argument("--json", action="store_true")
    f.set_defaults(func=cmd_frequencies)
    z = sub.add_parser("zeros", help="transmission zeros of a single-link scenario")
    z.add_argument("scenario")
    z.add_argument("--json", action="store_true")
    z.set_defaults(func=cmd_zeros)
    v = sub.add_parser("verify-fe", help="compare with a nonlinear FE model (optional extra)")
    v.add_argument("scenario")
    v.add_argument("--out", required=True)
    v.add_argument("--elements", type=int, default=None)
    v.set_defaults(func=cmd_verify_fe)
    o = sub.add_parser("optimize", help="rest-to-rest motion planning on the model ([optimize] section)")
    o.add_argument("scenario")
    o.add_argument("--out", required=True)
    o.add_argument("--quiet", action="store_true", help="no ipopt iteration table on stderr")
    o.set_defaults(func=cmd_optimize)
    return p


def main(argv=None) -> int:
    from .scenario import ScenarioError

    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (ScenarioError, UsageError) as exc:
        print(f"flexlink: {exc}", file=sys.stderr)
        return 2
    except FloatingPointError as exc:
        print(f"flexlink: simulation failed: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
