"""``flexlink generate``: models/*.toml -> generated/<model>/ (CSE'd C through Jinja templates).

A model file names a topology (``modes = [2, 2]``, ``gravity = false``).  The derivation is cached
on disk, keyed by the topology and a hash of the ``codegen/`` sources; the emitted files carry a
model hash over the topology, ``codegen/`` and ``templates/``; files whose text is unchanged are
not rewritten (derivations come from the cache, so an unchanged model costs only its CSE).  ``--check`` writes nothing, re-renders every model and
fails when any file would change (CI's staleness check).
"""
from __future__ import annotations

import hashlib
import os
import pickle
import sys
import time
import tomllib
from pathlib import Path
from typing import Dict, List

import sympy as sp

from .chain import ChainModel, Topology, chain_model, relative_substitution

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"
GENERATED = ROOT / "generated"
TEMPLATES = ROOT / "templates"

__all__ = ["derive", "render_model", "generate_main", "source_hash", "load_topology"]


def _hash_files(paths) -> str:
    h = hashlib.sha256()
    for p in sorted(paths):
        h.update(p.relative_to(ROOT).as_posix().encode())
        h.update(p.read_bytes())
    return h.hexdigest()


def source_hash(include_templates: bool = True) -> str:
    files = list((ROOT / "codegen").glob("*.py"))
    if include_templates:
        files += [p for p in TEMPLATES.rglob("*") if p.is_file()]
    return _hash_files(files)


def model_hash(topology: Topology, shash: str = None) -> str:
    """Hash of a generated model: its topology and the codegen/ + templates/ sources."""
    shash = shash or source_hash()
    return hashlib.sha256(f"{topology.name}|{shash}".encode()).hexdigest()[:16]


def cache_dir() -> Path:
    base = os.environ.get("FLEXLINK_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), "flexlink")
    return Path(base) / "derivations"


def derive(topology: Topology, progress=None) -> ChainModel:
    """The chain model of ``topology``, from the on-disk cache when the codegen sources match."""
    key = hashlib.sha256(f"{topology.name}|{source_hash(False)}".encode()).hexdigest()[:24]
    path = cache_dir() / f"{topology.name}-{key}.pkl"
    if path.is_file():
        try:
            with open(path, "rb") as fh:
                return pickle.load(fh)
        except Exception:  # a corrupt or foreign cache entry: derive again
            pass
    model = chain_model(topology, progress)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".{os.getpid()}.tmp")
    with open(tmp, "wb") as fh:
        pickle.dump(model, fh)
    os.replace(tmp, path)  # atomic: concurrent builders never see half a file
    return model


def load_topology(path: Path) -> Topology:
    raw = tomllib.loads(Path(path).read_text())
    unknown = set(raw) - {"modes", "gravity"}
    if unknown:
        raise ValueError(f"{path.name}: unknown key {sorted(unknown)[0]!r}")
    return Topology(tuple(raw["modes"]), bool(raw.get("gravity", False)))


# ----------------------------------------------------------------------------------- emission

def _c(expr) -> str:
    return sp.ccode(expr, standard="C99")


def _function(name: str, doc: str, exprs: List[sp.Expr], index: List[int], prelude) -> Dict:
    """One C function; ``prelude`` is ``[(symbol, rhs, depends_on)]`` in order, and only the
    entries the expressions need (directly or through later entries) are emitted."""
    temps, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("t"), optimizations="basic")
    ops = sum(sp.count_ops(e) for _, e in temps) + sum(sp.count_ops(e) for e in reduced)
    needed = set().union(*(sp.sympify(e).free_symbols for e in exprs)) if exprs else set()
    keep = []
    for sym, rhs, deps in reversed(prelude):
        if sym in needed:
            keep.append(f"const double {sym} = {rhs};")
            needed |= deps
    return {
        "name": name, "doc": doc, "ops": int(ops), "unpack": keep[::-1],
        "temps": [(str(s), _c(e)) for s, e in temps],
        "outputs": [(i, _c(e)) for i, e in zip(index, reduced)],
    }


