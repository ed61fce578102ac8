"""``geometry.json`` (what a viewer needs, written by every ``simulate``) and ``flexlink view``: one
self-contained HTML page that draws the arm as it moved, and ``--gif``, the same drawing as an animation.

The geometry itself (the links' deformed centrelines from their mode shapes and the modal amplitudes,
the rigid arm at the same joint angles) is ``flexlink.runtime.model.geometry``; this module only samples it,
writes it (docs/outputs.md has the schema) and draws it.
"""

from __future__ import annotations

import csv
import itertools
import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..model.errors import UsageError
from ..model.geometry import DEFAULT_POINTS, centrelines, rigid_joints, stations
from .page import MAX_FRAMES, frame_indices, render_html

__all__ = [
    "GEOMETRY",
    "GEOMETRY_FORMAT",
    "MAX_FRAMES",
    "MAX_GEOMETRY_SAMPLES",
    "desired_end_effector",
    "fe_geometry",
    "frame_indices",
    "load_run",
    "planned_end_effector",
    "render_html",
    "write_geometry",
    "write_gif",
    "write_plan_geometry",
    "write_view",
]

GEOMETRY = "geometry.json"
GEOMETRY_FORMAT = "flexlink-geometry/1"
DECIMALS = 10  # coordinates are written rounded to 1e-10 m (far below the 1e-6 m a drawing needs)
MAX_GEOMETRY_SAMPLES = 20_000  # geometry.json holds at most this many (~1.3 MB per 1000 samples per link)


# ---------------------------------------------------------------------------------------- the file


def desired_end_effector(run) -> np.ndarray | None:
    """``(N, 2)`` desired end-effector positions of a ``flexlink.runtime.scenario.run.Run`` at its output times, or
    None when the run has no desired path: the rigid kinematics of ``r_d`` (IMC / RLC), of the planned
    joint path (``rigid_inverse_dynamics``), or the desired tip arc (output redefinition)."""
    from ..model.numeric import rigid_end_effector

    sc, t = run.scenario, run.result.t
    lengths = [lk.length for lk in sc.arm.links]
    if run.kind == "open_loop":
        return planned_end_effector(sc, t)
    if run.kind == "output_redefinition":
        L = lengths[0]
        yd = np.asarray(run.detail.y_desired, float)
        return L * np.column_stack([np.cos(yd / L), np.sin(yd / L)])
    if run.kind not in ("open_loop", "prescribed_motion") and hasattr(run.detail, "r_d"):
        return rigid_end_effector(lengths, run.detail.r_d)
    return None


def planned_end_effector(sc, t) -> np.ndarray | None:
    """The rigid kinematics of an open-loop scenario's planned joint path (``rigid_inverse_dynamics``)
    at the times ``t``, or None for the other open-loop inputs."""
    from ..model.numeric import rigid_end_effector
    from ..model.paths import RestToRest

    if sc.input.get("type") != "rigid_inverse_dynamics":
        return None
    order = 5 if sc.input["path"] == "quintic" else int(sc.input["path"][4:])
    path = RestToRest(sc.input["initial"], sc.input["final"], sc.input["duration"], order)
    return rigid_end_effector([lk.length for lk in sc.arm.links], path(np.asarray(t, float)))


def _r(a) -> list:
    return np.round(np.asarray(a, float), DECIMALS).tolist()


