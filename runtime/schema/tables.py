"""Every table of a scenario file, declared once: the validators in ``scenario.py``,
``controllers.py`` and ``optimize.py`` walk these, and the reference tables of docs/scenario.md are
rendered from them (``python -m flexlink.runtime.schema --write-docs``).

The declarations are split by area: ``tables_arm`` (the arm, links, simulation, open-loop inputs),
``tables_control`` (the controllers' tables) and ``tables_optimize`` (``[optimize]``); the top level
is here."""

from __future__ import annotations

from .core import REQUIRED, Key, Table
from .tables_arm import ARM, BANG_BANG, LINK, PRESCRIBED, RIGID_INVERSE_DYNAMICS, SIMULATION, TABLE, ZERO
from .tables_control import (
    CONTROLLER,
    FRICTION,
    IMC,
    IMC_FAST,
    IMC_GAINS,
    IMC_NOISE,
    IMC_TRAJECTORY,
    INPUTS,
    PLANT_FACTORS,
    REDEFINITION,
    REDEFINITION_GAINS,
    REDEFINITION_PARAMETERS,
    REDEFINITION_TRAJECTORY,
)
from .tables_optimize import IPOPT, OPTIMIZE
from .values import title

__all__ = [
    "ARM",
    "BANG_BANG",
    "CONTROLLER",
    "FRICTION",
    "IMC",
    "IMC_FAST",
    "IMC_GAINS",
    "IMC_NOISE",
    "IMC_TRAJECTORY",
    "INPUTS",
    "IPOPT",
    "LINK",
    "OPTIMIZE",
    "PLANT_FACTORS",
    "PRESCRIBED",
    "REDEFINITION",
    "REDEFINITION_GAINS",
    "REDEFINITION_PARAMETERS",
    "REDEFINITION_TRAJECTORY",
    "RIGID_INVERSE_DYNAMICS",
    "SIMULATION",
    "TABLE",
    "TOP",
    "ZERO",
]


# ------------------------------------------------------------------------------ the top level

TOP = Table(
    "scenario",
    (
        Key(
            "name",
            "custom",
            "label of the run, used in the summary and plot titles",
            doc_default="file name without `.toml`",
            parse=title,
            doc_kind="string (at most 200 characters)",
        ),
        Key("description", "any", "free text, ignored by the computation"),
        Key(
            "reference",
            "any",
            "free-form table (for example published numbers to compare with), ignored by the computation",
        ),
        Key("arm", "table", "the `[arm]` table", default=REQUIRED, table=ARM, missing="missing [arm] table"),
        Key("input", "table", "the `[input]` table", doc_default='`type = "zero"`'),
        Key("simulation", "table", "the `[simulation]` table", doc_default="all defaults", table=SIMULATION),
        Key(
            "optimize",
            "table",
            "the `[optimize]` table of `flexlink optimize` (motion planning), below",
            table=OPTIMIZE,
        ),
    ),
)
