"""The result table of a study: one row per case (its number, its varied values, the run's summary
flattened to scalars, ``status`` and ``message``) as a pandas DataFrame, with the study's metadata."""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["StudyResult", "flatten_summary", "result_frame"]


class StudyResult:
    """``frame`` (pandas DataFrame, one row per case) and ``meta`` (what the study's summary.json holds)."""

    def __init__(self, frame: Any, meta: dict[str, Any]) -> None:
        self.frame, self.meta = frame, meta


def flatten_summary(summary: dict) -> dict[str, Any]:
    """Scalars of a run's summary; lists expand as ``name_1, name_2`` (nested: ``name_1_2``)."""
    out: dict[str, Any] = {}

    def put(key: str, v: Any) -> None:
        if isinstance(v, (list, tuple)):
            for i, x in enumerate(v, 1):
                put(f"{key}_{i}", x)
        elif isinstance(v, dict):
            for k2, x in v.items():
                put(f"{key}_{k2}", x)
        elif isinstance(v, np.generic):
            out[key] = v.item()
        else:
            out[key] = v

    for k, v in summary.items():
        put(k, v)
    return out


def result_frame(rows: list[dict[str, Any]], labels: list[dict[str, Any]]) -> Any:
    """The table: ``rows`` (``{"case": 0-based number, ...results, "status", "message"}``, in any
    order) matched to the cases' varied values ``labels``; cases numbered from 1, the varied values
    first and ``status``, ``message`` last."""
    import pandas as pd

    rows = sorted(rows, key=lambda r: r["case"])
    table = []
    for lab, row in zip(labels, rows):
        rec = {"case": row["case"] + 1, **lab}
        rec.update({k: v for k, v in row.items() if k not in ("case", "status", "message") and k not in lab})
        rec["status"], rec["message"] = row["status"], row["message"]
        table.append(rec)
    return pd.DataFrame(table)
