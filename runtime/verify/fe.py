"""A full nonlinear finite-element model of the same arm (Exudyn), as the thesis checked its model with
ANSYS (section 2.5): every link meshed with geometrically exact 2D beam elements
(``ObjectBeamGeometricallyExact2D``, Simo-Reissner: large rotations, axial and shear strain), joints as
coincident-position constraints between the rigid-body nodes of consecutive links, hub rotors, tip
bodies and payloads as concentrated mass and rotary inertia on those nodes, joint torques applied equal
and opposite to the two nodes of a joint, gravity, Rayleigh (stiffness-proportional) bending damping and
viscous joint damping; generalized-alpha time integration with Newton iterations.

Two element variants (``element``): ``"linear"``, 2-node elements (linear interpolation, one integration
point: its bending is locking-free but converges slowly, about as the square of the element size, in the
joint angles of a moving arm), and ``"quadratic"``, the same element with 3 nodes
(``nodeNumbers = [start, mid, end]``, quadratic interpolation), whose static tip deflection is exact to
shear flexibility on one element and whose frequencies and joint angles converge with a few elements.

Conventions match the plant: the relative joint angle of joint ``i`` is the rotation of link ``i``'s
base node minus that of link ``i-1``'s tip node (the tangent there), as ``theta_i`` is in the model.

The FE model needs the optional extra ``pip install 'flexlink[fe]'`` (Exudyn).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..model.numeric import rayleigh_factors

ELEMENTS = ("linear", "quadratic")

__all__ = [
    "DEFAULT_SECTION",
    "ELEMENTS",
    "FESection",
    "FEUnavailable",
    "build_arm",
    "cantilever_frequencies",
    "cantilever_static_tip",
    "free_frequencies",
    "require_exudyn",
    "simulate_fe",
]


class FEUnavailable(RuntimeError):
    """The optional FE extra is not installed."""


def require_exudyn():
    try:
        import exudyn
    except ImportError:
        raise FEUnavailable(
            "the finite-element comparison needs the optional extra: pip install 'flexlink[fe]' (it installs exudyn)"
        ) from None
    return exudyn


@dataclass(frozen=True)
class FESection:
    """Section data the scenario does not give: a thin section of height ``slenderness * L`` makes the beam
    Euler-Bernoulli-like (rotary inertia and shear negligible, axially stiff), which the assumed-mode
    model assumes."""

    slenderness: float = 0.03
    poisson: float = 0.3

    def parameters(self, L: float, rho: float, EI: float) -> dict[str, float]:
        h = self.slenderness * L
        EA = 12.0 * EI / h**2
        G_over_E = 1.0 / (2.0 * (1.0 + self.poisson))
        ks = 10 * (1 + self.poisson) / (12 + 11 * self.poisson)
        return {
            "massPerLength": rho,
            "crossSectionInertia": rho * h**2 / 12,
            "bendingStiffness": EI,
            "axialStiffness": EA,
            "shearStiffness": ks * G_over_E * EA,
        }


DEFAULT_SECTION = FESection()  # the section every FE function uses unless given another


@dataclass
class FEModel:
    SC: Any  # exudyn's SystemContainer and MainSystem
    mbs: Any
    base_nodes: list[int]
    tip_nodes: list[int]
    sensors: dict[str, Any]  # sensor numbers: per link, or per link and node ("nodes")
    references: dict[int, np.ndarray]
    link_nodes: list[list[int]] = field(default_factory=list)  # every node of each link, joint to tip


def _mass(mbs, node, m: float, J: float):
    from exudyn.itemInterface import ObjectGenericODE2

    if m > 0 or J > 0:
        mbs.AddObject(
            ObjectGenericODE2(
                nodeNumbers=[node],
                massMatrix=np.diag([m, m, J]),
                stiffnessMatrix=np.zeros((3, 3)),
                dampingMatrix=np.zeros((3, 3)),
            )
        )


def build_arm(
    arm,
    elements: int,
    q0=None,
    torque: Callable | None = None,
    section: FESection = DEFAULT_SECTION,
    clamp_base: bool = False,
    record_nodes: bool = False,
    element: str = "linear",
) -> FEModel:
    """The arm in the configuration ``q0`` (relative joint angles; modal amplitudes ignored: the FE arm
    starts straight). ``torque(t) -> (r,)`` drives the joints. ``elements`` per link of the kind
    ``element`` (``ELEMENTS``): a quadratic element has a node at its middle too, so a link has
    ``elements + 1`` (linear) or ``2 elements + 1`` (quadratic) nodes."""
    if element not in ELEMENTS:
        raise ValueError(f"element: {element!r} is not known (allowed: {', '.join(ELEMENTS)})")
    per = 1 if element == "linear" else 2  # node intervals per element
    exu = require_exudyn()
    from exudyn.itemInterface import (
        CoordinateConstraint,
        CoordinateSpringDamper,
        Force,
        LoadCoordinate,
        LoadMassProportional,
        MarkerBodyMass,
        MarkerNodeCoordinate,
        MarkerNodePosition,
        NodePointGround,
        NodeRigidBody2D,
        ObjectBeamGeometricallyExact2D,
        SensorNode,
    )

    SC = exu.SystemContainer()
    mbs = SC.AddSystem()
    r = arm.r
    rel = np.zeros(r) if q0 is None else np.asarray(q0, float)[:r]
    ground = mbs.AddNode(NodePointGround(referenceCoordinates=[0, 0, 0]))
    mg = [mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=ground, coordinate=k)) for k in range(3)]
    base_pt, psi = np.zeros(2), 0.0
    base_nodes: list[int] = []
    tip_nodes: list[int] = []
    refs: dict[int, np.ndarray] = {}
    link_nodes: list[list[int]] = []
    g = float(arm.gravity)
    betas = rayleigh_factors(arm)
    for i, lk in enumerate(arm.links):
        psi += rel[i]
        L, n = lk.length, elements
        d = np.array([np.cos(psi), np.sin(psi)])
        nodes = []
        for k in range(per * n + 1):
            p = base_pt + d * (L * k / (per * n))
            ref = np.array([p[0], p[1], psi])
            nodes.append(
                mbs.AddNode(
                    NodeRigidBody2D(
                        referenceCoordinates=list(ref), initialCoordinates=[0, 0, 0], initialVelocities=[0, 0, 0]
                    )
                )
            )
            refs[nodes[-1]] = ref
        par = section.parameters(L, lk.mass_per_length, lk.EI)
        beta = betas[i] if lk.modes else 0.0
        for k in range(n):
            beam = mbs.AddObject(
                ObjectBeamGeometricallyExact2D(
                    nodeNumbers=nodes[per * k : per * k + per + 1], length=L / n, bendingDamping=beta * lk.EI, **par
                )
            )
            if g:
                mbs.AddLoad(
                    LoadMassProportional(
                        markerNumber=mbs.AddMarker(MarkerBodyMass(bodyNumber=beam)), loadVector=[0, -g, 0]
                    )
                )
        link_nodes.append(nodes)
        base, tip = nodes[0], nodes[-1]
        _mass(mbs, base, 0.0, arm.hub(i))  # rotor / hub turning with the link's base
        _mass(mbs, tip, lk.tip_mass, lk.tip_inertia)  # tip body turning with the tip slope
        if g and lk.tip_mass:
            mbs.AddLoad(
                Force(
                    markerNumber=mbs.AddMarker(MarkerNodePosition(nodeNumber=tip)), loadVector=[0, -g * lk.tip_mass, 0]
                )
            )
        mb = [mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=base, coordinate=k)) for k in range(3)]
        if i == 0:
            for k in range(3 if clamp_base else 2):
                mbs.AddObject(CoordinateConstraint(markerNumbers=[mg[k], mb[k]]))
            prev_rot = mg[2]
        else:
            mt = [mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=tip_nodes[-1], coordinate=k)) for k in range(3)]
            for k in range(2):  # the revolute joint: coincident positions, free relative rotation
                mbs.AddObject(CoordinateConstraint(markerNumbers=[mt[k], mb[k]]))
            prev_rot = mt[2]
        if lk.joint_damping:
            mbs.AddObject(
                CoordinateSpringDamper(markerNumbers=[prev_rot, mb[2]], stiffness=0.0, damping=lk.joint_damping)
            )
        if torque is not None and not clamp_base:

            def on_link(mbs_, t, load, i=i):
                return float(torque(t)[i])

            def on_previous(mbs_, t, load, i=i):
                return -float(torque(t)[i])

            mbs.AddLoad(LoadCoordinate(markerNumber=mb[2], load=0.0, loadUserFunction=on_link))
            if i > 0:
                mbs.AddLoad(LoadCoordinate(markerNumber=prev_rot, load=0.0, loadUserFunction=on_previous))
        base_nodes.append(base)
        tip_nodes.append(tip)
        base_pt = base_pt + d * L
    sensors: dict[str, Any] = {"base": [], "tip": [], "tip_v": []}
    for b, t in zip(base_nodes, tip_nodes):
        sensors["base"].append(
            mbs.AddSensor(
                SensorNode(nodeNumber=b, storeInternal=True, outputVariableType=exu.OutputVariableType.Coordinates)
            )
        )
        sensors["tip"].append(
            mbs.AddSensor(
                SensorNode(nodeNumber=t, storeInternal=True, outputVariableType=exu.OutputVariableType.Coordinates)
            )
        )
        sensors["tip_v"].append(
            mbs.AddSensor(
                SensorNode(nodeNumber=t, storeInternal=True, outputVariableType=exu.OutputVariableType.Coordinates_t)
            )
        )
    if record_nodes:  # every node's position, for drawing the beam (verify-fe's geometry.json)
        sensors["nodes"] = [
            [
                mbs.AddSensor(
                    SensorNode(nodeNumber=n, storeInternal=True, outputVariableType=exu.OutputVariableType.Coordinates)
                )
                for n in nodes
            ]
            for nodes in link_nodes
        ]
    mbs.Assemble()
    return FEModel(SC, mbs, base_nodes, tip_nodes, sensors, refs, link_nodes)


def _settings(exu):
    s = exu.SimulationSettings()
    s.solution.file.write = False
    return s


def cantilever_frequencies(
    link, elements: int, n: int = 3, section: FESection = DEFAULT_SECTION, element: str = "linear"
) -> np.ndarray:
    """First ``n`` bending frequencies (rad/s) of the link clamped at its base with its tip body (FE)."""
    from ..model.arm import Arm

    model = build_arm(Arm([link], 0.0, 0.0), elements, clamp_base=True, section=section, element=element)
    w2 = np.array(model.mbs.ComputeODE2Eigenvalues(ignoreAlgebraicEquations=False)[0], float)
    w = np.sqrt(np.sort(np.abs(w2)))
    return w[w > 1e-6][:n]


def free_frequencies(
    arm, elements: int, n: int = 5, q0=None, section: FESection = DEFAULT_SECTION, element: str = "linear"
) -> np.ndarray:
    """First ``n`` nonzero frequencies (rad/s) of the whole arm with its joints free (pinned root, hubs
    and rotors as inertia), from the FE model's linearization at ``q0``."""
    model = build_arm(arm, elements, q0, section=section, element=element)
    w2 = np.sort(np.abs(np.array(model.mbs.ComputeODE2Eigenvalues(ignoreAlgebraicEquations=False)[0], float)))
    w = np.sqrt(w2)
    return w[w > 1e-3 * max(w.max(), 1.0) * 1e-3][:n]


