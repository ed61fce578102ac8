"""The FE model (``flexlink.runtime.fe``) with a prescribed joint angle: the spin-up beam in Exudyn.

Joint 1's rotation is tied to the prescribed angle by a coordinate constraint between the ground and
the hub node, ``phi_hub(t) - theta(t) = 0`` (an offset user function); the beam elements are
geometrically exact (Simo-Reissner), so centrifugal stiffening, axial loads and foreshortening are in
the FE model by construction, not by an assumed-mode approximation.  The output is the tip deflection
in the hub frame: the tip's distance from the hub's tangent line, the quantity the assumed-mode
model calls ``w(L) = sum_j phi_j(L) lam_j``.
"""

from __future__ import annotations

import time

import numpy as np

from .fe import DEFAULT_SECTION, FESection, _settings, build_arm, require_exudyn

__all__ = ["cantilever_frequencies_gravity", "simulate_fe_prescribed"]


def simulate_fe_prescribed(
    arm,
    profile,
    t_final: float,
    dt: float,
    elements: int,
    t_out: np.ndarray,
    section: FESection = DEFAULT_SECTION,
    spectral_radius: float = 0.9,
) -> dict[str, np.ndarray]:
    """Joint 1 follows ``profile(t)`` (rad) exactly; the other joints are free.  Returns the hub angle,
    every link's tip deflection in its base frame and the tips, at ``t_out``."""
    exu = require_exudyn()
    from exudyn.itemInterface import CoordinateConstraint, MarkerNodeCoordinate, NodePointGround

    model = build_arm(arm, elements)
    mbs = model.mbs
    ground = mbs.AddNode(NodePointGround(referenceCoordinates=[0, 0, 0]))
    mg = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=ground, coordinate=2))
    mh = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=model.base_nodes[0], coordinate=2))

    def offset(mbs_, t, item, l_off):
        return float(profile(t))

    # ConnectorCoordinate: factor1 * q_hub - q_ground - offset(t) = 0
    mbs.AddObject(CoordinateConstraint(markerNumbers=[mg, mh], offset=0.0, offsetUserFunction=offset))
    mbs.Assemble()
    s = _settings(exu)
    steps = int(np.ceil(t_final / dt - 1e-9))
    s.timeIntegration.numberOfSteps = steps
    s.timeIntegration.endTime = steps * dt
    s.timeIntegration.generalizedAlpha.spectralRadius = spectral_radius
    s.timeIntegration.newton.useModifiedNewton = True
    s.timeIntegration.verboseMode = 0
    s.timeIntegration.newton.relativeTolerance = 1e-6
    s.solution.sensors.writePeriod = dt
    s.linearSolver.solverType = exu.LinearSolverType.EigenSparse
    start = time.perf_counter()
    exu.SolveDynamic(mbs, s)
    wall = time.perf_counter() - start
    get = mbs.GetSensorStoredData
    base = [get(k) for k in model.sensors["base"]]
    tip = [get(k) for k in model.sensors["tip"]]
    t = base[0][:, 0]

    def sample(a):
        return np.stack([np.interp(t_out, t, a[:, j]) for j in range(1, a.shape[1])], axis=1)

    base_abs = [sample(b) + model.references[n] for b, n in zip(base, model.base_nodes)]
    tip_abs = [sample(b) + model.references[n] for b, n in zip(tip, model.tip_nodes)]
    r = arm.r
    deflection = np.empty((t_out.size, r))
    for i in range(r):
        psi = base_abs[i][:, 2]
        dvec = tip_abs[i][:, :2] - base_abs[i][:, :2]
        deflection[:, i] = -np.sin(psi) * dvec[:, 0] + np.cos(psi) * dvec[:, 1]
    return {
        "t": t_out,
        "hub": base_abs[0][:, 2],
        "deflection": deflection,
        "tips": np.stack([ta[:, :2] for ta in tip_abs], axis=1),
        "wall_time_s": wall,
        "steps": steps,
    }


def cantilever_frequencies_gravity(
    link, gravity: float, angle: float, elements: int, n: int = 2, section: FESection = DEFAULT_SECTION
) -> np.ndarray:
    """First ``n`` bending frequencies (rad/s) of the link clamped at ``angle`` (rad from horizontal;
    -pi/2 hanging, +pi/2 upright) under gravity, linearized about its static equilibrium (FE).

    The static equilibrium carries the axial pre-stress; the eigenvalue problem at that state has the
    geometric stiffness of the exact beam elements in it."""
    exu = require_exudyn()
    from ..model.arm import Arm

    arm = Arm([link], gravity, 0.0)
    model = build_arm(arm, elements, q0=[angle], clamp_base=True, section=section)
    mbs = model.mbs
    s = _settings(exu)
    # the residual of an axially stiff thin beam stalls near 1e-7 relative (as in runtime.fe)
    s.staticSolver.newton.relativeTolerance = 1e-7
    s.staticSolver.numberOfLoadSteps = 2
    s.staticSolver.verboseMode = 0
    exu.SolveStatic(mbs, s, showHints=False)
    # linearize about the static solution: make it the initial state, then eigenvalues there
    mbs.systemData.SetODE2Coordinates(mbs.systemData.GetODE2Coordinates(), exu.ConfigurationType.Initial)
    w2 = np.array(mbs.ComputeODE2Eigenvalues(ignoreAlgebraicEquations=False)[0], float)
    w = np.sqrt(np.sort(np.abs(w2)))
    return w[w > 1e-6][:n]
