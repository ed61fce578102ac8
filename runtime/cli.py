"""``flexlink`` command line (INTERFACE.md).  Exit 0 on success, 2 on invalid input, 1 for a run that
fails, 130 on Ctrl-C (one line each; runtime/errors.py maps the exceptions)."""
from __future__ import annotations

import argparse
import json
import sys

import numpy as np

__all__ = ["main"]


from .errors import RunError, UsageError  # noqa: E402  (UsageError: re-exported for the commands)


def _write_atomic(out, writer, *a, **kw):
    """Write a run's files into a temporary sibling of ``out`` and rename it into place when complete."""
    from .outdir import atomic_output
    with atomic_output(out) as tmp:
        writer(tmp, *a, **kw)


def _check_out(args):
    from .outdir import check_out
    check_out(getattr(args, "out", None))


def _load(args):
    """The scenario, validated as a whole (every command), with the limits of runtime/limits.py."""
    from .guards import load_checked
    from .limits import set_allow_large
    set_allow_large(getattr(args, "allow_large", False))
    return load_checked(args.scenario)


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
    from .build import CacheUnavailable, CompilerNotFound, require_cache, require_compiler
    if requested == "numeric":
        return False
    try:
        require_compiler()
        require_cache()
        return True
    except (CompilerNotFound, CacheUnavailable) as exc:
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
    from .build import CacheUnavailable
    try:
        return CompiledModel(arm, progress=lambda m: print(f"flexlink: {m}", file=sys.stderr, flush=True))
    except CacheUnavailable as exc:
        if requested == "c":
            raise UsageError(f"--backend c: {exc}")
        print(f"flexlink: {exc}. Using the numeric path.", file=sys.stderr)
        return None
    except BuildError as exc:
        raise UsageError(f"--backend c: {exc}")


def cmd_simulate(args):
    from .numeric import NumericModel
    from .output import write_run
    from .guards import blowup_message, check_step_size
    from .simulate import open_loop_input, run_open_loop, run_open_loop_compiled

    _check_out(args)
    if args.backend not in ("auto", "numeric", "c"):
        raise UsageError(f"--backend: must be 'c', 'numeric' or 'auto', got {args.backend!r}")
    sc = _load(args)
    if sc.input["type"] == "controller":
        return _simulate_controller(sc, args)
    s = sc.simulation
    check_step_size(sc)
    compiled = None if args.backend == "numeric" else _compiled_model(sc.arm, args.backend)
    tau, breaks = open_loop_input(sc.input, sc.arm)
    if compiled is not None:
        backend = "c"
        res = run_open_loop_compiled(compiled, sc.input, s.t_final, s.initial_q, s.initial_qd, s.integrator,
                                     s.dt, s.rtol, s.atol, s.output_dt, breaks, _progress(sc.name))
    else:
        backend = "numeric"
        try:
            res = run_open_loop(NumericModel(sc.arm), tau, s.t_final, s.initial_q, s.initial_qd, s.integrator,
                                s.dt, s.rtol, s.atol, s.output_dt, breaks, _progress(sc.name))
        except (FloatingPointError, np.linalg.LinAlgError) as exc:
            t_fail = getattr(exc, "t_fail", None)
            if t_fail is None:
                raise
            raise RunError(blowup_message(sc.arm, getattr(exc, "what", "the state became non-finite"),
                                          t_fail, s.dt, s.integrator)) from None
    summary = res.summary()
    summary.update({"model_hash": model_hash(sc.arm), "backend": backend, "scenario": sc.name,
                    "integrator": s.integrator, "max_abs_torque": np.abs(res.tau).max(axis=0).tolist(),
                    "energy_final": float(res.energy[-1])})
    _write_atomic(args.out, write_run, res, sc.arm.modes, summary, title=sc.name)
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
        _write_atomic(args.out, write_redefinition_run, run, sc.arm.modes, summary, title=sc.name)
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
    _write_atomic(args.out, write_controller_run, res, run, sc.arm.modes, summary, title=f"{sc.name} ({kind})")
    print(json.dumps(summary, indent=2))
    return 0


def model_hash(arm) -> str:
    """The hash of the generated model this topology uses (as in generated/<model>/MODEL_HASH)."""
    from codegen.chain import Topology
    from codegen.generate import model_hash as generated_hash
    return generated_hash(Topology(arm.modes, bool(arm.gravity)))


def cmd_frequencies(args):
    from .analysis import frequencies

    sc = _load(args)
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
    from .scenario import ScenarioError

    sc = _load(args)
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
    from pathlib import Path

    from codegen.generate import generate_main
    for m in args.models:
        p = Path(m)
        if not p.is_file():
            raise UsageError(f"generate: no such model file {m!r} (model files are models/*.toml)")
        _check_model_file(p)
    return generate_main(args.models, check=args.check, force=args.force)


def _check_model_file(p):
    """A models/*.toml file: ``modes = [n1, ...]`` (whole numbers within the limits), ``gravity`` a bool."""
    import tomllib

    from .limits import check_size
    from .scenario import ScenarioError
    try:
        raw = tomllib.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise UsageError(f"generate: cannot read {str(p)!r} as UTF-8 text ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise UsageError(f"generate: {p.name} is not valid TOML ({exc})") from None
    except RecursionError:
        raise UsageError(f"generate: {p.name} nests too deeply to be a model file") from None
    unknown = sorted(set(raw) - {"modes", "gravity"})
    if unknown:
        raise UsageError(f"{p.name}: {unknown[0]}: unknown key (allowed: gravity, modes)")
    modes = raw.get("modes")
    if not isinstance(modes, list) or not modes or any(isinstance(n, bool) or not isinstance(n, int) or n < 0
                                                       for n in modes):
        raise UsageError(f"{p.name}: modes: must be a list of whole numbers >= 0, one per link, got {modes!r}")
    if not isinstance(raw.get("gravity", False), bool):
        raise UsageError(f"{p.name}: gravity: must be true or false, got {raw['gravity']!r}")
    try:
        check_size(f"{p.name}: modes", "links", len(modes))
        for n in modes:
            check_size(f"{p.name}: modes", "modes_per_link", n)
    except ScenarioError as exc:
        raise UsageError(str(exc)) from None


def cmd_verify_fe(args):
    from .fe import FEUnavailable
    from .limits import check_size
    from .outdir import atomic_output
    from .verify_fe import verify

    _check_out(args)
    if args.elements is not None and args.elements < 1:
        raise UsageError(f"--elements: must be >= 1, got {args.elements}")
    sc = _load(args)
    if args.elements is not None:
        check_size("--elements", "fe_elements", args.elements)
    try:
        with atomic_output(args.out) as tmp:
            summary = verify(sc, tmp, args.elements,
                             say=lambda m: print(f"flexlink: {m}", file=sys.stderr, flush=True))
    except FEUnavailable as exc:
        raise UsageError(f"verify-fe: {exc}")
    print(json.dumps({k: v for k, v in summary.items() if k != "convergence"}, indent=2))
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
    add_limit_flag(p, s, f, z, v)
    return p


def add_limit_flag(*parsers):
    """``--allow-large``: lift the size limits of runtime/limits.py (for any subcommand parser)."""
    for parser in parsers:
        parser.add_argument("--allow-large", action="store_true", default=argparse.SUPPRESS,
                            help="run even beyond the documented size limits (steps, output rows, "
                                 "memory, modes, FE elements)")


def main(argv=None) -> int:
    from .errors import run_guarded

    parser = build_parser()
    args = parser.parse_args(argv)
    return run_guarded(args.func, args)


if __name__ == "__main__":
    sys.exit(main())
