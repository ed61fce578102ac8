"""The Python API ``flexlink.identify``: a parsed scenario (or an ``Arm``), measured records and the
dotted paths of the parameters to fit -> a ``FitResult``.

The fitted quantities are named as ``sweep`` names them (``arm.link.1.EI``, ``arm.link.2.tip_mass``,
``arm.hub_inertia``, ...); the scenario's values are the first guess.  Each record is a CSV file (read
here with the ``csv`` module, every cell parsed as a number, never evaluated) or a dict of columns:
``t``, the applied torques ``tau_1..tau_r`` and any measured ``theta_i``, ``dtheta_i``, ``tip_w_i``,
``ee_x``, ``ee_y``.  Reading a scenario file, writing the outputs and the plot are the command's
(``flexlink.runtime.app.identify``)::

    sc = flexlink.load_scenario("arm.toml")
    res = flexlink.identify(sc, "run1.csv", fit=["arm.link.1.EI", "arm.link.2.tip_mass"])
    res.estimates, res.ci95, res.correlation, res.warnings
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Sequence
from copy import deepcopy
from dataclasses import asdict, is_dataclass, replace
from pathlib import Path

import numpy as np

from ..model import limits
from ..model.arm import Arm
from ..model.limits import InputError
from ..schema import check_value
from ..schema import tables as T
from .experiment import choose_engine, experiment, initial_state, initial_unknowns, rk4_step
from .fit import INTERVAL_METHODS, Experiment, FitResult, Parameter, predict
from .fit import fit as fit_records
from .modal import compare_modes, free_part, nyquist_warning, realisation_order
from .sensitivity import output_columns
from .starts import check_starts, compare_starts, start_points

__all__ = [
    "FITTABLE",
    "LINK_FITTABLE",
    "arm_builder",
    "identify",
    "jsonable",
    "parse_fit",
    "parse_noise",
    "read_data",
    "refit_with_more_modes",
    "summary",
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


def _setup(scenario) -> tuple:
    """``(raw scenario, name, arm, initial_q, initial_qd, RK4 step)`` of a parsed scenario or an ``Arm``."""
    if isinstance(scenario, Arm):
        return {"arm": _arm_raw(scenario)}, "python", scenario, None, None, T.SIMULATION["dt"].default
    if isinstance(scenario, (str, Path, dict)):
        raise InputError(
            "identify: give a parsed scenario (flexlink.load_scenario(path) or flexlink.parse_scenario(dict)) or an Arm"
        )
    s = scenario.simulation
    return scenario.raw, scenario.name, scenario.arm, s.initial_q, s.initial_qd, s.dt


def _arm_raw(arm: Arm) -> dict:
    links = []
    for lk in arm.links:
        d = {k: v for k, v in asdict(lk).items() if v is not None}
        d = {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()}
        if not d.get("shapes"):
            d.pop("shapes", None)
        links.append(d)
    return {"gravity": arm.gravity, "hub_inertia": arm.hub_inertia, "model": arm.model, "link": links}


def _split(path: str) -> tuple[int | None, str]:
    """``arm.hub_inertia`` -> ``(None, "hub_inertia")``; ``arm.link.N.KEY`` -> ``(N - 1, KEY)``."""
    segs = path.split(".")
    return (None, segs[1]) if len(segs) == 2 else (int(segs[2]) - 1, segs[3])


def _value(arm: Arm, path: str) -> float:
    i, key = _split(path)
    return float(arm.hub_inertia if i is None else getattr(arm.links[i], key))


def _written(raw: dict, values: dict[str, float]) -> dict:
    """A copy of the raw scenario with ``values`` (path -> number) written in."""
    out = deepcopy(raw)
    for path, v in values.items():
        i, key = _split(path)
        (out["arm"] if i is None else out["arm"]["link"][i])[key] = v
    return out


def parse_fit(specs: Sequence[str], arm: Arm) -> list[Parameter]:
    """``PATH`` or ``PATH=LO:HI`` (comma-separated lists allowed) -> ``Parameter``s, first guesses from ``arm``."""
    items: list[str] = []
    for s in specs:
        items += [x.strip() for x in str(s).split(",") if x.strip()]
    if not items:
        raise InputError("--fit: name at least one parameter path (e.g. --fit arm.link.1.EI)")
    out, seen = [], set()
    for item in items:
        path, _, rng = item.partition("=")
        path = path.strip()
        segs = path.split(".")
        ok = path == "arm.hub_inertia" or (
            len(segs) == 4 and segs[:2] == ["arm", "link"] and segs[2].isdigit() and segs[3] in LINK_FITTABLE
        )
        if not ok:
            raise InputError(
                f"--fit {path}: not a fittable path (allowed: arm.hub_inertia, "
                f"arm.link.N.{{{','.join(LINK_FITTABLE)}}})"
            )
        if path in seen:
            raise InputError(f"--fit {path}: given more than once")
        seen.add(path)
        if segs[1] == "link" and not 1 <= int(segs[2]) <= len(arm.links):
            raise InputError(f"--fit {path}: the scenario has {len(arm.links)} links (1-based index)")
        guess = _value(arm, path)  # the parsed value (optional keys default to 0)
        lo = hi = None
        if rng:
            a, sep, b = rng.partition(":")
            try:
                lo, hi = float(a), float(b)
            except ValueError:
                raise InputError(f"--fit {item}: bounds must be LO:HI numbers, got {rng!r}") from None
            if not sep or not (0 < lo < hi) or not math.isfinite(hi):
                raise InputError(f"--fit {item}: bounds must satisfy 0 < LO < HI (log-scale quantities)")
        if guess <= 0:
            if lo is None or hi is None:  # set together: no bounds given
                raise InputError(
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
            raise InputError(f"--noise {col}: expected COLUMN=SD with SD a number, got {sd!r}") from None
        if not col or not math.isfinite(v) or v <= 0:
            raise InputError(
                f"--noise {col}={sd}: SD must be a finite number > 0 (the column's noise "
                "standard deviation, in its units)"
            )
        out[col] = v
    return out


def read_data(path: str | Path, arm: Arm) -> dict[str, np.ndarray]:
    """A CSV record -> ``{column: values}``; the header names the columns (``t``, ``tau_1..tau_r``,
    measured ones); every cell a finite number.  Errors name the file, the line and the column."""
    p = Path(path)
    name = p.name
    if not p.is_file():
        raise InputError(f"--data {str(p)!r}: no such file")
    if p.stat().st_size > MAX_DATA_BYTES:
        raise InputError(f"--data {name}: larger than {MAX_DATA_BYTES // 1_000_000} MB")
    allowed = ["t"] + [f"tau_{i + 1}" for i in range(arm.r)] + list(output_columns(arm))
    try:
        with open(p, newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except UnicodeDecodeError:
        raise InputError(f"--data {name}: not UTF-8 text") from None
    except (OSError, csv.Error) as exc:
        raise InputError(f"--data {name}: cannot be read as CSV ({exc})") from None
    rows = [r for r in rows if r and any(c.strip() for c in r)]
    if not rows:
        raise InputError(f"--data {name}: empty file (expected a header line t,tau_1,...)")
    header = [c.strip() for c in rows[0]]
    for c in header:
        if c not in allowed:
            raise InputError(
                f"--data {name}: unknown column {c!r} (allowed for this {arm.r}-link arm: {', '.join(allowed)})"
            )
    if len(set(header)) != len(header):
        dup = next(c for c in header if header.count(c) > 1)
        raise InputError(f"--data {name}: column {dup!r} appears twice")
    for c in ["t"] + [f"tau_{i + 1}" for i in range(arm.r)]:
        if c not in header:
            raise InputError(f"--data {name}: missing column {c!r} (needed: t, tau_1..tau_{arm.r})")
    if len(header) == 1 + arm.r:
        raise InputError(f"--data {name}: no measured column (give any of {', '.join(output_columns(arm))})")
    vals = np.empty((len(rows) - 1, len(header)))
    for i, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise InputError(f"--data {name}: line {i} has {len(row)} fields, the header {len(header)}")
        for j, cell in enumerate(row):
            try:
                v = float(cell)
            except ValueError:
                raise InputError(
                    f"--data {name}: line {i}, column {header[j]}: not a number: {cell.strip()[:30]!r}"
                ) from None
            if not math.isfinite(v):
                raise InputError(f"--data {name}: line {i}, column {header[j]}: not finite ({cell.strip()})")
            vals[i - 2, j] = v
    if vals.shape[0] < 3:
        raise InputError(f"--data {name}: needs at least 3 samples, got {vals.shape[0]}")
    data = {c: vals[:, j] for j, c in enumerate(header)}
    if np.any(np.diff(data["t"]) <= 0):
        k = int(np.argmax(np.diff(data["t"]) <= 0)) + 3
        raise InputError(f"--data {name}: t must increase strictly (line {k})")
    return data


def _load_records(data, arm: Arm, x0: np.ndarray, flag: str = "--data") -> list[Experiment]:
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


def arm_builder(arm: Arm, params: Sequence[Parameter]) -> Callable[[Sequence[float] | np.ndarray], Arm]:
    """``values -> Arm``: ``arm`` with the parameters' fields set to ``values``, each value checked
    as the scenario parser checks it (the schema's key and range), each link a ``dataclasses.replace``
    of the parsed one (so the ``Link`` and ``Arm`` checks run again)."""
    where = [_split(p.path) for p in params]

    def build(values: Sequence[float] | np.ndarray) -> Arm:
        links, hub = list(arm.links), arm.hub_inertia
        for (i, key), v in zip(where, values):
            decl = T.ARM[key] if i is None else T.LINK[key]
            here = f"arm.{key}" if i is None else f"arm.link[{i + 1}].{key}"
            x = check_value(here, decl, float(v), {})
            if decl.limit:
                limits.check_range(here, decl.limit, x)
            if i is None:
                hub = x
            else:
                links[i] = replace(links[i], **{key: x})
        try:
            return Arm(links, gravity=arm.gravity, hub_inertia=hub, model=arm.model)
        except ValueError as exc:
            raise InputError(f"arm.{exc}") from None

    return build


def _one_more_mode(arm: Arm) -> Arm | None:
    """``arm`` with one more assumed mode on every flexible link (``None`` when a link's modes are the
    user's own shapes, which cannot be extended)."""
    if any(lk.modes and lk.mode_family == "user" for lk in arm.links):
        return None
    links = [replace(lk, modes=lk.modes + 1) if lk.modes else lk for lk in arm.links]
    return Arm(links, gravity=arm.gravity, hub_inertia=arm.hub_inertia, model=arm.model)


def _grown_state(x0: np.ndarray, arm: Arm, bigger: Arm) -> np.ndarray:
    """A state of ``arm`` as one of ``bigger`` (same joints, each link's extra modal coordinates 0)."""
    out = []
    for half in (x0[: arm.nq], x0[arm.nq :]):
        parts, at = [half[: arm.r]], arm.r
        for m, mb in zip(arm.modes, bigger.modes):
            parts += [half[at : at + m], np.zeros(mb - m)]
            at += m
        out.append(np.concatenate(parts))
    return np.concatenate(out)


def refit_with_more_modes(
    arm: Arm,
    params: Sequence[Parameter],
    res: FitResult,
    noise: dict[str, float],
    max_step: float,
    engine: str,
    max_iter: int,
) -> dict | None:
    """The truncation check: the same fit on ``arm`` with one more mode per flexible link, started at
    ``res``'s estimates (the same records, noise and step).  Returns ``{"modes": the bigger arm's modes,
    "estimates": its estimates, "shift": path -> |estimate with one more mode - estimate| over the
    distance from the estimate to the end of its 95% interval on that side}`` (a shift above 1: the
    estimate with one more mode lies outside the reported interval) and appends a warning for each such
    quantity to ``res.warnings``; ``None`` when no mode can be added (user shapes)."""
    bigger = _one_more_mode(arm)
    if bigger is None:
        res.warnings.append("--check-modes: a link's modes are the user's own shapes; no mode can be added")
        return None
    start = [replace(p, guess=res.estimates[p.path]) for p in params]
    exps = [replace(e, x0=_grown_state(e.x0, arm, bigger)) for e in res.experiments]
    rk = rk4_step(arm_builder(bigger, start)([p.guess for p in start]), None, max_step, lambda m: None)
    more = fit_records(
        arm_builder(bigger, start),
        start,
        exps,
        noise,
        max_step=rk,
        engine=engine,
        max_iter=max_iter,
        continuation=False,
    )
    shift = {}
    for p in params:
        a, b = res.estimates[p.path], more.estimates[p.path]
        lo, hi = res.ci95[p.path]
        reach = (hi - a) if b >= a else (a - lo)
        shift[p.path] = float(abs(b - a) / reach) if reach > 0 else float("inf")
        if shift[p.path] > 1:
            res.warnings.append(
                f"mode truncation: adding a mode per link ({'-'.join(map(str, bigger.modes))}) moves {p.path} "
                f"by {shift[p.path]:.3g} x its interval ({a:.6g} -> {b:.6g}): the fit with modes per link "
                f"{'-'.join(map(str, arm.modes))} is biased by the missing ones; fit with more modes"
            )
    return {"modes": list(bigger.modes), "status": more.status, "estimates": more.estimates, "shift": shift}


def identify(
    scenario,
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
    check_modes: bool = False,
    starts: int = 1,
    seed: int = 0,
    say: Callable[[str], None] = lambda m: None,
) -> FitResult:
    """Fit the parameters named by ``fit`` (scenario paths, ``"PATH=LO:HI"`` for bounds) of
    ``scenario`` (a parsed ``Scenario``: ``flexlink.load_scenario`` / ``parse_scenario``; or an
    ``Arm``, started at rest with the default step) to ``data`` (CSV paths or dicts of columns, one
    per experiment; ``t``, ``tau_1..tau_r`` and measured columns).  ``noise``: ``{column: sd}`` (else
    estimated); ``validate``: records only predicted; ``engine``: ``"auto"`` (C when a compiler is
    present), ``"c"``, ``"casadi"``; ``intervals``: ``"wald"`` (Gauss-Newton covariance) or
    ``"profile"`` (likelihood ratio); ``fit_initial``: ``"q"``, ``"qd"`` or ``"all"`` fits that part
    of every record's initial state too (unknowns ``initial_q.N`` / ``initial_qd.N``, prefixed
    ``RECORD:`` when there are several records; ``N`` counts the generalised coordinates: the joint
    angles, then each link's modal coordinates); ``modal``: free-vibration records (their part after
    the last nonzero torque) for ERA frequencies and damping ratios beside the fitted model's
    (``res.modal``), ``modal_order`` the realisation's order (default: two per flexible mode of the
    model and two per joint); ``check_modes``: refit with one more mode per flexible link from the
    estimates and warn when that moves an estimate beyond its interval (``res.mode_check``; about one
    more fit; not with ``fit_initial``); ``starts``: the number of fits, the first from the scenario's
    values, the others from draws (seeded by ``seed``) in the log-box 0.7 .. 1/0.7 times them (bounds
    respected); the best (lowest negative log-likelihood) is the result, every start's fit is in
    ``res.starts`` and a warning names a start that ended in another minimum (``starts`` module).

    Returns a ``FitResult``: ``estimates``, ``std_errors``, ``ci95``, ``correlation``, ``residual_rms``
    (per column), ``residual_rms_validation``, ``iterations``, ``status``, ``warnings``; ``identified``
    holds the raw scenario with the estimates written in.
    """
    raw, name, arm, initial_q, initial_qd, dt = _setup(scenario)
    x0 = initial_state(arm, initial_q, initial_qd)
    params = parse_fit(list(fit) if not isinstance(fit, str) else [fit], arm)
    exps = _load_records(data, arm, x0)
    if not exps:
        raise InputError("--data: at least one record is needed")
    vals = _load_records(validate, arm, x0, "--validate")
    free = _load_records(modal, arm, x0, "--modal")
    order = realisation_order(modal_order, arm) if free else 0
    free_parts = [free_part(e, order) for e in free]
    noise = parse_noise(noise)
    measured = {c for e in exps for c in e.columns}
    for c in noise:
        if c not in measured:
            raise InputError(f"--noise {c}: no --data record has this column (measured: {', '.join(sorted(measured))})")
    build = arm_builder(arm, params)
    arm0 = build([p.guess for p in params])
    fitted = params + initial_unknowns(fit_initial, exps, arm.nq)
    max_step = rk4_step(arm0, initial_q, dt, say)
    if intervals not in INTERVAL_METHODS:
        raise InputError(f"--intervals: must be one of {', '.join(INTERVAL_METHODS)}, got {intervals!r}")
    if check_modes and fit_initial:
        raise InputError("--check-modes: not with --fit-initial (the extra modes' initial states are not fitted)")
    n_starts = check_starts(starts)
    eng = choose_engine(engine, say)
    points = start_points(fitted, n_starts, seed)
    fits = []
    for k, ps in enumerate(points):
        if n_starts > 1:
            say(f"identify: start {k + 1} of {n_starts}")
        # every start on the same RK4 step (the first guess's): their costs are of the same model
        fits.append(
            fit_records(
                build,
                ps,
                exps,
                noise,
                max_step=max_step,
                engine=eng,
                max_iter=max_iter,
                continuation=continuation,
                intervals=intervals,
                say=say,
            )
        )
    res = fits[0]
    if n_starts > 1:
        best, table, notes = compare_starts(fits, points, exps, noise)
        res = fits[best]
        res.starts = table
        res.warnings.extend(notes)
    if vals:
        res.residual_rms_validation, res.validation_predictions = predict(
            build, params, res.estimates, vals, max_step, eng
        )
    res.identified = _written(raw, {p.path: res.estimates[p.path] for p in params})
    arm_hat = build([res.estimates[p.path] for p in params])
    if free_parts:
        res.modal = compare_modes(free_parts, res.noise_sd, arm_hat, order)
    res.experiments = exps
    alias = nyquist_warning(arm_hat, exps)
    if alias:
        res.warnings.append(alias)
    if check_modes:
        say("identify: the same fit with one more mode per link (--check-modes)")
        noise_used = {c: res.noise_sd[c] for c in res.noise_sd if c in noise}
        res.mode_check = refit_with_more_modes(arm_hat, params, res, noise_used, max_step, eng, max_iter)
    res.validation_experiments = vals
    res.scenario_name = name
    res.engine = eng
    res.max_step = max_step
    return res


# ------------------------------------------------------------------------------------ summary


def jsonable(v):
    """``v`` with numpy scalars, dataclasses and non-finite floats made JSON-ready."""
    if isinstance(v, dict):
        return {k: jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [jsonable(x) for x in v]
    if isinstance(v, float) and not math.isfinite(v):
        return None if math.isnan(v) else ("inf" if v > 0 else "-inf")
    if isinstance(v, np.generic):
        return jsonable(v.item())
    if is_dataclass(v) and not isinstance(v, type):  # an instance (a dataclass type stays as it is)
        return jsonable(asdict(v))
    return v


def summary(res: FitResult, sources: Sequence[str] = (), validation: Sequence[str] = ()) -> dict:
    """The ``summary.json`` of a fit: the result's JSON-ready part, the validation residuals, the
    scenario's name, the record files, the engine and the RK4 step."""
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
    return jsonable(out)
