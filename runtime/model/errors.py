"""The two failures every floor may raise besides a bad scenario (``limits.InputError``, which the
scenario layer calls ``ScenarioError``): ``UsageError``, a bad command line or a bad path given to a
command (exit 2), and ``RunError``, a run that started and failed (exit 1).

They stand here, at the bottom, because the floors that raise them (the viewer reading a run
directory, a run that blows up, a sweep sorting its cases' failures) sit below the command line that
maps them to one line and an exit code (``flexlink.runtime.app.errors``).
"""

from __future__ import annotations

__all__ = ["RunError", "UsageError"]


class UsageError(Exception):
    """A bad command line (exit 2)."""


class RunError(Exception):
    """A run that started and failed (exit 1); the message says why and what to try."""
