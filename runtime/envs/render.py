"""``render_mode="rgb_array"``: the deformed arm drawn with matplotlib (Agg), as an RGB array."""

from __future__ import annotations

import numpy as np

__all__ = ["arm_polyline", "draw_arm"]


def arm_polyline(arm, q: np.ndarray, points: int = 20) -> np.ndarray:
    """Points (r * points + 1, 2), m, along the deformed links for coordinates ``q``: link ``i`` leaves
    its joint along the tip tangent of link ``i - 1`` turned by ``theta_i`` and bends by ``w_i(x)``."""
    r = arm.r
    out = [np.zeros(2)]
    base, angle, k = np.zeros(2), 0.0, r
    for i, lk in enumerate(arm.links):
        angle += q[i]
        n = arm.modes[i]
        x = np.linspace(0.0, lk.length, points + 1)[1:]
        if n:
            lam = q[k : k + n]
            w = lam @ arm.shapes(i)(x)
            slope = float(lam @ arm.shapes(i)(np.array([lk.length]), 1)[:, 0])
        else:
            w, slope = np.zeros_like(x), 0.0
        k += n
        c, s = np.cos(angle), np.sin(angle)
        pts = base + np.stack([c * x - s * w, s * x + c * w], axis=1)
        out.append(pts)
        base = pts[-1]
        angle += slope
    return np.vstack([out[0][None], *out[1:]])


def draw_arm(task, x: np.ndarray, target: np.ndarray, t: float, size=(320, 320)) -> np.ndarray:
    """The arm at state ``x`` (deformed, solid; its rigid shadow dashed) and the task's target: (H, W, 3) uint8."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    arm, r = task.arm, task.r
    q = x[: task.nq]
    fig = Figure(figsize=(size[0] / 80, size[1] / 80), dpi=80)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0.02, 0.02, 0.96, 0.96))
    rigid = q.copy()
    rigid[r:] = 0.0
    R = task.reach_radius * 1.1
    if task.task == "reach":
        ax.plot([target[0]], [target[1]], "rx", ms=10)
    else:
        goal = np.zeros(task.nq)
        goal[:r] = target if task.task == "rest_to_rest" else task.reference(np.array([t]))[0][0]
        g = arm_polyline(arm, goal, 2)
        ax.plot(g[:, 0], g[:, 1], ":", color="tab:red", lw=1.5)
    s = arm_polyline(arm, rigid, 2)
    ax.plot(s[:, 0], s[:, 1], "--", color="0.6", lw=1.5)
    p = arm_polyline(arm, q)
    ax.plot(p[:, 0], p[:, 1], "-", color="tab:blue", lw=3)
    ax.plot([0], [0], "ko", ms=6)
    ax.set_xlim(-R, R)
    ax.set_ylim(-R, R)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    ax.text(-0.95 * R, 0.88 * R, f"t = {t:.3f} s", fontsize=9)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[:, :, :3].copy()
