"""``flexlink generate``: models/*.toml -> generated/<model>/ (CSE'd C through Jinja templates).

A model file names a topology (``modes = [2, 2]``, ``gravity = false``).  The derivation is cached
on disk, keyed by the topology and a hash of the ``codegen/`` sources; the emitted files carry a
model hash over the topology, ``codegen/`` and ``templates/``; files whose text is unchanged are
not rewritten (derivations come from the cache, so an unchanged model costs only its CSE).  ``--check`` writes nothing, re-renders every model and
fails when any file would change (CI's staleness check).
"""

from __future__ import annotations

import os
import pickle
import sys
import time
import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import sympy as sp

from .chain import ChainModel, Topology, chain_model, relative_substitution
from .data import data_path, installed
from .emit import _c, _composed, _cse, _dense, _function, _prelude, _py, _symmetric

# the hashes and their tables live in a module without sympy (the runtime computes them); re-exported
from .hashes import (  # noqa: F401
    BACKEND_TEMPLATES,
    DERIVATION_SOURCES,
    EMISSION_SOURCES,
    NOC_TEMPLATES,
    RECURSIVE_SOURCES,
    cache_dir,
    derivation_key,
    model_hash,
    source_hash,
)

# a source checkout's top-level folders, or the installed package data (codegen/data.py)
MODELS = data_path("models")
GENERATED = data_path("generated")
TEMPLATES = data_path("templates")
CODEGEN = Path(__file__).resolve().parent

__all__ = ["derive", "generate_main", "load_topology", "render_model", "source_hash"]


def _load_cached(path: Path) -> ChainModel | None:
    """The chain model pickled at ``path``, or None where there is none or it does not load."""
    if not path.is_file():
        return None
    try:
        with open(path, "rb") as fh:
            return pickle.load(fh)
    # a corrupt or truncated entry (UnpicklingError, EOFError, the errors of a garbled opcode stream:
    # ValueError, TypeError, IndexError, KeyError), or one pickled by other sources (a class or module
    # that no longer exists): derive again
    except (
        OSError,
        EOFError,
        pickle.UnpicklingError,
        ValueError,
        TypeError,
        IndexError,
        KeyError,
        AttributeError,
        ImportError,
    ):
        return None


def derive(topology: Topology, say: Callable[[str], None] | None = None) -> ChainModel:
    """The chain model of ``topology``, from the on-disk cache when the codegen sources match
    (``say(message)``: the derivation's stage lines when it runs)."""
    key = derivation_key(topology)
    path = cache_dir() / f"{topology.name}-{key}.pkl"
    cached = _load_cached(path)
    if cached is not None:
        return cached
    model = chain_model(topology, say)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".{os.getpid()}.tmp")
    with open(tmp, "wb") as fh:
        pickle.dump(model, fh)
    os.replace(tmp, path)  # atomic: concurrent builders never see half a file
    return model


def load_topology(path: Path) -> Topology:
    raw = tomllib.loads(Path(path).read_text())
    unknown = set(raw) - {"modes", "gravity", "geometric_stiffening"}
    if unknown:
        raise ValueError(f"{path.name}: unknown key {min(unknown)!r}")
    gs = raw.get("geometric_stiffening", ())
    if isinstance(gs, bool):
        gs = (gs,) * len(raw["modes"])
    return Topology(tuple(raw["modes"]), bool(raw.get("gravity", False)), tuple(gs))


# ----------------------------------------------------------------------------------- emission


@dataclass(frozen=True)
class Backend:
    """An emission target: a printer (sympy expression -> source text; array references such as
    ``p[3]`` pass through) and its templates (``{output file: template}``, ``{name}`` the model's C name)."""

    name: str
    printer: Callable[[object], str]
    templates: dict[str, str]


# The one table of emission backends: a new target is a printer, its templates and a row here.
# (its templates are in hashes.BACKEND_TEMPLATES, which the model hash reads)
BACKENDS: dict[str, Backend] = {
    name: Backend(name, {"c": _c, "casadi": _py}[name], t) for name, t in BACKEND_TEMPLATES.items()
}