def write_geometry(
    out_dir,
    arm,
    t,
    q,
    ee=None,
    desired=None,
    points: int = DEFAULT_POINTS,
    compare=None,
    series=None,
    name: str | None = None,
    max_samples: int = MAX_GEOMETRY_SAMPLES,
) -> dict:
    """Write ``geometry.json`` into ``out_dir`` and return it (as a dict).

    ``ee`` (N, 2), the run's own end effector, is compared with the centrelines' last point
    (``ee_mismatch_max`` in the file: the geometry against the model's end-effector function).
    ``compare``: ``{label: (arm, q)}`` or ``{label: points}``, other arms drawn beside this one at the
    same times (``q`` (N, nq) at ``t``, or their centreline points ``(N, r, any, 2)``, e.g. an FE
    beam's nodes); ``series``: extra plots, ``[{"title", "unit", "names", "values"}]``.
    Runs of more than ``max_samples`` output samples are written at that many, evenly strided
    (``rows`` names them), so the file stays within a few tens of MB."""
    t = np.asarray(t, float)
    rows = frame_indices(t.size, max_samples)
    pick = lambda a: None if a is None else np.asarray(a)[rows]
    t, q, ee, desired = t[rows], pick(np.atleast_2d(np.asarray(q, float))), pick(ee), pick(desired)
    if compare:
        compare = {k: (c[0], pick(c[1])) if isinstance(c, tuple) else pick(c) for k, c in compare.items()}
    if series:
        series = [dict(x, values=[pick(v) for v in x["values"]]) for x in series]
    C = centrelines(arm, q, points)
    J = rigid_joints(arm, q)
    geo = {
        "format": GEOMETRY_FORMAT,
        "units": "m, s; positions in the base frame (x, y)",
        "links": [
            {
                "length": lk.length,
                "modes": int(lk.modes),
                "tip_mass": lk.tip_mass,
                "tip_inertia": lk.tip_inertia,
                "hub_inertia": arm.hub(i),
                "stations": _r(x),
            }
            for i, (lk, x) in enumerate(zip(arm.links, stations(arm, points)))
        ],
        "t": _r(t),
        "rows": rows.tolist(),
        "centreline": _r(C),
        "hubs": _r(C[:, :, 0]),
        "tips": _r(C[:, :, -1]),
        "rigid": _r(J),
        "desired_ee": None if desired is None else _r(desired),
        "ee_mismatch_max": None if ee is None else float(np.abs(C[:, -1, -1] - np.asarray(ee)).max()),
    }
    if name:
        geo["name"] = str(name)
    if compare:
        geo["compare"] = []
        for label, c in compare.items():
            if isinstance(c, tuple):
                a, qc = c
                geo["compare"].append(
                    {"label": label, "centreline": _r(centrelines(a, qc, points)), "rigid": _r(rigid_joints(a, qc))}
                )
            else:
                geo["compare"].append({"label": label, "centreline": _r(c)})
    if series:
        geo["series"] = [
            {"title": x["title"], "unit": x["unit"], "names": list(x["names"]), "values": [_r(v) for v in x["values"]]}
            for x in series
        ]
    Path(out_dir, GEOMETRY).write_text(json.dumps(geo, separators=(",", ":")) + "\n")
    return geo


def fe_geometry(sc) -> Callable[[Path, Any, dict], None]:
    """``on_result`` of verify-fe: ``geometry.json`` of the model's run with the FE beam's nodes beside it."""

    def write(out: Path, model: Any, fe: dict) -> None:
        r = sc.arm.r
        w = model.q @ sc.arm.tip_matrix().T
        series = [
            {
                "title": "tip deflections",
                "unit": "m",
                "names": [f"model w_{i + 1}" for i in range(r)] + [f"FE w_{i + 1}" for i in range(r)],
                "values": list(w.T) + list(fe["deflection"].T),
            },
            {
                "title": "joint angles, model - FE",
                "unit": "rad",
                "names": [f"dtheta_{i + 1}" for i in range(r)],
                "values": list((model.q[:, :r] - fe["theta"]).T),
            },
        ]
        write_geometry(
            out,
            sc.arm,
            model.t,
            model.q,
            model.ee,
            planned_end_effector(sc, model.t),
            compare={f"FE beam ({fe['elements']} elements per link)": fe["nodes"]},
            series=series,
        )

    return write


def write_plan_geometry(out: Path, arm: Any, run: Any, base: Any, W: np.ndarray, name: str) -> None:
    """``geometry.json`` of the replayed plan (``flexlink view DIR``) at up to 1000 of the RK4 replay's
    samples, with the rigid quintic's arm beside it (its state linearly interpolated to those times) and
    the torque / tip-deflection plots."""
    r = arm.r
    k = frame_indices(run.t.size, 1000)  # the replay's fine samples, evenly strided: a file of a few MB
    t, q, tau, ee = run.t[k], run.q[k], run.tau[k], run.ee[k]
    series = [
        {
            "title": "joint torques (plan)",
            "unit": "N m",
            "names": [f"tau_{i + 1}" for i in range(r)],
            "values": list(tau[:, :r].T),
        }
    ]
    w, names, compare = [q @ W.T], [f"plan w_{i + 1}" for i in range(r)], None
    if base is not None:
        qb = np.column_stack([np.interp(t, base.t, base.q[:, j]) for j in range(base.q.shape[1])])
        compare = {"rigid quintic": (arm, qb)}
        w.append(qb @ W.T)
        names += [f"quintic w_{i + 1}" for i in range(r)]
    series.append(
        {"title": "tip deflections", "unit": "m", "names": names, "values": list(np.concatenate(w, axis=1).T)}
    )
    write_geometry(out, arm, t, q, ee, compare=compare, series=series, name=name)


