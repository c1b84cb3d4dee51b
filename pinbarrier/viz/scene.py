r"""Draw a run into a meshcat scene: the robot's meshes, a ghost of the desired motion, end-effector paths.

A :class:`~pinbarrier.results.TrackingResult` becomes a meshcat *animation* that plays and scrubs:

* the **actual robot** :math:`q(t)`, drawn with its URDF visual meshes through Pinocchio's
  ``MeshcatVisualizer`` (for a robot with locked joints the geometry is built on the full URDF
  model and reduced with ``pin.buildReducedModel`` like the dynamics);
* a translucent green **ghost** of the desired configuration :math:`q_d(t)` (its collision meshes
  when the visuals are Collada files, whose own materials meshcat keeps and cannot make translucent);
* the **end-effector paths**, actual (blue) and desired (grey), as lines;
* optionally the 3D limit gauges of :mod:`pinbarrier.viz.gauges`;
* a camera framed on the robot's bounding box over the run (:func:`frame_camera`).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import meshcat
import meshcat.geometry as mg
import meshcat.transformations as mtf
import numpy as np
import pinocchio as pin
from meshcat.animation import Animation
from numpy.typing import NDArray
from pinocchio.visualize import MeshcatVisualizer

from ..errors import VizError
from ..results import TrackingResult
from ..robot import Robot
from .gauges import draw_gauges
from .geometry import bounding_box, end_effector_frame, has_collada, robot_geometry
from .robot_lookup import robot_for_result

FloatArray = NDArray[np.float64]

GHOST_RGBA = (0.15, 0.85, 0.35, 0.25)
ACTUAL_PATH_COLOR = 0x1F5FD0
DESIRED_PATH_COLOR = 0x707070
CAMERA_FOV = 75.0
"""meshcat's default camera: vertical field of view in degrees."""


@dataclass
class Scene:
    """What :func:`build_scene` drew: node names, frame count and any fallback taken."""

    robot_nodes: list[str]
    ghost_nodes: list[str]
    gauge_nodes: list[str]
    n_frames: int
    fps: float
    ee_frame: str
    center: FloatArray
    radius: float
    notes: list[str] = field(default_factory=list)
    frame_index: NDArray[np.int_] = field(default_factory=lambda: np.zeros(0, dtype=int))
    """Sample of the result shown at each frame (frame ``f`` plays at ``f / fps`` s after ``t[0]``)."""
    box: tuple[FloatArray, FloatArray] = field(default_factory=lambda: (np.zeros(3), np.zeros(3)))
    """Lower and upper corner of the robot's bounding box over the run, in the world frame."""
    camera: FloatArray = field(default_factory=lambda: np.zeros(3))
    """Camera position in the world frame (it looks at ``center``)."""


class _SetAnimationLast:
    """meshcat's ``set_animation`` command, stored by the server on a root node created after the scene.

    meshcat's server replays its scene tree to a browser that connects later in tree order, and
    stores an animation on the node named by the command's path ("" = the root, replayed *first*).
    An animation replayed before its objects cannot bind colour tracks to their materials, so the
    command names a node that is walked last. The browser ignores the path of ``set_animation``.
    """

    PATH = "/zz_pinbarrier_animation"

    def __init__(self, animation: Animation, play: bool = True, repetitions: int = 1) -> None:
        self.animation, self.play, self.repetitions = animation, play, repetitions

    def lower(self) -> dict[str, Any]:
        return {
            "type": "set_animation",
            "animations": self.animation.lower(),
            "options": {"play": self.play, "repetitions": self.repetitions},
            "path": self.PATH,
        }