def render_model(topology: Topology, model: ChainModel, model_hash: str, source: str) -> Dict[str, str]:
    """The generated files of one model, as ``{filename: text}``."""
    import jinja2

    name = topology.name.replace("-", "_")
    nq = len(model.q)
    sub = relative_substitution(model)
    prelude = [(s, f"p[{k}]", set()) for k, s in enumerate(model.params)]
    prelude += [(s, f"q[{k}]", set()) for k, s in enumerate(model.q)]
    prelude += [(s, f"qd[{k}]", set()) for k, s in enumerate(model.qd)]
    # absolute angles first, then their rates (the rates do not depend on the angles)
    prelude += [(s, _c(e), e.free_symbols) for s, e in sub.items() if not str(s).startswith("d")]
    prelude += [(s, _c(e), e.free_symbols) for s, e in sub.items() if str(s).startswith("d")]
    M, F, K = model.M, model.F, model.K
    upper = [(i, j) for i in range(nq) for j in range(i, nq)]
    functions = [
        _function("mass_matrix", "M(q), row-major nq x nq (qd unused)",
                  [M[i, j] for i, j in upper] + [M[i, j] for i, j in upper if i != j],
                  [i * nq + j for i, j in upper] + [j * nq + i for i, j in upper if i != j], prelude),
        _function("bias", "F(q, qd): Coriolis, centrifugal, gravity and damping, length nq",
                  list(F), list(range(nq)), prelude),
        _function("stiffness", "K = blockdiag(0, K_LL), row-major nq x nq (q, qd unused)",
                  list(K), list(range(nq * nq)), prelude),
    ]
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(TEMPLATES / "c"), keep_trailing_newline=True,
                             undefined=jinja2.StrictUndefined)
    ctx = dict(name=name, source=source, r=topology.r, modes=list(topology.modes),
               gravity=topology.gravity, model_hash=model_hash, nq=nq,
               coords=[str(c) for c in model.q], params=[str(s) for s in model.params], functions=functions)
    return {f"{name}.h": env.get_template("model.h.j2").render(**ctx),
            f"{name}.c": env.get_template("model.c.j2").render(**ctx)}


def generate_main(model_files=None, check: bool = False) -> int:
    files = [Path(f) for f in model_files] if model_files else sorted(MODELS.glob("*.toml"))
    if not files:
        print("flexlink generate: no model files", file=sys.stderr)
        return 2
    stale = []
    shash = source_hash()
    for i, f in enumerate(files, 1):
        try:
            topo = load_topology(f)
        except (ValueError, KeyError, tomllib.TOMLDecodeError) as exc:
            print(f"flexlink generate: {f}: {exc}", file=sys.stderr)
            return 2
        mhash = model_hash(topo, shash)
        out = GENERATED / f.stem
        t0 = time.perf_counter()
        model = derive(topo, progress=None if check else (lambda msg: print(f"    {msg}", flush=True)))
        t1 = time.perf_counter()
        texts = render_model(topo, model, mhash, f"models/{f.name}")
        texts["MODEL_HASH"] = mhash + "\n"
        if check:
            # compare every file byte for byte: a hand edit is as stale as an old hash
            differ = [n for n, t in texts.items() if not (out / n).is_file() or (out / n).read_text() != t]
            extra = [p.name for p in out.glob("*") if p.name not in texts] if out.is_dir() else []
            if differ or extra:
                stale.append(f.stem)
                print(f"[{i}/{len(files)}] {f.stem}: STALE ({', '.join(differ + extra)})")
            else:
                print(f"[{i}/{len(files)}] {f.stem}: current ({mhash})")
            continue
        out.mkdir(parents=True, exist_ok=True)
        written = []
        for name, text in texts.items():
            if not (out / name).is_file() or (out / name).read_text() != text:
                (out / name).write_text(text)
                written.append(name)
        what = f"wrote {', '.join(written)}" if written else "unchanged"
        print(f"[{i}/{len(files)}] {f.stem}: {what} (model {mhash}; derivation {t1 - t0:.1f} s, "
              f"emission {time.perf_counter() - t1:.1f} s)", flush=True)
    if stale:
        print(f"generated/ is stale for: {', '.join(stale)} (run 'make generate')", file=sys.stderr)
        return 1
    return 0
