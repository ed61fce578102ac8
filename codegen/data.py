"""Where the pipeline's data folders are: ``models/``, ``templates/`` and ``generated/``.

In a source checkout they are the top-level folders beside ``codegen/`` (the layout shows the
pipeline).  An installed wheel carries the same files as package data of ``codegen``
(``codegen/_models``, ``codegen/_templates``, ``codegen/_generated``; see ``pyproject.toml``), read
through ``importlib.resources``.  Installed copies are read-only: models derived at run time go to the
cache (``$FLEXLINK_CACHE``), never into the installation.
"""

from __future__ import annotations

import importlib.resources
from pathlib import Path

__all__ = ["FOLDERS", "SOURCE_ROOT", "data_path", "installed", "logical_name"]

SOURCE_ROOT = Path(__file__).resolve().parents[1]
FOLDERS = ("models", "templates", "generated")


def _installed_path(folder: str):
    p = importlib.resources.files("flexlink.codegen") / f"_{folder}"
    return Path(str(p)) if p.is_dir() else None


def installed() -> bool:
    """True when running from an installed wheel (the data is package data of ``flexlink.codegen``)."""
    return _installed_path("templates") is not None


def data_path(folder: str) -> Path:
    """The directory of ``folder`` (one of ``FOLDERS``): the installed copy, else the source tree's."""
    if folder not in FOLDERS:
        raise ValueError(f"unknown data folder {folder!r} (one of {', '.join(FOLDERS)})")
    return _installed_path(folder) or SOURCE_ROOT / folder


def logical_name(path: Path) -> str:
    """``path`` as it is named in a source checkout (``templates/c/model.h.j2``,
    ``codegen/chain.py``), wherever it lies: hashes over sources are the same installed or not."""
    path = Path(path).resolve()
    code = Path(__file__).resolve().parent
    for folder in FOLDERS:
        base = data_path(folder).resolve()
        if path.is_relative_to(base):
            return f"{folder}/{path.relative_to(base).as_posix()}"
    if path.is_relative_to(code):
        return f"codegen/{path.relative_to(code).as_posix()}"
    return path.relative_to(SOURCE_ROOT).as_posix()
