r"""Draw a run into a meshcat scene: the robot's meshes, a ghost of the desired motion, end-effector paths.

A :class:`~pinbarrier.results.TrackingResult` becomes a meshcat *animation* that plays and scrubs:

* the **actual robot** :math:`q(t)`, drawn with its URDF visual meshes through Pinocchio's
  ``MeshcatVisualizer`` (for a robot with locked joints the geometry is built on the full URDF
  model and reduced with ``pin.buildReducedModel`` like the dynamics);
* a translucent green **ghost** of the desired configuration :math:`q_d(t)` (its collision meshes
  when the visuals are Collada files, whose own materials meshcat keeps and cannot make translucent);
* the **end-effector paths**, actual (blue) and desired (grey), as lines;
* optionally the 3D limit gauges of :mod:`pinbarrier.viz.gauges`;
* a floor grid sized to the robot, and a camera framed on the robot over the whole run (:func:`frame_camera`).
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
from .geometry import end_effector_frame, geometry_points, has_collada, robot_geometry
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


def view_direction(path: FloatArray, extent: FloatArray, azimuth: float = 35.0) -> FloatArray:
    """Unit vector from the target towards the camera, chosen from the end-effector path.

    A path that covers an area of a vertical plane is seen across that plane from 20 deg above, one
    in a horizontal plane from 55 deg above; a path in 3D from 25 deg above and 35 deg round from the side on which
    the box is widest (``azimuth``), so that the arm's depth reads too.
    """
    up = np.array([0.0, 0.0, 1.0])
    side = np.array([1.0, 0.0, 0.0]) if extent[0] < extent[1] else np.array([0.0, -1.0, 0.0])
    elevation = 25.0
    if len(path) >= 3:
        s, vt = np.linalg.svd(path - path.mean(axis=0), full_matrices=False)[1:]
        # planar motion (an area, not a short arc): look along the plane's normal
        if s[0] > 0 and s[1] > 0.25 * s[0] and s[-1] < 0.05 * s[0]:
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
    points: FloatArray, target: FloatArray, back: FloatArray, aspect: float, fov: float = CAMERA_FOV, pad: float = 1.04
) -> tuple[FloatArray, float]:
    """Camera offset from ``target`` along ``back`` at which every one of ``points`` (N x 3) is in view.

    With ``b`` the unit ``back``, ``r`` the horizontal right axis and ``u`` the camera's up, a point
    ``p`` (from the target) is in view at distance ``d`` when ``|p . r| <= tan(h) (d - p . b)`` and
    ``|p . u| <= tan(v) (d - p . b)``, ``v`` half the vertical field of view and ``tan(h) = aspect tan(v)``;
    ``d`` is the smallest such distance that also keeps every point ``near`` (meshcat's near plane,
    0.01 m, plus 5 % of the size of the cloud) in front of the camera, times ``pad``. Returns the
    offset and ``d``.
    """
    b = back / np.linalg.norm(back)
    r = np.cross(np.array([0.0, 0.0, 1.0]), b)
    r = r / np.linalg.norm(r) if np.linalg.norm(r) > 1e-9 else np.array([1.0, 0.0, 0.0])
    u = np.cross(b, r)
    tan_v = np.tan(np.radians(fov) / 2)
    tan_h = tan_v * aspect
    p = np.asarray(points, dtype=float) - target
    near = 0.01 + 0.05 * float(np.max(np.linalg.norm(p, axis=1)))
    d = float(np.max(p @ b + np.maximum(np.maximum(np.abs(p @ r) / tan_h, np.abs(p @ u) / tan_v), near)))
    d *= pad
    return b * d, d


def _floor_grid(lo: FloatArray, hi: FloatArray, z: float) -> FloatArray:
    """Endpoints (3 x 2k) of floor lines at height ``z`` under the box ``[lo, hi]``, 10 to 20 cells across."""
    span = float(max(hi[0] - lo[0], hi[1] - lo[1], 1e-3))
    step = next(s for s in (0.01, 0.02, 0.05, 0.1, 0.2, 0.25, 0.5, 1.0, 2.0, 5.0, 10.0) if 2 * span / s <= 20)
    x0, x1 = np.floor((lo[0] - 0.5 * span) / step) * step, np.ceil((hi[0] + 0.5 * span) / step) * step
    y0, y1 = np.floor((lo[1] - 0.5 * span) / step) * step, np.ceil((hi[1] + 0.5 * span) / step) * step
    segs = [((x, y0, z), (x, y1, z)) for x in np.arange(x0, x1 + 0.5 * step, step)]
    segs += [((x0, y, z), (x1, y, z)) for y in np.arange(y0, y1 + 0.5 * step, step)]
    return np.array([pt for seg in segs for pt in seg], dtype=float).T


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
    cloud = np.vstack([geometry_points(geo.model, robot_geom, configs), p_act, p_des])
    lo_pt, hi_pt = cloud.min(axis=0), cloud.max(axis=0)
    center = 0.5 * (lo_pt + hi_pt)
    radius = max(0.05, 0.5 * float(np.linalg.norm(hi_pt - lo_pt)))
    # with 3D gauges beside the robot, look straight from the side: the panel then stands beside the arm
    back = view_direction(np.vstack([p_act, p_des]), hi_pt - lo_pt, azimuth=0.0 if gauges else 35.0)
    up = np.array([0.0, 0.0, 1.0])
    right = np.cross(up, back)
    right /= np.linalg.norm(right)

    # ---- gauges: a panel to the right of the robot, one row per joint, position then velocity
    anim = Animation(default_framerate=fps_eff)
    gauge_nodes: list[str] = []
    framed = cloud
    if gauges:
        half_w = float(np.max(np.abs((cloud - center) @ right)))
        gauge_nodes, panel_right = draw_gauges(vis, anim, result, idx, center, radius, half_w, right, up)
        height = 0.11 * radius * result.nv
        edge = center + right * panel_right
        framed = np.vstack([cloud, edge + 0.6 * height * up, edge - 0.6 * height * up])

    # ---- a floor sized to the robot, at its base (or under its lowest point); meshcat's 20 m grid hidden
    floor_z = min(0.0, float(lo_pt[2]))
    vis["floor"].set_object(
        mg.LineSegments(mg.PointsGeometry(_floor_grid(lo_pt, hi_pt, floor_z)), mg.LineBasicMaterial(color=0x9A9A9A))
    )
    top_vis["/Grid"].set_property("visible", False)

    # ---- camera framing what is shown; the root shift puts its middle at the origin (the orbit target)
    mid = 0.5 * (framed.min(axis=0) + framed.max(axis=0))
    shift = mtf.translation_matrix(-mid)
    vis.set_transform(shift)
    top_vis["/Axes"].set_transform(shift)
    offset, _ = frame_camera(framed, mid, back, aspect)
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