QQP = "const double *q, const double *qd, const double *p, double *out"
ZZP = "const double *z, const double *zd, const double *p, double *out"
TERMS = "const double *q, const double *qd, const double *u, const double *p, double *M, double *b"


def _API(nq: int, r: int):
    """The functions every emitted model has: ``(name, doc, args, static, batch output size or 0)``.
    The symbolic path emits each from its expression; the scalable path implements the same ones."""
    ZT = TERMS.replace("*q, const double *qd", "*z, const double *zd")
    return [
        ("mass_matrix", "M(q), row-major nq x nq (qd unused)", QQP, False, nq * nq),
        ("bias", "F(q, qd): Coriolis, centrifugal, gravity and damping, length nq", QQP, False, nq),
        ("stiffness", "K = blockdiag(0, K_LL), row-major nq x nq (q, qd unused)", QQP, False, nq * nq),
        ("input_matrix", "B = [I; 0], row-major nq x r (q, qd unused)", QQP, False, nq * r),
        ("terms", "M (lower triangle, row-major nq x nq) and b = B u - F - K q: M q'' = b", TERMS, True, 0),
        ("energy", "T + V: kinetic, strain and gravity energy (1 value)", QQP, False, 1),
        ("tips", "tip positions of every link, [x_1, y_1, ..., x_r, y_r]", QQP, False, 2 * r),
        ("tip_velocities", "tip velocities of every link, [vx_1, vy_1, ..., vx_r, vy_r]", QQP, False, 2 * r),
        ("end_effector", "end-effector position and velocity [x, y, vx, vy]", QQP, False, 4),
        ("shadow", "end effector of the rigid arm at the same joint angles [x, y]", QQP, False, 2),
        ("chord", "chord angles r = theta + W Lambda (length r)", QQP, False, r),
        ("abs_mass_matrix", "M^(Z_D) (2-54), absolute coordinates z = Z_D, row-major", ZZP, False, nq * nq),
        ("abs_bias", "F^(Z_D, Z_D') (2-54), absolute coordinates, length nq", ZZP, False, nq),
        ("abs_stiffness", "K^ (2-54), absolute coordinates, row-major nq x nq", ZZP, False, nq * nq),
        ("abs_input_matrix", "B^(Z_D) (2-37 ... 2-41), absolute coordinates, row-major nq x r", ZZP, False, nq * r),
        ("abs_terms", "M^ (lower triangle) and b = B^ u - F^ - K^ z: M^ z'' = b", ZT, True, 0),
        (
            "rigid_terms",
            "the rigid counterpart (modes 0, parameters p_rigid): M (full) and F",
            "const double *q, const double *qd, const double *p, double *M, double *F",
            False,
            0,
        ),
    ]


# ``terms`` is M (lower triangle) and b = B u - F - K q: built from the CSE of ``mass_matrix`` and of
# ``bias``, run once each, plus a light CSE pass over the result (emit._composed).  Before, ``terms``
# CSE'd M and F a second time: a quarter of the emission's CPU time for r = 2 and 3, and more ops in
# ``terms`` (bench/RESULTS.md).  The functions it reuses are emitted exactly as before.
# {composed: (its M, its F)}
COMPOSED = {"terms": ("mass_matrix", "bias"), "abs_terms": ("abs_mass_matrix", "abs_bias")}


