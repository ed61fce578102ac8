"""The compiled models' libraries: which C a topology is built from, and the cffi module built from it.

``load_library("r2_n2-2")`` builds (or takes from the cache) the C of ``generated/r2_n2-2``.  A
topology without a committed ``generated/`` directory is derived and emitted into the cache on first
use (sympy, seconds; one derivation however many processes ask, verified against its manifest),
then compiled together with the hand-written C runtime (``runtime_sources``).  ``CompiledModel``
(``flexlink.runtime.backends.compiled``) binds a library to an arm's parameters.
"""

from __future__ import annotations

import os
import shutil
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from flexlink.codegen.data import data_path

from .build import build_extension

if TYPE_CHECKING:  # imported where used: a compiled model does not load the code generator
    from flexlink.codegen.topology import Topology

__all__ = [
    "AUTO_SYMBOLIC_LINKS",
    "AUTO_SYMBOLIC_NQ",
    "RUNTIME_C",
    "Library",
    "choose_assembly",
    "load_library",
    "model_directory",
    "runtime_sources",
]

# generated/ of a source checkout, or the installed package data (codegen/data.py); read-only here:
# topologies that are not in it are emitted into the cache
GENERATED = data_path("generated")


def _topology(spec: str | Topology) -> Topology:
    from flexlink.codegen.topology import Topology

    if isinstance(spec, Topology):
        return spec
    if isinstance(spec, str):
        import re

        m = re.fullmatch(r"r(\d+)_n([\d-]+?)(_g)?(_gs[01]*)?", spec)
        if not m:
            raise ValueError(f"model name {spec!r} is not of the form r<links>_n<modes-per-link>[_g][_gs]")
        modes = tuple(int(x) for x in m.group(2).split("-"))
        if len(modes) != int(m.group(1)):
            raise ValueError(f"model name {spec!r}: {m.group(1)} links but modes {modes}")
        gs: tuple[bool, ...] = ()
        if m.group(4):
            flags = m.group(4)[3:]
            gs = tuple(c == "1" for c in flags) if flags else tuple(n > 0 for n in modes)
        topo = Topology(modes, bool(m.group(3)), gs)
        if topo.name != spec:
            raise ValueError(f"model name {spec!r} is not canonical (expected {topo.name!r})")
        return topo
    raise TypeError(f"expected a model name or Topology, got {type(spec).__name__}")


# Which assembly a model is emitted with (see codegen/kernels.py): "symbolic" expands the whole chain
# into one expression (the golden reference; fastest for small arms), "noc" emits one-link kernels and
# assembles the chain in C (builds in seconds for any number of links).  "recursive" is the scalable
# path's model with its forward dynamics by the articulated-body recursion (codegen/recursive.py, O(r)).
#
# "auto" is a fixed function of the topology (never a timing taken at run time: a run's outputs must
# not depend on the machine), set from one measured run of bench/recursive.py (`small`: the ch2 Ex3
# arm, forward dynamics per state and RK4 step in C, bench/RESULTS.md):
# * one link: symbolic.  Its expression stays small; the recursion's fixed cost per call dominates
#   (symbolic / recursive 0.2-0.55 for 1 to 3 modes, with or without stiffening);
# * two links, no geometric stiffening, nq <= AUTO_SYMBOLIC_NQ (up to 2 + 2 modes): symbolic (1 + 1
#   modes: 0.63 fd, 0.69 RK4; 2 + 2: 0.99 and 1.03, equal within the run's noise, so the shipped
#   scenarios keep the path they had);
# * two links with more modes (3 + 3: recursive 2.1x faster), or with geometric stiffening on any link
#   (the stiffened expansion grows much faster: 1 + 1 modes 1.06-1.10x, 2 + 2 4.3x, 3 + 3 9.5-10x, and
#   a cold symbolic derivation of minutes against seconds): recursive;
# * three links and more: recursive (cheaper than the scalable path's dense solve at every size,
#   2.5x at r = 6, 5x at r = 10 with two modes per link; every other function is the scalable path's).
ASSEMBLIES = ("auto", "symbolic", "noc", "recursive")
AUTO_SYMBOLIC_LINKS = 2  # auto never takes the symbolic path beyond this many links
AUTO_SYMBOLIC_NQ = 6  # ... nor, at two links, beyond this many coordinates or with stiffening


def _auto_assembly(topo: Topology) -> str:
    nq = topo.r + sum(topo.modes)
    if topo.r == 1:
        return "symbolic"
    if topo.r <= AUTO_SYMBOLIC_LINKS and not any(topo.stiffening) and nq <= AUTO_SYMBOLIC_NQ:
        return "symbolic"
    return "recursive"


