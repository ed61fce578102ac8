"""The package version: one source, ``version`` in ``pyproject.toml``.

Installed (wheel or editable), it is read from the distribution's metadata; in a bare source
checkout on ``PYTHONPATH`` (no install), from ``pyproject.toml`` itself.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["version"]


def version() -> str:
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as dist_version

    try:
        return dist_version("flexlink")
    except PackageNotFoundError:
        pass
    pyproject = Path(__file__).resolve().parents[2] / "pyproject.toml"
    try:
        import tomllib

        return str(tomllib.loads(pyproject.read_text())["project"]["version"])
    except (OSError, KeyError, ValueError, ImportError):
        return "0+unknown"
