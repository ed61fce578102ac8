"""``flexlink`` command line: the parser and ``main``.  Exit 0 on success, 2 on invalid input, 1 for a
run that fails, 130 on Ctrl-C (one line each; ``flexlink.runtime.app.errors`` maps the exceptions).

The built-in commands' functions are in ``flexlink.runtime.app.commands``; a command added as one
block (its ``cmd_`` function beside its subparser) sits here between its ``# ----`` markers.
"""

from __future__ import annotations

import argparse
import json
import sys

from ..backends.select import BACKENDS

# the commands' shared helpers are imported under the names the command blocks below use
from .commands import check_out as _check_out
from .commands import (
    cmd_design,
    cmd_frequencies,
    cmd_generate,
    cmd_init,
    cmd_optimize,
    cmd_simulate,
    cmd_sweep,
    cmd_verify_fe,
    cmd_view,
    cmd_zeros,
)
from .commands import load as _load
from .commands import say as _say

__all__ = ["main"]


from .errors import RunError, UsageError  # noqa: F401  (UsageError: re-exported for the commands)


class _Parser(argparse.ArgumentParser):
    """argparse with the project's one-line errors: ``flexlink: COMMAND: what is wrong``, exit 2
    (instead of the usage block and a ``prog: error:`` line)."""

    def error(self, message):
        prog = self.prog.split(" ", 1)[1] if " " in self.prog else "command line"
        hint = f"{self.prog} --help shows the usage"
        sys.stderr.write(f"flexlink: {prog}: {' '.join(message.split())} ({hint})\n")
        sys.exit(2)


# ---- export-controller: the IMC/RLC as standalone C ---------------------------------------------
def cmd_export_controller(args):
    from .export_controller import export_controller

    _check_out(args)
    sc = _load(args)
    summary = export_controller(sc, args.out, args.sample_time, say=_say)
    print(json.dumps(summary, indent=2))
    return 0


def _add_export_controller(sub):
    e = sub.add_parser("export-controller", help="the scenario's IMC/RLC as standalone C (no heap, libm only)")
    e.add_argument("scenario")
    e.add_argument("--out", required=True)
    e.add_argument(
        "--sample-time",
        type=float,
        default=None,
        metavar="TS",
        help="sample time in seconds (default: the scenario's input.sample_time)",
    )
    e.set_defaults(func=cmd_export_controller)
    return e


# ---- end export-controller ----------------------------------------------------------------------


# ---- identify: fit an arm's parameters to measured records ---------------------------------------
def cmd_identify(args):
    from ..model.limits import set_allow_large
    from .identify import cli_identify

    set_allow_large(getattr(args, "allow_large", False))
    return cli_identify(args)