def choose_assembly(topology: str | Topology, assembly: str | None = None) -> str:
    """``"symbolic"``, ``"noc"`` or ``"recursive"`` for ``topology``; ``assembly`` (or ``$FLEXLINK_ASSEMBLY``) may force one.

    ``"auto"`` (the default) is a fixed function of the topology (the comment above: symbolic for one
    link, and for two links without stiffening up to ``AUTO_SYMBOLIC_NQ`` coordinates; recursive otherwise)."""
    topo = _topology(topology)
    want = assembly or os.environ.get("FLEXLINK_ASSEMBLY") or "auto"
    if want not in ASSEMBLIES:
        raise ValueError(f"assembly: expected one of {', '.join(ASSEMBLIES)}, got {want!r}")
    if want != "auto":
        return want
    return _auto_assembly(topo)


def model_directory(topology, say: Callable[[str], None] | None = None, assembly: str | None = None) -> Path:
    """``generated/<model>`` when committed (symbolic), else the model emitted into the cache (built once);
    ``say(message)`` reports a derivation (default: a line on stderr)."""
    topo = _topology(topology)
    path = choose_assembly(topo, assembly)
    d = GENERATED / topo.name
    if path == "symbolic" and (d / "MODEL_HASH").is_file():
        return d
    from flexlink.codegen.generate import derive, model_hash, render_model, render_noc_model

    from .build import BuildError, file_lock, require_cache

    mhash = model_hash(topo, assembly=path)
    d = require_cache().parent / "generated" / f"{topo.name}-{mhash}"
    if _model_dir_ok(d, mhash):
        return d
    d.parent.mkdir(parents=True, exist_ok=True)
    with file_lock(d.with_name(d.name + ".lock")):  # one derivation, however many processes ask at once
        if _model_dir_ok(d, mhash):  # another process derived it while we waited
            return d
        say = say or (lambda msg: print(f"flexlink: {msg}", file=sys.stderr, flush=True))
        if d.exists():
            why = (
                "has no manifest (an older flexlink or an interrupted write)"
                if not (d / MANIFEST).exists()
                else "does not match its manifest (incomplete or corrupted)"
            )
            say(f"model {topo.name}: the cached derivation in {d} {why}; deriving it again")
            shutil.rmtree(d, ignore_errors=True)
        t0 = time.perf_counter()
        if path == "recursive":
            from flexlink.codegen.recursive import render_recursive_model

            say(
                f"model {topo.name}: emitting one-link kernels, the forward dynamics by the articulated-body "
                f"recursion (recursive path; once, cached in {d.parent})"
            )
            texts = render_recursive_model(topo, mhash, f"topology {topo.name} (runtime, recursive path)")
        elif path == "noc":
            say(
                f"model {topo.name}: emitting one-link kernels, the chain assembled in C (scalable path; "
                f"once, cached in {d.parent})"
            )
            texts = render_noc_model(topo, mhash, f"topology {topo.name} (runtime, scalable path)")
        else:
            say(f"model {topo.name} is not in generated/: deriving it (once; cached in {d.parent})")
            texts = render_model(
                topo, derive(topo, say=lambda m: say(f"  {m}")), mhash, f"topology {topo.name} (runtime)"
            )
        texts["MODEL_HASH"] = mhash + "\n"
        tmp = d.with_name(d.name + f".{os.getpid()}.tmp")
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir(parents=True)
        for name, text in texts.items():
            (tmp / name).write_text(text)
        # the manifest is written last: a directory without a matching one is never used
        (tmp / MANIFEST).write_text("".join(f"{_digest(tmp / n)} {n}\n" for n in sorted(texts)))
        try:
            tmp.rename(d)
        except OSError as exc:
            shutil.rmtree(tmp, ignore_errors=True)
            raise BuildError(f"cannot move the derived model into {d} ({exc.strerror or exc})") from None
        if not _model_dir_ok(d, mhash):
            raise BuildError(f"the derived model in {d} does not verify after writing")
        say(f"  derived and emitted in {time.perf_counter() - t0:.1f} s")
    return d


MANIFEST = "MANIFEST"


def _digest(path: Path) -> str:
    from .build import file_digest

    return file_digest(path)


def _model_dir_ok(d: Path, mhash: str) -> bool:
    """A cached derivation is used only when its MODEL_HASH and every file's SHA-256 match its manifest."""
    try:
        if (d / "MODEL_HASH").read_text().strip() != mhash:
            return False
        lines = (d / MANIFEST).read_text().splitlines()
        if not lines:
            return False
        for line in lines:
            digest, name = line.split(" ", 1)
            if _digest(d / name) != digest:
                return False
        return True
    except (OSError, ValueError):
        return False


_LIBS: dict[tuple[str, str], Library] = {}
RUNTIME_C = Path(__file__).resolve().parent / "c"


