"""Physical description of an arm: links, tip bodies, hubs, damping, mode shapes.

``Arm`` is what the numeric path and (through ``parameters.parameter_vector``) the generated code evaluate.
Mode shapes and modal integrals are computed here, once per arm.
"""

from __future__ import annotations

import contextlib
import contextvars
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from flexlink.codegen.topology import Topology

from .modes import (
    ModalIntegrals,
    ModeShapes,
    clamped_free_modes,
    clamped_mass_modes,
    modal_integrals,
    slewing_modes,
    stiffening_integrals,
    user_modes,
)

__all__ = ["Arm", "Link", "mode_checks_skipped"]

# the finite-element cross-check of the root finding (clamped-mass and slewing families) costs far more
# than the roots themselves; an optimiser that rebuilds one arm at nearby values (identify's central
# differences of the parameter map) checks the first arm and skips the check for its neighbours
_MODE_CHECK: contextvars.ContextVar = contextvars.ContextVar("flexlink_mode_check", default=True)


@contextlib.contextmanager
def mode_checks_skipped() -> Iterator[None]:
    """Arms built inside the block skip the FE cross-check of their mode-shape roots."""
    token = _MODE_CHECK.set(False)
    try:
        yield
    finally:
        _MODE_CHECK.reset(token)


FAMILIES = ("clamped-mass", "clamped-free", "slewing", "user")
TIP_LOADS = ("own", "distal")


@dataclass
class Link:
    """One link: a uniform beam from its joint to its tip (SI units; the scenario's ``[[arm.link]]``).

    ``length`` m, ``mass_per_length`` kg/m (``rho A``), ``EI`` N m^2 (bending in the plane of
    motion), ``modes`` assumed modes (0: rigid), ``mode_family`` ``"clamped-mass"`` |
    ``"clamped-free"`` | ``"user"`` (with ``shapes``, expressions in ``x`` and ``L``),
    ``mode_tip_load`` ``"own"`` | ``"distal"``, ``tip_mass`` kg and ``tip_inertia`` kg m^2 (the tip
    body), ``hub_inertia`` kg m^2 (at the joint), ``joint_damping`` N m s/rad, ``damping_ratio``
    (modal, Rayleigh).  Invalid values raise ``ValueError`` naming the field.
    """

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
    shapes: Sequence[str] | None = None  # user family: expressions in x and L
    geometric_stiffening: bool = False  # foreshortening terms (centrifugal / axial / gravity pre-stress)

    def __post_init__(self) -> None:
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
        if not isinstance(self.geometric_stiffening, bool):
            # Link's contract: every bad field raises ValueError naming it (what the scenario loader and
            # API callers catch), a wrong type included
            raise ValueError(  # noqa: TRY004
                f"geometric_stiffening: must be true or false, got {self.geometric_stiffening!r}"
            )
        if self.mode_family == "user" and (not self.shapes or len(self.shapes) != self.modes):
            raise ValueError(
                f"shapes: the user family needs {self.modes} expressions, "
                f"got {0 if not self.shapes else len(self.shapes)}"
            )


