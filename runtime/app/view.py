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
from pathlib import Path

import numpy as np

from ..model.geometry import DEFAULT_POINTS, centrelines, rigid_joints, stations
from .errors import UsageError

__all__ = [
    "GEOMETRY",
    "GEOMETRY_FORMAT",
    "MAX_FRAMES",
    "MAX_GEOMETRY_SAMPLES",
    "desired_end_effector",
    "frame_indices",
    "load_run",
    "planned_end_effector",
    "render_html",
    "write_geometry",
    "write_gif",
    "write_view",
]

GEOMETRY = "geometry.json"
GEOMETRY_FORMAT = "flexlink-geometry/1"
DECIMALS = 10  # coordinates are written rounded to 1e-10 m (far below the 1e-6 m a drawing needs)
MAX_FRAMES = 2000  # the page embeds at most this many samples (evenly strided; the first and last kept)
MAX_GEOMETRY_SAMPLES = 20_000  # geometry.json holds at most this many (~1.3 MB per 1000 samples per link)


# ---------------------------------------------------------------------------------------- the file


def desired_end_effector(run) -> np.ndarray | None:
    """``(N, 2)`` desired end-effector positions of a ``flexlink.runtime.app.run.Run`` at its output times, or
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


# ---------------------------------------------------------------------------------------- the page


def frame_indices(n: int, max_frames: int = MAX_FRAMES) -> np.ndarray:
    """Indices of the samples the page embeds: all, or ``max_frames`` evenly strided ones."""
    if n <= max_frames:
        return np.arange(n)
    return np.unique(np.round(np.linspace(0, n - 1, max_frames)).astype(int))


def page_data(run: dict, max_frames: int = MAX_FRAMES) -> dict:
    geo = run["geometry"]
    idx = frame_indices(len(geo["t"]), max_frames)
    pick = lambda a: None if a is None else np.asarray(a, float)[idx].tolist()
    return {
        "name": run["name"],
        "t": pick(geo["t"]),
        "fractions": [(np.asarray(lk["stations"]) / lk["length"]).tolist() for lk in geo["links"]],
        "tip_mass": [lk["tip_mass"] for lk in geo["links"]],
        "centreline": pick(geo["centreline"]),
        "rigid": pick(geo["rigid"]),
        "desired": pick(geo.get("desired_ee")),
        "compare": [{"label": str(c["label"]), "centreline": pick(c["centreline"])} for c in geo.get("compare") or []],
        "series": [
            {
                "title": s["title"],
                "unit": s["unit"],
                "names": s["names"],
                "values": [np.round(np.asarray(v)[idx], 12).tolist() for v in s["values"]],
            }
            for s in run["series"]
        ],
    }


def render_html(run: dict, max_frames: int = MAX_FRAMES) -> str:
    """The page: all script, style and data inline (no network)."""
    data = json.dumps(page_data(run, max_frames), separators=(",", ":")).replace("</", "<\\/")
    title = str(run["name"]).replace("&", "&amp;").replace("<", "&lt;")
    return _PAGE.replace("__TITLE__", title).replace("__DATA__", data).replace("__SCRIPT__", _SCRIPT)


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
        images.append(im.convert("P", palette=Image.ADAPTIVE, colors=32))
    duration = round(1000 / fps)
    _atomic_file(
        out,
        lambda p: images[0].save(
            p, format="GIF", save_all=True, append_images=images[1:], duration=duration, loop=0, optimize=True
        ),
    )
    return out


_PAGE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>flexlink view: __TITLE__</title>
<link rel="icon" href="data:,">
<style>
body{font:14px system-ui,sans-serif;margin:12px;color:#222;background:#fafafa}
h1{font-size:17px;margin:0 0 8px}
#controls{display:flex;flex-wrap:wrap;gap:12px;align-items:center;margin:6px 0}
#controls label{display:flex;gap:6px;align-items:center}
canvas{background:#fff;border:1px solid #ccc;display:block;margin:4px 0}
#slider{width:420px}
.readout{font-variant-numeric:tabular-nums;min-width:9em}
</style></head><body>
<h1>flexlink view: __TITLE__</h1>
<div id="controls">
<button id="play">play</button>
<label>speed <select id="speed"><option>0.1</option><option>0.25</option><option>0.5</option>
<option selected>1</option><option>2</option><option>4</option></select></label>
<label>time <input id="slider" type="range" min="0" max="0" value="0"></label>
<span id="tlabel" class="readout"></span>
<label>deflection <input id="mag" type="range" min="1" max="100" value="1"></label>
<span id="mlabel" class="readout"></span>
</div>
<canvas id="arm" width="960" height="480"></canvas>
<div id="plots"></div>
<script type="application/json" id="flexlink-data">__DATA__</script>
<script>__SCRIPT__</script>
</body></html>
"""

