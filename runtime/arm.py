"""Physical description of an arm: links, tip bodies, hubs, damping, mode shapes (MODEL.md section 1).

``Arm`` is what the numeric path and (through ``parameter_vector``) the generated code evaluate.
Mode shapes and modal integrals are computed here, once per arm.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import List, Optional, Sequence

import numpy as np

from .modes import (ModalIntegrals, ModeShapes, clamped_free_modes, clamped_mass_modes,
                    modal_integrals, user_modes)

__all__ = ["Link", "Arm", "parameter_names"]

FAMILIES = ("clamped-mass", "clamped-free", "user")
TIP_LOADS = ("own", "distal")


@dataclass
class Link:
    length: float
    mass_per_length: float
    EI: float
    modes: int = 2
    mode_family: str = "clamped-mass"
    mode_tip_load: str = "own"
    tip_mass: float = 0.0
    tip_inertia: float = 0.0
    hub_inertia: float = 0.0
    joint_damping: float = 0.0
    damping_ratio: float = 0.0
    shapes: Optional[Sequence[str]] = None  # user family: expressions in x and L

    def __post_init__(self):
        for name in ("length", "mass_per_length", "EI"):
            v = getattr(self, name)
            if not np.isfinite(v) or v <= 0:
                raise ValueError(f"{name}: must be > 0, got {v}")
        for name in ("tip_mass", "tip_inertia", "hub_inertia", "joint_damping", "damping_ratio"):
            v = getattr(self, name)
            if not np.isfinite(v) or v < 0:
                raise ValueError(f"{name}: must be >= 0, got {v}")
        if int(self.modes) != self.modes or self.modes < 0:
            raise ValueError(f"modes: must be a whole number >= 0, got {self.modes}")
        if self.mode_family not in FAMILIES:
            raise ValueError(f"mode_family: must be one of {', '.join(FAMILIES)}, got {self.mode_family!r}")
        if self.mode_tip_load not in TIP_LOADS:
            raise ValueError(f"mode_tip_load: must be 'own' or 'distal', got {self.mode_tip_load!r}")
        if self.mode_family == "user":
            if not self.shapes or len(self.shapes) != self.modes:
                raise ValueError(f"shapes: the user family needs {self.modes} expressions, "
                                 f"got {0 if not self.shapes else len(self.shapes)}")


@dataclass
class Arm:
    links: List[Link]
    gravity: float = 0.0
    hub_inertia: float = 0.0          # shoulder hub, adds to link 1's hub_inertia
    model: str = "nonlinear"          # or "linear" (single link, MODEL.md section 7)
    _shapes: list = field(default_factory=list, repr=False)
    _integrals: list = field(default_factory=list, repr=False)
    _omega1: Optional[float] = field(default=None, repr=False)

    def __post_init__(self):
        if not self.links:
            raise ValueError("arm.link: at least one link is needed")
        if self.model not in ("nonlinear", "linear"):
            raise ValueError(f"model: must be 'nonlinear' or 'linear', got {self.model!r}")
        if self.model == "linear" and (len(self.links) != 1 or self.gravity != 0.0):
            raise ValueError("model: 'linear' is the horizontal single-link model (one link, gravity 0)")
        if self.hub_inertia < 0:
            raise ValueError(f"hub_inertia: must be >= 0, got {self.hub_inertia}")
        self._shapes, self._integrals = [], []
        for i, lk in enumerate(self.links):
            try:
                with np.errstate(over="raise", invalid="raise", divide="raise"):
                    self._shapes.append(self._mode_shapes(i))
                    self._integrals.append(modal_integrals(self._shapes[-1], lk.mass_per_length, lk.EI))
            except (ValueError, ArithmeticError) as exc:  # LinAlgError is a ValueError
                msg = str(exc)
                if msg.startswith(("shapes[", "modes:")):
                    raise ValueError(f"link[{i + 1}].{msg}") from None
                raise ValueError(f"link[{i + 1}]: the mode shapes cannot be computed for these values "
                                 f"({type(exc).__name__}: {msg}); check length, mass_per_length, EI and "
                                 "the tip load") from None

    # ---------------------------------------------------------------- topology
    @property
    def r(self) -> int:
        return len(self.links)

    @property
    def modes(self) -> tuple:
        return tuple(int(lk.modes) for lk in self.links)

    @property
    def nq(self) -> int:
        return self.r + sum(self.modes)

    def shapes(self, i: int) -> ModeShapes:
        return self._shapes[i]

    def integrals(self, i: int) -> ModalIntegrals:
        return self._integrals[i]

    def hub(self, i: int) -> float:
        return self.links[i].hub_inertia + (self.hub_inertia if i == 0 else 0.0)

    # ---------------------------------------------------------------- modes
    def boundary_tip_load(self, i: int):
        """(mass, rotary inertia) used in link ``i``'s clamped-mass boundary conditions."""
        lk = self.links[i]
        if lk.mode_tip_load == "own":
            return lk.tip_mass, lk.tip_inertia
        # all outboard bodies, arm stretched out, inertia about link i's tip
        mass, inertia, d = lk.tip_mass, lk.tip_inertia, 0.0
        for k in range(i + 1, self.r):
            o = self.links[k]
            inertia += self.hub(k)
            mrod = o.mass_per_length * o.length
            inertia += o.mass_per_length * ((d + o.length) ** 3 - d**3) / 3.0
            d += o.length
            mass += mrod + o.tip_mass
            inertia += o.tip_mass * d**2 + o.tip_inertia
        return mass, inertia

    def _mode_shapes(self, i: int) -> ModeShapes:
        lk = self.links[i]
        if lk.mode_family == "user":
            return user_modes(lk.length, list(lk.shapes))
        if lk.mode_family == "clamped-free":
            return clamped_free_modes(lk.length, lk.mass_per_length, lk.EI, lk.modes)
        mt, jt = self.boundary_tip_load(i)
        return clamped_mass_modes(lk.length, lk.mass_per_length, lk.EI, lk.modes, mt, jt)

    def link_frequencies(self, i: int) -> np.ndarray:
        """Natural frequencies (rad/s) of link ``i`` alone, clamped, carrying its own tip body (Ritz)."""
        from scipy.linalg import eigh
        mi, lk = self._integrals[i], self.links[i]
        if mi.n == 0:
            return np.zeros(0)
        Mll = mi.Phi + lk.tip_mass * np.outer(mi.phiL, mi.phiL) + lk.tip_inertia * np.outer(mi.dphiL, mi.dphiL)
        return np.sqrt(np.abs(eigh(mi.K, Mll, eigvals_only=True)))

    def rayleigh_beta(self, i: int) -> float:
        """``2 zeta_i / omega_1`` (3-9): the Rayleigh factor of link ``i``'s modal damping.

        ``omega_1`` is the arm's first flexible frequency with the joints free, ``eig((J_LL)_0 K_LL)``
        at the stretched-out configuration.  With it, thesis Chapter 3 Example 2's zeros come out
        within 1% (77.3, -71.7, -1.34 +- 52.3i against 77.58, -72.17, -1.31 +- 52.20i); with the
        clamped link's first frequency instead, they are 104, -53, -12.6 +- 50.8i.
        """
        lk = self.links[i]
        if lk.damping_ratio == 0.0 or lk.modes == 0:
            return 0.0
        if self._omega1 is None:
            from .analysis import frequencies
            undamped = Arm([replace(x, damping_ratio=0.0) for x in self.links], self.gravity,
                           self.hub_inertia, self.model)
            self._omega1 = 2 * np.pi * frequencies(undamped)["free_hz"][0]
        return 2.0 * lk.damping_ratio / self._omega1

    # ---------------------------------------------------------------- variants
    def rigid_counterpart(self) -> "Arm":
        """The same arm with every link rigid (same masses, tip bodies and hubs)."""
        return Arm([replace(lk, modes=0, shapes=None, mode_family="clamped-mass") for lk in self.links],
                   self.gravity, self.hub_inertia, "nonlinear")

    def with_links(self, **changes) -> "Arm":
        return Arm([replace(lk, **changes) for lk in self.links], self.gravity, self.hub_inertia, self.model)

    # ---------------------------------------------------------------- parameters
    def parameter_vector(self) -> np.ndarray:
        """Numeric parameter vector in the layout of ``codegen.symbols.parameter_layout``."""
        out: List[float] = []
        for i, lk in enumerate(self.links):
            mi = self._integrals[i]
            n = mi.n
            out += [lk.length, mi.m, mi.S, mi.I, *mi.a, *mi.b]
            out += [mi.Phi[j, k] for j in range(n) for k in range(j, n)]
            out += [mi.K[j, k] for j in range(n) for k in range(j, n)]
            out += [*mi.phiL, *mi.dphiL, lk.tip_mass, lk.tip_inertia, self.hub(i), lk.joint_damping,
                    self.rayleigh_beta(i)]
        out.append(self.gravity)
        return np.asarray(out, dtype=float)


def parameter_names(modes: Sequence[int]) -> List[str]:
    """Names of the parameter vector entries (same order as ``Arm.parameter_vector``)."""
    names: List[str] = []
    for i, n in enumerate(modes, start=1):
        names += [f"L{i}", f"m{i}", f"S{i}", f"I{i}"]
        names += [f"a{i}_{j + 1}" for j in range(n)] + [f"b{i}_{j + 1}" for j in range(n)]
        names += [f"Phi{i}_{j + 1}{k + 1}" for j in range(n) for k in range(j, n)]
        names += [f"K{i}_{j + 1}{k + 1}" for j in range(n) for k in range(j, n)]
        names += [f"phiL{i}_{j + 1}" for j in range(n)] + [f"dphiL{i}_{j + 1}" for j in range(n)]
        names += [f"mt{i}", f"Jt{i}", f"Ih{i}", f"cj{i}", f"beta{i}"]
    return names + ["g"]