def add_identify_parser(sub):
    y = sub.add_parser("identify", help="fit the arm's parameters to measured records (output-error least squares)")
    y.add_argument("scenario")
    y.add_argument(
        "--data",
        action="append",
        required=True,
        metavar="FILE.csv",
        help="a record: t, tau_1..tau_r and any of theta_i, dtheta_i, tip_w_i, ee_x, ee_y (repeatable)",
    )
    y.add_argument(
        "--fit",
        action="append",
        required=True,
        metavar="PATH[=LO:HI][,PATH...]",
        help="scenario paths to fit (arm.link.N.EI, arm.link.N.tip_mass, arm.hub_inertia, ...)",
    )
    y.add_argument(
        "--validate",
        action="append",
        default=None,
        metavar="FILE.csv",
        help="a record only predicted (residual_rms_validation)",
    )
    y.add_argument(
        "--noise",
        action="append",
        default=None,
        metavar="COLUMN=SD",
        help="a column's noise standard deviation (default: estimated from the residuals)",
    )
    y.add_argument(
        "--engine",
        default="auto",
        choices=("auto", "c", "casadi"),
        help="sensitivities in generated C (auto: when a compiler is present) or CasADi's VM",
    )
    y.add_argument(
        "--fit-initial",
        nargs="?",
        const="all",
        default=None,
        choices=("q", "qd", "all"),
        help="fit each record's initial state too: q, qd or all (default all)",
    )
    y.add_argument(
        "--modal",
        action="append",
        default=None,
        metavar="FILE.csv",
        help="a free-vibration record: ERA frequencies and damping ratios beside the fitted model's (repeatable)",
    )
    y.add_argument(
        "--modal-order", type=int, default=None, help="ERA realisation order (default: 2 per mode + 2 per joint)"
    )
    y.add_argument(
        "--intervals",
        default="wald",
        choices=("wald", "profile"),
        help="95%% intervals from the Gauss-Newton covariance (wald) or the likelihood ratio (profile)",
    )
    y.add_argument(
        "--check-modes",
        action="store_true",
        help="refit with one more mode per link; warn when that moves an estimate beyond its interval",
    )
    y.add_argument(
        "--starts",
        type=int,
        default=1,
        metavar="N",
        help="N fits: the scenario's values, then N-1 seeded draws within 0.7..1/0.7 of them; the best is reported",
    )
    y.add_argument("--seed", type=int, default=0, help="the seed of --starts' draws (default 0)")
    y.add_argument("--max-iter", type=int, default=100, help="residual evaluations per stage (default 100)")
    y.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    y.add_argument("--out", required=True)
    y.set_defaults(func=cmd_identify)
    return y


# ---- end identify


class _Version(argparse.Action):
    """``--version``, its text read only when asked (the package metadata costs every other command)."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings, dest, nargs=0, default=default, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        from .version import version

        print(f"flexlink {version()}")  # on stdout, as argparse's own version action
        parser.exit()


def build_parser():
    p = _Parser(
        prog="flexlink",
        description="flexible-link manipulator toolchain: derive, simulate, control, plan",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="""examples:
  flexlink init my_arm.toml                                   a commented template scenario
  flexlink simulate my_arm.toml --out out/my_arm              timeseries.csv, summary.json, plot.png
  flexlink frequencies my_arm.toml --json                     natural frequencies (Hz)
  flexlink design scenarios/ch4_ex1.toml                      a controller's eps and poles
  flexlink view out/my_arm                                    out/my_arm/view.html: the arm as it moved
  flexlink verify-fe scenarios/ch2_ex3.toml --out out/fe      against a nonlinear FE model
  flexlink optimize scenarios/optimize_flexible.toml --out out/plan
  flexlink sweep scenarios/ch2_ex3.toml --vary arm.link.2.tip_mass=0.5:2.5:5 --out out/grid
  flexlink identify my_arm.toml --data run1.csv --fit arm.link.1.EI,arm.link.2.tip_mass --out out/fit

