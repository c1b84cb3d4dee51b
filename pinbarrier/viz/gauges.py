"""Limit gauges drawn in the 3D scene (for the live view, whose page is meshcat's own and has no overlay).

Per joint, a position gauge in :math:`[\\delta_1, \\Delta_1]` and a velocity gauge in
:math:`[\\delta_2, \\Delta_2]`: a bar with red end caps and a marker that slides with the joint and
takes the colour of the normalised margin :math:`\\mu` of :mod:`pinbarrier.plots`; a grey tick shows
the desired value. The standalone replay shows the same numbers in an HTML panel instead
(:mod:`pinbarrier.viz.overlay`).
"""

from __future__ import annotations

import io

import meshcat
import meshcat.geometry as mg
import meshcat.transformations as mtf
import numpy as np
from meshcat.animation import Animation
from numpy.typing import NDArray

from ..plots import margin_color, normalized_margin
from ..results import TrackingResult

FloatArray = NDArray[np.float64]


def _label_texture(text: str, fontsize: int = 28) -> mg.ImageTexture:
    """A PNG texture of ``text`` (Matplotlib Agg), for labels in the 3D scene."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(4.0, 0.5), dpi=160)
    FigureCanvasAgg(fig)
    fig.patch.set_facecolor((1.0, 1.0, 1.0, 0.75))  # light backing: black text stays readable on the dark floor
    fig.text(0.02, 0.5, text, fontsize=fontsize, va="center", ha="left", color="black", family="DejaVu Sans")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", facecolor=fig.get_facecolor())
    return mg.ImageTexture(image=mg.PngImage(buf.getvalue()))


class _Plane(mg.Geometry):  # type: ignore[misc]
    """three.js ``PlaneGeometry`` (in its x-y plane, seen from +z), which meshcat-python does not wrap."""

    def __init__(self, width: float, height: float) -> None:
        super().__init__()
        self.width, self.height = float(width), float(height)

    def lower(self, object_data: object) -> dict[str, object]:
        return {"uuid": self.uuid, "type": "PlaneGeometry", "width": self.width, "height": self.height}


_FACING = mtf.rotation_matrix(np.pi / 2, [1.0, 0.0, 0.0])
"""Turns a label plane (x right, y up, seen from +z) upright in the panel, facing the camera (the panel's -y side).

A label is a one-sided plane: a thin box showed its texture on both faces, one of them mirrored,
and the two read through each other."""


def frame_matrix(origin: FloatArray, right: FloatArray, up: FloatArray) -> FloatArray:
    """Pose whose x axis is ``right`` and z axis ``up``, at ``origin``."""
    T = np.eye(4)
    normal = np.cross(up, right)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = right, normal, up, origin
    return T


def _along(v: FloatArray, lo: float, up: float, length: float) -> FloatArray:
    """Position of a gauge marker along a bar of ``length`` for values ``v`` in ``[lo, up]`` (middle if unbounded)."""
    if not (np.isfinite(lo) and np.isfinite(up)):
        return np.full(len(v), 0.5 * length)
    return length * np.clip((v - lo) / (up - lo), -0.05, 1.05)


def draw_gauges(
    vis: meshcat.Visualizer,
    anim: Animation,
    result: TrackingResult,
    idx: NDArray[np.int_],
    center: FloatArray,
    radius: float,
    half_w: float,
    right: FloatArray,
    up: FloatArray,
) -> tuple[list[str], float]:
    """Position and velocity gauges of every joint, markers animated in place and colour.

    Returns the gauge nodes and the right edge of the panel (along ``right``, from ``center``).
    """
    n = result.nv
    b = result.bounds
    L = 0.4 * radius  # bar length
    w = 0.03 * radius  # bar thickness
    row = 0.11 * radius  # row spacing
    col = 0.52 * radius  # column spacing (position | velocity)
    label_w = 0.45 * radius
    start = half_w + 0.1 * radius + label_w  # panel origin, along ``right`` from ``center``
    origin = center + right * start + up * (0.5 * (n - 1) * row)
    panel = frame_matrix(origin, right, up)
    vis["gauges"].set_transform(panel)
    bar_mat = mg.MeshLambertMaterial(color=0xB8B8B8)
    cap_mat = mg.MeshLambertMaterial(color=0xC81E1E)
    tick_mat = mg.MeshLambertMaterial(color=0x505050)
    nodes: list[str] = []
    for kind, (x, xd, lo, up_b), offset in (
        ("position", (result.q, result.q_des, b.q_lower, b.q_upper), 0.0),
        ("velocity", (result.dq, result.dq_des, b.dq_lower, b.dq_upper), col),
    ):
        mu = normalized_margin(x, lo, up_b)
        header = vis[f"gauges/{kind}_label"]
        header.set_object(
            _Plane(0.9 * L, 0.9 * L / 8), mg.MeshBasicMaterial(map=_label_texture(kind), transparent=True)
        )
        header.set_transform(mtf.translation_matrix([offset + 0.5 * L, 0.0, row * 0.9]) @ _FACING)
        for i in range(n):
            base = f"gauges/{kind}/{i:02d}"
            z = -i * row
            finite = bool(np.isfinite(lo[i]) and np.isfinite(up_b[i]))
            vis[f"{base}/bar"].set_object(mg.Box([L, w * 0.5, w * 0.5]), bar_mat)
            vis[f"{base}/bar"].set_transform(mtf.translation_matrix([offset + 0.5 * L, 0.0, z]))
            if finite:
                for side, s in (("lower", 0.0), ("upper", L)):
                    vis[f"{base}/{side}"].set_object(mg.Box([w * 0.4, w, 1.6 * w]), cap_mat)
                    vis[f"{base}/{side}"].set_transform(mtf.translation_matrix([offset + s, 0.0, z]))
                if kind == "velocity" and lo[i] < 0 < up_b[i]:
                    zero = L * (0 - lo[i]) / (up_b[i] - lo[i])
                    vis[f"{base}/zero"].set_object(mg.Box([w * 0.2, w * 0.7, w * 1.1]), tick_mat)
                    vis[f"{base}/zero"].set_transform(mtf.translation_matrix([offset + zero, 0.0, z]))
            marker = vis[f"{base}/marker"]
            marker.set_object(mg.Box([w * 0.9, w * 1.3, w * 2.0]), mg.MeshLambertMaterial(color=0x30B040))
            desired = vis[f"{base}/desired"]
            desired.set_object(mg.Box([w * 0.25, w * 1.5, w * 2.0]), tick_mat)
            nodes.append(f"{base}/marker")

            px, pd = (_along(v[idx, i], lo[i], up_b[i], L) for v in (x, xd))
            colors = margin_color(mu[idx, i])
            for f in range(len(idx)):
                fr = anim.at_frame(vis, f)
                fr[f"{base}/marker"].set_transform(mtf.translation_matrix([offset + px[f], 0.0, z]))
                fr[f"{base}/desired"].set_transform(mtf.translation_matrix([offset + pd[f], 0.0, z]))
                fr[f"{base}/marker/<object>"].set_property("material.color", "color", colors[f].tolist())
            marker.set_transform(mtf.translation_matrix([offset + px[0], 0.0, z]))
            desired.set_transform(mtf.translation_matrix([offset + pd[0], 0.0, z]))
            marker["<object>"].set_property("material.color", [float(c) for c in colors[0]])
    # joint names, left of the position column
    for i, name in enumerate(result.joint_names):
        lab = vis[f"gauges/names/{i:02d}"]
        lab.set_object(
            _Plane(0.95 * label_w, 0.95 * label_w / 8),
            mg.MeshBasicMaterial(map=_label_texture(name), transparent=True),
        )
        lab.set_transform(mtf.translation_matrix([-0.5 * label_w, 0.0, -i * row]) @ _FACING)
    return nodes, start + col + L + 0.05 * radius
