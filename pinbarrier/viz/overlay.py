r"""The HTML panel beside the standalone replay's 3D view: where each joint is against its bounds, and the error.

At the replay's current time (meshcat's animation clock, read every animation frame) the panel shows

* per joint, a **position bar** over :math:`[\delta_1, \Delta_1]` and a **velocity bar** over
  :math:`[\delta_2, \Delta_2]`: a marker at the actual value coloured by the normalised margin
  :math:`\mu` of :mod:`pinbarrier.plots` (green far from the bounds, red near one), a dark tick at the
  desired value, and the numbers: the value and its margin :math:`\min(x - \delta, \Delta - x)` to
  the nearer bound, named;
* the **joint closest to a bound** (smallest :math:`\mu` over positions and velocities), its row
  highlighted and a line saying which bound and by how much;
* a **time plot of the tracking error** :math:`q_i - q_{d,i}` of every joint over the whole run with
  a cursor at the current time (click the plot to seek there).

Every number is computed here in Python at the frames the animation shows (frame ``f`` at
``f / fps`` s); the page's script only picks the frame of the clock and writes the numbers, so the
page and :func:`overlay_data` agree by construction. Each row carries its numbers as ``data-*``
attributes too, which is what the browser test reads.
"""

from __future__ import annotations

import html
import json
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..plots import margin_color, normalized_margin
from ..results import TrackingResult

FloatArray = NDArray[np.float64]

DIGITS = 6
"""Significant digits of the numbers embedded in the page."""


def _num(a: FloatArray) -> list[Any]:
    """Nested lists of floats rounded to :data:`DIGITS` significant digits; None for NaN or infinity."""
    flat = [None if not np.isfinite(v) else float(f"{v:.{DIGITS}g}") for v in np.ravel(a)]
    return np.array(flat, dtype=object).reshape(np.shape(a)).tolist()


def _hex(rgb: FloatArray) -> list[Any]:
    ints = np.clip(np.round(255 * np.asarray(rgb)), 0, 255).astype(int)
    return [[f"#{r:02x}{g:02x}{b:02x}" for r, g, b in row] for row in ints]


def nearest_bound(x: FloatArray, lower: FloatArray, upper: FloatArray) -> tuple[FloatArray, NDArray[np.int_]]:
    """Distance ``min(x - lower, upper - x)`` to the nearer bound (negative outside) and which (0 lower, 1 upper).

    ``inf`` where that side's bound is infinite.
    """
    with np.errstate(invalid="ignore"):
        below, above = x - lower, upper - x
    side = (above < below).astype(int)
    return np.where(side == 1, above, below), side


def overlay_data(result: TrackingResult, frame_index: NDArray[np.int_], fps: float) -> dict[str, Any]:
    """The numbers the panel shows at each animation frame (``frame_index[f]`` is the sample of frame ``f``)."""
    idx = np.asarray(frame_index, dtype=int)
    b = result.bounds
    out: dict[str, Any] = {
        "robot": result.robot_name,
        "controller": result.controller,
        "joints": list(result.joint_names),
        "fps": float(fps),
        "t": _num(result.t[idx] - result.t[0]),
        "bounds": {
            "q": _num(np.stack([b.q_lower, b.q_upper], axis=1)),
            "dq": _num(np.stack([b.dq_lower, b.dq_upper], axis=1)),
        },
        "e": _num(result.q[idx] - result.q_des[idx]),
    }
    mus = []
    for kind, x, xd, lo, up in (
        ("q", result.q[idx], result.q_des[idx], b.q_lower, b.q_upper),
        ("dq", result.dq[idx], result.dq_des[idx], b.dq_lower, b.dq_upper),
    ):
        mu = normalized_margin(x, lo, up)
        margin, side = nearest_bound(x, lo, up)
        out[kind] = _num(x)
        out[kind + "_des"] = _num(xd)
        out[kind + "_margin"] = _num(margin)
        out[kind + "_side"] = side.tolist()
        out[kind + "_mu"] = _num(mu)
        out[kind + "_color"] = _hex(margin_color(mu))
        mus.append(mu)
    # the (joint, kind) of smallest normalised margin at each frame; None when every bound is infinite
    both = np.concatenate(mus, axis=1)
    closest: list[Any] = []
    for row in both:
        if np.all(np.isnan(row)):
            closest.append(None)
            continue
        k = int(np.nanargmin(row))
        closest.append([k % result.nv, "q" if k < result.nv else "dq"])
    out["closest"] = closest
    return out