def model_functions(
    topology: Topology, model: ChainModel, rigid: ChainModel, relative_angles: bool = True, shared_cse: bool = True
) -> list[dict]:
    """Every emitted function of one model (the C and CasADi templates render the same list).

    ``relative_angles=False`` emits every function in the absolute angles (the form before the
    rotation-invariant rewrite; bench/scaling.py measures both).  ``shared_cse=False`` CSEs ``terms``
    and ``abs_terms`` on their own, M and F a second time (the emission before; bench/emission.py)."""
    from .outputs import chain_outputs

    nq, r = len(model.q), topology.r
    u = [sp.Symbol(f"u{k + 1}", real=True) for k in range(r)]
    U = sp.Matrix(u)

    # Rotating the whole arm changes neither its inertia nor (without gravity) its velocity and damping
    # terms, so those are emitted in the angles relative to link 1, rth_i = th_i - th_1 (th_1 = 0):
    # cos(th2 - th1) instead of its expansion, about 40% fewer ops for two links (bench/RESULTS.md).
    # rth_i is computed directly from q (or as z_i - z_1), never by rounding th_i first.
    rth = {ls.th: sp.Symbol(f"rth{ls.i}", real=True) for ls in model.links[1:]}

    def invariant(expr):
        th1 = model.links[0].th
        sub = {th1: 0, **rth}
        return expr.subs(sub).applyfunc(sp.expand) if isinstance(expr, sp.MatrixBase) else sp.expand(expr.subs(sub))

    def relative(m: ChainModel, with_u: bool):
        sub = relative_substitution(m)
        arrays = {"p": m.params, "q": m.q, "qd": m.qd}
        if with_u:
            arrays["u"] = u
        # absolute angles first, then their rates (the rates do not depend on the angles)
        extra = [(s, e) for s, e in sub.items() if not str(s).startswith("d")]
        extra += [(s, e) for s, e in sub.items() if str(s).startswith("d")]
        th1 = m.links[0].th
        extra += [(rth[ls.th], sp.expand(sub[ls.th] - sub[th1])) for ls in m.links[1:]]
        return _prelude(arrays, extra)

    rel, rel_u = relative(model, False), relative(model, True)
    rth_abs = [(rth[ls.th], ls.th - model.links[0].th) for ls in model.links[1:]]
    absolute = _prelude({"p": model.params, "z": model.ZD, "zd": model.ZDd}, rth_abs)
    absolute_u = _prelude({"p": model.params, "z": model.ZD, "zd": model.ZDd, "u": u}, rth_abs)
    # what is invariant: M always; the velocity and damping terms, and the energy, without gravity
    inv = invariant if relative_angles else (lambda e: e)
    invF = invariant if relative_angles and not topology.gravity else (lambda e: e)
    q, z = sp.Matrix(model.q), sp.Matrix(model.ZD)
    outs = chain_outputs(model)
    rigid_u = relative(rigid, False)
    Minv, MDinv = inv(model.M), inv(model.M_D)
    Finv, FDinv = invF(model.F), invF(model.F_D)
    body = {  # lazily: a composed function needs only its linear part
        "mass_matrix": lambda: (_symmetric("out", Minv), rel),
        "bias": lambda: (_dense("out", Finv), rel),
        "stiffness": lambda: (_dense("out", model.K), rel),
        "input_matrix": lambda: (_dense("out", model.B), rel),
        "terms": lambda: (
            _symmetric("M", Minv, lower_only=True) + _dense("b", invF(model.B * U - model.F - model.K * q)),
            rel_u,
        ),
        "energy": lambda: (_dense("out", invF(outs["energy"])), rel),
        "tips": lambda: (_dense("out", outs["tips"]), rel),
        "tip_velocities": lambda: (_dense("out", outs["tip_velocities"]), rel),
        "end_effector": lambda: (_dense("out", outs["end_effector"]), rel),
        "shadow": lambda: (_dense("out", outs["shadow"]), rel),
        "chord": lambda: (_dense("out", outs["chord"]), rel),
        "abs_mass_matrix": lambda: (_symmetric("out", MDinv), absolute),
        "abs_bias": lambda: (_dense("out", FDinv), absolute),
        "abs_stiffness": lambda: (_dense("out", model.K_D), absolute),
        "abs_input_matrix": lambda: (_dense("out", model.B_D), absolute),
        "abs_terms": lambda: (
            _symmetric("M", MDinv, lower_only=True) + _dense("b", invF(model.B_D * U - model.F_D - model.K_D * z)),
            absolute_u,
        ),
        "rigid_terms": lambda: (_symmetric("M", inv(rigid.M)) + _dense("F", invF(rigid.F)), rigid_u),
    }
    # b = lin - F with lin = B u - K q (the same invariant rewrite as F: it is linear)
    linear = {
        "terms": (lambda: invF(model.B * U - model.K * q), Minv, rel_u),
        "abs_terms": (lambda: invF(model.B_D * U - model.K_D * z), MDinv, absolute_u),
    }
    cses: dict[str, Any] = {}
    fns: list[Any] = []
    for name, doc, args, static, batch in _API(nq, r):
        if shared_cse and name in COMPOSED:
            (tM, rM), (tF, rF) = (cses[n] for n in COMPOSED[name])
            lin, Mx, prelude = linear[name]
            lin = lin()
            lower = _symmetric("M", Mx, lower_only=True)  # the first entries of mass_matrix's outputs
            pieces = [
                (tM, [(arr, i, e) for (arr, i, _), e in zip(lower, rM)]),
                (tF, [("b", k, lin[k] - e) for k, e in enumerate(rF)]),
            ]
            free = [e for _, _, e in lower] + list(lin) + [e for _, _, e in body[COMPOSED[name][1]]()[0]]
            fns.append(_composed(name, doc, args, pieces, free, prelude, static=static, batch_size=batch))
            continue
        outputs, prelude = body[name]()
        cses[name] = _cse(outputs)
        fns.append(_function(name, doc, args, outputs, prelude, static=static, batch_size=batch, cse=cses[name]))
    return fns


