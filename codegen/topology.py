"""What a generated model depends on, and its name: ``Topology`` (no sympy).

The runtime names, finds and hashes generated models without deriving anything, so this module
imports nothing heavier than the standard library: a run on a model that is already compiled never
loads sympy.  ``chain.py`` (the derivation) re-exports ``Topology``.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Topology"]


@dataclass(frozen=True)
class Topology:
    """What a generated model depends on: modes per link, whether gravity is present and which links
    carry geometric stiffening (``stiffening``: one flag per link, default none; a rigid link's flag
    is ignored)."""

    modes: tuple
    gravity: bool = False
    stiffening: tuple = ()

    def __post_init__(self) -> None:
        if len(self.modes) < 1:
            raise ValueError("a chain needs at least one link")
        if any(int(n) != n or n < 0 for n in self.modes):
            raise ValueError(f"modes must be whole numbers >= 0, got {self.modes}")
        object.__setattr__(self, "modes", tuple(int(n) for n in self.modes))
        gs = tuple(bool(x) for x in self.stiffening) or (False,) * len(self.modes)
        if len(gs) != len(self.modes):
            raise ValueError(f"stiffening needs one flag per link, got {self.stiffening}")
        object.__setattr__(self, "stiffening", tuple(g and n > 0 for g, n in zip(gs, self.modes)))

    @property
    def r(self) -> int:
        """The number of links."""
        return len(self.modes)

    @property
    def name(self) -> str:
        """The model's name, as in ``generated/<name>``: ``r2_n2-2``, ``r1_n3_gs``, ``r2_n1-1_g``."""
        name = "r{}_n{}{}".format(self.r, "-".join(map(str, self.modes)), "_g" if self.gravity else "")
        if any(self.stiffening):
            # a new key, so models without stiffening keep their names, files and hashes
            name += (
                "_gs"
                if all(g for g, n in zip(self.stiffening, self.modes) if n)
                else "_gs" + "".join("1" if g else "0" for g in self.stiffening)
            )
        return name
