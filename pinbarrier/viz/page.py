"""The standalone HTML page: meshcat's viewer, the recorded commands (deduplicated, compressed) and an overlay.

The commands are stored once each as msgpack bytes, cut into pieces so that a large value met
twice (the same mesh file under two nodes) is stored once, then zlib-compressed and
base64-encoded; the page inflates them with the browser's ``DecompressionStream`` and hands them
to the viewer *synchronously in order*: meshcat's own ``static_html()`` needs a running server and
re-issues the commands through asynchronous ``fetch()`` calls in scene-tree order, which can bind
the animation before the objects exist. The animation keys are stored as 32-bit floats (what
three.js keeps anyway). ``file.html#t=1.5`` opens paused at 1.5 s; ``#nogui`` hides the controls.
"""

from __future__ import annotations

import base64
import json
import zlib
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import meshcat
import umsgpack

BLOB_MIN = 2048
"""Values (strings, bytes) at least this long are stored once however many commands hold them."""


def _viewer_js() -> str:
    path = Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"
    return path.read_text(encoding="utf-8")


def _large_values(obj: Any) -> Iterator[str | bytes]:
    if isinstance(obj, dict):
        for v in obj.values():
            yield from _large_values(v)
    elif isinstance(obj, list):
        for v in obj:
            yield from _large_values(v)
    elif isinstance(obj, (str, bytes)) and len(obj) >= BLOB_MIN:
        yield obj


def _single_precision(command: bytes) -> bytes:
    """An animation command re-encoded with 32-bit floats; any other command unchanged."""
    data = umsgpack.unpackb(command)
    if not isinstance(data, dict) or data.get("type") != "set_animation":
        return command
    return bytes(umsgpack.packb(data, force_float_precision="single"))


def encode_commands(packed: Sequence[bytes]) -> dict[str, Any]:
    """The page's payload: unique byte pieces (zlib, base64) and each command as a list of piece indices."""
    pieces: list[bytes] = []
    index: dict[bytes, int] = {}

    def piece(b: bytes) -> int:
        if b not in index:
            index[b] = len(pieces)
            pieces.append(b)
        return index[b]

    commands: list[list[int]] = []
    for raw in packed:
        raw = _single_precision(raw)
        cuts: list[tuple[int, int]] = []
        for value in _large_values(umsgpack.unpackb(raw)):
            enc = umsgpack.packb(value)
            at = raw.find(enc, cuts[-1][1] if cuts else 0)
            if at >= 0:
                cuts.append((at, at + len(enc)))
        parts, start = [], 0
        for a, b in cuts:
            parts += [raw[start:a], raw[a:b]]
            start = b
        parts.append(raw[start:])
        commands.append([piece(p) for p in parts if p])
    blob = zlib.compress(b"".join(pieces), 9)
    return {
        "data": base64.b64encode(blob).decode("ascii"),
        "sizes": [len(p) for p in pieces],
        "commands": commands,
    }


_HTML = """<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>{title}</title>
<style>
html, body {{ margin: 0; height: 100%; overflow: hidden; }}
#pb-layout {{ display: flex; width: 100vw; height: 100vh; }}
#meshcat-pane {{ flex: 1 1 auto; min-width: 0; height: 100%; overflow: hidden; position: relative; }}
{overlay_css}
</style>
</head>
<body>
<div id="pb-layout"><div id="meshcat-pane"></div>{overlay_html}</div>
<script>{viewer_js}</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
var pinbarrierCommands = {payload};
function pinbarrierDecode(s) {{
  var bin = atob(s), a = new Uint8Array(bin.length);
  for (var i = 0; i < bin.length; i++) a[i] = bin.charCodeAt(i);
  return a;
}}
// pinbarrierTime(): the replay's clock, the time of the animation as meshcat's scrubber shows it
function pinbarrierTime() {{
  var a = viewer.animator;
  return a.actions.length ? a.actions.reduce(function (m, x) {{ return Math.max(m, x.time); }}, 0) : a.time;
}}
// pinbarrierSeek(t): pause the replay at t seconds
function pinbarrierSeek(t) {{
  viewer.animator.pause(); viewer.animator.seek(t); viewer.animator.display_progress(t);
}}
async function pinbarrierLoad() {{
  var p = pinbarrierCommands, zipped = pinbarrierDecode(p.data);
  var stream = new Blob([zipped]).stream().pipeThrough(new DecompressionStream("deflate"));
  var all = new Uint8Array(await new Response(stream).arrayBuffer()), pieces = [], off = 0;
  for (var i = 0; i < p.sizes.length; i++) {{ pieces.push(all.subarray(off, off + p.sizes[i])); off += p.sizes[i]; }}
  // in order and synchronously: objects first, then the animation that binds to them
  for (var k = 0; k < p.commands.length; k++) {{
    var ids = p.commands[k], n = 0;
    for (var j = 0; j < ids.length; j++) n += pieces[ids[j]].length;
    var cmd = new Uint8Array(n); n = 0;
    for (var j = 0; j < ids.length; j++) {{ cmd.set(pieces[ids[j]], n); n += pieces[ids[j]].length; }}
    viewer.handle_command_bytearray(cmd);
  }}
  pinbarrierCommands = null;
  var h = window.location.hash, m = /t=([0-9.eE+-]+)/.exec(h);
  if (m) pinbarrierSeek(parseFloat(m[1]));
  if (h.indexOf("nogui") < 0) viewer.gui.open();
  document.body.setAttribute("data-pinbarrier-loaded", "1");
  if (typeof pinbarrierOverlayStart === "function") pinbarrierOverlayStart();
}}
pinbarrierLoad();
</script>
{overlay_js}
</body>
</html>
"""


def standalone_html(
    packed: Sequence[bytes],
    title: str = "pinbarrier replay",
    *,
    overlay_html: str = "",
    overlay_css: str = "",
    overlay_js: str = "",
) -> str:
    """An HTML page holding meshcat's viewer and the given commands; opens without a server.

    ``overlay_*`` add a panel beside the 3D view (see :mod:`pinbarrier.viz.overlay`); its script may
    define ``pinbarrierOverlayStart()``, called once the scene is loaded.
    """
    payload = json.dumps(encode_commands(packed), separators=(",", ":"))
    return _HTML.format(
        title=title,
        viewer_js=_viewer_js(),
        payload=payload,
        overlay_html=overlay_html,
        overlay_css=overlay_css,
        overlay_js=overlay_js,
    )
