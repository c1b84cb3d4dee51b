r"""See a run in meshcat: the robot's meshes, a ghost of the desired motion, the end-effector path and limit gauges.

A :class:`~pinbarrier.results.TrackingResult` becomes a meshcat *animation* that plays and scrubs
(open the controls, folder "Animations"):

* the **actual robot** :math:`q(t)`, drawn with its URDF visual meshes through Pinocchio's
  ``MeshcatVisualizer`` (for a robot with locked joints the geometry is built on the full URDF
  model and reduced with ``pin.buildReducedModel`` like the dynamics);
* a translucent green **ghost** of the desired configuration :math:`q_d(t)` (its collision meshes
  when the visuals are Collada files, whose own materials meshcat keeps and cannot make translucent);
* the **end-effector paths**, actual (blue) and desired (grey), as lines;
* per joint, two **limit gauges**: position in :math:`[\delta_1, \Delta_1]` and velocity in
  :math:`[\delta_2, \Delta_2]`, a bar with red end caps and a marker that slides with the joint and
  takes the colour of the normalised margin :math:`\mu` of :mod:`pinbarrier.plots` (green far from the
  bounds, red when one is approached); a grey tick shows the desired value.

Two outputs:

* :func:`export_html` writes a **standalone HTML replay** that opens from disk with no server. The
  scene is recorded by :class:`RecordingWindow` (a stand-in for meshcat's ZMQ window) and replayed
  *synchronously in order*: meshcat's own ``static_html()`` needs a running server and re-issues the
  commands through asynchronous ``fetch()`` calls in scene-tree order, which can bind the animation
  before the objects exist. ``file.html#t=1.5`` opens paused at 1.5 s; ``#nogui`` hides the controls.
* :func:`show` starts a **live** meshcat server bound to 127.0.0.1 only (:func:`start_server`):
  meshcat 0.3.2 binds its ZMQ socket to 127.0.0.1 but its tornado web server to every interface
  (``app.listen(port)`` without an address), which would expose the robot to the network.
"""

from __future__ import annotations

import base64
import io
import os
import subprocess
import sys
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import meshcat
import meshcat.geometry as mg
import meshcat.transformations as mtf
import numpy as np
import pinocchio as pin
import umsgpack
from meshcat.animation import Animation
from numpy.typing import NDArray
from pinocchio.visualize import MeshcatVisualizer

from .errors import PinbarrierError, URDFError
from .plots import margin_color, normalized_margin
from .results import TrackingResult
from .robot import Robot

FloatArray = NDArray[np.float64]

LOOPBACK = "127.0.0.1"
GHOST_RGBA = (0.15, 0.85, 0.35, 0.25)
ACTUAL_PATH_COLOR = 0x1F5FD0
DESIRED_PATH_COLOR = 0x707070


class VizError(PinbarrierError):
    """The scene cannot be built (geometry missing, viewer server failed to start)."""


# ================================================================================ recording window
class RecordingWindow:
    """Collects meshcat commands in order instead of sending them to a server.

    Used as ``meshcat.Visualizer(window=RecordingWindow())``. A later ``set_transform`` or
    ``set_property`` of the same path and property replaces the earlier one in place, so a scene
    redrawn many times stays small; ``delete`` of a path drops what was recorded under it.
    """

    def __init__(self) -> None:
        self.commands: list[dict[str, Any] | None] = []
        self._index: dict[tuple[str, str, str], int] = {}
        self.web_url = ""
        self.zmq_url = ""

    def send(self, command: Any) -> None:
        data = command if isinstance(command, dict) else command.lower()
        kind, path = data["type"], data.get("path", "")
        if kind == "delete":
            for k, old in enumerate(self.commands):
                if old is not None and str(old.get("path", "")).startswith(path):
                    self.commands[k] = None
            self._index = {key: k for key, k in self._index.items() if not key[1].startswith(path)}
            return
        key = (kind, path, str(data.get("property", "")))
        if kind in ("set_transform", "set_property", "set_object") and key in self._index:
            self.commands[self._index[key]] = data
            return
        self._index[key] = len(self.commands)
        self.commands.append(data)

    def packed(self) -> list[bytes]:
        """The recorded commands, msgpack-encoded as meshcat's viewer decodes them, ``set_animation`` last."""
        live = [c for c in self.commands if c is not None]
        live.sort(key=lambda c: c["type"] == "set_animation")  # stable: animation binds to existing objects
        return [umsgpack.packb(c) for c in live]

    # meshcat.Visualizer calls these on its window
    def get_scene(self) -> str:
        return standalone_html(self.packed())

    def wait(self) -> str:
        return "ok"


