"""The recursive path: the scalable path's model with its forward dynamics by the articulated-body recursion.

The emitted model is the scalable path's (``generate.render_noc_model``: one-link SFLMB kernels, every
function of the model API assembled in C), plus ``templates/c/aba_chain.c``: the forward dynamics as one
backward sweep of articulated inertias and bias forces over each link's joint-plus-modes block and one
forward sweep of accelerations, O(r) instead of the dense M and its O(nq^3) factorization
(docs/recursive.md).  The runtime takes the model's ``forward_dynamics`` in place of its own, so the
simulation loops and batches run on the recursion.  The CasADi module is the scalable path's with the
same recursion on SX as its ``forward_dynamics`` (``templates/casadi/aba_chain.py``).

Its own files, so that the symbolic and scalable models' hashes do not move with it.
"""

from __future__ import annotations

from .chain import Topology
from .generate import RECURSIVE_SOURCES, TEMPLATES, model_hash, render_noc_model

__all__ = ["RECURSIVE_TEMPLATES", "recursive_model_hash", "render_recursive_model"]

RECURSIVE_TEMPLATES = RECURSIVE_SOURCES[1:]  # the C model, the C recursion, the CasADi recursion


def recursive_model_hash(topology: Topology) -> str:
    """Hash of the recursive path's model: its topology, the scalable path's sources and its own
    (``generate.model_hash(topology, assembly="recursive")``)."""
    return model_hash(topology, assembly="recursive")


def render_recursive_model(topology: Topology, model_hash: str, source: str) -> dict[str, str]:
    """The recursive path's files of ``topology``: the scalable path's, its C and CasADi with the recursion."""
    import jinja2

    texts = render_noc_model(topology, model_hash, source)
    name = topology.name.replace("-", "_")
    env = jinja2.Environment(
        loader=jinja2.FileSystemLoader(TEMPLATES), keep_trailing_newline=True, undefined=jinja2.StrictUndefined
    )
    texts[f"{name}.c"] = env.get_template(RECURSIVE_TEMPLATES[0]).render(
        base=texts[f"{name}.c"], name=name, r=topology.r
    )
    inverse = (
        "/* recursive path: the inverse dynamics M q'' + F (K q left out), recursive Newton-Euler, O(r) */\n"
        f"void {name}_inverse_dynamics(const double *q, const double *qd, const double *qdd, const double *p, "
        "double *out);\n"
    )
    texts[f"{name}.cdef"] += inverse
    # declared in the header too: cffi's stub includes it and calls the function (undeclared, C99 compilers
    # warn of an implicit declaration and newer ones refuse it)
    header = texts[f"{name}.h"]
    guard = header.rindex("#endif")
    texts[f"{name}.h"] = header[:guard] + inverse + "\n" + header[guard:]
    # the CasADi module: the scalable path's, with the same recursion on SX as its forward dynamics
    texts[f"{name}_casadi.py"] += env.get_template(RECURSIVE_TEMPLATES[2]).render()
    return texts
