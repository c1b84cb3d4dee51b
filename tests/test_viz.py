"""meshcat views of a run: recorded scene, standalone HTML replay, loopback-only server, real browser."""

from __future__ import annotations

import os
import socket
import time
from pathlib import Path

import meshcat
import numpy as np
import pytest
import umsgpack

import pinbarrier as pb
from pinbarrier import plots, seed, viz

IN_CI = bool(os.environ.get("CI"))


def need_chromium() -> str:
    """Chromium's path; in CI a missing browser fails the test (CI installs it), locally it skips."""
    exe = viz.find_chromium()
    if exe is None:
        if IN_CI:
            pytest.fail("chromium is not installed but CI is set: .ci/run installs Debian's chromium package")
        pytest.skip("chromium not installed (apt-get install chromium); set CI=1 to make this a failure")
    return exe


@pytest.fixture(scope="module")
def two_link_run(two_link: pb.Robot) -> pb.TrackingResult:
    return pb.track(
        two_link,
        pb.SeedTrajectory(),
        duration=2.0,
        bounds=seed.bounds(two_link.joint_names),
        gains=seed.GAINS,
        theta0=0.7 * two_link.theta,
    )


@pytest.fixture(scope="module")
def panda_run(panda: pb.Robot) -> pb.TrackingResult:
    return pb.track(panda, duration=0.6)


def recorded(result: pb.TrackingResult, robot: pb.Robot, **kw) -> tuple[viz.RecordingWindow, viz.Scene]:
    window = viz.RecordingWindow()
    scene = viz.build_scene(meshcat.Visualizer(window=window), result, robot, **kw)
    return window, scene


def animation_of(window: viz.RecordingWindow) -> dict[str, dict]:
    """The recorded animation's clips by node path."""
    anim = [umsgpack.unpackb(c) for c in window.packed() if umsgpack.unpackb(c)["type"] == "set_animation"]
    assert len(anim) == 1
    return {a["path"]: a["clip"] for a in anim[0]["animations"]}


# ---------------------------------------------------------------------------------------------- recording
def test_recording_window_replaces_repeated_transforms_and_drops_deleted_paths():
    w = viz.RecordingWindow()
    vis = meshcat.Visualizer(window=w)
    vis["a/b"].set_object(meshcat.geometry.Box([1, 1, 1]))
    for x in range(5):
        vis["a/b"].set_transform(np.diag([1.0, 1.0, 1.0, 1.0]) + np.eye(4) * x)
    vis["c"].set_object(meshcat.geometry.Sphere(1.0))
    assert len([c for c in w.commands if c]) == 3
    assert w.commands[1]["matrix"][0] == 5.0  # the last transform, in the first one's place
    vis["a"].delete()
    kinds = [umsgpack.unpackb(c)["path"] for c in w.packed()]
    assert kinds == ["/meshcat/c"]


def test_geometry_of_a_locked_panda_matches_its_reduced_model(panda: pb.Robot):
    geo = viz.robot_geometry(panda)
    assert list(geo.model.names) == list(panda.model.names)
    assert geo.visual.ngeoms >= 10 and geo.collision.ngeoms >= 10
    # the fingers' meshes hang on the last arm joint once their joints are locked
    assert max(g.parentJoint for g in geo.visual.geometryObjects) == panda.model.njoints - 1
    assert all(g.meshPath.endswith(".dae") for g in geo.visual.geometryObjects if g.meshPath)


def test_end_effector_is_the_farthest_frame_on_the_last_joint(panda: pb.Robot, two_link: pb.Robot):
    assert panda.model.frames[viz.end_effector_frame(panda.model)].name == "panda_hand_tcp"
    assert two_link.model.frames[viz.end_effector_frame(two_link.model)].name == "tool"


def test_scene_animates_robot_ghost_and_gauges(two_link: pb.Robot, two_link_run: pb.TrackingResult):
    window, scene = recorded(two_link_run, two_link, fps=20)
    geo = viz.robot_geometry(two_link)
    assert len(scene.robot_nodes) == geo.visual.ngeoms == len(scene.ghost_nodes)
    assert len(scene.gauge_nodes) == 2 * two_link.nv
    span = two_link_run.t[-1] - two_link_run.t[0]
    assert scene.n_frames == int(np.floor(span * 20)) + 1
    clips = animation_of(window)
    for node in scene.robot_nodes + scene.ghost_nodes:
        clip = clips["/meshcat/pinbarrier/" + node]
        names = {t["name"] for t in clip["tracks"]}
        assert {".position", ".quaternion"} <= names
        assert all(len(t["keys"]) == scene.n_frames for t in clip["tracks"])
    # the ghost follows q_des and the robot q: they differ where tracking is imperfect (theta0 = 0.7 theta)
    last = scene.robot_nodes[-1]
    p_robot = np.array([k["value"] for k in clips["/meshcat/pinbarrier/" + last]["tracks"][0]["keys"]])
    p_ghost = np.array([k["value"] for k in clips["/meshcat/pinbarrier/" + scene.ghost_nodes[-1]]["tracks"][0]["keys"]])
    assert np.abs(p_robot - p_ghost).max() > 1e-4