def runtime_sources(
    cname: str, header: str, model_c: str, model_cdef: str, units: int | None = None
) -> tuple[dict[str, str], str, str]:
    """``(sources, cdef, stub header)`` that compile one generated model with the C runtime.

    The generated files hold the model's mathematics only; the solver, inputs, batch wrappers and
    simulation loops are the hand-written ``runtime/backends/c/flexlink_runtime.{h,c}``, compiled in
    the same translation unit as the model's static functions (which stay private) through a glue
    header that names the model and its sizes.  A model whose header asks for several compile units
    (``<NAME>_COMPILE_UNITS``) is compiled once per unit k, with ``FLEXLINK_UNIT(k)`` selecting its
    functions, and the build compiles the units in parallel; ``units=1`` forces one unit.
    """
    up = cname.upper()
    if units is None:
        try:
            units = Library._define(header, f"{up}_COMPILE_UNITS")
        except KeyError:  # a model generated before split units: one unit
            units = 1
    glue_h = (
        f"/* glue: the flexlink C runtime for model {cname} */\n"
        f"#ifndef FLEXLINK_GLUE_{up}_H\n#define FLEXLINK_GLUE_{up}_H\n"
        f'#include "{cname}.h"\n'
        f"#define FLEXLINK_MODEL {cname}\n#define FLEXLINK_NQ {up}_NQ\n#define FLEXLINK_NU {up}_NU\n"
        f"#define FLEXLINK_BATCH_FUNCTIONS {up}_BATCH_FUNCTIONS\n"
        f'#include "flexlink_runtime.h"\n#endif\n'
    )

    def unit(k):
        select = f"#define FLEXLINK_UNIT(k) ((k) == {k})\n" if units > 1 else ""
        runtime = '#include "flexlink_runtime.c.inc"\n' if k == 0 else ""
        return f'{select}#include "{cname}_runtime.h"\n#include "{cname}.c.inc"\n{runtime}'

    sources = {
        f"{cname}.h": header,
        f"{cname}.c.inc": model_c,
        f"{cname}_runtime.h": glue_h,
        f"{cname}_runtime.c": unit(0),
        "flexlink_runtime.h": (RUNTIME_C / "flexlink_runtime.h").read_text(),
        "flexlink_runtime.c.inc": (RUNTIME_C / "flexlink_runtime.c").read_text(),
    }
    sources.update({f"{cname}_unit{k}.c": unit(k) for k in range(1, units)})
    cdef = (RUNTIME_C / "flexlink_runtime.cdef").read_text().replace("@MODEL@", cname) + model_cdef
    return sources, cdef, f"{cname}_runtime.h"


class Library:
    """One compiled model: the cffi ``ffi``/``lib`` pair and the model's sizes."""

    def __init__(self, topology, say: Callable[[str], None] | None = None, assembly: str | None = None):
        self.topology = _topology(topology)
        self.assembly = choose_assembly(self.topology, assembly)
        self.dir = model_directory(self.topology, say, self.assembly)
        self.cname = self.topology.name.replace("-", "_")
        header = (self.dir / f"{self.cname}.h").read_text()
        sources, cdef, stub = runtime_sources(
            self.cname,
            header,
            (self.dir / f"{self.cname}.c").read_text(),
            (self.dir / f"{self.cname}.cdef").read_text(),
        )
        self.module = build_extension(self.cname, sources, cdef, stub, say=say)
        self.ffi, self.lib = self.module.ffi, self.module.lib
        up = self.cname.upper()
        self.nq = self._define(header, f"{up}_NQ")
        self.np = self._define(header, f"{up}_NP")
        self.np_rigid = self._define(header, f"{up}_NP_RIGID")
        self.r = self._define(header, f"{up}_NU")
        self.model_hash = (self.dir / "MODEL_HASH").read_text().strip()

    @staticmethod
    def _define(header: str, name: str) -> int:
        for line in header.splitlines():
            parts = line.split()
            if len(parts) == 3 and parts[0] == "#define" and parts[1] == name:
                return int(parts[2])
        raise KeyError(name)

    def fn(self, name: str):
        return getattr(self.lib, f"{self.cname}_{name}")

    def ptr(self, a: np.ndarray):
        return self.ffi.cast("double *", self.ffi.from_buffer(a))


def load_library(topology, say: Callable[[str], None] | None = None, assembly: str | None = None) -> Library:
    """The compiled library of a model name (``"r2_n2-2"``) or ``Topology`` (process-wide cache);
    ``say(message)`` reports a derivation or a compilation; ``assembly``: "auto" (default), "symbolic", "noc" or "recursive" (see ``choose_assembly``)."""
    topo = _topology(topology)
    key = (topo.name, choose_assembly(topo, assembly))
    if key not in _LIBS:
        _LIBS[key] = Library(topo, say, key[1])
    return _LIBS[key]