_SCRIPT = r"""
(function () {
  "use strict";
  var D = JSON.parse(document.getElementById("flexlink-data").textContent);
  var N = D.t.length, R = D.centreline[0].length;
  var frame = 0, mag = 1, playing = false, speed = 1, simTime = D.t[0], last = null;
  var arm = document.getElementById("arm"), ctx = arm.getContext("2d");
  var slider = document.getElementById("slider"), magIn = document.getElementById("mag");
  slider.max = String(N - 1);

  // rigid link i's point at station fraction f: the straight link between the rigid joints
  function rigidPoint(k, i, f) {
    var a = D.rigid[k][i], b = D.rigid[k][i + 1];
    return [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])];
  }
  // drawn points of every link at frame k and magnification m: rigid + m (deformed - rigid)
  function points(k, m) {
    var out = [];
    for (var i = 0; i < R; i++) {
      var link = [], c = D.centreline[k][i], fr = D.fractions[i];
      for (var j = 0; j < c.length; j++) {
        var r = rigidPoint(k, i, fr[j]);
        link.push([r[0] + m * (c[j][0] - r[0]), r[1] + m * (c[j][1] - r[1])]);
      }
      out.push(link);
    }
    return out;
  }
  var box = null;
  function bounds() {  // over every frame at the current magnification, the rigid arm and the path
    var lo = [0, 0], hi = [0, 0];
    function add(p) { lo[0] = Math.min(lo[0], p[0]); lo[1] = Math.min(lo[1], p[1]);
                      hi[0] = Math.max(hi[0], p[0]); hi[1] = Math.max(hi[1], p[1]); }
    for (var k = 0; k < N; k++) {
      points(k, mag).forEach(function (l) { l.forEach(add); });
      D.rigid[k].forEach(add);
      if (D.desired) add(D.desired[k]);
      D.compare.forEach(function (c) { c.centreline[k].forEach(function (l) { l.forEach(add); }); });
    }
    var pad = 0.06 * Math.max(hi[0] - lo[0], hi[1] - lo[1]) + 1e-3;
    var w = hi[0] - lo[0] + 2 * pad, h = hi[1] - lo[1] + 2 * pad;
    var s = Math.min(arm.width / w, arm.height / h);
    box = {s: s, x0: lo[0] - pad - (arm.width / s - w) / 2, y0: lo[1] - pad - (arm.height / s - h) / 2};
  }
  function X(p) { return (p[0] - box.x0) * box.s; }
  function Y(p) { return arm.height - (p[1] - box.y0) * box.s; }
  function line(pts, style, width, dash) {
    ctx.beginPath(); ctx.strokeStyle = style; ctx.lineWidth = width; ctx.setLineDash(dash || []);
    pts.forEach(function (p, j) { if (j) ctx.lineTo(X(p), Y(p)); else ctx.moveTo(X(p), Y(p)); });
    ctx.stroke(); ctx.setLineDash([]);
  }
  function dot(p, rad, fill) {
    ctx.beginPath(); ctx.fillStyle = fill; ctx.arc(X(p), Y(p), rad, 0, 2 * Math.PI); ctx.fill();
  }
  function drawArm() {
    ctx.clearRect(0, 0, arm.width, arm.height);
    // a 0.1 m grid
    ctx.strokeStyle = "#eee"; ctx.lineWidth = 1;
    var g0 = Math.floor(box.x0 * 10), g1 = Math.ceil((box.x0 + arm.width / box.s) * 10);
    for (var g = g0; g <= g1; g++) { ctx.beginPath(); ctx.moveTo(X([g / 10, 0]), 0); ctx.lineTo(X([g / 10, 0]), arm.height); ctx.stroke(); }
    g0 = Math.floor(box.y0 * 10); g1 = Math.ceil((box.y0 + arm.height / box.s) * 10);
    for (g = g0; g <= g1; g++) { ctx.beginPath(); ctx.moveTo(0, Y([0, g / 10])); ctx.lineTo(arm.width, Y([0, g / 10])); ctx.stroke(); }
    if (D.desired) {
      line(D.desired, "#2a9d50", 1.5);
      dot(D.desired[frame], 4, "#2a9d50");
    }
    var tail = [];
    for (var k = 0; k <= frame; k++) tail.push(D.centreline[k][R - 1][D.centreline[k][R - 1].length - 1]);
    if (mag === 1) line(tail, "rgba(192,57,43,0.45)", 1);
    line(D.rigid[frame], "#888", 2, [7, 5]);
    var P = points(frame, mag);
    P.forEach(function (l) { line(l, "#1f5fbf", 4); });
    D.compare.forEach(function (c) {  // other arms at the same time (drawn as stored, magnification 1), on top
      c.centreline[frame].forEach(function (l) { line(l, "rgba(214,137,16,0.95)", 2); dot(l[l.length - 1], 3, "#d68910"); });
    });
    P.forEach(function (l, i) {
      dot(l[0], 6, "#333");                                         // the hub (joint) of link i
      dot(l[l.length - 1], D.tip_mass[i] > 0 ? 6 : 3, "#c0392b");  // its tip body
    });
    ctx.fillStyle = "#333"; ctx.fillRect(X([0, 0]) - 9, Y([0, 0]), 18, 8);  // the base
    ctx.fillStyle = "#222"; ctx.font = "14px system-ui,sans-serif";
    ctx.fillText("t = " + D.t[frame].toFixed(3) + " s    deflection \u00d7" + mag, 10, 20);
    ctx.fillStyle = "#1f5fbf"; ctx.fillText("flexible arm", 10, 40);
    ctx.fillStyle = "#888"; ctx.fillText("rigid arm (dashed)", 110, 40);
    if (D.desired) { ctx.fillStyle = "#2a9d50"; ctx.fillText("desired path", 250, 40); }
    D.compare.forEach(function (c, n) { ctx.fillStyle = "#d68910"; ctx.fillText(c.label + " (orange, x1)", 360 + 200 * n, 40); });
  }
  // plots, synchronised with the time cursor
  var plots = [], colours = ["#1f5fbf", "#c0392b", "#2a9d50", "#8e44ad", "#d68910", "#17a589"];
  D.series.forEach(function (s) {
    var c = document.createElement("canvas"); c.width = 960; c.height = 170;
    document.getElementById("plots").appendChild(c);
    var lo = Infinity, hi = -Infinity;
    s.values.forEach(function (v) { v.forEach(function (y) { lo = Math.min(lo, y); hi = Math.max(hi, y); }); });
    if (!(hi > lo)) { lo -= 1; hi += 1; }
    var p = {c: c, s: s, lo: lo - 0.05 * (hi - lo), hi: hi + 0.05 * (hi - lo)};
    c.addEventListener("click", function (e) {
      var rect = c.getBoundingClientRect(), f = (e.clientX - rect.left - 60) / (c.width - 70);
      seek(D.t[0] + f * (D.t[N - 1] - D.t[0])); setPlaying(false);
    });
    plots.push(p);
  });
  function drawPlot(p) {
    var c = p.c, g = c.getContext("2d"), L = 60, W = c.width - 70, H = c.height - 40, T = 20;
    var t0 = D.t[0], t1 = D.t[N - 1] > t0 ? D.t[N - 1] : t0 + 1;
    function px(t) { return L + (t - t0) / (t1 - t0) * W; }
    function py(y) { return T + (p.hi - y) / (p.hi - p.lo) * H; }
    g.clearRect(0, 0, c.width, c.height);
    g.strokeStyle = "#999"; g.lineWidth = 1; g.strokeRect(L, T, W, H);
    g.fillStyle = "#222"; g.font = "12px system-ui,sans-serif";
    g.fillText(p.s.title + " (" + p.s.unit + ")", L, 14);
    g.fillText(p.hi.toPrecision(3), 2, T + 10); g.fillText(p.lo.toPrecision(3), 2, T + H);
    g.fillText(t0.toFixed(2) + " s", L, T + H + 14); g.fillText(t1.toFixed(2) + " s", L + W - 40, T + H + 14);
    if (p.lo < 0 && p.hi > 0) { g.strokeStyle = "#ddd"; g.beginPath(); g.moveTo(L, py(0)); g.lineTo(L + W, py(0)); g.stroke(); }
    p.s.values.forEach(function (v, n) {
      g.strokeStyle = colours[n % colours.length]; g.lineWidth = 1.5; g.beginPath();
      v.forEach(function (y, k) { if (k) g.lineTo(px(D.t[k]), py(y)); else g.moveTo(px(D.t[k]), py(y)); });
      g.stroke();
      g.fillStyle = g.strokeStyle;
      g.fillText(p.s.names[n] + " = " + v[frame].toPrecision(4), L + 10 + 150 * n, T + 14);
    });
    g.strokeStyle = "#000"; g.beginPath(); g.moveTo(px(D.t[frame]), T); g.lineTo(px(D.t[frame]), T + H); g.stroke();
  }
  function draw() {
    drawArm(); plots.forEach(drawPlot);
    slider.value = String(frame);
    document.getElementById("tlabel").textContent = "t = " + D.t[frame].toFixed(4) + " s";
    document.getElementById("mlabel").textContent = "\u00d7" + mag;
  }
  function nearest(t) {  // the sample nearest to t (the times increase)
    var a = 0, b = N - 1;
    if (t <= D.t[0]) return 0;
    if (t >= D.t[N - 1]) return N - 1;
    while (b - a > 1) { var m = (a + b) >> 1; if (D.t[m] <= t) a = m; else b = m; }
    return (t - D.t[a] <= D.t[b] - t) ? a : b;
  }
  function seek(t) { frame = nearest(Number(t)); simTime = D.t[frame]; draw(); return D.t[frame]; }
  function setPlaying(on) {
    playing = on; document.getElementById("play").textContent = on ? "pause" : "play"; last = null;
    if (on && frame === N - 1) { frame = 0; simTime = D.t[0]; }
    if (on) requestAnimationFrame(tick);
  }
  function tick(now) {
    if (!playing) return;
    if (last !== null) {
      simTime += speed * (now - last) / 1000;
      if (simTime >= D.t[N - 1]) { simTime = D.t[N - 1]; frame = N - 1; draw(); setPlaying(false); return; }
      frame = nearest(simTime); draw();
    }
    last = now; requestAnimationFrame(tick);
  }
  document.getElementById("play").addEventListener("click", function () { setPlaying(!playing); });
  document.getElementById("speed").addEventListener("change", function (e) { speed = Number(e.target.value); });
  slider.addEventListener("input", function () { frame = Number(slider.value); simTime = D.t[frame]; draw(); });
  magIn.addEventListener("input", function () { mag = Number(magIn.value); bounds(); draw(); });
  window.flexlink = {
    seek: seek,
    time: function () { return D.t[frame]; },
    pose: function () { return points(frame, 1); },
    frames: N
  };
  bounds(); draw();
})();
"""