def _viewer_js() -> str:
    path = Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"
    return path.read_text(encoding="utf-8")


_HTML = """<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>{title}</title>
<style>body {{ margin: 0; }} #meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}</style>
</head>
<body>
<div id="meshcat-pane"></div>
<script>{viewer_js}</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
var pinbarrierCommands = [
{commands}
];
function pinbarrierDecode(s) {{
  var bin = atob(s), a = new Uint8Array(bin.length);
  for (var i = 0; i < bin.length; i++) a[i] = bin.charCodeAt(i);
  return a;
}}
// in order and synchronously: objects first, then the animation that binds to them
for (var k = 0; k < pinbarrierCommands.length; k++) viewer.handle_command_bytearray(pinbarrierDecode(pinbarrierCommands[k]));
pinbarrierCommands = null;
(function () {{
  var h = window.location.hash, m = /t=([0-9.eE+-]+)/.exec(h);
  if (m) {{ viewer.animator.pause(); viewer.animator.seek(parseFloat(m[1])); viewer.animator.display_progress(parseFloat(m[1])); }}
  if (h.indexOf("nogui") < 0) viewer.gui.open();
}})();
</script>
</body>
</html>
"""


def standalone_html(packed: Sequence[bytes], title: str = "pinbarrier replay") -> str:
    """An HTML page holding meshcat's viewer and the given commands; opens without a server."""
    commands = ",\n".join(f'"{base64.b64encode(c).decode("ascii")}"' for c in packed)
    return _HTML.format(title=title, viewer_js=_viewer_js(), commands=commands)


# ================================================================================ loopback server
@dataclass
class MeshcatServer:
    """A meshcat ZMQ/web server process bound to one host; :meth:`close` stops it."""

    process: subprocess.Popen[bytes]
    zmq_url: str
    web_url: str

    @property
    def pid(self) -> int:
        return int(self.process.pid)

    def close(self) -> None:
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()

    def __enter__(self) -> MeshcatServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def start_server(host: str = LOOPBACK, timeout: float = 20.0) -> MeshcatServer:
    """Start meshcat's server in a subprocess with both its ZMQ and its web socket bound to ``host``.

    The subprocess runs :func:`_serve` (this module with ``--serve``), which subclasses meshcat's
    ``ZMQWebSocketBridge`` so that the tornado app listens on ``host`` instead of every interface.
    """
    import queue
    import threading

    proc = subprocess.Popen(
        [sys.executable, "-u", "-m", "pinbarrier.viz", "--serve", "--host", host],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        env=dict(os.environ),
        start_new_session=True,
    )
    lines: queue.Queue[str] = queue.Queue()

    def reader() -> None:  # a thread, so a silent server cannot block us past the timeout
        assert proc.stdout is not None
        for raw in proc.stdout:
            lines.put(raw.decode("utf-8", "replace").strip())

    threading.Thread(target=reader, daemon=True).start()
    urls: dict[str, str] = {}
    try:
        while len(urls) < 2:
            key, _, value = lines.get(timeout=timeout).partition("=")
            if value:
                urls[key] = value
    except queue.Empty:
        proc.kill()
        proc.wait()
        raise VizError(f"the meshcat server did not start within {timeout:g} s (exit code {proc.poll()})") from None
    return MeshcatServer(proc, urls["zmq_url"], urls["web_url"])


def listening_addresses(pid: int) -> list[tuple[str, int]]:
    """(address, port) of every TCP socket process ``pid`` listens on (psutil)."""
    import psutil

    conns = psutil.Process(pid).net_connections(kind="inet")
    return sorted({(c.laddr.ip, c.laddr.port) for c in conns if c.status == psutil.CONN_LISTEN})


def is_loopback(address: str) -> bool:
    """True for 127.0.0.0/8 and ::1; False for the wildcards 0.0.0.0 and :: and every other address."""
    import ipaddress

    return ipaddress.ip_address(address.split("%")[0]).is_loopback


def _serve(host: str) -> None:
    """Run meshcat's ZMQ/web bridge with the web server bound to ``host`` (body of the server subprocess)."""
    from meshcat.servers.zmqserver import ZMQWebSocketBridge

    class LoopbackBridge(ZMQWebSocketBridge):  # type: ignore[misc]
        def make_app(self) -> Any:
            app = super().make_app()
            listen = app.listen

            def listen_on_host(port: int, **kwargs: Any) -> Any:
                # meshcat calls app.listen(port): tornado then binds 0.0.0.0 and ::
                return listen(port, address=host, **kwargs)

            app.listen = listen_on_host
            return app

    bridge = LoopbackBridge(host=host)
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)
    try:
        bridge.run()
    except KeyboardInterrupt:
        pass