def test_gauge_colours_follow_the_margins(two_link: pb.Robot, two_link_run: pb.TrackingResult):
    window, scene = recorded(two_link_run, two_link, fps=20)
    clips = animation_of(window)
    mq, _ = plots.result_margins(two_link_run)
    idx = np.clip(
        np.searchsorted(two_link_run.t, two_link_run.t[0] + np.arange(scene.n_frames) / scene.fps - 1e-12), 0, None
    )
    for i in range(two_link.nv):
        clip = clips[f"/meshcat/pinbarrier/gauges/position/{i:02d}/marker/<object>"]
        (track,) = clip["tracks"]
        assert track["name"] == ".material.color" and track["type"] == "color"
        colors = np.array([k["value"] for k in track["keys"]])
        np.testing.assert_allclose(colors, plots.margin_color(mq[idx, i]), atol=1e-12)
    # the seed run takes joint 1 close to its lower bound: some frame is red, some green
    colors = np.array(
        [k["value"] for k in clips["/meshcat/pinbarrier/gauges/position/00/marker/<object>"]["tracks"][0]["keys"]]
    )
    assert (colors[:, 0] > 0.8).any() and (colors[:, 1] - colors[:, 0] > 0.3).any()


def test_standalone_html_needs_no_server(two_link: pb.Robot, two_link_run: pb.TrackingResult, tmp_path: Path):
    path, _scene = viz.export_html(two_link_run, tmp_path / "run.html", two_link)
    text = path.read_text()
    assert text.startswith("<!DOCTYPE html>")
    assert "MeshCat.Viewer" in text and "handle_command_bytearray" in text
    assert "viewer.connect(" not in text and "WebSocket(" not in text.split("pinbarrierCommands")[1]
    assert not list(tmp_path.glob("*.tmp"))


def test_replay_onto_a_directory_or_under_a_file_is_refused_and_leaves_nothing(
    two_link: pb.Robot, two_link_run: pb.TrackingResult, tmp_path: Path
):
    (tmp_path / "adir").mkdir()
    (tmp_path / "afile").write_text("x")
    for target in (tmp_path / "adir", tmp_path / "afile" / "run.html"):
        with pytest.raises(viz.VizError, match="cannot write the replay to"):
            viz.export_html(two_link_run, target, two_link)
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["adir", "afile"]


def test_scene_rejects_a_result_of_another_robot(panda: pb.Robot, two_link_run: pb.TrackingResult):
    with pytest.raises(viz.VizError, match="differ"):
        viz.build_scene(meshcat.Visualizer(window=viz.RecordingWindow()), two_link_run, panda)


def test_robot_is_found_again_from_a_saved_result(panda_run: pb.TrackingResult, tmp_path: Path):
    back = pb.TrackingResult.load(panda_run.save(tmp_path / "r.npz"))
    robot = viz.robot_for_result(back)
    assert robot.joint_names == panda_run.joint_names


# ---------------------------------------------------------------------------------------------- loopback
def test_is_loopback_rejects_wildcards():
    assert viz.is_loopback("127.0.0.1") and viz.is_loopback("::1")
    assert not viz.is_loopback("0.0.0.0") and not viz.is_loopback("::") and not viz.is_loopback("192.168.1.2")


def _interface_addresses() -> list[str]:
    import psutil

    return [
        a.address
        for addrs in psutil.net_if_addrs().values()
        for a in addrs
        if a.family == socket.AF_INET and not viz.is_loopback(a.address)
    ]