def cantilever_static_tip(
    link, elements: int, P: float, section: FESection = DEFAULT_SECTION, element: str = "linear"
) -> float:
    """Static transverse tip deflection of the clamped link under a tip force ``P`` (FE, geometrically exact)."""
    exu = require_exudyn()
    from exudyn.itemInterface import Force, MarkerNodePosition

    from ..model.arm import Arm

    model = build_arm(
        Arm([replace(link, tip_mass=0.0, tip_inertia=0.0)], 0.0, 0.0),
        elements,
        clamp_base=True,
        section=section,
        element=element,
    )
    mbs = model.mbs
    mbs.AddLoad(
        Force(markerNumber=mbs.AddMarker(MarkerNodePosition(nodeNumber=model.tip_nodes[0])), loadVector=[0, P, 0])
    )
    mbs.Assemble()
    s = _settings(exu)
    s.staticSolver.numberOfLoadSteps = 1  # a small load: the linear regime
    # the residual of an axially stiff thin beam does not go below ~1e-7 relative (EA / EI ~ 1e4 / L^2)
    s.staticSolver.newton.relativeTolerance = 1e-6
    exu.SolveStatic(mbs, s, showHints=False)
    return float(mbs.GetNodeOutput(model.tip_nodes[0], exu.OutputVariableType.Coordinates)[1])


