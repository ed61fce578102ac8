"""A controller's design without simulating it (``flexlink design``): for the integral-manifold
family (IMC/RLC) ``eps``, ``mu`` and the fast-loop and observer poles at each schedule point; for the
output redefinition the zeros of the redefined output (its internal dynamics) and the eigenvalues of
the joint-PD closed loop on the linear model.  Each as a JSON-ready dict and as lines of text."""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["design_lines", "inversion_summary", "manifold_summary"]


def _pairs(z) -> list[list[float]]:
    """Complex numbers as sorted ``[re, im]`` pairs."""
    return [[float(np.real(w)), float(np.imag(w))] for w in np.sort_complex(np.asarray(z))]


def manifold_summary(arm, spec, name: str) -> dict[str, Any]:
    """The IMC/RLC design of ``arm`` (``spec``: a ``ControllerSpec``); ``DesignError`` if a schedule
    point is not stabilized."""
    from .imc import design

    des = design(arm, spec)
    return {
        "controller": name,
        "epsilon": float(des.eps),
        "mu": float(des.mu),
        "fast_design": spec.fast_design,
        "observer_placement": spec.observer_placement,
        "schedule_joint": spec.schedule_joint + 1,
        "schedule": [
            {"angle": float(v), "controller_poles": _pairs(c), "observer_poles": _pairs(o)}
            for v, c, o in zip(des.grid, des.controller_poles, des.observer_poles)
        ],
    }


def inversion_summary(arm, spec: dict, name: str) -> dict[str, Any]:
    """The output redefinition of ``arm`` on its linear model with ``spec["inversion_modes"]`` modes:
    the zeros and the eigenvalues of the loop closed by the joint PD (``spec["kp"]``, ``spec["kd"]``)."""
    from ..model.analysis import linear_state_space
    from ..model.arm import Arm
    from .inversion import closed_loop_matrix, internal_dynamics

    inv = arm.with_links(modes=spec["inversion_modes"])
    A, B, C = linear_state_space(Arm(inv.links, 0.0, inv.hub_inertia, "linear"))
    return {
        "controller": name,
        "zeros": _pairs(internal_dynamics(A, B, C).eig),
        "closed_loop_eigenvalues": _pairs(np.linalg.eigvals(closed_loop_matrix(A, B, spec["kp"], spec["kd"]))),
    }


def design_lines(out: dict[str, Any]) -> list[str]:
    """The table under the heading: one of ``manifold_summary`` / ``inversion_summary``, as text."""
    if "schedule" not in out:
        return [
            "  zeros: " + ", ".join(f"{a:+.5g}{b:+.5g}i" for a, b in out["zeros"]),
            "  closed-loop eigenvalues: " + ", ".join(f"{a:+.5g}{b:+.5g}i" for a, b in out["closed_loop_eigenvalues"]),
        ]
    head = (
        f"  epsilon = {out['epsilon']:.6g}, mu = {out['mu']:.6g}; fast design {out['fast_design']}, "
        f"observer placement {out['observer_placement']} (poles on the fast time scale)"
    )
    lines = [head]

    def fmt(ps: list[list[float]]) -> str:
        return ", ".join(f"{a:+.4g}{b:+.4g}i" for a, b in ps)

    joint = out["schedule_joint"]
    for row in out["schedule"]:
        lines.append(f"  joint {joint} = {row['angle']:+.4f} rad: controller {fmt(row['controller_poles'])}")
        lines.append(f"  {'':>{len(str(joint)) + 17}}  observer   {fmt(row['observer_poles'])}")
    return lines
