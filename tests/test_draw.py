"""``usdanim draw``'s server without a browser: recognition on release, editing, animate, save (byte-identical
to ``usdanim sketch`` on the saved file), the token, bad requests, and a port in use."""

from __future__ import annotations

import json
import socket
import subprocess
import sys

import numpy as np
import pytest
from draw_helpers import Client, copy_stage
from pxr import UsdGeom

from usdanim.cli import main
from usdanim.commands.demo_strokes import demo_strokes
from usdanim.draw.launch import prepare
from usdanim.draw.server import MAX_BODY, DrawServer, bind
from usdanim.sketch.strokes import load_strokes
from usdanim.usd.read import open_stage

MOTIONS = ["walk", "run", "jump", "frontflip", "backflip", "climb"]


@pytest.fixture(scope="module")
def draw_server(built_scene, synth_scan, tmp_path_factory):
    stage = copy_stage(built_scene, tmp_path_factory.mktemp("draw_api") / "out")
    state = prepare(stage, "drawn", scan=synth_scan, template_dir=tmp_path_factory.mktemp("templates"))
    server = DrawServer(state, bind("127.0.0.1", 0))
    server.start()
    yield server, Client(server.url), stage
    server.stop()


def _demo(server: DrawServer, camera=None):
    session = server.state.session
    stage = open_stage(session.stage_path)
    pts = np.asarray(UsdGeom.Mesh(stage.GetPrimAtPath("/World/Room/Floor")).GetPointsAttr().Get())
    return demo_strokes(session.rays, pts[:, [0, 2]].min(0), pts[:, [0, 2]].max(0), camera=camera)


def _points(stroke) -> list:
    return np.column_stack([stroke.points, stroke.times_ms]).tolist()