# ---------------------------------------------------------------------------------------- reading


def _columns(path: Path) -> dict[str, np.ndarray]:
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    if len(rows) < 2:
        raise ValueError(f"{path.name} has no data rows")
    head, body = rows[0], np.array(rows[1:], dtype=float)
    return {name: body[:, k] for k, name in enumerate(head)}


def load_run(run_dir) -> dict:
    """What the page needs from a ``simulate`` output directory: the geometry, the torques, tip
    deflections and (closed loops) tracking errors.  A bad directory: ``UsageError`` (one line)."""
    d = Path(run_dir)
    if not d.is_dir():
        raise UsageError(
            f"RUN_DIR: {str(d)!r} is not a directory (give a `flexlink simulate` or `optimize` output directory)"
        )
    g = d / GEOMETRY
    if not g.is_file():
        raise UsageError(
            f"RUN_DIR: {str(d)!r} has no {GEOMETRY} (a `flexlink simulate` or `optimize` "
            "output directory written by this version; run it again)"
        )
    try:
        geo = json.loads(g.read_text(encoding="utf-8"))
        if not isinstance(geo, dict) or geo.get("format") != GEOMETRY_FORMAT:
            raise ValueError(f"not a {GEOMETRY_FORMAT} file")
        C = np.asarray(geo["centreline"], float)
        t = np.asarray(geo["t"], float)
        if C.ndim != 4 or C.shape[0] != t.size or C.shape[3] != 2 or t.size < 1:
            raise ValueError("centreline and t do not match")
        ts = _columns(d / "timeseries.csv") if (d / "timeseries.csv").is_file() else {}
        tr = _columns(d / "tracking.csv") if (d / "tracking.csv").is_file() else {}
        summary = json.loads((d / "summary.json").read_text(encoding="utf-8")) if (d / "summary.json").is_file() else {}
    except (OSError, ValueError, KeyError, TypeError, UnicodeDecodeError) as exc:
        raise UsageError(f"RUN_DIR: {str(d)!r}: cannot read the run ({type(exc).__name__}: {exc})") from None
    series: list[dict] = []

    def group(title, unit, src, prefix):
        names = sorted(
            (k for k in src if k.startswith(prefix) and k[len(prefix) :].isdigit()), key=lambda k: int(k[len(prefix) :])
        )
        if names and src["t"].size == t.size:
            series.append({"title": title, "unit": unit, "names": names, "values": [src[k] for k in names]})

    group("joint torques", "N m", ts, "tau_")
    group("tip deflections", "m", ts, "tip_w_")
    group("tip deflections", "m", ts, "tip_deflection_")
    group("tracking error", "rad", tr, "error_")
    if "error" in tr and tr["t"].size == t.size:
        series.append({"title": "tracking error", "unit": "m", "names": ["error"], "values": [tr["error"]]})
    for x in geo.get("series") or []:  # plots the run put in the file itself (optimize)
        series.append(
            {
                "title": str(x["title"]),
                "unit": str(x["unit"]),
                "names": [str(n) for n in x["names"]],
                "values": [np.asarray(v, float) for v in x["values"]],
            }
        )
    return {
        "geometry": geo,
        "series": series,
        "summary": summary,
        "name": summary.get("scenario") or geo.get("name") or d.name,
        "ee": np.column_stack([ts["ee_x"], ts["ee_y"]]) if "ee_x" in ts else None,
    }


