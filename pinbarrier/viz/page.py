"""The standalone HTML page: meshcat's viewer, the recorded commands (deduplicated, compressed) and an overlay.

The commands are stored once each as msgpack bytes, cut into pieces so that a large value met
twice (the same mesh file under two nodes) is stored once, then zlib-compressed and
base64-encoded; the page inflates them with the browser's ``DecompressionStream`` (and meshcat's
viewer script, stored the same way) and hands them
to the viewer *synchronously in order*: meshcat's own ``static_html()`` needs a running server and
re-issues the commands through asynchronous ``fetch()`` calls in scene-tree order, which can bind
the animation before the objects exist. Two roundings that cannot be seen: the animation keys are
stored as 32-bit floats (what three.js keeps anyway), and Collada meshes keep vertex positions to
0.1 mm and normals to 1e-3 (:func:`quantise_collada`; the Panda's meshes are written with 7
significant digits). ``file.html#t=1.5`` opens paused at 1.5 s; ``#nogui`` hides the controls.
"""

from __future__ import annotations

import base64
import json
import math
import re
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


def _zipped(data: bytes) -> str:
    """zlib-compressed (what ``DecompressionStream("deflate")`` inflates), base64-encoded."""
    return base64.b64encode(zlib.compress(data, 9)).decode("ascii")


POSITION_STEP = 1e-4
"""Collada vertex positions are rounded to this many metres (the file's ``<unit meter>`` honoured)."""
NORMAL_DECIMALS = 3

_FLOAT_ARRAY = re.compile(r"(<float_array[^>]*\bid=\"[^\"]*-(positions|normals)-array\"[^>]*>)([^<]*)(</float_array>)")


def quantise_collada(text: str) -> str:
    """A Collada file with its position and normal arrays rounded (:data:`POSITION_STEP`, :data:`NORMAL_DECIMALS`)."""
    unit = re.search(r"<unit[^>]*\bmeter=\"([0-9.eE+-]+)\"", text)
    meter = float(unit.group(1)) if unit else 1.0
    pos_decimals = max(0, math.ceil(-math.log10(POSITION_STEP / meter))) if meter > 0 else 6

    def rounded(m: re.Match[str]) -> str:
        decimals = pos_decimals if m.group(2) == "positions" else NORMAL_DECIMALS
        try:
            values = [float(v) for v in m.group(3).split()]
        except ValueError:  # not a plain list of numbers: leave it as it is
            return m.group(0)
        body = " ".join(f"{v:.{decimals}f}".rstrip("0").rstrip(".") or "0" for v in values)
        return m.group(1) + body + m.group(4)

    return _FLOAT_ARRAY.sub(rounded, text)


def _is_collada(value: str | bytes) -> bool:
    return isinstance(value, str) and "<COLLADA" in value[:1000]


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
        cuts: list[tuple[int, int, str | bytes]] = []
        for value in _large_values(umsgpack.unpackb(raw)):
            enc = umsgpack.packb(value)
            at = raw.find(enc, cuts[-1][1] if cuts else 0)
            if at >= 0:
                cuts.append((at, at + len(enc), value))
        parts: list[bytes] = []
        start = 0
        for a, b, value in cuts:
            kept = (
                umsgpack.packb(quantise_collada(value)) if isinstance(value, str) and _is_collada(value) else raw[a:b]
            )
            parts += [raw[start:a], kept]
            start = b
        parts.append(raw[start:])
        commands.append([piece(p) for p in parts if p])
    return {
        "data": _zipped(b"".join(pieces)),
        "sizes": [len(p) for p in pieces],
        "commands": commands,
    }


_HTML = """<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>{title}</title>
<style>
html, body {{ margin: 0; height: 100%; overflow: hidden; }}
#pb-layout {{ display: flex; width: 100vw; height: 100vh; }}
#pb-view {{ flex: 1 1 auto; min-width: 0; height: 100%; position: relative; }}
#meshcat-pane {{ width: 100%; height: 100%; overflow: hidden; }}
{overlay_css}
</style>
</head>
<body>
<div id="pb-layout"><div id="pb-view"><div id="meshcat-pane"></div></div>{overlay_html}</div>
<script>
var viewer = null;
var pinbarrierViewerJs = "{viewer_js}";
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
async function pinbarrierInflate(s) {{
  var stream = new Blob([pinbarrierDecode(s)]).stream().pipeThrough(new DecompressionStream("deflate"));
  return new Uint8Array(await new Response(stream).arrayBuffer());
}}
async function pinbarrierLoad() {{
  // meshcat's viewer script, then the viewer in the pane
  var js = document.createElement("script");
  js.textContent = new TextDecoder().decode(await pinbarrierInflate(pinbarrierViewerJs));
  document.head.appendChild(js);
  pinbarrierViewerJs = null;
  viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
  var p = pinbarrierCommands, all = await pinbarrierInflate(p.data), pieces = [], off = 0;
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
        viewer_js=_zipped(_viewer_js().encode("utf-8")),
        payload=payload,
        overlay_html=overlay_html,
        overlay_css=overlay_css,
        overlay_js=overlay_js,
    )
