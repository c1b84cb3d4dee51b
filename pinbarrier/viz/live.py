"""Play a run in a live meshcat server bound to 127.0.0.1 (:mod:`pinbarrier.viz.server`)."""

from __future__ import annotations

from dataclasses import dataclass

import meshcat

from ..results import TrackingResult
from ..robot import Robot
from .scene import Scene, build_scene
from .server import MeshcatServer, start_server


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
    """Start a meshcat server on 127.0.0.1 and play ``result`` in it; open :attr:`LiveView.url` in a browser.

    meshcat's own page has no room for the HTML overlay, so the bounds are shown as 3D gauges.
    """
    server = start_server()
    try:
        vis = meshcat.Visualizer(zmq_url=server.zmq_url)
        scene = build_scene(vis, result, robot, fps=fps, gauges=True)
    except Exception:
        server.close()
        raise
    if open_browser:
        import webbrowser

        webbrowser.open(server.web_url, new=2)
    return LiveView(server, vis, scene)
