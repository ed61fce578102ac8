"""The scenario schema: every key of a scenario file declared once (kind, unit, default, range or
allowed values, meaning).  The parsers validate against it (``validate``) and the reference tables
of docs/scenario.md are rendered from it (``render_docs``; refresh the page with
``python -m flexlink.runtime.schema --write-docs``)."""

from .core import ABSENT, REQUIRED, Key, ScenarioError, Table, check_table, check_value, number, validate
from .docs import DOC_TABLES, render_docs, render_table
from .values import MAX_POLY_ORDER, polynomial_order

__all__ = [
    "ABSENT",
    "DOC_TABLES",
    "MAX_POLY_ORDER",
    "REQUIRED",
    "Key",
    "ScenarioError",
    "Table",
    "check_table",
    "check_value",
    "number",
    "polynomial_order",
    "render_docs",
    "render_table",
    "validate",
]
