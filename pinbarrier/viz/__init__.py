r"""See a run in meshcat: the robot's meshes, a ghost of the desired motion, the end-effector path and the bounds.

One module per job:

* :mod:`~pinbarrier.viz.geometry`: the robot's visual/collision geometry, reduced like its model; its
  bounding box over a run;
* :mod:`~pinbarrier.viz.scene`: the run drawn as a meshcat animation, the camera framed on the robot;
* :mod:`~pinbarrier.viz.gauges`: limit gauges in the 3D scene (the live view);
* :mod:`~pinbarrier.viz.overlay`: the HTML panel of the standalone replay (bars per joint, margins in
  numbers, the joint closest to a bound, a time plot of the tracking error on the replay's clock);
* :mod:`~pinbarrier.viz.recording` and :mod:`~pinbarrier.viz.page`: meshcat commands recorded in
  order and written into one page (deduplicated, compressed);
* :mod:`~pinbarrier.viz.export`: :func:`export_html`, the **standalone HTML replay** that opens from
  disk with no server; ``file.html#t=1.5`` opens paused at 1.5 s, ``#nogui`` hides the controls;
* :mod:`~pinbarrier.viz.server` and :mod:`~pinbarrier.viz.live`: :func:`show`, a **live** meshcat
  server bound to 127.0.0.1 only (:func:`start_server`): meshcat 0.3.2 binds its ZMQ socket to
  127.0.0.1 but its tornado web server to every interface, which would expose the robot to the network;
* :mod:`~pinbarrier.viz.screenshot`: headless Chromium screenshots and DOM dumps of a replay;
* :mod:`~pinbarrier.viz.robot_lookup`: the robot a saved result was run on.

The viewer depends on the robot and the results, never the reverse.
"""

from ..errors import VizError
from .export import export_html
from .geometry import RobotGeometry, bounding_box, end_effector_frame, robot_geometry
from .live import LiveView, show
from .overlay import overlay_data
from .page import standalone_html
from .recording import RecordingWindow
from .robot_lookup import robot_for_result
from .scene import ACTUAL_PATH_COLOR, DESIRED_PATH_COLOR, GHOST_RGBA, Scene, build_scene, frame_camera
from .screenshot import CHROMIUM_FLAGS, dump_dom, find_chromium, screenshot
from .server import LOOPBACK, MeshcatServer, is_loopback, listening_addresses, start_server

__all__ = [
    "ACTUAL_PATH_COLOR",
    "CHROMIUM_FLAGS",
    "DESIRED_PATH_COLOR",
    "GHOST_RGBA",
    "LOOPBACK",
    "LiveView",
    "MeshcatServer",
    "RecordingWindow",
    "RobotGeometry",
    "Scene",
    "VizError",
    "bounding_box",
    "build_scene",
    "dump_dom",
    "end_effector_frame",
    "export_html",
    "find_chromium",
    "frame_camera",
    "is_loopback",
    "listening_addresses",
    "overlay_data",
    "robot_for_result",
    "robot_geometry",
    "screenshot",
    "show",
    "standalone_html",
    "start_server",
]