def _load_model(
    vis: meshcat.Visualizer, model: pin.Model, geom: pin.GeometryModel, root: str, color: Sequence[float] | None
) -> tuple[MeshcatVisualizer, list[str]]:
    """Load ``geom`` under ``root`` with Pinocchio's MeshcatVisualizer; returns it and the geometries that failed."""
    viz = MeshcatVisualizer(model, None, geom, copy_models=False)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        viz.initViewer(viewer=vis)
        viz.loadViewerModel(rootNodeName=root, visual_color=None if color is None else list(color))
    failed = [
        g.name
        for g in geom.geometryObjects
        if any(g.name in str(w.message) and issubclass(w.category, UserWarning) for w in caught)
    ]
    return viz, failed


def _placements(
    viz: MeshcatVisualizer, geom: pin.GeometryModel, qc: FloatArray
) -> list[tuple[str, FloatArray, FloatArray]]:
    """(node, 4x4 pose without scale, scale) of every geometry at configuration ``qc``."""
    pin.forwardKinematics(viz.model, viz.data, qc)
    pin.updateGeometryPlacements(viz.model, viz.data, geom, viz.visual_data)
    out = []
    for k, g in enumerate(geom.geometryObjects):
        node = viz.getViewerNodeName(g, pin.GeometryType.VISUAL)
        out.append((node, viz.visual_data.oMg[k].homogeneous.copy(), np.asarray(g.meshScale, float).copy()))
    return out


def view_direction(path: FloatArray, extent: FloatArray) -> FloatArray:
    """Unit vector from the target towards the camera, chosen from the end-effector path.

    A path in a vertical plane is seen across that plane from 20 deg above; a path in a horizontal
    plane from 55 deg above; a path in 3D from 25 deg above and 35 deg round from the side on which
    the box is widest, so that the arm's depth reads too.
    """
    up = np.array([0.0, 0.0, 1.0])
    side = np.array([1.0, 0.0, 0.0]) if extent[0] < extent[1] else np.array([0.0, -1.0, 0.0])
    azimuth, elevation = 35.0, 25.0
    if len(path) >= 3:
        s, vt = np.linalg.svd(path - path.mean(axis=0), full_matrices=False)[1:]
        if s[0] > 0 and s[-1] < 0.05 * s[0]:  # planar motion: look along the plane's normal
            n = vt[-1]
            if abs(n[2]) > 0.7:
                elevation = 55.0
            else:
                side = n - n[2] * up
                side /= np.linalg.norm(side)
                side = side if side @ np.array([0.3, -1.0, 0.0]) >= 0 else -side  # prefer the -y (front) side
                azimuth, elevation = 0.0, 20.0
    a, e = np.radians(azimuth), np.radians(elevation)
    horizontal = np.cos(a) * side + np.sin(a) * np.cross(up, side)
    return np.cos(e) * horizontal + np.sin(e) * up


def frame_camera(
    lo: FloatArray, hi: FloatArray, back: FloatArray, aspect: float, fov: float = CAMERA_FOV, pad: float = 1.1
) -> tuple[FloatArray, float]:
    """Camera offset from the box centre along ``back`` at which the whole box ``[lo, hi]`` is in view.

    Every corner ``p`` (from the centre) must satisfy ``|p . r| <= tan(h) (d - p . b)`` and the same
    for the up axis, with ``h`` the half field of view on that axis; ``d`` is the smallest such
    distance times ``pad``. Returns the offset and ``d``.
    """
    b = back / np.linalg.norm(back)
    r = np.cross(np.array([0.0, 0.0, 1.0]), b)
    r = r / np.linalg.norm(r) if np.linalg.norm(r) > 1e-9 else np.array([1.0, 0.0, 0.0])
    u = np.cross(b, r)
    tan_v = np.tan(np.radians(fov) / 2)
    tan_h = tan_v * aspect
    c = 0.5 * (lo + hi)
    corners = np.array([[(hi if (k >> a) & 1 else lo)[a] for a in range(3)] for k in range(8)]) - c
    d = max(float(p @ b + max(abs(p @ r) / tan_h, abs(p @ u) / tan_v)) for p in corners)
    d = max(d, 1e-3) * pad
    return b * d, d


