import functools
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


@functools.lru_cache(maxsize=None)
def chain(modes, gravity=True):
    from codegen.chain import Topology, chain_model
    return chain_model(Topology(tuple(modes), gravity))


@functools.lru_cache(maxsize=None)
def brute(modes, gravity=True):
    from codegen.brute_force import brute_force_chain
    from codegen.chain import Topology
    return brute_force_chain(Topology(tuple(modes), gravity))


def random_arm(rng, modes, gravity=9.81, damping=False, **kw):
    """A physically sensible random arm (positive lengths, masses, stiffness; tip bodies; hubs)."""
    from runtime.model.arm import Arm, Link
    links = []
    for n in modes:
        links.append(Link(length=0.3 + 0.7 * rng.random(), mass_per_length=0.2 + rng.random(),
                          EI=0.5 + 20 * rng.random(), modes=n, tip_mass=0.05 + rng.random(),
                          tip_inertia=0.01 * rng.random(), hub_inertia=0.01 * rng.random(),
                          joint_damping=0.2 * rng.random() if damping else 0.0,
                          damping_ratio=0.05 * rng.random() if damping else 0.0, **kw))
    return Arm(links, gravity=gravity, hub_inertia=0.01 * rng.random())


@pytest.fixture
def rng():
    return np.random.default_rng(20261214)
