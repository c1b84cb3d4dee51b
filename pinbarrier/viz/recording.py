"""Record meshcat commands in order instead of sending them to a server (the standalone replay's source)."""

from __future__ import annotations

from typing import Any

import umsgpack

from .page import standalone_html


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
