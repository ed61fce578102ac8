"""The documented limits of a run, in one table (docs/limits.md prints the same numbers).

Everything a scenario or a command line asks for is checked against these limits before any work
starts, so a typo (``dt = 1e-9``, ``modes = 50``) is refused in a second with the number it would
have cost instead of running for hours or exhausting memory.  ``--allow-large`` (or the environment
variable ``FLEXLINK_ALLOW_LARGE=1``) lifts the size limits for people who mean it; the value ranges
of physical quantities and tolerances stay, since outside them the numbers are meaningless anyway.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

__all__ = [
    "LIMITS",
    "OVERRIDE_HINT",
    "RANGES",
    "InputError",
    "Limit",
    "LimitError",
    "allow_large",
    "check_range",
    "check_size",
    "limits_table",
    "set_allow_large",
]

OVERRIDE_HINT = "--allow-large runs it anyway"


class InputError(ValueError):
    """A user mistake in what a run was asked to do; the message names the field
    (``arm.link[2].EI: ...``).  The scenario layer's ``ScenarioError`` is this error."""


class LimitError(InputError):
    """A request beyond a documented size limit (the ``LIMITS`` table); ``--allow-large`` lifts it."""


@dataclass(frozen=True)
class Limit:
    value: float
    what: str
    why: str


# size limits: lifted by --allow-large
LIMITS = {
    "scenario_bytes": Limit(1_000_000, "size of a scenario file (bytes)", "a scenario is a page of TOML"),
    "links": Limit(
        12,
        "links of an arm",
        "each new topology compiles once (seconds); the dense solve and the "
        "closed-loop graphs grow with the square of the coordinates",
    ),
    "modes_per_link": Limit(
        8,
        "assumed modes of one link",
        "the modal series converges long before; higher clamped-mass roots lose accuracy",
    ),
    "coordinates": Limit(
        48,
        "generalized coordinates of an arm (links + modes)",
        "the dense solve grows as nq^3 and the symbolic expansion far faster",
    ),
    "steps": Limit(5_000_000, "integration steps (t_final / dt)", "hours on the numeric path"),
    "output_rows": Limit(1_000_000, "output samples (t_final / output_dt)", "a CSV of ~1 GB"),
    "memory_bytes": Limit(
        2_000_000_000,
        "estimated memory of the sampled outputs (bytes)",
        "the outputs are held in memory before they are written",
    ),
    "table_rows": Limit(100_000, "rows of an input table", "a torque table is read into memory"),
    "fe_elements": Limit(
        256,
        "finite elements per link (verify-fe --elements)",
        "the FE run's cost grows with elements and its shrinking step",
    ),
    "schedule_points": Limit(200, "gain-schedule points of a controller", "one design per point"),
    "redefinition_segments": Limit(
        1_000,
        "segments of an output redefinition (input.redefinition.segments)",
        "one dense solve per segment, each held for the run",
    ),
    "redefinition_order": Limit(
        20,
        "continuity order h of an output redefinition (input.redefinition.h)",
        "each segment solves a dense system of 2 (h + 1) + (unstable zeros) unknowns",
    ),
    "sweep_cases": Limit(
        100_000,
        "cases of a sweep (the product of the --vary counts, times --samples)",
        "every case is validated and held in memory before the first one runs",
    ),
    "sweep_workers": Limit(
        256,
        "local worker processes of a sweep (--workers)",
        "each is a Python process that loads its own compiled models",
    ),
    "optimize_steps": Limit(
        1_000_000,
        "integration sub-steps of an optimize plan (intervals x substeps, or "
        "intervals x elements x collocation points)",
        "all of them are evaluated at every ipopt iteration",
    ),
    "optimize_variables": Limit(
        500_000,
        "decision variables of an optimize plan",
        "ipopt factorises a sparse system of that order at every iteration",
    ),
}

# value ranges: always enforced (magnitudes where the model's arithmetic is meaningful)
RANGES = {
    "length": (1e-3, 1e3, "m"),
    "mass_per_length": (1e-6, 1e6, "kg/m"),
    "EI": (1e-6, 1e12, "N m^2"),
    "tip_mass": (0.0, 1e6, "kg"),
    "tip_inertia": (0.0, 1e6, "kg m^2"),
    "hub_inertia": (0.0, 1e6, "kg m^2"),
    "joint_damping": (0.0, 1e6, "N m s"),
    "damping_ratio": (0.0, 10.0, ""),
    "gravity": (-1e3, 1e3, "m/s^2"),
    "rtol": (1e-13, 1.0, ""),
    "atol": (1e-300, 1e3, ""),
    "t_final": (0.0, 1e7, "s"),
    "q_weight": (1e-9, 1e9, ""),  # the LQR weights of the fast controller: beyond this ratio the
    "r_weight": (1e-9, 1e9, ""),  # Riccati equation is solved to no significant digit
}

_ALLOW = {"large": os.environ.get("FLEXLINK_ALLOW_LARGE", "") not in ("", "0")}


def allow_large() -> bool:
    return _ALLOW["large"]


def set_allow_large(flag: bool) -> None:
    _ALLOW["large"] = bool(flag) or os.environ.get("FLEXLINK_ALLOW_LARGE", "") not in ("", "0")


def _fmt(v) -> str:
    if isinstance(v, int) and abs(v) >= 10**15:
        return f"{str(v)[:6]}...({len(str(abs(v)))} digits)"
    v = float(v)
    return f"{int(v):,}" if v.is_integer() and abs(v) < 1e15 else f"{v:.3g}"


def check_size(field: str, name: str, value: float, detail: str = "") -> None:
    """Raise ``LimitError`` when ``value`` exceeds ``LIMITS[name]`` (unless ``--allow-large``)."""
    lim = LIMITS[name]
    if value > lim.value and not allow_large():
        raise LimitError(
            f"{field}: {detail or lim.what} would be {_fmt(value)}, beyond the limit "
            f"{_fmt(lim.value)} ({lim.why}; {OVERRIDE_HINT})"
        )


def check_range(field: str, name: str, value: float) -> None:
    """Raise ``InputError`` when ``value`` is outside ``RANGES[name]``."""
    lo, hi, unit = RANGES[name]
    if value < lo or value > hi:
        u = f" {unit}" if unit else ""
        raise InputError(f"{field}: {value:g}{u} is outside the supported range [{lo:g}, {hi:g}]{u}")


def limits_table() -> str:
    """The limits as a Markdown table (docs/limits.md)."""
    rows = ["| limit | value | why |", "|---|---|---|"]
    rows += [f"| {lim.what} | {_fmt(lim.value)} | {lim.why} |" for lim in LIMITS.values()]
    rows += ["", "| quantity | allowed range |", "|---|---|"]
    rows += [f"| `{k}` | {lo:g} .. {hi:g} {u} |" for k, (lo, hi, u) in RANGES.items()]
    return "\n".join(rows)