@dataclass
class Arm:
    """A planar serial arm: ``links`` from the shoulder out, ``gravity`` m/s^2 along ``-y``,
    ``hub_inertia`` kg m^2 of the shoulder (added to link 1's), ``model`` ``"nonlinear"`` or
    ``"linear"`` (the linearized single link).  ``r`` links, ``modes`` per link, ``nq = r + sum(modes)``
    coordinates ``q = [theta_1..theta_r, lambda_11, ...]``; the mode shapes and modal integrals are
    computed on construction.
    """

    links: list[Link]
    gravity: float = 0.0
    hub_inertia: float = 0.0  # shoulder hub, adds to link 1's hub_inertia
    model: str = "nonlinear"  # or "linear" (the linearized horizontal single link)
    _shapes: list[ModeShapes] = field(default_factory=list, repr=False)
    _integrals: list[ModalIntegrals] = field(default_factory=list, repr=False)

    def __post_init__(self) -> None:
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
                raise ValueError(
                    f"link[{i + 1}]: the mode shapes cannot be computed for these values "
                    f"({type(exc).__name__}: {msg}); check length, mass_per_length, EI and "
                    "the tip load"
                ) from None
        if any(self.stiffening) and self.model == "linear":
            raise ValueError("geometric_stiffening: needs the nonlinear model (model = 'nonlinear')")
        self._gs_integrals = [
            stiffening_integrals(s, lk.mass_per_length) if g else None
            for s, lk, g in zip(self._shapes, self.links, self.stiffening)
        ]

    # ---------------------------------------------------------------- topology
    @property
    def r(self) -> int:
        return len(self.links)

    @property
    def modes(self) -> tuple[int, ...]:
        return tuple(int(lk.modes) for lk in self.links)

    @property
    def stiffening(self) -> tuple[bool, ...]:
        """Per link: geometric stiffening on (only for links with modes)."""
        return tuple(bool(lk.geometric_stiffening) and int(lk.modes) > 0 for lk in self.links)

    def topology(self) -> Topology:
        """The generated model this arm runs on (``.name``: ``r2_n2-2``, ...): modes per link, gravity
        on or off, the stiffening flags.  The one place an arm becomes a ``Topology``."""
        from flexlink.codegen.topology import Topology

        return Topology(self.modes, bool(self.gravity), self.stiffening)

    def gs_integrals(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """``(Dg, Eg, PsiL)`` of link ``i`` (``flexlink.runtime.modes.stiffening_integrals``), or None."""
        return self._gs_integrals[i]

    @property
    def nq(self) -> int:
        return self.r + sum(self.modes)

    def shapes(self, i: int) -> ModeShapes:
        return self._shapes[i]

    def integrals(self, i: int) -> ModalIntegrals:
        return self._integrals[i]

    def tip_matrix(self) -> np.ndarray:
        """``W`` (r x nq): ``W q`` are the links' tip deflections in their base frames,
        ``w_i(L_i) = sum_j phi_ij(L_i) lam_ij``."""
        W = np.zeros((self.r, self.nq))
        k = self.r
        for i, n in enumerate(self.modes):
            if n:
                W[i, k : k + n] = self.integrals(i).phiL
            k += n
        return W

    def hub(self, i: int) -> float:
        return self.links[i].hub_inertia + (self.hub_inertia if i == 0 else 0.0)

    # ---------------------------------------------------------------- modes
    def boundary_tip_load(self, i: int) -> tuple[float, float]:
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
            return user_modes(lk.length, list(lk.shapes or ()))  # validated: one per mode
        if lk.mode_family == "clamped-free":
            return clamped_free_modes(lk.length, lk.mass_per_length, lk.EI, lk.modes)
        mt, jt = self.boundary_tip_load(i)
        if lk.mode_family == "slewing":
            return slewing_modes(
                lk.length, lk.mass_per_length, lk.EI, lk.modes, self.hub(i), mt, jt, check=_MODE_CHECK.get()
            )
        return clamped_mass_modes(lk.length, lk.mass_per_length, lk.EI, lk.modes, mt, jt, check=_MODE_CHECK.get())

    def link_frequencies(self, i: int) -> np.ndarray:
        """Natural frequencies (rad/s) of the eigenproblem link ``i``'s modes solve.

        clamped-mass: the clamped link with the tip load of its boundary conditions (its own tip body,
        or the distal load for ``mode_tip_load = "distal"``); clamped-free: the bare cantilever;
        slewing: the link pinned at its hub inertia with that tip load.  These are exact
        eigenfunctions, so the frequencies are ``b_j^2 sqrt(EI / rho)``.  The user family solves no
        eigenproblem: its values are the Ritz frequencies of the clamped link with its own tip body.
        """
        lk = self.links[i]
        betas = self._shapes[i].betas
        if lk.modes and betas.size == lk.modes:
            return betas**2 * np.sqrt(lk.EI / lk.mass_per_length)
        return self.own_tip_ritz_frequencies(i)

    def own_tip_ritz_frequencies(self, i: int) -> np.ndarray:
        """Ritz frequencies (rad/s) of link ``i`` alone, clamped, carrying its own tip body."""
        from scipy.linalg import eigh

        mi, lk = self._integrals[i], self.links[i]
        if mi.n == 0:
            return np.zeros(0)
        Mll = mi.Phi + lk.tip_mass * np.outer(mi.phiL, mi.phiL) + lk.tip_inertia * np.outer(mi.dphiL, mi.dphiL)
        return np.sqrt(np.abs(eigh(mi.K, Mll, eigvals_only=True)))

    # ---------------------------------------------------------------- variants
    def rigid_counterpart(self) -> Arm:
        """The same arm with every link rigid (same masses, tip bodies and hubs); built once per arm
        and shared (an ``Arm`` does not change once built)."""
        rigid = self.__dict__.get("_rigid_counterpart")
        if rigid is None:
            rigid = Arm(
                [replace(lk, modes=0, shapes=None, mode_family="clamped-mass") for lk in self.links],
                self.gravity,
                self.hub_inertia,
                "nonlinear",
            )
            self.__dict__["_rigid_counterpart"] = rigid
        return rigid

    def with_links(self, **changes: Any) -> Arm:
        return Arm([replace(lk, **changes) for lk in self.links], self.gravity, self.hub_inertia, self.model)

    def with_link(self, i: int, **changes: Any) -> Arm:
        """A copy of the arm with link ``i`` (0-based, as in ``arm.links``) changed, for example
        ``arm.with_link(1, tip_mass=0.5)``; the keys are ``Link``'s fields, validated the same way."""
        if not -self.r <= i < self.r:
            raise IndexError(f"link index {i}: the arm has {self.r} links (0 .. {self.r - 1})")
        unknown = sorted(set(changes) - set(Link.__dataclass_fields__))
        if unknown:
            raise TypeError(f"with_link: {unknown[0]!r} is not a Link field")
        links = list(self.links)
        links[i] = replace(links[i], **changes)
        return Arm(links, self.gravity, self.hub_inertia, self.model)