exit status: 0 success, 2 invalid input (one line naming the field), 1 a run that failed, 130 Ctrl-C""",
    )
    p.add_argument("--version", action=_Version, help="show the version and exit")
    sub = p.add_subparsers(dest="command", required=True)
    g = sub.add_parser("generate", help="regenerate generated/ from models/*.toml")
    g.add_argument("models", nargs="*")
    g.add_argument("--check", action="store_true", help="fail if generated/ is stale; write nothing")
    g.add_argument("--force", action="store_true", help="re-emit models whose hash is unchanged")
    g.set_defaults(func=cmd_generate)
    s = sub.add_parser("simulate", help="run one scenario")
    s.add_argument("scenario")
    s.add_argument("--out", required=True)
    s.add_argument(
        "--backend",
        default="auto",
        choices=BACKENDS,
        help="c (compiled), numeric, or auto (default: c when a C compiler is present and the model is nonlinear)",
    )
    s.add_argument("--view", action="store_true", help="also write view.html (flexlink view) into --out")
    s.add_argument(
        "--no-plot",
        dest="plot",
        action="store_false",
        help="write every output but the figures (plot.png, tracking.png)",
    )
    s.set_defaults(func=cmd_simulate)
    vw = sub.add_parser("view", help="draw a simulate run in one self-contained HTML page (and a GIF)")
    vw.add_argument("run_dir", metavar="RUN_DIR", help="a `flexlink simulate` or `optimize` output directory")
    vw.add_argument("--out", default=None, help="the HTML file to write (default: RUN_DIR/view.html)")
    vw.add_argument("--gif", default=None, metavar="FILE", help="also write the drawing as an animated GIF")
    vw.add_argument(
        "--magnify",
        type=float,
        default=1.0,
        help="the GIF's deflection magnification, 1 to 100 (the page has a slider)",
    )
    vw.set_defaults(func=cmd_view)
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
    v.add_argument(
        "--element",
        default=None,
        choices=("linear", "quadratic"),
        help="the FE beam element: 3-node quadratic (the default: it converges with few elements) or "
        "2-node linear (the only one for prescribed motion, and its default); docs/limits.md",
    )
    v.add_argument("--backend", default="auto", choices=BACKENDS, help="the assumed-mode model's backend")
    v.set_defaults(func=cmd_verify_fe)
    i = sub.add_parser("init", help="write a commented template scenario to start from")
    i.add_argument("path", help="the scenario file to write (an existing file is never overwritten)")
    i.set_defaults(func=cmd_init)
    d = sub.add_parser("design", help="a controller's design summary (eps, poles) without simulating")
    d.add_argument("scenario")
    d.add_argument("--json", action="store_true", help="one JSON object instead of the table")
    d.set_defaults(func=cmd_design)
    o = sub.add_parser("optimize", help="rest-to-rest motion planning on the model ([optimize] section)")
    o.add_argument("scenario")
    o.add_argument("--out", required=True)
    o.add_argument("--quiet", action="store_true", help="no ipopt iteration table on stderr")
    o.set_defaults(func=cmd_optimize)
    w = sub.add_parser("sweep", help="parameter grids and Monte Carlo of one scenario on Dask")
    w.add_argument("scenario")
    w.add_argument(
        "--vary",
        action="append",
        metavar="PATH=START:STOP:COUNT|PATH=v1,v2,...",
        help="a dotted scenario path (1-based link index, e.g. arm.link.2.tip_mass) and its values; "
        "several --vary make a full grid",
    )
    w.add_argument("--samples", type=int, default=None, help="Monte-Carlo draws of the --perturb values")
    w.add_argument("--perturb", action="append", metavar="PATH=normal:REL_SD|PATH=uniform:REL_HALFWIDTH")
    w.add_argument("--seed", type=int, default=0)
    w.add_argument("--workers", type=int, default=None, help="size of the local Dask cluster (default: CPU count)")
    w.add_argument("--scheduler", default=None, help="address of a running Dask scheduler (tcp://host:8786)")
    w.add_argument(
        "--chunk-size", type=int, default=None, help="cases per Dask task (default: about 4 tasks per worker)"
    )
    w.add_argument("--backend", default="auto", choices=BACKENDS, help="as for simulate")
    w.add_argument(
        "--batch",
        default="auto",
        choices=("auto", "off"),
        help="auto: open-loop cases on one compiled model, without --workers/--scheduler, run as one "
        "batched C call on threads in this process; off: always Dask",
    )
    w.add_argument("--out", required=True)
    w.set_defaults(func=cmd_sweep)
    ex = _add_export_controller(sub)
    y = add_identify_parser(sub)
    add_limit_flag(s, f, z, v, w, o, d, ex, y)
    return p


def add_limit_flag(*parsers):
    """``--allow-large``: lift the documented size limits (for any subcommand parser)."""
    for parser in parsers:
        parser.add_argument(
            "--allow-large",
            action="store_true",
            default=argparse.SUPPRESS,
            help="run even beyond the documented size limits (steps, output rows, memory, modes, FE elements)",
        )


def main(argv=None) -> int:
    from .errors import run_guarded

    parser = build_parser()
    args = parser.parse_args(argv)
    return run_guarded(args.func, args)


if __name__ == "__main__":
    sys.exit(main())
