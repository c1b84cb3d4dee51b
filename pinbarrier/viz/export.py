"""Write the standalone HTML replay of a run: the recorded scene, the overlay panel, one file, no server."""

from __future__ import annotations

import html
from pathlib import Path

import meshcat

from ..errors import VizError
from ..results import TrackingResult
from ..robot import Robot
from .overlay import overlay_parts
from .page import standalone_html
from .recording import RecordingWindow
from .scene import Scene, build_scene

PANE_ASPECT = 1.0
"""Width/height of the 3D pane beside the overlay panel at 1280x800 (820x800), which the camera frames."""


def export_html(
    result: TrackingResult,
    path: str | Path,
    robot: Robot | None = None,
    *,
    fps: float = 30.0,
    play: bool = True,
    overlay: bool = True,
) -> tuple[Path, Scene]:
    """Write the standalone HTML replay of ``result`` (no server needed to open it).

    With ``overlay`` (the default) the bounds and the tracking error are shown in an HTML panel
    beside the 3D view (:mod:`pinbarrier.viz.overlay`); without it, as gauges in the 3D scene.
    """
    window = RecordingWindow()
    vis = meshcat.Visualizer(window=window)
    scene = build_scene(
        vis, result, robot, fps=fps, play=play, gauges=not overlay, aspect=PANE_ASPECT if overlay else 1.5
    )
    parts = overlay_parts(result, scene.frame_index, scene.fps) if overlay else {}
    path = Path(path)
    title = html.escape(f"pinbarrier: {result.robot_name} / {result.controller}")
    tmp = path.with_name(path.name + ".tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_text(standalone_html(window.packed(), title=title, **parts), encoding="utf-8")
        tmp.replace(path)  # nothing half-written under the real name
    except OSError as exc:
        raise VizError(
            f"cannot write the replay to {path}: {exc.strerror or exc}; choose a writable file path"
        ) from exc
    finally:
        if tmp.parent.is_dir():
            tmp.unlink(missing_ok=True)
    return path, scene