def test_meshcat_server_listens_on_loopback_only():
    with viz.start_server() as server:
        listening = viz.listening_addresses(server.pid)
        ports = {p for _, p in listening}
        assert len(ports) >= 2, listening  # the ZMQ socket and the web server
        assert all(viz.is_loopback(a) for a, _ in listening), listening
        web_port = int(server.web_url.rsplit(":", 1)[1].split("/")[0])
        assert web_port in ports
        # the web server answers on 127.0.0.1 ...
        with socket.create_connection(("127.0.0.1", web_port), timeout=5):
            pass
        # ... and refuses this machine's own non-loopback addresses (traffic stays on this host)
        for addr in _interface_addresses():
            for port in ports:
                with pytest.raises(OSError), socket.create_connection((addr, port), timeout=2):
                    pass
    deadline = time.monotonic() + 5
    while server.process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert server.process.poll() is not None


# ---------------------------------------------------------------------------------------------- real browser
def _pixels(path: Path) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGB"), dtype=int)


@pytest.mark.browser
def test_html_replay_of_a_panda_run_draws_the_robot(panda: pb.Robot, panda_run: pb.TrackingResult, tmp_path: Path):
    need_chromium()
    window, _scene = recorded(panda_run, panda)
    full = tmp_path / "panda.html"
    full.write_text(viz.standalone_html(window.packed()))
    # the same scene, camera and gauges without the robot and its ghost: the empty scene
    vis = meshcat.Visualizer(window=window)
    vis["pinbarrier/robot"].delete()
    vis["pinbarrier/ghost"].delete()
    empty = tmp_path / "empty.html"
    empty.write_text(viz.standalone_html(window.packed()))
    size = (900, 600)
    a = _pixels(viz.screenshot(full, tmp_path / "panda.png", time=0.3, size=size))
    b = _pixels(viz.screenshot(empty, tmp_path / "empty.png", time=0.3, size=size))
    assert a.shape == b.shape == (size[1], size[0], 3)
    assert b.std() > 5  # the empty scene rendered (background gradient, grid, gauges), not a blank page
    diff = np.abs(a - b).sum(axis=2) > 40
    ys, xs = np.nonzero(diff)
    # the robot covers a sizeable blob, on the left of the image where it stands (the gauges are right)
    assert diff.mean() > 0.02, diff.mean()
    assert np.median(xs) < 0.5 * size[0], np.median(xs)
    assert 0.1 * size[1] < np.median(ys) < 0.9 * size[1]


def _cdp_evaluate(ws_url: str, expressions: dict[str, str], until: str, timeout: float) -> dict[str, object]:
    """Evaluate JavaScript in a live page over the DevTools protocol, polling in real time until ``until`` holds."""
    import json

    from tornado.ioloop import IOLoop
    from tornado.websocket import websocket_connect

    async def session() -> dict[str, object]:
        conn = await websocket_connect(ws_url)
        counter = 0

        async def evaluate(expr: str) -> object:
            nonlocal counter
            counter += 1
            conn.write_message(json.dumps({"id": counter, "method": "Runtime.evaluate",
                                           "params": {"expression": expr, "returnByValue": True}}))  # fmt: skip
            while True:
                msg = json.loads(await conn.read_message())
                if msg.get("id") == counter:
                    return msg["result"]["result"].get("value")

        deadline = time.monotonic() + timeout
        while not await evaluate(until):
            if time.monotonic() > deadline:
                break
            await __import__("asyncio").sleep(0.25)  # real time: the scene arrives over the websocket
        out = {k: await evaluate(v) for k, v in expressions.items()}
        conn.close()
        return out

    return IOLoop.current().run_sync(session, timeout=timeout + 30)


@pytest.mark.browser
def test_live_view_serves_the_scene_to_a_real_browser(
    two_link: pb.Robot, two_link_run: pb.TrackingResult, tmp_path: Path
):
    import json
    import subprocess
    import urllib.request

    exe = need_chromium()
    live = viz.show(two_link_run, two_link)
    profile = tmp_path / "profile"
    browser = subprocess.Popen(
        [exe, *viz.CHROMIUM_FLAGS, f"--user-data-dir={profile}", "--remote-debugging-address=127.0.0.1",
         "--remote-debugging-port=0", "--window-size=800,600", live.url],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        port_file = profile / "DevToolsActivePort"
        deadline = time.monotonic() + 30
        while not port_file.is_file() and time.monotonic() < deadline:
            time.sleep(0.1)
        port = int(port_file.read_text().split()[0])
        pages = json.loads(urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=10).read())
        page = next(p for p in pages if p.get("type") == "page")
        robot_path = '["meshcat", "pinbarrier", "robot", "visuals"]'
        count = f"Object.keys(viewer.scene_tree.find({robot_path}).children).length"
        meshes = (
            f"Object.values(viewer.scene_tree.find({robot_path}).children)"
            ".filter(n => n.children['<object>'] && n.children['<object>'].object.isMesh).length"
        )
        got = _cdp_evaluate(
            page["webSocketDebuggerUrl"],
            {"meshes": meshes, "duration": "viewer.animator.duration", "url": "window.location.href"},
            until=f"typeof viewer !== 'undefined' && {count} >= {len(live.scene.robot_nodes)} && viewer.animator.duration > 0",
            timeout=30,
        )
    finally:
        browser.terminate()
        browser.wait(timeout=10)
        live.close()
    assert str(got["url"]).startswith("http://127.0.0.1:")
    assert got["meshes"] == len(live.scene.robot_nodes)
    span = two_link_run.t[-1] - two_link_run.t[0]
    assert float(got["duration"]) == pytest.approx(span, rel=0.05)


