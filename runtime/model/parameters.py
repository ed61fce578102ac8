"""The runtime parameter vector of a generated model: an arm's values in the layout of
``flexlink.codegen.symbols.parameter_layout`` (documented in every generated header)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .arm import Arm
from .numeric import rayleigh_factors

__all__ = ["parameter_names", "parameter_vector"]


def parameter_vector(arm: Arm) -> np.ndarray:
    """Numeric parameter vector of ``arm`` (the order of ``parameter_names(arm.modes)``)."""
    betas = rayleigh_factors(arm)
    out: list[float] = []
    for i, lk in enumerate(arm.links):
        mi = arm.integrals(i)
        n = mi.n
        out += [lk.length, mi.m, mi.S, mi.I, *mi.a, *mi.b]
        out += [mi.Phi[j, k] for j in range(n) for k in range(j, n)]
        out += [mi.K[j, k] for j in range(n) for k in range(j, n)]
        out += [*mi.phiL, *mi.dphiL, lk.tip_mass, lk.tip_inertia, arm.hub(i), lk.joint_damping, betas[i]]
        gs = arm.gs_integrals(i)
        if gs is not None:  # geometric stiffening: the three foreshortening matrices (upper triangles)
            for A in gs:
                out += [A[j, k] for j in range(n) for k in range(j, n)]
    out.append(arm.gravity)
    return np.asarray(out, dtype=float)


def parameter_names(modes: Sequence[int], stiffening: Sequence[bool] = ()) -> list[str]:
    """Names of the parameter vector entries (same order as ``parameter_vector``)."""
    names: list[str] = []
    gs = list(stiffening) or [False] * len(modes)
    for i, n in enumerate(modes, start=1):
        names += [f"L{i}", f"m{i}", f"S{i}", f"I{i}"]
        names += [f"a{i}_{j + 1}" for j in range(n)] + [f"b{i}_{j + 1}" for j in range(n)]
        names += [f"Phi{i}_{j + 1}{k + 1}" for j in range(n) for k in range(j, n)]
        names += [f"K{i}_{j + 1}{k + 1}" for j in range(n) for k in range(j, n)]
        names += [f"phiL{i}_{j + 1}" for j in range(n)] + [f"dphiL{i}_{j + 1}" for j in range(n)]
        names += [f"mt{i}", f"Jt{i}", f"Ih{i}", f"cj{i}", f"beta{i}"]
        if gs[i - 1] and n:
            for c in ("Dg", "Eg", "PsiL"):
                names += [f"{c}{i}_{j + 1}{k + 1}" for j in range(n) for k in range(j, n)]
    return names + ["g"]