# ================================================================================ geometry
@dataclass
class RobotGeometry:
    """Kinematic model and geometry of a robot for display, consistent with ``robot.model``."""

    model: pin.Model
    visual: pin.GeometryModel
    collision: pin.GeometryModel
    notes: list[str] = field(default_factory=list)


def robot_geometry(robot: Robot) -> RobotGeometry:
    """Visual and collision geometry of ``robot``, reduced like its model when joints are locked."""
    if robot.urdf_path is None:
        raise VizError(f"robot {robot.name!r} has no URDF path: geometry cannot be loaded")
    urdf = str(robot.urdf_path)
    dirs = [str(p) for p in robot.package_dirs]
    try:
        full = pin.buildModelFromUrdf(urdf)
        visual = pin.buildGeomFromUrdf(full, urdf, pin.GeometryType.VISUAL, package_dirs=dirs)
        collision = pin.buildGeomFromUrdf(full, urdf, pin.GeometryType.COLLISION, package_dirs=dirs)
    except Exception as exc:  # Pinocchio raises ValueError/RuntimeError for a missing mesh
        raise VizError(f"cannot load the geometry of {urdf} (package dirs {dirs}): {exc}") from exc
    model = full
    if robot.locked_joints:
        ids = [full.getJointId(n) for n in robot.locked_joints]
        q_ref = np.clip(pin.neutral(full), full.lowerPositionLimit, full.upperPositionLimit)
        model, (visual, collision) = pin.buildReducedModel(full, [visual, collision], ids, q_ref)
    if list(model.names) != list(robot.model.names):
        raise VizError(f"display model joints {list(model.names)} differ from the robot's {list(robot.model.names)}")
    return RobotGeometry(model, visual, collision)


def end_effector_frame(model: pin.Model) -> int:
    """The frame on the last joint farthest from that joint's origin (a TCP or tool frame when there is one)."""
    last = model.njoints - 1
    best, best_d = model.getFrameId(model.names[last]), -1.0
    for fid, frame in enumerate(model.frames):
        if frame.parentJoint == last:
            d = float(np.linalg.norm(frame.placement.translation))
            if d >= best_d - 1e-12:  # ties: the body frame, listed after its joint frame
                best, best_d = fid, d
    return best


def _has_collada(geom: pin.GeometryModel) -> bool:
    return any(g.meshPath.lower().endswith(".dae") for g in geom.geometryObjects)


# ================================================================================ scene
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