CSS = """
#pb-overlay { flex: 0 0 460px; height: 100%; overflow-y: auto; box-sizing: border-box; padding: 12px 14px;
  background: #fbfbfa; border-left: 1px solid #c8c8c8; font: 14px/1.35 "DejaVu Sans", Arial, sans-serif;
  color: #1a1a1a; }
#pb-overlay h1 { font-size: 16px; margin: 0 0 4px 0; }
#pb-time { font-variant-numeric: tabular-nums; font-size: 15px; }
#pb-closest { margin: 6px 0 8px 0; padding: 5px 7px; background: #fff3d6; border: 1px solid #e0c070;
  border-radius: 4px; }
#pb-joints { border-collapse: collapse; width: 100%; table-layout: fixed; }
#pb-joints th { font-size: 12px; font-weight: normal; color: #555; text-align: left; padding: 2px 3px; }
#pb-joints td { padding: 4px 3px; vertical-align: top; border-top: 1px solid #e4e4e4; }
#pb-joints td.pb-name { overflow-wrap: anywhere; font-weight: bold; font-size: 13px; }
#pb-joints tr.pb-closest td { background: #ffe9b8; }
#pb-joints tr.pb-closest td.pb-name { color: #9a3a00; }
.pb-bar { position: relative; height: 12px; background: #dcdcdc; border-left: 3px solid #c81e1e;
  border-right: 3px solid #c81e1e; margin: 3px 0 2px 0; }
.pb-bar.pb-open { border-color: #999; }
.pb-mark { position: absolute; top: -3px; width: 8px; height: 18px; margin-left: -4px; border-radius: 2px;
  box-shadow: 0 0 0 1px #333; }
.pb-des { position: absolute; top: -4px; width: 2px; height: 20px; margin-left: -1px; background: #333; }
.pb-num { font-size: 12px; font-variant-numeric: tabular-nums; }
.pb-num span { white-space: nowrap; }
.pb-num.pb-near { color: #b00000; font-weight: bold; }
#pb-plot { display: block; margin-top: 6px; cursor: crosshair; }
#pb-plot text { font: 11px "DejaVu Sans", Arial, sans-serif; fill: #444; }
#pb-legend { font-size: 12px; }
#pb-legend span { display: inline-block; margin-right: 10px; white-space: nowrap; }
#pb-note { font-size: 11px; color: #666; margin-top: 6px; }
"""

HTML = """<aside id="pb-overlay" data-frame="-1">
<h1 id="pb-title">{title}</h1>
<div id="pb-time">t = – s</div>
<div id="pb-closest">closest to a bound: –</div>
<table id="pb-joints"><colgroup><col style="width:27%"><col style="width:36.5%"><col style="width:36.5%"></colgroup>
<thead><tr><th>joint</th><th>position q in [δ₁, Δ₁]</th><th>velocity q̇ in [δ₂, Δ₂]</th></tr></thead>
<tbody></tbody></table>
<div style="margin-top:10px"><b>tracking error q − q<sub>d</sub></b> <span id="pb-enorm"></span></div>
<svg id="pb-plot" width="430" height="170"></svg>
<div id="pb-legend"></div>
<div id="pb-note">Marker: actual value, coloured by the margin μ (green ≥ 0.3, red ≤ 0.05 of the half-range);
tick: desired value; red ends: the bounds. Margin: distance to the nearer bound. SI units (rad, rad/s;
m, m/s for prismatic joints).</div>
</aside>"""

