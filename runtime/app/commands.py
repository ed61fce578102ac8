"""What each built-in ``flexlink`` command does: ``cmd_NAME(args) -> exit code``, and the helpers they share.

The parser that maps the command line onto these functions is ``flexlink.runtime.app.cli``
(``build_parser``, ``main``); a command whose parser and function are kept together as one block
lives there.  Every heavy import is inside the function that needs it.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from .errors import UsageError

if TYPE_CHECKING:
    from ..scenario.parse import Scenario

__all__ = [
    "check_out",
    "cmd_design",
    "cmd_frequencies",
    "cmd_generate",
    "cmd_init",
    "cmd_optimize",
    "cmd_simulate",
    "cmd_sweep",
    "cmd_verify_fe",
    "cmd_view",
    "cmd_zeros",
    "load",
    "percent_display",
    "say",
    "write_atomic",
]


def write_atomic(out: str, writer: Callable[..., object], *a: Any, **kw: Any) -> None:
    """Write a run's files into a temporary sibling of ``out`` and rename it into place when complete."""
    from .outdir import atomic_output

    with atomic_output(out) as tmp:
        writer(tmp, *a, **kw)


def check_out(args: argparse.Namespace) -> None:
    """``--out`` checked before any work (one line, exit 2, if it cannot be written)."""
    from .outdir import check_out as check_out_path

    check_out_path(getattr(args, "out", None))


def load(args: argparse.Namespace) -> Scenario:
    """The scenario, validated as a whole (every command), within the documented limits."""
    from ..model.limits import set_allow_large
    from ..scenario.guards import load_checked

    set_allow_large(getattr(args, "allow_large", False))
    return load_checked(args.scenario)


def percent_display(label: str) -> Callable[[float], None] | None:
    """The ``on_progress(fraction)`` callback of a run: a percentage redrawn on a terminal (None otherwise)."""
    if not sys.stderr.isatty():
        return None

    def show(frac):
        sys.stderr.write(f"\r{label}: {100 * frac:5.1f}%")
        if frac >= 1.0:
            sys.stderr.write("\n")
        sys.stderr.flush()

    return show


def say(message: str) -> None:
    """One ``flexlink: message`` line on stderr (the message sink every command passes down)."""
    print(f"flexlink: {message}", file=sys.stderr, flush=True)


def cmd_simulate(args: argparse.Namespace) -> int:
    from ..scenario.run import run_scenario

    check_out(args)
    sc = load(args)
    run = run_scenario(sc, args.backend, percent_display(sc.name), say=say)
    for note in run.notes:
        say(note)

    def write(out_dir):  # --no-plot: every file but the figures, and matplotlib never imported
        return run.write(out_dir, plot=getattr(args, "plot", True))

    write_atomic(args.out, _with_view(write) if getattr(args, "view", False) else write)
    print(json.dumps(run.summary, indent=2))
    return 0


def _with_view(write: Callable[[str], object]) -> Callable[[str], None]:
    """``write(dir)`` followed by the run's ``view.html`` in the same directory (``simulate --view``)."""

    def both(out_dir):
        from pathlib import Path

        from ..view.viewer import write_view

        write(out_dir)
        write_view(out_dir, Path(out_dir) / "view.html")

    return both


def cmd_view(args: argparse.Namespace) -> int:
    """``flexlink view RUN_DIR [--out FILE.html] [--gif FILE]``: the run drawn in one HTML page."""
    from ..view.viewer import check_file_out, write_gif, write_view

    if args.gif is not None:
        check_file_out(args.gif, "--gif")  # both targets checked before anything is written
    if not 1 <= args.magnify <= 100:
        raise UsageError(f"--magnify: must be between 1 and 100, got {args.magnify:g}")
    out = write_view(args.run_dir, args.out)
    print(f"wrote {out}")
    if args.gif is not None:
        print(f"wrote {write_gif(args.run_dir, args.gif, magnification=args.magnify)}")
    return 0


def cmd_frequencies(args: argparse.Namespace) -> int:
    from ..model.analysis import frequencies

    sc = load(args)
    q0 = sc.simulation.initial_q
    f = frequencies(sc.arm, q0)
    if args.json:
        print(json.dumps(f))
        return 0
    print(f"natural frequencies (Hz) of {sc.name}")
    for i, row in enumerate(f["links_hz"]):
        lk = sc.arm.links[i]
        held = "pinned at its hub" if lk.mode_family == "slewing" else "clamped"
        print(
            f"  link {i + 1} alone, {held} ({lk.mode_family}, tip load {lk.mode_tip_load}): "
            + (", ".join(f"{x:.4f}" for x in row) or "rigid")
        )
    print("  arm, joints locked: " + (", ".join(f"{x:.4f}" for x in f["locked_hz"]) or "-"))
    print("  arm, joints free:   " + (", ".join(f"{x:.4f}" for x in f["free_hz"]) or "-"))
    return 0