def build_scene(
    vis: meshcat.Visualizer,
    result: TrackingResult,
    robot: Robot | None = None,
    *,
    fps: float = 30.0,
    max_frames: int = 1500,
    ghost: bool = True,
    gauges: bool = True,
    play: bool = True,
    aspect: float = 1.5,
) -> Scene:
    """Draw ``result`` into ``vis`` as an animation (see the module docstring).

    ``aspect`` is the width/height of the view the camera is framed for (the standalone page's 3D
    pane is about square, meshcat's own page the whole window).
    """
    robot = robot if robot is not None else robot_for_result(result)
    if robot.joint_names != tuple(result.joint_names):
        raise VizError(f"result joints {list(result.joint_names)} differ from robot joints {list(robot.joint_names)}")
    if len(result.t) == 0:
        raise VizError("the result has no samples to show")
    geo = robot_geometry(robot)
    notes = list(geo.notes)
    # Everything hangs under one root node, shifted so the middle of what is shown sits at the world
    # origin: meshcat's orbit camera always looks at the origin (moving /Cameras/default does not move
    # its target), so the scene is moved instead, with the floor grid and axes.
    top_vis = vis
    vis = top_vis["pinbarrier"]
    vis.delete()

    # ---- actual robot: visual meshes, or collision meshes when a visual cannot be loaded
    viz_robot, failed = _load_model(vis, geo.model, geo.visual, "robot", None)
    robot_geom = geo.visual
    if failed:
        notes.append(f"visual meshes {failed} could not be loaded; showing the collision meshes instead")
        vis["robot"].delete()
        viz_robot, failed2 = _load_model(vis, geo.model, geo.collision, "robot", (0.85, 0.85, 0.85, 1.0))
        robot_geom = geo.collision
        if failed2:
            notes.append(f"collision meshes {failed2} could not be loaded either")

    # ---- ghost of the desired motion: translucent; Collada keeps its own materials, so use collision meshes
    viz_ghost, ghost_geom = None, None
    if ghost:
        ghost_geom = geo.collision if has_collada(geo.visual) and geo.collision.ngeoms else geo.visual
        if ghost_geom is geo.collision:
            notes.append("ghost drawn with the collision meshes (Collada visuals cannot be made translucent)")
        viz_ghost, gfailed = _load_model(vis, geo.model, ghost_geom, "ghost", GHOST_RGBA)
        if gfailed:
            notes.append(f"ghost geometries {gfailed} could not be loaded")

    # ---- frames shown: the run resampled at fps (fewer frames for very long runs)
    t = result.t
    span = float(t[-1] - t[0])
    n_frames = int(min(max_frames, max(2, np.floor(span * fps) + 1)))
    fps_eff = (n_frames - 1) / span if span > 0 else fps
    times = t[0] + np.arange(n_frames) / fps_eff if span > 0 else np.array([t[0], t[0]])
    idx = np.clip(np.searchsorted(t, times - 1e-12), 0, len(t) - 1)

    # ---- end-effector paths
    ee = end_effector_frame(geo.model)
    data = geo.model.createData()

    def ee_positions(q: FloatArray) -> FloatArray:
        pts = np.empty((len(q), 3))
        for k, qk in enumerate(q):
            pin.framesForwardKinematics(geo.model, data, robot.configuration(qk))
            pts[k] = data.oMf[ee].translation
        return pts

    step = max(1, len(t) // 2000)
    p_act, p_des = ee_positions(result.q[::step]), ee_positions(result.q_des[::step])
    vis["paths/actual"].set_object(
        mg.Line(mg.PointsGeometry(p_act.T.astype(np.float32)), mg.LineBasicMaterial(color=ACTUAL_PATH_COLOR))
    )
    vis["paths/desired"].set_object(
        mg.Line(mg.PointsGeometry(p_des.T.astype(np.float32)), mg.LineBasicMaterial(color=DESIRED_PATH_COLOR))
    )

    # ---- the robot's bounding box over the run (actual and desired, at up to 60 frames each)
    sub = idx[:: max(1, n_frames // 60)]
    configs = [robot.configuration(q) for q in np.vstack([result.q[sub], result.q_des[sub]])]
    lo_pt, hi_pt = bounding_box(geo.model, robot_geom, configs)
    lo_pt, hi_pt = (
        np.minimum(lo_pt, np.vstack([p_act, p_des]).min(axis=0)),
        np.maximum(hi_pt, np.vstack([p_act, p_des]).max(axis=0)),
    )
    center = 0.5 * (lo_pt + hi_pt)
    radius = max(0.05, 0.5 * float(np.linalg.norm(hi_pt - lo_pt)))
    back = view_direction(np.vstack([p_act, p_des]), hi_pt - lo_pt)
    up = np.array([0.0, 0.0, 1.0])
    right = np.cross(up, back)
    right /= np.linalg.norm(right)

    # ---- gauges: a panel to the right of the robot, one row per joint, position then velocity
    anim = Animation(default_framerate=fps_eff)
    gauge_nodes: list[str] = []
    frame_lo, frame_hi = lo_pt, hi_pt
    if gauges:
        corners = np.array([[(hi_pt if (k >> a) & 1 else lo_pt)[a] for a in range(3)] for k in range(8)])
        half_w = float(np.max(np.abs((corners - center) @ right)))
        gauge_nodes, panel_right = draw_gauges(vis, anim, result, idx, center, radius, half_w, right, up)
        edge = center + right * panel_right
        frame_lo, frame_hi = np.minimum(lo_pt, edge), np.maximum(hi_pt, edge)

    # ---- camera framing what is shown; the root shift puts its middle at the origin (the orbit target)
    mid = 0.5 * (frame_lo + frame_hi)
    shift = mtf.translation_matrix(-mid)
    vis.set_transform(shift)
    top_vis["/Grid"].set_transform(mtf.translation_matrix([-mid[0], -mid[1], -mid[2] + min(0.0, lo_pt[2])]))
    top_vis["/Axes"].set_transform(shift)
    offset, _ = frame_camera(frame_lo, frame_hi, back, aspect)
    cam = mid + offset
    # meshcat's camera node is y-up: world (x, y, z) is (x, z, -y) there
    top_vis["/Cameras/default/rotated/<object>"].set_property(
        "position", [float(offset[0]), float(offset[2]), float(-offset[1])]
    )

    # ---- animation: robot and ghost at every frame
    plans = [(viz_robot, robot_geom, result.q)]
    if viz_ghost is not None and ghost_geom is not None:
        plans.append((viz_ghost, ghost_geom, result.q_des))
    robot_nodes: list[str] = []
    ghost_nodes: list[str] = []
    for which, (viz, geom, q) in enumerate(plans):
        for f, k in enumerate(idx):
            for node, T, scale in _placements(viz, geom, robot.configuration(q[k])):
                frame = anim.at_frame(vis, f)[node]
                frame.set_transform(T)
                if not np.allclose(scale, 1.0):
                    frame.set_property("scale", "vector3", scale.tolist())
        nodes = [viz.getViewerNodeName(g, pin.GeometryType.VISUAL) for g in geom.geometryObjects]
        (robot_nodes if which == 0 else ghost_nodes).extend(nodes)
        # a still scene (before the animation binds, and for viewers without animation) shows t = 0
        for node, T, scale in _placements(viz, geom, robot.configuration(q[idx[0]])):
            S = np.diag([*scale, 1.0])
            vis[node].set_transform(T @ S)
    vis.window.send(_SetAnimationLast(anim, play=play, repetitions=1))
    return Scene(
        robot_nodes,
        ghost_nodes,
        gauge_nodes,
        n_frames,
        fps_eff,
        geo.model.frames[ee].name,
        center,
        radius,
        notes,
        frame_index=idx,
        box=(lo_pt, hi_pt),
        camera=cam,
    )