# The symbolic model's C is compiled as this many translation units in parallel (both cores of a small
# machine; runtime/backends/build.py).  The static functions (terms, abs_terms, rigid_terms) go with
# the runtime that calls them into unit 0, about half of the ops; more units would not shorten that one.
COMPILE_UNITS = 2


def assign_units(functions: list[dict], units: int = COMPILE_UNITS) -> None:
    """Set ``f["unit"]`` of every function: static ones in unit 0, then the others largest first,
    each into the unit with the fewest ops so far (deterministic: ties by the list's order)."""
    load = [0] * units
    order = sorted(range(len(functions)), key=lambda k: (not functions[k]["static"], -functions[k]["ops"], k))
    for k in order:
        f = functions[k]
        f["unit"] = 0 if f["static"] else min(range(units), key=lambda u: (load[u], u))
        load[f["unit"]] += f["ops"]


def render_model(
    topology: Topology,
    model: ChainModel,
    model_hash: str,
    source: str,
    rigid: ChainModel | None = None,
    relative_angles: bool = True,
    shared_cse: bool = True,
) -> dict[str, str]:
    """The generated files of one model, as ``{filename: text}``."""
    import jinja2

    if rigid is None:
        rigid = derive(Topology((0,) * topology.r, topology.gravity))
    name = topology.name.replace("-", "_")
    nq = len(model.q)
    functions = model_functions(topology, model, rigid, relative_angles, shared_cse)
    assign_units(functions)
    ctx = {
        "name": name,
        "source": source,
        "r": topology.r,
        "modes": list(topology.modes),
        "gravity": topology.gravity,
        "model_hash": model_hash,
        "nq": nq,
        "coords": [str(c) for c in model.q],
        "abs_coords": [str(c) for c in model.ZD],
        "params": [str(s) for s in model.params],
        "rigid_params": [str(s) for s in rigid.params],
        "functions": functions,
        "units": COMPILE_UNITS,
    }
    texts = {}
    for backend in BACKENDS.values():
        env = jinja2.Environment(
            loader=jinja2.FileSystemLoader(TEMPLATES), keep_trailing_newline=True, undefined=jinja2.StrictUndefined
        )
        env.filters["code"] = backend.printer
        for pattern, template in backend.templates.items():
            texts[pattern.format(name=name)] = env.get_template(template).render(**ctx)
    return texts


