"""A keyword renamed in the public API, accepted under its old name for one release.

The lowest floor, so any layer's public function can use it: ``flexlink.compiled_model(arm,
progress=...)`` became ``say=`` (the message sink), ``flexlink.run_scenario(..., progress=...)`` and
``flexlink.simulate_policy(..., progress=...)`` became ``on_progress=`` (the fraction callback);
docs/api.md lists them.
"""

from __future__ import annotations

import warnings
from typing import TypeVar

__all__ = ["renamed_keyword"]

T = TypeVar("T")


def renamed_keyword(function: str, old: str, new: str, old_value: T | None, new_value: T | None) -> T | None:
    """The value of keyword ``new`` of ``function``, taken from ``old`` (with a DeprecationWarning) when
    only the old name was given; both given is a TypeError, as for any keyword passed twice."""
    if old_value is None:
        return new_value
    if new_value is not None:
        raise TypeError(f"{function}() got both {old}= and {new}= ({old}= is the old name of {new}=)")
    warnings.warn(
        f"{function}(..., {old}=...) is deprecated and will be removed in the next release: use {new}=",
        DeprecationWarning,
        stacklevel=3,
    )
    return old_value
