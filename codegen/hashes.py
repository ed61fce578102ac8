"""The hashes of generated models, and the tables they are computed from (no sympy).

A generated model's ``MODEL_HASH`` is a hash over its topology's name and the sources its text
depends on (``EMISSION_SOURCES`` and the templates of every emission backend); the derivation cache's
key is the same over ``DERIVATION_SOURCES``; the scalable path's models hash ``KERNEL_SOURCES`` and
``NOC_TEMPLATES``.  The runtime computes them to find a compiled model, so this module imports only
the standard library: a run on a model that is already compiled never loads sympy.

This file and ``topology.py`` are not among the hashed sources: a topology enters every hash by its
name, and the rule here is the hash itself (a change to it changes every hash anyway).
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Iterable
from pathlib import Path

from .data import data_path, logical_name
from .topology import Topology

__all__ = [
    "BACKEND_TEMPLATES",
    "DERIVATION_SOURCES",
    "EMISSION_SOURCES",
    "KERNEL_SOURCES",
    "NOC_TEMPLATES",
    "RECURSIVE_SOURCES",
    "cache_dir",
    "cache_root",
    "derivation_key",
    "model_hash",
    "source_hash",
]

TEMPLATES = data_path("templates")  # a source checkout's templates/, or the installed package data
CODEGEN = Path(__file__).resolve().parent

# What a derived model depends on (the derivation cache key), and what an emitted model depends on
# (its MODEL_HASH): only these, so that editing a check (brute_force.py), an evaluator or anything in
# runtime/ (the controllers, the C runtime) leaves generated/ valid.
DERIVATION_SOURCES = ("symbols.py", "trig.py", "sflmb.py", "chain.py")
EMISSION_SOURCES = DERIVATION_SOURCES + ("outputs.py", "emit.py", "generate.py")
# what the scalable path's emitted code depends on (its model hash)
KERNEL_SOURCES = ("symbols.py", "trig.py", "sflmb.py", "chain.py", "kernels.py", "emit.py", "generate.py")
# what the recursive path adds to the scalable path's sources (codegen/recursive.py; its model hash)
RECURSIVE_SOURCES = ("recursive.py", "c/aba_model.c.j2", "c/aba_chain.c", "casadi/aba_chain.py")

# {emission backend: {output file: template}} (``{name}``: the model's C name); generate.BACKENDS
# pairs each with its printer
BACKEND_TEMPLATES: dict[str, dict[str, str]] = {
    "c": {"{name}.h": "c/model.h.j2", "{name}.c": "c/model.c.j2", "{name}.cdef": "c/model.cdef.j2"},
    "casadi": {"{name}_casadi.py": "casadi/model.py.j2"},
}
# the scalable path's files: the same header and cdef as the symbolic models, its own C
NOC_TEMPLATES = {
    "{name}.h": "c/model.h.j2",
    "{name}.c": "c/noc_model.c.j2",
    "{name}.cdef": "c/model.cdef.j2",
    "{name}_casadi.py": "casadi/noc_model.py.j2",
}


def _hash_files(paths: Iterable[Path]) -> str:
    h = hashlib.sha256()
    for name, p in sorted((logical_name(p), p) for p in paths):  # the same order installed or not
        h.update(name.encode())
        h.update(p.read_bytes())
    return h.hexdigest()


def source_hash(include_templates: bool = True) -> str:
    """SHA-256 over the emission sources and every backend's templates (``include_templates``), or
    over the derivation sources alone."""
    names = EMISSION_SOURCES if include_templates else DERIVATION_SOURCES
    files = [CODEGEN / n for n in names]
    if include_templates:
        files += [TEMPLATES / t for templates in BACKEND_TEMPLATES.values() for t in templates.values()]
    return _hash_files(files)


def model_hash(topology: Topology, shash: str | None = None, assembly: str = "symbolic") -> str:
    """Hash of a generated model: its topology and the codegen/ + templates/ sources
    (``assembly = "noc"``: the scalable path's own sources, ``KERNEL_SOURCES``; ``"recursive"``: those
    and ``RECURSIVE_SOURCES``, codegen/recursive.py's)."""
    if assembly in ("noc", "recursive"):
        files = (
            [CODEGEN / n for n in KERNEL_SOURCES]
            + [TEMPLATES / t for t in NOC_TEMPLATES.values()]
            + [TEMPLATES / "c/noc_chain.c", TEMPLATES / "casadi/noc_chain.py"]
        )
        if assembly == "recursive":
            files += [CODEGEN / RECURSIVE_SOURCES[0]] + [TEMPLATES / t for t in RECURSIVE_SOURCES[1:]]
        return hashlib.sha256(f"{topology.name}|{assembly}|{_hash_files(files)}".encode()).hexdigest()[:16]
    shash = shash or source_hash()
    return hashlib.sha256(f"{topology.name}|{shash}".encode()).hexdigest()[:16]


def derivation_key(topology: Topology) -> str:
    """The derivation cache's key of ``topology``: its name and the derivation sources."""
    return hashlib.sha256(f"{topology.name}|{source_hash(False)}".encode()).hexdigest()[:24]


def cache_root() -> Path:
    """flexlink's cache directory: ``$FLEXLINK_CACHE``, else ``$XDG_CACHE_HOME/flexlink`` (default
    ``~/.cache/flexlink``).  Derivations and compiled builds live in subdirectories of it; this is the
    one place the root is chosen."""
    base = os.environ.get("FLEXLINK_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), "flexlink"
    )
    return Path(base)


def cache_dir() -> Path:
    """Where derived chain models are cached (``cache_root()/derivations``)."""
    return cache_root() / "derivations"