def _label_texture(text: str, fontsize: int = 28) -> mg.ImageTexture:
    """A PNG texture of ``text`` (Matplotlib Agg), for labels in the 3D scene."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(4.0, 0.5), dpi=160)
    FigureCanvasAgg(fig)
    fig.patch.set_alpha(0.0)
    fig.text(0.0, 0.5, text, fontsize=fontsize, va="center", ha="left", color="black", family="DejaVu Sans")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", transparent=True)
    return mg.ImageTexture(image=mg.PngImage(buf.getvalue()))


_FACING = mtf.rotation_matrix(np.pi, [1.0, 0.0, 0.0])
"""Turns a label box so the camera sees its +y face, on which the texture reads left to right."""


def _color_int(rgb: Sequence[float]) -> int:
    r, g, b = (int(round(255 * float(np.clip(c, 0, 1)))) for c in rgb[:3])
    return (r << 16) | (g << 8) | b


def _frame_matrix(origin: FloatArray, right: FloatArray, up: FloatArray) -> FloatArray:
    """Pose whose x axis is ``right`` and z axis ``up``, at ``origin``."""
    T = np.eye(4)
    normal = np.cross(up, right)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = right, normal, up, origin
    return T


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
) -> Scene:
    """Draw ``result`` into ``vis`` as an animation (see the module docstring)."""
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
        ghost_geom = geo.collision if _has_collada(geo.visual) and geo.collision.ngeoms else geo.visual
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

    # ---- end-effector paths and the size of the workspace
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
    joints_at: list[FloatArray] = []
    for qk in result.q[idx[:: max(1, n_frames // 20)]]:
        pin.forwardKinematics(geo.model, data, robot.configuration(qk))
        joints_at.extend(data.oMi[j].translation.copy() for j in range(geo.model.njoints))
    cloud = np.vstack([p_act, p_des, np.array(joints_at), np.zeros((1, 3))])
    lo_pt, hi_pt = cloud.min(axis=0), cloud.max(axis=0)
    center = 0.5 * (lo_pt + hi_pt)
    radius = max(0.2, 0.5 * float(np.linalg.norm(hi_pt - lo_pt)))
    vis["paths/actual"].set_object(
        mg.Line(mg.PointsGeometry(p_act.T.astype(np.float32)), mg.LineBasicMaterial(color=ACTUAL_PATH_COLOR))
    )
    vis["paths/desired"].set_object(
        mg.Line(mg.PointsGeometry(p_des.T.astype(np.float32)), mg.LineBasicMaterial(color=DESIRED_PATH_COLOR))
    )

    # ---- camera: look across the plane the end effector moves in, from slightly above
    extent = hi_pt - lo_pt
    view = np.array([1.0, 0.0, 0.0]) if extent[0] < extent[1] else np.array([0.0, -1.0, 0.0])
    up = np.array([0.0, 0.0, 1.0])
    right = np.cross(-view, up)
    half_w = float(np.max(np.abs((cloud - center) @ right)))

    # ---- gauges: a panel to the right of the robot, one row per joint, position then velocity
    anim = Animation(default_framerate=fps_eff)
    gauge_nodes: list[str] = []
    left_edge, right_edge = -half_w, half_w
    if gauges:
        gauge_nodes, panel_right = _draw_gauges(vis, anim, result, idx, center, radius, half_w, right, up)
        right_edge = panel_right

    # ---- camera framing the robot and the panel; the root shift puts their middle at the origin
    mid = center + right * 0.5 * (left_edge + right_edge)
    shift = mtf.translation_matrix(-mid)
    vis.set_transform(shift)
    top_vis["/Grid"].set_transform(shift)
    top_vis["/Axes"].set_transform(shift)
    half_span = 0.5 * (right_edge - left_edge)
    half_height = 0.5 * float(extent[2]) + 0.1 * radius
    # horizontal half field of view ~ 45 deg at a 3:2 window, vertical 37.5 deg (meshcat's fov is 75)
    dist = 0.9 * max(half_span / np.tan(np.radians(45)), half_height / np.tan(np.radians(37.5))) + 0.5 * radius
    cam = view * dist + up * 0.3 * dist
    top_vis["/Cameras/default/rotated/<object>"].set_property(
        "position", [float(cam[0]), float(cam[2]), float(-cam[1])]
    )

    # ---- animation: robot, ghost and gauge markers at every frame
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
        robot_nodes, ghost_nodes, gauge_nodes, n_frames, fps_eff, geo.model.frames[ee].name, center, radius, notes
    )


def _along(v: FloatArray, lo: float, up: float, length: float) -> FloatArray:
    """Position of a gauge marker along a bar of ``length`` for values ``v`` in ``[lo, up]`` (middle if unbounded)."""
    if not (np.isfinite(lo) and np.isfinite(up)):
        return np.full(len(v), 0.5 * length)
    return length * np.clip((v - lo) / (up - lo), -0.05, 1.05)


def _draw_gauges(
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
    L = 0.55 * radius  # bar length
    w = 0.035 * radius  # bar thickness
    row = 0.13 * radius  # row spacing
    col = 0.75 * radius  # column spacing (position | velocity)
    label_w = 0.5 * radius
    start = half_w + 0.1 * radius + label_w  # panel origin, along ``right`` from ``center``
    origin = center + right * start + up * (0.5 * (n - 1) * row)
    panel = _frame_matrix(origin, right, up)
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
            mg.Box([0.9 * L, 0.001, 0.11 * L]), mg.MeshBasicMaterial(map=_label_texture(kind), transparent=True)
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
            mg.Box([0.95 * label_w, 0.001, 0.95 * label_w / 8]),
            mg.MeshBasicMaterial(map=_label_texture(name), transparent=True),
        )
        lab.set_transform(mtf.translation_matrix([-0.5 * label_w, 0.0, -i * row]) @ _FACING)
    return nodes, start + col + L + 0.05 * radius


# ================================================================================ entry points
def robot_for_result(result: TrackingResult) -> Robot:
    """The robot a saved result was run on: its example arm, or its URDF with the other joints locked."""
    from .assets import EXAMPLE_ARMS

    if result.robot_name in EXAMPLE_ARMS:
        robot = Robot.from_example(result.robot_name)
        if robot.joint_names == tuple(result.joint_names):
            return robot
    if not result.urdf_path:
        raise URDFError(f"result of {result.robot_name!r} records no URDF path; pass the robot explicitly")
    full = pin.buildModelFromUrdf(result.urdf_path) if Path(result.urdf_path).is_file() else None
    if full is None:
        raise URDFError(f"URDF of the run not found: {result.urdf_path}; pass the robot explicitly")
    locked = [n for n in list(full.names)[1:] if n not in result.joint_names]
    robot = Robot.from_urdf(result.urdf_path, locked)
    robot.name = result.robot_name
    return robot


def export_html(
    result: TrackingResult,
    path: str | Path,
    robot: Robot | None = None,
    *,
    fps: float = 30.0,
    play: bool = True,
) -> tuple[Path, Scene]:
    """Write the standalone HTML replay of ``result`` (no server needed to open it)."""
    window = RecordingWindow()
    vis = meshcat.Visualizer(window=window)
    scene = build_scene(vis, result, robot, fps=fps, play=play)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    title = f"pinbarrier: {result.robot_name} / {result.controller}"
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(standalone_html(window.packed(), title=title), encoding="utf-8")
    tmp.replace(path)
    return path, scene


@dataclass
class LiveView:
    """A live meshcat view: the loopback server, the visualizer connected to it and the scene drawn."""

    server: MeshcatServer
    vis: meshcat.Visualizer
    scene: Scene

    @property
    def url(self) -> str:
        return self.server.web_url

    def close(self) -> None:
        self.server.close()


def show(
    result: TrackingResult, robot: Robot | None = None, *, fps: float = 30.0, open_browser: bool = False
) -> LiveView:
    """Start a meshcat server on 127.0.0.1 and play ``result`` in it; open :attr:`LiveView.url` in a browser."""
    server = start_server()
    try:
        vis = meshcat.Visualizer(zmq_url=server.zmq_url)
        scene = build_scene(vis, result, robot, fps=fps)
    except Exception:
        server.close()
        raise
    if open_browser:
        import webbrowser

        webbrowser.open(server.web_url, new=2)
    return LiveView(server, vis, scene)


# ================================================================================ headless screenshots
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--enable-unsafe-swiftshader",  # software WebGL for a trusted local file, no GPU needed
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--hide-scrollbars",
)


def find_chromium() -> str | None:
    """Path of a Chromium/Chrome executable, or None."""
    import shutil

    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable", "chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


def screenshot(
    html: str | Path,
    png: str | Path,
    *,
    time: float | None = None,
    size: tuple[int, int] = (1200, 800),
    gui: bool = False,
    budget_ms: int = 10000,
    timeout: float = 90.0,
) -> Path:
    """Screenshot a standalone replay with headless Chromium, paused at ``time`` (s) when given.

    ``--virtual-time-budget`` lets the page's scripts and rendering run to completion on virtual
    time, which suits a file with no network; a live server page needs a real-time wait instead.
    """
    import tempfile

    exe = find_chromium()
    if exe is None:
        raise VizError("no chromium/google-chrome executable on PATH: install Debian's `chromium` package")
    html, png = Path(html).resolve(), Path(png).resolve()
    if not html.is_file():
        raise VizError(f"replay file not found: {html}")
    png.parent.mkdir(parents=True, exist_ok=True)
    frag = [] if gui else ["nogui"]
    if time is not None:
        frag.insert(0, f"t={time:g}")
    url = html.as_uri() + ("#" + "&".join(frag) if frag else "")
    with tempfile.TemporaryDirectory(prefix="pinbarrier-chromium-") as profile:
        cmd = [
            exe,
            *CHROMIUM_FLAGS,
            f"--user-data-dir={profile}",
            f"--virtual-time-budget={int(budget_ms)}",
            f"--window-size={size[0]},{size[1]}",
            f"--screenshot={png}",
            url,
        ]
        try:
            out = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
        except subprocess.TimeoutExpired as exc:
            raise VizError(f"chromium did not finish the screenshot of {html} within {timeout:g} s") from exc
    if out.returncode != 0 or not png.is_file():
        tail = "\n".join(out.stderr.splitlines()[-5:])
        raise VizError(f"chromium failed to screenshot {html} (exit code {out.returncode}): {tail}")
    return png


if __name__ == "__main__":
    import argparse

    parser = argparse.ArgumentParser(description="meshcat server bound to one host (used by start_server)")
    parser.add_argument("--serve", action="store_true")
    parser.add_argument("--host", default=LOOPBACK)
    args = parser.parse_args()
    if args.serve:
        _serve(args.host)