def _atomic_file(path: Path, write) -> None:
    """``write(tmp_path)`` then rename into ``path`` (a reader sees the old file or the complete new one)."""
    path = path.absolute()
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.tmp-", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    try:
        write(Path(tmp))
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def check_file_out(path, flag: str) -> Path:
    """A file to write: not a directory, its folder existing and writable (one line otherwise)."""
    p = Path(path)
    if not str(path).strip():
        raise UsageError(f"{flag}: empty path")
    if p.is_dir():
        raise UsageError(f"{flag}: {str(p)!r} is a directory (give a file name)")
    parent = p.absolute().parent
    if not parent.is_dir():
        raise UsageError(f"{flag}: the folder {str(parent)!r} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise UsageError(f"{flag}: cannot write in {str(parent)!r} (permission denied)")
    return p


def write_view(run_dir, out=None, flag: str = "--out") -> Path:
    """Write the HTML page of ``run_dir`` to ``out`` (default ``run_dir/view.html``)."""
    run = load_run(run_dir)
    out = check_file_out(out if out is not None else Path(run_dir) / "view.html", flag)
    text = render_html(run)
    _atomic_file(out, lambda p: p.write_text(text, encoding="utf-8"))
    return out


# ---------------------------------------------------------------------------------------- the GIF


def write_gif(
    run_dir, out, magnification: float = 1.0, frames: int = 60, fps: int = 15, size=(480, 320), flag: str = "--gif"
) -> Path:
    """The same drawing as an animated GIF (pillow): deformed links, the rigid arm dashed, the desired
    path, hubs and tip bodies, ``frames`` evenly spaced samples, the time and magnification written."""
    from PIL import Image, ImageDraw

    run = load_run(run_dir)
    out = check_file_out(out, flag)
    geo = run["geometry"]
    idx = frame_indices(len(geo["t"]), frames)
    t = np.asarray(geo["t"])[idx]
    C = np.asarray(geo["centreline"])[idx]
    J = np.asarray(geo["rigid"])[idx]
    fr = [np.asarray(lk["stations"]) / lk["length"] for lk in geo["links"]]
    Rg = np.stack(
        [J[:, i, None] + f[None, :, None] * (J[:, i + 1, None] - J[:, i, None]) for i, f in enumerate(fr)], axis=1
    )
    D = Rg + magnification * (C - Rg)  # the page's magnification: rigid + m (deformed - rigid)
    des = None if geo.get("desired_ee") is None else np.asarray(geo["desired_ee"])
    others = [np.asarray(c["centreline"])[idx] for c in geo.get("compare") or []]
    allp = np.concatenate(
        [D.reshape(-1, 2), J.reshape(-1, 2), np.zeros((1, 2))]
        + ([des] if des is not None else [])
        + [o.reshape(-1, 2) for o in others]
    )
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    W, H = size
    top = 22  # room for the caption
    pad = 0.06 * max(hi - lo) + 1e-3
    s = min(W / (hi[0] - lo[0] + 2 * pad), (H - top) / (hi[1] - lo[1] + 2 * pad))
    cx, cy = (lo + hi) / 2

    def px(p):
        p = np.atleast_2d(p)
        return [(float(W / 2 + (x - cx) * s), float(top + (H - top) / 2 - (y - cy) * s)) for x, y in p]

    def dashed(dr, pts, fill, width, on=7.0, off=5.0):
        for (x0, y0), (x1, y1) in itertools.pairwise(pts):
            n = np.hypot(x1 - x0, y1 - y0)
            d = 0.0
            while d < n:
                e = min(d + on, n)
                dr.line(
                    [
                        (x0 + (x1 - x0) * d / n, y0 + (y1 - y0) * d / n),
                        (x0 + (x1 - x0) * e / n, y0 + (y1 - y0) * e / n),
                    ],
                    fill=fill,
                    width=width,
                )
                d = e + off

    def dot(dr, p, r, fill):
        ((x, y),) = px(p)
        dr.ellipse([x - r, y - r, x + r, y + r], fill=fill)

    images = []
    for k in range(len(t)):
        im = Image.new("RGB", (W, H), "white")
        dr = ImageDraw.Draw(im)
        if des is not None:
            dr.line(px(des), fill=(42, 157, 80), width=1)
        dashed(dr, px(J[k]), (136, 136, 136), 2)
        for i in range(D.shape[1]):
            dr.line(px(D[k, i]), fill=(31, 95, 191), width=4, joint="curve")
        for o in others:  # compared arms (optimize's rigid quintic, verify-fe's FE beam) on top, as stored
            for i in range(o.shape[1]):
                dr.line(px(o[k, i]), fill=(214, 137, 16), width=2, joint="curve")
        for i in range(D.shape[1]):
            dot(dr, D[k, i, 0], 4, (51, 51, 51))
            dot(dr, D[k, i, -1], 4 if geo["links"][i]["tip_mass"] > 0 else 2, (192, 57, 43))
        ((bx, by),) = px([0.0, 0.0])
        dr.rectangle([bx - 7, by, bx + 7, by + 5], fill=(51, 51, 51))
        dr.text(
            (6, 5),
            f"{run['name']}   t = {t[k]:.3f} s   deflection x{magnification:g}   (rigid arm dashed)",
            fill=(20, 20, 20),
        )
        images.append(im.convert("P", palette=Image.Palette.ADAPTIVE, colors=32))
    duration = round(1000 / fps)
    _atomic_file(
        out,
        lambda p: images[0].save(
            p, format="GIF", save_all=True, append_images=images[1:], duration=duration, loop=0, optimize=True
        ),
    )
    return out
