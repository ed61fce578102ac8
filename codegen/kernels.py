"""The scalable path: one link's SFLMB terms as C kernels, the chain assembled numerically in C.

The full-chain path (``chain.chain_model``) expands the whole chain into one expression, whose size
grows roughly as ``nq^4``: fine for two links, minutes to emit and compile from four.  The thesis's
method is modular, and so is this path: sympy derives the terms of ONE link with ``n`` modes on a
moving base once (``sflmb``), as functions of that link's own coordinates and of its base's motion:

* ``body``: the link's SFLMB mass matrix ``M_i`` in ``[X0, Y0, th, lam]`` and its velocity and
  gravity terms ``h_i = C_i q_i' + G_i`` (with the base's velocity in ``q_i'``);
* ``tip``: the tip's offset from the base ``o = R(th) [L (- u_c(L)), sum phiL_j lam_j]``, its
  Jacobian ``J`` in ``[th, lam]`` and the velocity part of its acceleration ``J' [th', lam']``;
* ``pot``: the link's strain and gravity potential (for the energy output).

The hand-written C of ``templates/c/noc_chain.c`` then does numerically what ``chain.chain_model``
does symbolically: the constraints put each base at the previous tip, the natural orthogonal
complement ``T = dZ/dZ_D`` is built from the tip Jacobians, ``M^ = sum T_i' M_i T_i``,
``F^ = sum T_i' (M_i T_i' Z_D' + h_i)`` plus the joint and modal damping, and the relative-angle form
``M = P' M^ P``, ``F = P' F^`` by suffix sums.  The cost is O(r) kernels plus O(r nq^2) flops.

Kernels depend only on ``(modes, stiffening, gravity)``, so a ten-link arm of identical links
compiles one kernel.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from .chain import Topology, tip_offsets
from .emit import _dense, _function, _prelude
from .hashes import KERNEL_SOURCES  # re-exported: what the scalable path's model hash reads
from .sflmb import sflmb
from .symbols import link_symbols

__all__ = ["KERNEL_SOURCES", "KernelKey", "LinkLayout", "kernel_functions", "link_layouts"]


@dataclass(frozen=True)
class KernelKey:
    n: int
    gs: bool
    gravity: bool

    @property
    def cname(self) -> str:
        return f"k_n{self.n}{'_gs' if self.gs else ''}{'_g' if self.gravity else ''}"


@dataclass(frozen=True)
class LinkLayout:
    """Where link ``i``'s numbers are: its parameter slice in ``p`` and its coordinates in ``z``/``q``."""

    key: KernelKey
    po: int  # offset of the link's slice in p
    zo: int  # Z_D index of th_i (its lam follow)
    lo: int  # q index of lam_i1 (q = [theta_1..theta_r, Lambda])
    iL: int  # positions inside the slice
    iphiL: int
    idphiL: int
    iK: int
    icj: int
    ibeta: int
    np: int  # the slice's length


def link_layouts(topology: Topology, rigid: bool = False) -> list[LinkLayout]:
    """The link table of ``topology`` (``rigid``: the rigid counterpart, every link with 0 modes)."""
    out = []
    po = zo = 0
    lo = topology.r
    for i, (n, gs) in enumerate(zip(topology.modes, topology.stiffening)):
        if rigid:
            n, gs = 0, False
        ls = link_symbols(1, n, gs)
        names = [str(s) for s in ls.parameters()]
        idx = names.index
        out.append(
            LinkLayout(
                KernelKey(n, gs, topology.gravity),
                po,
                zo,
                lo,
                idx("L1"),
                idx("phiL1_1") if n else 0,
                idx("dphiL1_1") if n else 0,
                idx("K1_11") if n else 0,
                idx("cj1"),
                idx("beta1"),
                len(names),
            )
        )
        po += len(names)
        zo += 1 + n
        lo += n
    return out


def _kernel_exprs(key: KernelKey):
    ls = link_symbols(1, key.n, key.gs)
    blk = sflmb(ls, gravity=key.gravity)
    qd = sp.Matrix(ls.qd)
    h = (blk.C * qd + blk.G).applyfunc(sp.expand)
    own, down = [ls.th, *ls.lam], sp.Matrix([ls.dth, *ls.dlam])
    o = tip_offsets(ls, ls.th, ls.lam)
    J = o.jacobian(own)
    a = (J * down).jacobian(own) * down
    V = sp.expand(blk.V_strain + blk.V_gravity)
    return ls, blk.M, h, o, J, a, V


def _args(inputs, outputs) -> str:
    """The C argument list: the inputs ``[(C type, name)]``, then each output as ``double *name``."""
    return ", ".join(
        [f"{t}{n}" if t.endswith("*") else f"{t} {n}" for t, n in inputs] + [f"double *{n}" for n in outputs]
    )


# The kernels of one link, by name suffix: (doc, inputs [(C type, name)], output arrays).  The C function
# takes the inputs then the outputs; the CasADi form takes the inputs (``pyargs``) and returns the
# outputs (``arrays``, with their sizes).  The docs with {n} and {size} are filled per key.
KERNEL_TABLE = {
    "body": (
        "SFLMB M (full, {size}x{size}) and h = C q' + G of one link with {n} modes",
        [("const double *", "pl"), ("double", "g"), ("const double *", "x"), ("const double *", "v")],
        ("M", "h"),
    ),
    "tip": (
        "tip offset o, its Jacobian J in [th, lam] (2 x (1+n)) and J' [th', lam']",
        [("const double *", "pl"), ("const double *", "x"), ("const double *", "xd")],
        ("o", "J", "a"),
    ),
    "pot": (
        "strain and gravity potential of the link on its base b = [X0, Y0]",
        [("const double *", "pl"), ("double", "g"), ("const double *", "b"), ("const double *", "x")],
        ("V",),
    ),
}


def kernel_functions(keys) -> list[dict]:
    """The emitted kernel functions (``generate._function`` dicts, CSE'd) of every key, in order."""
    fns = []
    for key in sorted(set(keys), key=lambda k: (k.n, k.gs, k.gravity)):
        ls, M, h, o, J, a, V = _kernel_exprs(key)
        pl = ls.parameters()
        x = [ls.th, *ls.lam]
        v = [ls.dX0, ls.dY0, ls.dth, *ls.dlam]
        xd = [ls.dth, *ls.dlam]
        parts = {
            "body": (_dense("M", M) + _dense("h", h), {"pl": pl, "x": x, "v": v}),
            "tip": (_dense("o", o) + _dense("J", J) + _dense("a", a), {"pl": pl, "x": x, "xd": xd}),
            "pot": (_dense("V", sp.Matrix([V])), {"pl": pl, "b": [ls.X0, ls.Y0], "x": x}),
        }
        for kind, (doc, inputs, outputs) in KERNEL_TABLE.items():
            exprs, arrays = parts[kind]
            f = _function(
                f"{key.cname}_{kind}",
                doc.format(n=key.n, size=M.shape[0]),
                _args(inputs, outputs),
                exprs,
                _prelude(arrays),
                static=True,
            )
            sizes: dict[str, int] = {}
            for arr, i, _ in f["outputs"]:
                sizes[arr] = max(sizes.get(arr, 0), i + 1)
            f["arrays"] = [(name, sizes.get(name, 0)) for name in outputs]  # the CasADi form returns these
            f["pyargs"] = ", ".join(name for _, name in inputs)  # and takes these
            fns.append(f)
    return fns
