"""Output expressions of a chain model: energy, link tips, end-effector position and velocity, the
rigid shadow and the chord angles ``r = theta + W Lambda`` (docs/derivation.md, sections 5 and 6; thesis 5-14 ... 6-16).

Every expression is written in the absolute angles ``th_i``, their rates ``dth_i`` and the modal
coordinates, exactly like the chain matrices, so the emitters unpack them from ``q, qd`` the same way.
"""

from __future__ import annotations

import sympy as sp

from .chain import ChainModel, tip_offsets

__all__ = ["chain_outputs"]


def chain_outputs(model: ChainModel) -> dict[str, sp.Matrix]:
    """``{energy (1), potential (1), tips (2r), tip_velocities (2r), end_effector (4: x, y, vx, vy),
    shadow (2), chord (r)}``."""
    links = model.links
    zd = sp.Matrix(model.ZDd)
    base = sp.Matrix([0, 0])
    tips = []
    V = sp.Integer(0)
    for ls, blk in zip(links, model.blocks):
        V += blk.V_strain + blk.V_gravity.subs({ls.X0: base[0], ls.Y0: base[1]})
        base = base + tip_offsets(ls, ls.th, ls.lam)
        tips += [base[0], base[1]]
    ee_v = base.jacobian(model.ZD) * zd
    tip_v = sp.Matrix(tips).jacobian(model.ZD) * zd
    qd = sp.Matrix(model.qd)
    # T = qd' M qd / 2 in the relative rates (M is written in absolute angles, as generated)
    T = (qd.T * model.M * qd)[0, 0] / 2
    psi = sp.Integer(0)
    shadow = sp.Matrix([0, 0])
    chord = []
    for i, ls in enumerate(links):
        psi = psi + model.q[i]
        shadow += ls.L * sp.Matrix([sp.cos(psi), sp.sin(psi)])
        r_i = model.q[i] + sum((ls.phiL[j] * ls.lam[j] / ls.L for j in range(ls.n)), sp.Integer(0))
        if i > 0:
            pl = links[i - 1]
            r_i += sum(((pl.dphiL[j] - pl.phiL[j] / pl.L) * pl.lam[j] for j in range(pl.n)), sp.Integer(0))
        chord.append(r_i)
    return {
        "energy": sp.Matrix([T + V]),
        "potential": sp.Matrix([sp.expand(V)]),
        "tips": sp.Matrix(tips),
        "tip_velocities": tip_v,
        "end_effector": sp.Matrix([base[0], base[1], ee_v[0], ee_v[1]]),
        "shadow": shadow,
        "chord": sp.Matrix(chord),
    }