# ---------------------------------------------------------------------------------------------- overlay
def test_overlay_data_are_the_run_at_the_frames_shown(two_link: pb.Robot, two_link_run: pb.TrackingResult):
    _window, scene = recorded(two_link_run, two_link, fps=20, gauges=False)
    data = viz.overlay_data(two_link_run, scene.frame_index, scene.fps)
    r, b = two_link_run, two_link_run.bounds
    idx = scene.frame_index
    assert len(data["t"]) == scene.n_frames and data["joints"] == list(r.joint_names)
    np.testing.assert_allclose(data["t"], r.t[idx] - r.t[0], rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(data["q"], r.q[idx], rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(data["dq"], r.dq[idx], rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(data["e"], r.q[idx] - r.q_des[idx], rtol=1e-5, atol=1e-9)
    # margins written out here, not through the module's helpers
    lo_gap, up_gap = r.q[idx] - b.q_lower, b.q_upper - r.q[idx]
    np.testing.assert_allclose(data["q_margin"], np.minimum(lo_gap, up_gap), rtol=1e-5, atol=1e-9)
    assert np.array_equal(np.array(data["q_side"]), (up_gap < lo_gap).astype(int))
    half_q, half_dq = 0.5 * (b.q_upper - b.q_lower), 0.5 * (b.dq_upper - b.dq_lower)
    mu_q = np.minimum(lo_gap, up_gap) / half_q
    mu_dq = np.minimum(r.dq[idx] - b.dq_lower, b.dq_upper - r.dq[idx]) / half_dq
    both = np.concatenate([mu_q, mu_dq], axis=1)
    for f, c in enumerate(data["closest"]):
        k = int(np.argmin(both[f]))
        assert c == [k % r.nv, "q" if k < r.nv else "dq"]
    # the seed run takes joint 1 close to its lower bound: it is the closest joint at some frame
    assert [0, "q"] in data["closest"]


class _Dom(__import__("html.parser").parser.HTMLParser):
    """Attributes (and text) of the overlay's rows, panel and closest-joint line in a dumped DOM."""

    def __init__(self) -> None:
        super().__init__()
        self.rows: dict[str, dict[str, str]] = {}
        self.ids: dict[str, dict[str, str]] = {}
        self.text: dict[str, str] = {}
        self._in: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = {k: v or "" for k, v in attrs}
        if tag == "tr" and "data-joint" in a:
            self.rows[a["data-joint"]] = a
        if "id" in a:
            self.ids[a["id"]] = a
        self._in.append(a.get("id", "") if tag != "br" else "")

    def handle_endtag(self, tag: str) -> None:
        if self._in:
            self._in.pop()

    def handle_data(self, data: str) -> None:
        for i in self._in:
            if i:
                self.text[i] = self.text.get(i, "") + data


@pytest.mark.browser
def test_overlay_shows_the_runs_numbers_at_two_times_in_a_real_browser(
    two_link: pb.Robot, two_link_run: pb.TrackingResult, tmp_path: Path
):
    need_chromium()
    path, scene = viz.export_html(two_link_run, tmp_path / "run.html", two_link, fps=20)
    r, b = two_link_run, two_link_run.bounds
    seen_closest = set()
    for when in (0.53, 1.47):  # between frames: the nearest frame is shown
        dom = _Dom()
        dom.feed(viz.dump_dom(path, time=when))
        panel = dom.ids["pb-overlay"]
        # the replay's clock is where the URL put it, and the panel shows the frame of that clock
        assert float(panel["data-clock"]) == pytest.approx(when, abs=1e-9)
        f = int(panel["data-frame"])
        assert f == round(when * scene.fps)
        k = int(scene.frame_index[f])  # the sample shown
        assert float(panel["data-t"]) == pytest.approx(r.t[k] - r.t[0], abs=1e-6)
        assert abs(float(panel["data-t"]) - when) <= 0.5 / scene.fps + 1e-3
        assert f"t = {r.t[k] - r.t[0]:.3f} s" in dom.text["pb-time"]
        mus = {}
        for i, name in enumerate(r.joint_names):
            row = dom.rows[name]
            for kind, x, lo, up in (("q", r.q, b.q_lower, b.q_upper), ("dq", r.dq, b.dq_lower, b.dq_upper)):
                v = x[k, i]
                gap_lo, gap_up = v - lo[i], up[i] - v
                assert float(row[f"data-{kind}"]) == pytest.approx(v, rel=1e-5, abs=1e-9)
                assert float(row[f"data-{kind}-margin"]) == pytest.approx(min(gap_lo, gap_up), rel=1e-5, abs=1e-9)
                assert row[f"data-{kind}-side"] == ("upper" if gap_up < gap_lo else "lower")
                mus[(i, kind)] = min(gap_lo, gap_up) / (0.5 * (up[i] - lo[i]))
            assert float(row["data-e"]) == pytest.approx(r.q[k, i] - r.q_des[k, i], rel=1e-5, abs=1e-9)
        # the highlighted row and the closest-joint line name the smallest normalised margin
        i_min, kind_min = min(mus, key=mus.get)
        highlighted = [n for n, row in dom.rows.items() if "pb-closest" in row.get("class", "")]
        assert highlighted == [r.joint_names[i_min]]
        closest = dom.ids["pb-closest"]
        assert closest["data-joint"] == r.joint_names[i_min] and closest["data-kind"] == kind_min
        x = (r.q if kind_min == "q" else r.dq)[k, i_min]
        lo, up = (b.q_lower, b.q_upper) if kind_min == "q" else (b.dq_lower, b.dq_upper)
        margin = min(x - lo[i_min], up[i_min] - x)
        shown = f"{margin:.3f}" if abs(margin) >= 0.01 else f"{margin:.2e}".replace("e-0", "e-")
        assert shown in dom.text["pb-closest"]
        seen_closest.add((i_min, kind_min, f))
    assert len(seen_closest) == 2  # two different frames were read


def test_replay_payload_stores_a_mesh_once_and_decodes_to_the_recorded_commands(
    panda: pb.Robot, panda_run: pb.TrackingResult
):
    import base64
    import zlib

    from pinbarrier.viz import page

    window, _scene = recorded(panda_run, panda, gauges=False)
    packed = window.packed()
    payload = page.encode_commands(packed)
    blob = zlib.decompress(base64.b64decode(payload["data"]))
    assert len(blob) == sum(payload["sizes"])
    offsets = np.concatenate([[0], np.cumsum(payload["sizes"])])
    pieces = [blob[offsets[i] : offsets[i + 1]] for i in range(len(payload["sizes"]))]
    assert len(set(pieces)) == len(pieces)  # every piece stored once
    decoded = [b"".join(pieces[i] for i in ids) for ids in payload["commands"]]
    assert len(decoded) == len(packed)
    n_collada = 0
    for raw, back in zip(packed, decoded):
        a, c = umsgpack.unpackb(raw), umsgpack.unpackb(back)
        assert a["type"] == c["type"] and a.get("path") == c.get("path")
        if a["type"] == "set_animation":  # 32-bit floats
            for ta, tc in zip(a["animations"], c["animations"]):
                for x, y in zip(ta["clip"]["tracks"], tc["clip"]["tracks"]):
                    va, vc = (np.array([k["value"] for k in t["keys"]], float) for t in (x, y))
                    np.testing.assert_allclose(vc, va, rtol=1e-6, atol=1e-7)
        elif "<COLLADA" in str(raw[:5000]):
            n_collada += 1
        else:
            assert raw == back  # everything else byte for byte
    assert n_collada >= 10
    # the two Panda fingers share one Collada file: its text is stored once
    finger = [p for p in pieces if b"<COLLADA" in p[:64] and b"finger" in p]
    assert len(finger) <= 1


def test_quantised_collada_rounds_positions_to_a_tenth_of_a_millimetre():
    from pinbarrier.viz import page

    doc = (
        '<COLLADA><asset><unit name="millimeter" meter="0.001"/></asset>'
        '<float_array id="m-positions-array" count="3">12.34567 -0.0004 1e3</float_array>'
        '<float_array id="m-normals-array" count="3">0.70710678 -0.70710678 0</float_array>'
        '<float_array id="m-map-0-array" count="2">0.123456789 0.5</float_array></COLLADA>'
    )
    out = page.quantise_collada(doc)
    pos = [float(v) for v in out.split('"m-positions-array" count="3">')[1].split("<")[0].split()]
    nor = [float(v) for v in out.split('"m-normals-array" count="3">')[1].split("<")[0].split()]
    np.testing.assert_allclose(pos, [12.35, 0.0, 1000.0], atol=0.05)  # 0.1 mm in a file in millimetres
    np.testing.assert_allclose(nor, [0.707, -0.707, 0.0], atol=5e-4)
    assert "0.123456789" in out  # texture coordinates untouched


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=60, deadline=None)
@given(
    pts=st.lists(st.tuples(*[st.floats(-2, 2)] * 3), min_size=2, max_size=30),
    azimuth=st.floats(0, 2 * np.pi),
    elevation=st.floats(-1.2, 1.2),
    aspect=st.floats(0.5, 2.5),
)
def test_framed_camera_sees_every_point_and_one_on_the_edge(pts, azimuth, elevation, aspect):
    from pinbarrier.viz.scene import CAMERA_FOV, frame_camera

    p = np.array(pts)
    target = 0.5 * (p.min(axis=0) + p.max(axis=0))
    back = np.array([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)])
    offset, d = frame_camera(p, target, back, aspect, pad=1.0)
    b = offset / d
    r = np.cross([0.0, 0.0, 1.0], b)
    r /= np.linalg.norm(r)
    u = np.cross(b, r)
    rel = p - (target + offset)  # from the camera
    depth = -(rel @ b)
    tan_v = np.tan(np.radians(CAMERA_FOV) / 2)
    near = 0.01 + 0.05 * np.linalg.norm(p - target, axis=1).max()
    slack_h = tan_v * aspect * depth - np.abs(rel @ r)
    slack_v = tan_v * depth - np.abs(rel @ u)
    slack_near = depth - near
    assert np.all(slack_near >= -1e-9)  # every point in front of the near plane
    assert np.all(slack_h >= -1e-9) and np.all(slack_v >= -1e-9)  # and inside the field of view
    assert min(slack_h.min(), slack_v.min(), slack_near.min()) <= 1e-9  # tight: no closer camera would do


def test_export_without_overlay_draws_the_gauges_in_3d(
    two_link: pb.Robot, two_link_run: pb.TrackingResult, tmp_path: Path
):
    path, scene = viz.export_html(two_link_run, tmp_path / "g.html", two_link, overlay=False)
    assert len(scene.gauge_nodes) == 2 * two_link.nv
    assert 'id="pb-overlay"' not in path.read_text()
    path, scene = viz.export_html(two_link_run, tmp_path / "o.html", two_link)
    assert scene.gauge_nodes == [] and 'id="pb-overlay"' in path.read_text()


def test_viewer_imports_point_one_way():
    """viz uses robot, results, plots, errors and assets; none of those (nor the laws) imports viz."""
    import ast

    root = Path(pb.__file__).parent

    def imported(path: Path) -> set[str]:
        pkg = path.relative_to(root.parent).with_suffix("").parts[:-1]
        out = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level:
                base = list(pkg[: len(pkg) - node.level + 1])
                mod = ".".join(base + ([node.module] if node.module else []))
                out |= {mod} if node.module else {f"{mod}.{a.name}" for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("pinbarrier"):
                out.add(node.module)
            elif isinstance(node, ast.Import):
                out |= {a.name for a in node.names if a.name.startswith("pinbarrier")}
        return out

    allowed = {"pinbarrier.errors", "pinbarrier.plots", "pinbarrier.results", "pinbarrier.robot", "pinbarrier.assets"}
    for path in (root / "viz").glob("*.py"):
        outside = {m for m in imported(path) if not m.startswith("pinbarrier.viz")}
        assert outside <= allowed, (path.name, outside - allowed)
    for path in root.rglob("*.py"):
        if "viz" in path.relative_to(root).parts or path.name == "cli.py":  # the CLI is the top layer
            continue
        assert not any(m.startswith("pinbarrier.viz") for m in imported(path)), path
