"""``flexlink identify``: fit a scenario's physical parameters to measured records.

The fitted quantities are named by the dotted scenario paths ``sweep`` accepts (``arm.link.1.EI``,
``arm.link.2.tip_mass``, ``arm.hub_inertia``, ...); the scenario's values are the first guess.  Each
record is a CSV file with ``t``, the applied torques ``tau_1..tau_r`` and any measured columns of
``theta_i``, ``dtheta_i``, ``tip_w_i``, ``ee_x``, ``ee_y`` (parsed as numbers with the ``csv`` module,
never evaluated).  The algorithm is ``flexlink.runtime.identify`` (``fit``, ``problem``, ``intervals``,
``experiment``, ``modal``); this module parses, runs it and writes the outputs.

    res = identify("arm.toml", "run1.csv", fit=["arm.link.1.EI", "arm.link.2.tip_mass"])
    res.estimates, res.ci95, res.correlation, res.warnings
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, is_dataclass
from pathlib import Path

import numpy as np

from ..identify.experiment import choose_engine, experiment, initial_state, initial_unknowns, rk4_step
from ..identify.fit import INTERVAL_METHODS, Experiment, FitResult, Parameter, predict
from ..identify.fit import fit as fit_records
from ..identify.modal import compare_modes, free_part, nyquist_warning, realisation_order
from ..identify.sensitivity import output_columns
from ..studies.paths import apply_override, get_path
from .scenario import Scenario, ScenarioError, parse_arm

__all__ = [
    "FITTABLE",
    "cli_identify",
    "identified_toml",
    "identify",
    "parse_fit",
    "parse_noise",
    "read_data",
    "write_identify",
]

# the numeric keys a fit may name; all are positive or non-negative, so all are fitted in log scale
LINK_FITTABLE = (
    "length",
    "mass_per_length",
    "EI",
    "tip_mass",
    "tip_inertia",
    "hub_inertia",
    "joint_damping",
    "damping_ratio",
)
FITTABLE = ("arm.hub_inertia", *(f"arm.link.N.{k}" for k in LINK_FITTABLE))
MAX_DATA_BYTES = 200_000_000


# ------------------------------------------------------------------------------------- inputs


def _raw_of(arm_or_scenario) -> tuple:
    """``(raw scenario dict, name, Scenario)`` of a file path, a ``Scenario``, a raw dict or an ``Arm``."""
    from ..model.arm import Arm
    from .guards import load_checked
    from .scenario import parse_scenario

    if isinstance(arm_or_scenario, Scenario):
        return arm_or_scenario.raw, arm_or_scenario.name, arm_or_scenario
    if isinstance(arm_or_scenario, Arm):
        raw = {"arm": _arm_raw(arm_or_scenario)}
        return raw, "python", parse_scenario(raw, "python")
    if isinstance(arm_or_scenario, dict):
        return arm_or_scenario, str(arm_or_scenario.get("name", "scenario")), parse_scenario(arm_or_scenario)
    sc = load_checked(arm_or_scenario)
    return sc.raw, sc.name, sc


def _arm_raw(arm) -> dict:
    links = []
    for lk in arm.links:
        d = {k: v for k, v in asdict(lk).items() if v is not None}
        d = {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()}
        if not d.get("shapes"):
            d.pop("shapes", None)
        links.append(d)
    return {"gravity": arm.gravity, "hub_inertia": arm.hub_inertia, "model": arm.model, "link": links}


def parse_fit(specs: Sequence[str], raw: dict) -> list[Parameter]:
    """``PATH`` or ``PATH=LO:HI`` (comma-separated lists allowed) -> ``Parameter``s, first guesses from ``raw``."""
    items: list[str] = []
    for s in specs:
        items += [x.strip() for x in str(s).split(",") if x.strip()]
    if not items:
        raise ScenarioError("--fit: name at least one parameter path (e.g. --fit arm.link.1.EI)")
    out, seen = [], set()
    for item in items:
        path, _, rng = item.partition("=")
        path = path.strip()
        segs = path.split(".")
        ok = path == "arm.hub_inertia" or (
            len(segs) == 4 and segs[:2] == ["arm", "link"] and segs[2].isdigit() and segs[3] in LINK_FITTABLE
        )
        if not ok:
            raise ScenarioError(
                f"--fit {path}: not a fittable path (allowed: arm.hub_inertia, "
                f"arm.link.N.{{{','.join(LINK_FITTABLE)}}})"
            )
        if path in seen:
            raise ScenarioError(f"--fit {path}: given more than once")
        seen.add(path)
        links = raw.get("arm", {}).get("link", [])
        if segs[1] == "link" and not 1 <= int(segs[2]) <= len(links):
            raise ScenarioError(f"--fit {path}: the scenario has {len(links)} links (1-based index)")
        try:
            guess = get_path(raw, path)
        except ScenarioError:
            guess = 0.0  # optional keys default to 0 (EI, length, mass_per_length are required by the parser)
        if isinstance(guess, bool) or not isinstance(guess, (int, float)) or not math.isfinite(guess):
            raise ScenarioError(f"--fit {path}: the scenario's value {guess!r} is not a number")
        lo = hi = None
        if rng:
            a, sep, b = rng.partition(":")
            try:
                lo, hi = float(a), float(b)
            except ValueError:
                raise ScenarioError(f"--fit {item}: bounds must be LO:HI numbers, got {rng!r}") from None
            if not sep or not (0 < lo < hi) or not math.isfinite(hi):
                raise ScenarioError(f"--fit {item}: bounds must satisfy 0 < LO < HI (log-scale quantities)")
        if guess <= 0:
            if lo is None or hi is None:  # set together: no bounds given
                raise ScenarioError(
                    f"--fit {path}: the first guess (the scenario's value) is {guess:g}; fitting "
                    "in log scale needs a positive start: set one in the scenario or give bounds "
                    "PATH=LO:HI (the start is then their geometric mean)"
                )
            guess = math.sqrt(lo * hi)
        out.append(Parameter(path, float(guess), True, lo, hi))
    return out


def parse_noise(specs: Sequence[str] | dict[str, float] | None) -> dict[str, float]:
    """``COLUMN=SD`` strings (or a dict) -> ``{column: sd}``, every sd finite and > 0."""
    if not specs:
        return {}
    items = specs.items() if isinstance(specs, dict) else [str(s).partition("=")[::2] for s in specs]
    out = {}
    for col, sd in items:
        col = str(col).strip()
        try:
            v = float(sd)
        except (TypeError, ValueError):
            raise ScenarioError(f"--noise {col}: expected COLUMN=SD with SD a number, got {sd!r}") from None
        if not col or not math.isfinite(v) or v <= 0:
            raise ScenarioError(
                f"--noise {col}={sd}: SD must be a finite number > 0 (the column's noise "
                "standard deviation, in its units)"
            )
        out[col] = v
    return out


def read_data(path, arm) -> dict[str, np.ndarray]:
    """A CSV record -> ``{column: values}``; the header names the columns (``t``, ``tau_1..tau_r``,
    measured ones); every cell a finite number.  Errors name the file, the line and the column."""
    p = Path(path)
    name = p.name
    if not p.is_file():
        raise ScenarioError(f"--data {str(p)!r}: no such file")
    if p.stat().st_size > MAX_DATA_BYTES:
        raise ScenarioError(f"--data {name}: larger than {MAX_DATA_BYTES // 1_000_000} MB")
    allowed = ["t"] + [f"tau_{i + 1}" for i in range(arm.r)] + list(output_columns(arm))
    try:
        with open(p, newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except UnicodeDecodeError:
        raise ScenarioError(f"--data {name}: not UTF-8 text") from None
    except (OSError, csv.Error) as exc:
        raise ScenarioError(f"--data {name}: cannot be read as CSV ({exc})") from None
    rows = [r for r in rows if r and any(c.strip() for c in r)]
    if not rows:
        raise ScenarioError(f"--data {name}: empty file (expected a header line t,tau_1,...)")
    header = [c.strip() for c in rows[0]]
    for c in header:
        if c not in allowed:
            raise ScenarioError(
                f"--data {name}: unknown column {c!r} (allowed for this {arm.r}-link arm: {', '.join(allowed)})"
            )
    if len(set(header)) != len(header):
        dup = next(c for c in header if header.count(c) > 1)
        raise ScenarioError(f"--data {name}: column {dup!r} appears twice")
    for c in ["t"] + [f"tau_{i + 1}" for i in range(arm.r)]:
        if c not in header:
            raise ScenarioError(f"--data {name}: missing column {c!r} (needed: t, tau_1..tau_{arm.r})")
    if len(header) == 1 + arm.r:
        raise ScenarioError(f"--data {name}: no measured column (give any of {', '.join(output_columns(arm))})")
    vals = np.empty((len(rows) - 1, len(header)))
    for i, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise ScenarioError(f"--data {name}: line {i} has {len(row)} fields, the header {len(header)}")
        for j, cell in enumerate(row):
            try:
                v = float(cell)
            except ValueError:
                raise ScenarioError(
                    f"--data {name}: line {i}, column {header[j]}: not a number: {cell.strip()[:30]!r}"
                ) from None
            if not math.isfinite(v):
                raise ScenarioError(f"--data {name}: line {i}, column {header[j]}: not finite ({cell.strip()})")
            vals[i - 2, j] = v
    if vals.shape[0] < 3:
        raise ScenarioError(f"--data {name}: needs at least 3 samples, got {vals.shape[0]}")
    data = {c: vals[:, j] for j, c in enumerate(header)}
    if np.any(np.diff(data["t"]) <= 0):
        k = int(np.argmax(np.diff(data["t"]) <= 0)) + 3
        raise ScenarioError(f"--data {name}: t must increase strictly (line {k})")
    return data


def _load_records(data, arm, x0, flag="--data") -> list[Experiment]:
    if data is None:
        return []
    items = data if isinstance(data, (list, tuple)) else [data]
    out = []
    for i, d in enumerate(items):
        if isinstance(d, (str, Path)):
            out.append(experiment(read_data(d, arm), arm, x0, Path(d).name))
        else:
            out.append(experiment(d, arm, x0, f"{flag}[{i + 1}]"))
    return out


def _builder(raw: dict, params: Sequence[Parameter]) -> Callable:
    base = raw["arm"]

    def build(values):
        arm_raw = {"arm": base}
        for prm, v in zip(params, values):
            arm_raw = apply_override(arm_raw, prm.path, float(v))
        return parse_arm(arm_raw["arm"])

    return build


def identify(
    arm_or_scenario,
    data,
    fit: Sequence[str] = (),
    *,
    noise=None,
    validate=None,
    engine: str = "auto",
    max_iter: int = 100,
    continuation: bool = True,
    intervals: str = "wald",
    fit_initial: str | None = None,
    modal=None,
    modal_order: int | None = None,
    say: Callable[[str], None] = lambda m: None,
) -> FitResult:
    """Fit the parameters named by ``fit`` (scenario paths, ``"PATH=LO:HI"`` for bounds) of
    ``arm_or_scenario`` (a scenario file, a ``Scenario``, a raw scenario dict or an ``Arm``) to
    ``data`` (CSV paths or dicts of columns, one per experiment; ``t``, ``tau_1..tau_r`` and measured
    columns).  ``noise``: ``{column: sd}`` (else estimated); ``validate``: records only predicted;
    ``engine``: ``"auto"`` (C when a compiler is present), ``"c"``, ``"casadi"``; ``intervals``:
    ``"wald"`` (Gauss-Newton covariance) or ``"profile"`` (likelihood ratio); ``fit_initial``:
    ``"q"``, ``"qd"`` or ``"all"`` fits that part of every record's initial state too (unknowns
    ``initial_q.N`` / ``initial_qd.N``, prefixed ``RECORD:`` when there are several records; ``N``
    counts the generalised coordinates: the joint angles, then each link's modal coordinates);
    ``modal``: free-vibration records (their part after the last nonzero torque) for ERA frequencies and
    damping ratios beside the fitted model's (``res.modal``), ``modal_order`` the realisation's order
    (default: two per flexible mode of the model and two per joint).

    Returns a ``FitResult``: ``estimates``, ``std_errors``, ``ci95``, ``correlation``, ``residual_rms``
    (per column), ``residual_rms_validation``, ``iterations``, ``status``, ``warnings``; ``identified``
    holds the raw scenario with the estimates written in.
    """
    raw, name, sc = _raw_of(arm_or_scenario)
    params = parse_fit(list(fit) if not isinstance(fit, str) else [fit], raw)
    arm = sc.arm
    s = sc.simulation
    x0 = initial_state(arm, s.initial_q, s.initial_qd)
    exps = _load_records(data, arm, x0)
    if not exps:
        raise ScenarioError("--data: at least one record is needed")
    vals = _load_records(validate, arm, x0, "--validate")
    free = _load_records(modal, arm, x0, "--modal")
    order = realisation_order(modal_order, arm) if free else 0
    free_parts = [free_part(e, order) for e in free]
    noise = parse_noise(noise)
    measured = {c for e in exps for c in e.columns}
    for c in noise:
        if c not in measured:
            raise ScenarioError(
                f"--noise {c}: no --data record has this column (measured: {', '.join(sorted(measured))})"
            )
    build = _builder(raw, params)
    arm0 = build([p.guess for p in params])
    fitted = params + initial_unknowns(fit_initial, exps, arm.nq)
    max_step = rk4_step(arm0, s.initial_q, s.dt, say)
    if intervals not in INTERVAL_METHODS:
        raise ScenarioError(f"--intervals: must be one of {', '.join(INTERVAL_METHODS)}, got {intervals!r}")
    eng = choose_engine(engine, say)
    res = fit_records(
        build,
        fitted,
        exps,
        noise,
        max_step=max_step,
        engine=eng,
        max_iter=max_iter,
        continuation=continuation,
        intervals=intervals,
        say=say,
    )
    if vals:
        res.residual_rms_validation, res.validation_predictions = predict(
            build, params, res.estimates, vals, max_step, eng
        )
    ident = raw
    for p in params:
        ident = apply_override(ident, p.path, res.estimates[p.path])
    res.identified = ident
    arm_hat = build([res.estimates[p.path] for p in params])
    if free_parts:
        res.modal = compare_modes(free_parts, res.noise_sd, arm_hat, order)
    res.experiments = exps
    alias = nyquist_warning(arm_hat, exps)
    if alias:
        res.warnings.append(alias)
    res.validation_experiments = vals
    res.scenario_name = name
    res.engine = eng
    res.max_step = max_step
    return res


# ------------------------------------------------------------------------------------ outputs


def identified_toml(res: FitResult, sources: Sequence[str] = ()) -> str:
    """The scenario with the estimates written in (the writer ``optimize`` uses for replay.toml)."""
    from .optimize import _toml_table, _toml_value

    raw = res.identified
    if raw is None:
        raise ValueError("identified_toml: the result holds no identified scenario (FitResult.identified)")
    lines = [f"# identified by flexlink identify from {', '.join(sources) or 'data'}"]
    for p, v in res.estimates.items():
        lo, hi = res.ci95[p]
        lines.append(f"#   {p} = {v:.6g}  (95% interval {lo:.6g} .. {hi:.6g})")
    for k, v in raw.items():
        if not isinstance(v, dict):
            lines.append(f"{k} = {_toml_value(v)}")
    lines.append("")
    for k, v in raw.items():
        if isinstance(v, dict):
            lines += _toml_table(k, v)
    return "\n".join(lines) + "\n"


def _plot(path, res: FitResult):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sets = [("fit", e, pr) for e, pr in zip(res.experiments, res.predictions)][:3]
    sets += [
        ("validation", e, pr)
        for e, pr in zip(
            getattr(res, "validation_experiments", []) or [], getattr(res, "validation_predictions", []) or []
        )
    ][:2]
    cols = sorted({c for _, e, _ in sets for c in e.columns})
    fig, ax = plt.subplots(2 * len(sets), 1, figsize=(10, 3.2 * 2 * len(sets)), squeeze=False)
    for n, (kind, e, pr) in enumerate(sets):
        a, b = ax[2 * n, 0], ax[2 * n + 1, 0]
        for c in cols:
            if c not in e.columns:
                continue
            m = pr[c].size
            scale = float(np.max(np.abs(e.columns[c]))) or 1.0
            a.plot(e.t[:m], e.columns[c][:m] / scale, ".", ms=2, alpha=0.5, label=f"{c} data")
            a.plot(e.t[:m], pr[c] / scale, "-", lw=1, label=f"{c} model")
            b.plot(e.t[:m], (pr[c] - e.columns[c][:m]) / res.noise_sd[c], lw=0.7, label=c)
        a.set(title=f"{kind}: {e.name} (each column over its largest |value|)", ylabel="scaled")
        b.set(ylabel="residual / noise sd", xlabel="t (s)")
        for x in (a, b):
            x.grid(alpha=0.3)
            x.legend(fontsize=7, ncol=4)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _jsonable(v):
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, float) and not math.isfinite(v):
        return None if math.isnan(v) else ("inf" if v > 0 else "-inf")
    if isinstance(v, np.generic):
        return _jsonable(v.item())
    if is_dataclass(v) and not isinstance(v, type):  # an instance (a dataclass type stays as it is)
        return _jsonable(asdict(v))
    return v


def summary(res: FitResult, sources: Sequence[str] = (), validation: Sequence[str] = ()) -> dict:
    out = res.summary()
    out["residual_rms_validation"] = getattr(res, "residual_rms_validation", None)
    out.update(
        {
            "scenario": getattr(res, "scenario_name", None),
            "data": list(sources),
            "validate": list(validation),
            "engine": getattr(res, "engine", None),
            "rk4_max_step": getattr(res, "max_step", None),
        }
    )
    return _jsonable(out)


def write_identify(out, res: FitResult, sources: Sequence[str] = (), validation: Sequence[str] = ()) -> Path:
    """``out/`` with summary.json, identified.toml and fit.png, written atomically."""
    from .outdir import atomic_output

    with atomic_output(out) as tmp:
        (tmp / "summary.json").write_text(json.dumps(summary(res, sources, validation), indent=2) + "\n")
        (tmp / "identified.toml").write_text(identified_toml(res, sources))
        _plot(tmp / "fit.png", res)
    return Path(out)


def cli_identify(args) -> int:
    """``flexlink identify`` (see ``flexlink.runtime.app.cli``)."""
    import sys

    from .outdir import check_out

    check_out(args.out)
    if args.max_iter < 1:
        raise ScenarioError(f"--max-iter: must be a whole number >= 1, got {args.max_iter}")
    say = (lambda m: None) if args.quiet else (lambda m: print(f"flexlink: {m}", file=sys.stderr, flush=True))
    res = identify(
        args.scenario,
        args.data,
        args.fit,
        noise=args.noise,
        validate=args.validate,
        engine=args.engine,
        max_iter=args.max_iter,
        intervals=getattr(args, "intervals", "wald"),
        fit_initial=getattr(args, "fit_initial", None),
        modal=getattr(args, "modal", None),
        modal_order=getattr(args, "modal_order", None),
        say=say,
    )
    write_identify(args.out, res, [str(d) for d in args.data], [str(v) for v in (args.validate or [])])
    for w in res.warnings:
        print(f"flexlink: warning: {w}", file=sys.stderr)
    show = {
        "status": res.status,
        "iterations": res.iterations,
        "estimates": res.estimates,
        "ci95": res.ci95,
        "residual_rms": res.residual_rms,
    }
    if res.modal:
        show["modal"] = {"era": res.modal["era"], "model": res.modal["model"]}
    print(json.dumps(_jsonable(show), indent=2))
    if res.status != "converged":
        print(
            f"flexlink: identify did not converge (status {res.status}: {res.message}); the files in "
            f"{args.out} hold the last estimate",
            file=sys.stderr,
        )
        return 1
    return 0