def simulate_fe(
    arm,
    torque: Callable,
    t_final: float,
    dt: float,
    elements: int,
    t_out: np.ndarray,
    q0=None,
    section: FESection = DEFAULT_SECTION,
    spectral_radius: float = 0.9,
    record_nodes: bool = False,
    element: str = "linear",
    modified_newton: bool = True,
    newton_tolerance: float = 1e-6,
) -> dict[str, np.ndarray]:
    """Generalized-alpha run; returns relative joint angles, tip positions, end-effector position and
    velocity and the tip deflections (distance of each tip from its link's base tangent), at ``t_out``;
    ``base_angle`` and ``tip_angle`` (N, r) are the absolute angles of each link's cross-section at its
    base and at its tip (rad), from which other joint-angle conventions can be built; with
    ``record_nodes`` also ``nodes``, every node's position ``(N, r, nodes per link, 2)``. ``element``: the
    element kind (``ELEMENTS``, see ``build_arm``). ``modified_newton`` (the Jacobian kept over a step's
    iterations) and ``newton_tolerance`` (relative) set the solver's Newton iteration: a section much
    stiffer axially or in shear than the default needs the full Newton."""
    exu = require_exudyn()
    model = build_arm(arm, elements, q0, torque, section, record_nodes=record_nodes, element=element)
    s = _settings(exu)
    steps = int(np.ceil(t_final / dt - 1e-9))
    s.timeIntegration.numberOfSteps = steps
    s.timeIntegration.endTime = steps * dt
    s.timeIntegration.generalizedAlpha.spectralRadius = spectral_radius
    s.timeIntegration.newton.useModifiedNewton = modified_newton
    s.timeIntegration.verboseMode = 0
    s.timeIntegration.newton.relativeTolerance = newton_tolerance
    s.solution.sensors.writePeriod = dt
    s.linearSolver.solverType = exu.LinearSolverType.EigenSparse
    start = time.perf_counter()
    exu.SolveDynamic(model.mbs, s)
    wall = time.perf_counter() - start
    get = model.mbs.GetSensorStoredData
    base = [get(k) for k in model.sensors["base"]]
    tip = [get(k) for k in model.sensors["tip"]]
    tip_v = [get(k) for k in model.sensors["tip_v"]]
    t = base[0][:, 0]

    def sample(a):
        return np.stack([np.interp(t_out, t, a[:, j]) for j in range(1, a.shape[1])], axis=1)

    r = arm.r
    base_abs = [sample(b) + model.references[n] for b, n in zip(base, model.base_nodes)]
    tip_abs = [sample(b) + model.references[n] for b, n in zip(tip, model.tip_nodes)]
    theta = np.empty((t_out.size, r))
    deflection = np.empty((t_out.size, r))
    for i in range(r):
        prev = 0.0 if i == 0 else tip_abs[i - 1][:, 2]
        theta[:, i] = base_abs[i][:, 2] - prev
        psi = base_abs[i][:, 2]
        dvec = tip_abs[i][:, :2] - base_abs[i][:, :2]
        deflection[:, i] = -np.sin(psi) * dvec[:, 0] + np.cos(psi) * dvec[:, 1]
    out = {
        "t": t_out,
        "theta": theta,
        "ee": tip_abs[-1][:, :2],
        "ee_v": sample(tip_v[-1])[:, :2],
        "tips": np.stack([ta[:, :2] for ta in tip_abs], axis=1),
        "deflection": deflection,
        "wall_time_s": wall,
        "steps": steps,
        "base_angle": np.stack([b[:, 2] for b in base_abs], axis=1),
        "tip_angle": np.stack([ta[:, 2] for ta in tip_abs], axis=1),
    }
    if record_nodes:
        out["nodes"] = np.stack(
            [
                np.stack([sample(get(k))[:, :2] + model.references[n][:2] for k, n in zip(ks, ns)], axis=1)
                for ks, ns in zip(model.sensors["nodes"], model.link_nodes)
            ],
            axis=1,
        )
    return out
