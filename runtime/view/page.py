"""The page of ``flexlink view``: the run's data (at most ``MAX_FRAMES`` samples) and the script and
style that draw it, assembled into one self-contained HTML file (no network).  ``view`` reads the
run and writes the file; this module only builds the text."""

from __future__ import annotations

import json

import numpy as np

__all__ = ["MAX_FRAMES", "frame_indices", "page_data", "render_html"]

MAX_FRAMES = 2000  # the page embeds at most this many samples (evenly strided; the first and last kept)


def frame_indices(n: int, max_frames: int = MAX_FRAMES) -> np.ndarray:
    """Indices of the samples the page embeds: all, or ``max_frames`` evenly strided ones."""
    if n <= max_frames:
        return np.arange(n)
    return np.unique(np.round(np.linspace(0, n - 1, max_frames)).astype(int))


def page_data(run: dict, max_frames: int = MAX_FRAMES) -> dict:
    """The page's data: the geometry and the plotted series at the embedded samples."""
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