def cmd_zeros(args: argparse.Namespace) -> int:
    from ..model.analysis import transmission_zeros
    from ..scenario.parse import ScenarioError

    sc = load(args)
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


def cmd_generate(args: argparse.Namespace) -> int:
    from .generate import cli_generate

    return cli_generate(args)


def cmd_verify_fe(args: argparse.Namespace) -> int:
    from ..model.limits import check_size
    from ..scenario.run import fe_model_runner
    from ..verify.fe import FEUnavailable
    from ..verify.verify_fe import verify
    from ..view.viewer import fe_geometry
    from .outdir import atomic_output

    check_out(args)
    if args.elements is not None and args.elements < 1:
        raise UsageError(f"--elements: must be >= 1, got {args.elements}")
    sc = load(args)
    if args.elements is not None:
        check_size("--elements", "fe_elements", args.elements)
    try:
        with atomic_output(args.out) as tmp:
            if sc.input["type"] == "prescribed_motion":
                from ..verify.verify_prescribed import verify_prescribed

                if args.element not in (None, "linear"):
                    raise UsageError("--element: a prescribed-motion comparison meshes with the linear element only")

                try:
                    summary = verify_prescribed(sc, tmp, args.elements, say=say)
                except ValueError as exc:
                    raise UsageError(str(exc)) from None
            else:
                summary = verify(
                    sc,
                    tmp,
                    fe_model_runner(sc, args.backend, say),
                    args.elements,
                    say=say,
                    on_result=fe_geometry(sc),
                    element=args.element or "quadratic",
                )
    except FEUnavailable as exc:
        raise UsageError(f"verify-fe: {exc}")
    print(json.dumps({k: v for k, v in summary.items() if k != "convergence"}, indent=2))
    return 0


def cmd_init(args: argparse.Namespace) -> int:
    import importlib.resources
    from pathlib import Path

    path = Path(args.path)
    if path.exists():
        raise UsageError(f"init: {str(path)!r} exists; not overwriting it (choose another path)")
    text = (importlib.resources.files("flexlink.runtime.app") / "template.toml").read_text()
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "x") as fh:  # "x": never overwrite, even if the file appeared meanwhile
        fh.write(text)
    print(f"wrote {path}; run it with: flexlink simulate {path} --out out/{path.stem}")
    return 0


def cmd_optimize(args: argparse.Namespace) -> int:
    from ..backends.select import select
    from ..scenario.optimize import parse_optimize, run_optimize

    check_out(args)
    sc = load(args)
    spec = parse_optimize(sc.raw.get("optimize"), sc.arm)  # bad input: one line, exit 2, before any work
    if spec.compile == "c":
        select(sc.arm, "c", closed_loop=True)  # the compiled path needs a compiler: one line if there is none
    from .outdir import atomic_output

    with atomic_output(args.out) as tmp:  # the plan, replay and summary appear in --out together, or not at all
        summary = run_optimize(sc, tmp, say=say, show_progress=not args.quiet)
    print(json.dumps({k: v for k, v in summary.items() if k != "definitions"}, indent=2))
    if not summary["success"]:  # a failed solve: ipopt's status in one line, the best iterate kept
        say(f"optimize: ipopt: {summary['status']} (best iterate written to {args.out})")
        return 1
    return 0


def cmd_design(args: argparse.Namespace) -> int:
    """A controller's design without simulating: eps and mu, the fast-loop and observer poles at each
    schedule point (IMC/RLC), or the zeros and closed-loop eigenvalues (output redefinition); the
    design is the control layer's (``flexlink.runtime.control.summary``)."""
    import warnings

    from ..control.errors import DesignError
    from ..control.summary import design_lines, inversion_summary, manifold_summary
    from ..scenario.controllers import controller_entry
    from ..scenario.parse import ScenarioError

    sc = load(args)
    if sc.input.get("type") != "controller":
        raise ScenarioError('input.type: `design` needs a closed-loop scenario (type = "controller")')
    entry = controller_entry(sc.input)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        spec = entry.parse(sc.input, sc.arm)
    if entry.family == "manifold":
        try:
            out = manifold_summary(sc.arm, spec, entry.name)
        except DesignError as exc:
            raise ScenarioError(str(exc)) from None
    else:
        out = inversion_summary(sc.arm, spec, entry.name)
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"design of {sc.name} ({entry.name}: {entry.summary})")
    print("\n".join(design_lines(out)))
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    from ..model.limits import set_allow_large
    from .sweep import cli_sweep

    check_out(args)  # before the cluster starts
    set_allow_large(getattr(args, "allow_large", False))
    return cli_sweep(args)