JS = """<script>
var pinbarrierOverlay = %(data)s;
(function () {
  var D = pinbarrierOverlay, n = D.joints.length, N = D.t.length;
  var COLORS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
                "#bcbd22", "#17becf"];
  var SIDE = ["lower", "upper"], KIND = {q: "position", dq: "velocity"};
  // 3 decimals, or 3 significant digits below 0.01 (a margin of 0.004 must not read 0.004 or 0.000 alike)
  function fmt(v) { return v === null ? "∞" : (Math.abs(v) >= 0.01 || v === 0 ? v.toFixed(3) : v.toExponential(2)); }
  function frac(v, b) { return (b[0] === null || b[1] === null) ? 0.5 : Math.min(1.04, Math.max(-0.04, (v - b[0]) / (b[1] - b[0]))); }
  var body = document.querySelector("#pb-joints tbody"), rows = [];
  for (var i = 0; i < n; i++) {
    var tr = document.createElement("tr");
    tr.setAttribute("data-joint", D.joints[i]);
    var name = document.createElement("td"); name.className = "pb-name";
    D.joints[i].split("_").forEach(function (part, j, all) {  // long names wrap after an underscore
      name.appendChild(document.createTextNode(part + (j < all.length - 1 ? "_" : "")));
      if (j < all.length - 1) name.appendChild(document.createElement("wbr"));
    });
    name.style.borderLeft = "4px solid " + COLORS[i %% COLORS.length];
    tr.appendChild(name);
    var cells = {};
    ["q", "dq"].forEach(function (k) {
      var td = document.createElement("td"), bar = document.createElement("div"), mark = document.createElement("div"),
          des = document.createElement("div"), num = document.createElement("div");
      bar.className = "pb-bar" + ((D.bounds[k][i][0] === null || D.bounds[k][i][1] === null) ? " pb-open" : "");
      mark.className = "pb-mark"; des.className = "pb-des"; num.className = "pb-num pb-" + k;
      bar.appendChild(des); bar.appendChild(mark); td.appendChild(bar); td.appendChild(num);
      td.title = "bounds [" + fmt(D.bounds[k][i][0]) + ", " + fmt(D.bounds[k][i][1]) + "]";
      var val = document.createElement("span"), mrg = document.createElement("span");
      val.className = "pb-val"; mrg.className = "pb-mrg";
      num.appendChild(val); num.appendChild(document.createTextNode(" ")); num.appendChild(mrg);
      tr.appendChild(td); cells[k] = {mark: mark, des: des, num: num, val: val, mrg: mrg};
    });
    body.appendChild(tr); rows.push({tr: tr, cells: cells});
  }
  // the error plot: every joint over the whole run, a cursor at the clock
  var svg = document.getElementById("pb-plot"), W = 430, H = 170, L = 52, R = 8, T = 8, B = 22, NS = "http://www.w3.org/2000/svg";
  var tEnd = D.t[N - 1] || 1, E = 0;
  for (var f = 0; f < N; f++) for (var i = 0; i < n; i++) if (D.e[f][i] !== null) E = Math.max(E, Math.abs(D.e[f][i]));
  E = E || 1;
  function X(t) { return L + (W - L - R) * t / tEnd; }
  function Y(v) { return T + (H - T - B) * (1 - (v + E) / (2 * E)); }
  function el(tag, attrs, text) {
    var e = document.createElementNS(NS, tag);
    for (var a in attrs) e.setAttribute(a, attrs[a]);
    if (text !== undefined) e.textContent = text;
    svg.appendChild(e); return e;
  }
  el("rect", {x: L, y: T, width: W - L - R, height: H - T - B, fill: "#fff", stroke: "#bbb"});
  [-E, 0, E].forEach(function (v) {
    el("line", {x1: L, x2: W - R, y1: Y(v), y2: Y(v), stroke: v === 0 ? "#999" : "#e4e4e4"});
    el("text", {x: L - 4, y: Y(v) + 4, "text-anchor": "end"}, v === 0 ? "0" : v.toExponential(1));
  });
  for (var k = 0; k <= 4; k++) {
    var tk = tEnd * k / 4;
    el("text", {x: X(tk), y: H - 6, "text-anchor": "middle"}, tk.toFixed(tEnd < 4 ? 2 : 1) + (k === 4 ? " s" : ""));
  }
  for (var i = 0; i < n; i++) {
    var pts = [];
    for (var f = 0; f < N; f++) if (D.e[f][i] !== null) pts.push(X(D.t[f]).toFixed(1) + "," + Y(D.e[f][i]).toFixed(1));
    el("polyline", {points: pts.join(" "), fill: "none", stroke: COLORS[i %% COLORS.length], "stroke-width": 1.3});
  }
  var cursor = el("line", {id: "pb-cursor", x1: L, x2: L, y1: T, y2: H - B, stroke: "#000", "stroke-width": 1.5});
  svg.addEventListener("click", function (ev) {
    var r = svg.getBoundingClientRect(), t = (ev.clientX - r.left - L) / (W - L - R) * tEnd;
    pinbarrierSeek(Math.max(0, Math.min(tEnd, t)));
  });
  var legend = document.getElementById("pb-legend");
  for (var i = 0; i < n; i++) {
    var s = document.createElement("span"); s.style.color = COLORS[i %% COLORS.length];
    s.textContent = "■ " + D.joints[i]; legend.appendChild(s);
  }
  var panel = document.getElementById("pb-overlay"), last = -1;
  function show(f) {
    panel.setAttribute("data-frame", f); panel.setAttribute("data-t", D.t[f]);
    document.getElementById("pb-time").textContent = "t = " + D.t[f].toFixed(3) + " s   (frame " + f + " of " + (N - 1) + ")";
    var c = D.closest[f], en = 0;
    for (var i = 0; i < n; i++) {
      var row = rows[i];
      row.tr.className = (c && c[0] === i) ? "pb-closest" : "";
      row.tr.setAttribute("data-e", D.e[f][i]);
      if (D.e[f][i] !== null) en += D.e[f][i] * D.e[f][i];
      ["q", "dq"].forEach(function (k) {
        var cell = row.cells[k], v = D[k][f][i], m = D[k + "_margin"][f][i], side = SIDE[D[k + "_side"][f][i]];
        cell.mark.style.left = (100 * frac(v, D.bounds[k][i])).toFixed(2) + "%%";
        cell.des.style.left = (100 * frac(D[k + "_des"][f][i], D.bounds[k][i])).toFixed(2) + "%%";
        cell.mark.style.background = D[k + "_color"][f][i];
        cell.val.textContent = fmt(v) + " ·"; cell.mrg.textContent = fmt(m) + " to " + side;
        cell.num.className = "pb-num pb-" + k + ((c && c[0] === i && c[1] === k) ? " pb-near" : "");
        row.tr.setAttribute("data-" + k, v);
        row.tr.setAttribute("data-" + k + "-margin", m);
        row.tr.setAttribute("data-" + k + "-side", side);
      });
    }
    document.getElementById("pb-enorm").textContent = "‖q − q_d‖ = " + fmt(Math.sqrt(en));
    var box = document.getElementById("pb-closest");
    if (c) {
      var k = c[1], m = D[k + "_margin"][f][c[0]];
      box.innerHTML = "closest to a bound: <b>" + D.joints[c[0]].replace(/[<&]/g, "") + "</b> " + KIND[k] + ", <b>" + fmt(m) +
        "</b> from its " + SIDE[D[k + "_side"][f][c[0]]] + " bound (μ = " + D[k + "_mu"][f][c[0]].toFixed(3) + ")";
      box.setAttribute("data-joint", D.joints[c[0]]); box.setAttribute("data-kind", k); box.setAttribute("data-margin", m);
    } else {
      box.textContent = "closest to a bound: no finite bound"; box.removeAttribute("data-joint");
    }
    cursor.setAttribute("x1", X(D.t[f])); cursor.setAttribute("x2", X(D.t[f]));
  }
  function tick() {
    var clock = pinbarrierTime(), f = Math.round(clock * D.fps);
    panel.setAttribute("data-clock", clock);
    f = Math.max(0, Math.min(N - 1, isFinite(f) ? f : 0));
    if (f !== last) { show(f); last = f; }
    window.requestAnimationFrame(tick);
  }
  window.pinbarrierOverlayStart = tick;
  show(0);
})();
</script>"""


def overlay_parts(result: TrackingResult, frame_index: NDArray[np.int_], fps: float) -> dict[str, str]:
    """``overlay_html``, ``overlay_css`` and ``overlay_js`` for :func:`pinbarrier.viz.page.standalone_html`."""
    data = json.dumps(overlay_data(result, frame_index, fps), separators=(",", ":"), allow_nan=False)
    title = html.escape(f"{result.robot_name} / {result.controller}")
    # "</" cannot close the script early: the data is JSON, escape the slash
    return {
        "overlay_html": HTML.format(title=title),
        "overlay_css": CSS,
        "overlay_js": JS % {"data": data.replace("</", "<\\/")},
    }