def test_strokes_recognised_on_release_and_saved_as_sketch_would(draw_server, tmp_path):
    server, client, stage = draw_server
    client.call("POST", "api/clear")
    opening = server.state.opening
    camera = {k: opening[k] for k in ("intrinsics", "camera_to_world", "image_size")}
    strokes = _demo(server)
    got = []
    for s in strokes.strokes:
        status, body = client.call("POST", "api/strokes", {"points": _points(s), "view": "3d", "camera": camera})
        assert status == 200, body
        assert body["stroke"]["error"] is None
        assert body["stroke"]["ms"] < 100  # release → label: recognition and its 3D path
        got.append(body["stroke"]["motion"])
    assert got == MOTIONS
    status, anim = client.call("POST", "api/animate")
    assert status == 200
    assert anim["motions"] == MOTIONS and anim["frames"] == anim["ranges"][-1][1] + 1
    assert len(anim["poses"]) == anim["frames"] * anim["joints"] * 7
    status, saved = client.call("POST", "api/save", {"name": "drawn"})
    assert status == 200, saved
    strokes_file = stage.parent / "shots" / "drawn.strokes.json"
    assert saved["strokes_file"] == str(strokes_file)
    load_strokes(strokes_file)  # valid against the schema
    layers = ["drawn.usda", "drawn/strokes.usda", "drawn/animation.usda"]
    drawn = {p: (stage.parent / "shots" / p).read_bytes() for p in layers}
    assert main(["sketch", str(stage), str(strokes_file), "--name", "drawn"]) == 0
    assert {p: (stage.parent / "shots" / p).read_bytes() for p in layers} == drawn
    # the page plays what the shot holds: the hips at every frame as the animation layer has them
    from usdanim.usd.skinning import SkinnedBody

    skinned = SkinnedBody(open_stage(stage.parent / "shots" / "drawn.usda"))
    poses = np.array(anim["poses"]).reshape(anim["frames"], anim["joints"], 7)
    for f in (0, anim["frames"] // 2, anim["frames"] - 1):
        world = skinned.joint_world(f)
        assert np.allclose(poses[f, :, 4:], world[:, 3, :3], atol=1e-3)


def test_editing_undo_delete_reorder_force(draw_server):
    server, client, _ = draw_server
    client.call("POST", "api/clear")
    camera = {k: server.state.opening[k] for k in ("intrinsics", "camera_to_world", "image_size")}
    strokes = _demo(server).strokes
    ids = []
    for s in strokes[:3]:
        ids.append(client.call("POST", "api/strokes", {"points": _points(s), "view": "3d", "camera": camera})[1][
            "stroke"]["id"])  # fmt: skip
    status, body = client.call("POST", f"api/strokes/{ids[2]}/motion", {"motion": "backflip"})
    assert status == 200 and body["stroke"]["motion"] == "backflip" and body["stroke"]["forced"] == "backflip"
    status, body = client.call("POST", "api/order", {"ids": [ids[2], ids[0], ids[1]]})
    assert [s["id"] for s in body["strokes"]] == [ids[2], ids[0], ids[1]]
    status, body = client.call("DELETE", f"api/strokes/{ids[0]}")
    assert [s["id"] for s in body["strokes"]] == [ids[2], ids[1]]
    status, body = client.call("POST", "api/undo")  # the delete taken back
    assert [s["id"] for s in body["strokes"]] == [ids[2], ids[0], ids[1]]
    status, body = client.call("POST", "api/undo")  # the reorder
    assert [s["id"] for s in body["strokes"]] == ids
    status, body = client.call("POST", "api/undo")  # the forced motion
    assert body["strokes"][2]["motion"] == "jump" and body["strokes"][2]["forced"] is None
    client.call("POST", "api/clear")
    status, body = client.call("POST", "api/undo")
    assert len(body["strokes"]) == 3
    # a forced motion goes into the strokes file
    client.call("POST", f"api/strokes/{ids[2]}/motion", {"motion": "backflip"})
    doc = server.state.session.document()
    assert [s.get("motion") for s in doc["strokes"]] == [None, None, "backflip"]


def test_a_stroke_that_misses_or_matches_nothing_is_marked(draw_server):
    server, client, _ = draw_server
    client.call("POST", "api/clear")
    camera = {k: server.state.opening[k] for k in ("intrinsics", "camera_to_world", "image_size")}
    up = [[1, 0, 0, 0], [0, 0, 1, 50], [0, -1, 0, 0], [0, 0, 0, 1]]  # 50 m above the room, looking up
    above = dict(camera, camera_to_world=up)
    sky = client.call("POST", "api/strokes", {"points": [[600, 300, 0], [900, 300, 50]], "view": "3d",
                                                "camera": above})[1]["stroke"]  # fmt: skip
    assert sky["motion"] is None and "misses the scene" in sky["error"]
    theta = np.linspace(0, 2 * np.pi, 80)
    circle = np.column_stack([640 + 100 * np.cos(theta), 400 + 100 * np.sin(theta), theta * 100]).tolist()
    coil = client.call("POST", "api/strokes", {"points": circle, "view": "3d", "camera": camera})[1]["stroke"]
    assert coil["motion"] is None and "no motion" in coil["error"]
    status, body = client.call("POST", "api/animate")
    assert status == 400 and "no stroke" in body["error"]


def test_photo_views_use_the_scans_camera(draw_server):
    server, client, _ = draw_server
    state = client.call("GET", "api/state")[1]
    photos = server.state.photos
    assert len(state["photos"]) == len(photos.photos) > 0
    for k, p in enumerate(photos.photos[:3]):
        assert state["photos"][k]["camera_to_world"] == p.camera.camera_to_world.tolist()
        assert state["photos"][k]["image_size"] == list(p.camera.image_size)
    status, raw = client.call("GET", "api/photos/0/thumb.jpg")
    assert status == 200 and raw["raw"][:2] == b"\xff\xd8"
    # a stroke on a photo takes the server's camera of that photo, whatever the page sends
    s = _demo(server).strokes[0]
    body = client.call("POST", "api/strokes", {"points": _points(s), "view": "photo:0", "camera": {"bogus": 1}})[1]
    assert body["stroke"]["camera"]["camera_to_world"] == photos.photos[0].camera.camera_to_world.tolist()


def test_token_and_bad_requests(draw_server):
    server, client, _ = draw_server
    base = server.url.rsplit("/", 2)[0] + "/"
    assert client.call("GET", "api/state", url=base)[0] == 403
    assert client.call("GET", "wrongtoken/api/state", url=base)[0] == 403
    assert client.call("GET", f"{server.state.token}x/api/state", url=base)[0] == 403
    assert client.call("POST", "api/strokes", raw=b"{not json")[0] == 400
    assert client.call("POST", "api/strokes", raw=b"[1, 2]")[0] == 400
    # a body over the limit: the answer comes from its Content-Length, before the body is read (a raw socket, so
    # that the client reads the answer instead of sending on into a closed connection)
    host, port = server.sock.getsockname()[:2]
    with socket.create_connection((host, port), timeout=10) as raw:
        raw.sendall(f"POST /{server.state.token}/api/strokes HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
                    f"Content-Length: {MAX_BODY + 10}\r\n\r\n".encode() + b" " * 1000)  # fmt: skip
        answer = b""
        while b"request body over" not in answer:
            chunk = raw.recv(4096)
            if not chunk:
                break
            answer += chunk
    assert answer.startswith(b"HTTP/1.1 413") and b"request body over" in answer
    assert client.call("POST", "api/strokes", {"points": [[1, 2]], "view": "3d"})[0] == 400
    assert client.call("POST", "api/strokes", {"points": [[1, "a"], [2, 3]], "view": "3d"})[0] == 400
    assert client.call("POST", "api/strokes", {"points": [[1, 2], [3, 4]], "view": "photo:99999"})[0] == 404
    assert client.call("POST", "api/strokes/99999/motion", {"motion": "walk"})[0] == 404
    assert client.call("DELETE", "api/strokes/99999")[0] == 404
    assert client.call("POST", "api/order", {"ids": [99999]})[0] == 400
    assert client.call("GET", "api/photos/99999/full.jpg")[0] == 404
    assert client.call("GET", "static/..%2F..%2Fcli.py")[0] == 404
    assert client.call("GET", "static/../../../etc/passwd")[0] in (403, 404)
    status, body = client.call("POST", "api/save", {"name": "../../evil"})
    assert status == 400 and "shot name" in body["error"]
    assert not (server.state.session.stage_dir.parent / "evil.usda").exists()
    # still serving
    assert client.call("GET", "api/state")[0] == 200


def test_templates_recorded_from_drawn_gestures(draw_server):
    server, client, _ = draw_server
    s = _demo(server).strokes[2]  # the jump arc
    status, body = client.call("POST", "api/templates", {"motion": "jump", "points": _points(s)})
    assert status == 200, body
    text = open(body["template"], encoding="utf-8").read()
    assert 'Name="jump-01"' in text and text.count("<Point ") == len(s.points)
    assert client.call("POST", "api/templates", {"motion": "walk", "points": _points(s)})[0] == 400


def test_reopen_a_saved_shot(draw_server, synth_scan):
    server, client, stage = draw_server
    saved = stage.parent / "shots" / "drawn.strokes.json"
    if not saved.exists():
        pytest.skip("needs the save test's strokes file")
    state = prepare(stage, "drawn", scan=synth_scan)
    reopened = state.session.strokes
    assert len(reopened) == len(json.loads(saved.read_text())["strokes"])
    assert all(s.error is None for s in reopened)
    assert state.session.document() == json.loads(saved.read_text())


def test_port_in_use_is_one_line_and_exit_1(built_scene, synth_scan):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen(1)
        port = taken.getsockname()[1]
        command = [sys.executable, "-m", "usdanim", "draw", str(built_scene / "scene.usda"), "--port", str(port),
                   "--no-browser"]  # fmt: skip
        proc = subprocess.run(command, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and f"port {port}" in lines[0] and "in use" in lines[0]