def render_noc_model(topology: Topology, model_hash: str, source: str) -> dict[str, str]:
    """The scalable path's files of ``topology``: one-link kernels, the chain assembled in C."""
    import jinja2

    from .kernels import kernel_functions, link_layouts

    name = topology.name.replace("-", "_")
    links, rigid_links = link_layouts(topology), link_layouts(topology, rigid=True)
    kernels = kernel_functions([l.key for l in links + rigid_links])
    nq = sum(1 + n for n in topology.modes)
    coords = [f"q{i + 1}" for i in range(topology.r)] + [
        f"lam{i + 1}_{j + 1}" for i, n in enumerate(topology.modes) for j in range(n)
    ]
    abs_coords = [
        c for i, n in enumerate(topology.modes) for c in [f"th{i + 1}"] + [f"lam{i + 1}_{j + 1}" for j in range(n)]
    ]
    from .symbols import link_symbols, parameter_layout

    params = parameter_layout(
        [link_symbols(i + 1, n, gs) for i, (n, gs) in enumerate(zip(topology.modes, topology.stiffening))]
    )
    rigid_params = parameter_layout([link_symbols(i + 1, 0) for i in range(topology.r)])
    functions = [
        {"name": n, "doc": d, "args": a, "static": st, "batch": b, "ops": "assembled in C from the kernels"}
        for n, d, a, st, b in _API(nq, topology.r)
    ]
    ctx = {
        "name": name,
        "source": source,
        "r": topology.r,
        "modes": list(topology.modes),
        "gravity": topology.gravity,
        "model_hash": model_hash,
        "nq": nq,
        "coords": coords,
        "abs_coords": abs_coords,
        "params": [str(s) for s in params],
        "rigid_params": [str(s) for s in rigid_params],
        "functions": functions,
        "kernels": kernels,
        "links": links,
        "rigid_links": rigid_links,
        "nmax": max(topology.modes),
        "units": 1,
    }
    env = jinja2.Environment(
        loader=jinja2.FileSystemLoader(TEMPLATES), keep_trailing_newline=True, undefined=jinja2.StrictUndefined
    )
    out = {}
    for pattern, t in NOC_TEMPLATES.items():
        env.filters["code"] = _py if t.startswith("casadi/") else _c
        out[pattern.format(name=name)] = env.get_template(t).render(**ctx)
    return out


def generate_main(model_files=None, check: bool = False, force: bool = False) -> int:
    if installed() and not check:
        print(
            "flexlink generate: this is an installed copy, whose generated/ is read-only; run it in a "
            "source checkout (models not in generated/ are derived into the cache on first use)",
            file=sys.stderr,
        )
        return 2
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
        if (
            not check
            and not force
            and (out / "MODEL_HASH").is_file()
            and (out / "MODEL_HASH").read_text().strip() == mhash
        ):
            print(f"[{i}/{len(files)}] {f.stem}: unchanged (model hash {mhash}; --force re-emits)", flush=True)
            continue
        t0 = time.perf_counter()
        model = derive(topo, say=None if check else (lambda msg: print(f"    {msg}", flush=True)))
        t1 = time.perf_counter()
        texts = render_model(topo, model, mhash, f"models/{f.name}")
        texts["MODEL_HASH"] = mhash + "\n"
        if check:
            # compare every file byte for byte: a hand edit is as stale as an old hash
            differ = [n for n, t in texts.items() if not (out / n).is_file() or (out / n).read_text() != t]
            extra = (
                [p.name for p in out.glob("*") if p.name not in texts and p.name != "__pycache__"]
                if out.is_dir()
                else []
            )  # bytecode of the CasADi module is not an emitted file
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
        print(
            f"[{i}/{len(files)}] {f.stem}: {what} (model {mhash}; derivation {t1 - t0:.1f} s, "
            f"emission {time.perf_counter() - t1:.1f} s)",
            flush=True,
        )
    if stale:
        print(f"generated/ is stale for: {', '.join(stale)} (run 'make generate')", file=sys.stderr)
        return 1
    return 0
