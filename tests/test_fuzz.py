"""Property-based fuzzing (hypothesis) of every reader: the only outcomes allowed are success, or a
``UsdanimError`` whose message is one line naming the file. ``make test`` runs a bounded number of examples;
``USDANIM_FUZZ_EXAMPLES=5000`` runs a longer campaign."""

from __future__ import annotations

import json
import math
import os
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from usdanim.errors import UsdanimError

EXAMPLES = int(os.environ.get("USDANIM_FUZZ_EXAMPLES", "60"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])

numbers = st.one_of(st.integers(-10**12, 10**12), st.floats(allow_nan=True, allow_infinity=True),
                    st.sampled_from([0, -1, 1e308, -1e-308, math.nan, math.inf]))  # fmt: skip
json_leaf = st.one_of(st.none(), st.booleans(), numbers, st.text(max_size=20))
json_value = st.recursive(json_leaf, lambda inner: st.one_of(st.lists(inner, max_size=6),
                          st.dictionaries(st.text(max_size=10), inner, max_size=6)), max_leaves=30)  # fmt: skip


def _one_line_naming(exc: UsdanimError, path: Path) -> None:
    message = str(exc)
    assert "\n" not in message and message.strip(), message
    assert str(path) in message or path.name in message, message


def _valid_strokes() -> dict:
    return {"format": "usdanim.strokes", "version": 1, "image_size": [640, 480],
            "camera": {"intrinsics": [[500, 0, 320], [0, 500, 240], [0, 0, 1]],
                       "camera_to_world": [[1, 0, 0, 0], [0, 1, 0, 1], [0, 0, 1, 0], [0, 0, 0, 1]]},
            "strokes": [{"points": [[10, 10, 0], [100, 12, 50], [200, 15, 90]]}]}  # fmt: skip


def _mutate(doc: object, path: list, value: object) -> object:
    """``doc`` with the element at ``path`` (indices into dicts' sorted keys / lists, clipped) replaced by ``value``."""
    if not path or not isinstance(doc, dict | list) or not doc:
        return value
    if isinstance(doc, dict):
        key = sorted(doc)[path[0] % len(doc)]
        return {**doc, key: _mutate(doc[key], path[1:], value)}
    k = path[0] % len(doc)
    return [*doc[:k], _mutate(doc[k], path[1:], value), *doc[k + 1 :]]


@FUZZ
@given(path=st.lists(st.integers(0, 20), max_size=5), value=json_value)
def test_strokes_file_mutations(tmp_path_factory, path, value):
    from usdanim.sketch.strokes import load_strokes

    f = tmp_path_factory.mktemp("strokes") / "s.json"
    f.write_text(json.dumps(_mutate(_valid_strokes(), path, value)), encoding="utf-8")
    try:
        strokes = load_strokes(f)
    except UsdanimError as exc:
        _one_line_naming(exc, f)
        return
    for s in strokes.strokes:  # what loads is usable: finite pixels, a rigid camera
        assert np.all(np.isfinite(s.points)) and np.all(np.isfinite(s.camera.camera_to_world))


@FUZZ
@given(data=st.one_of(st.binary(max_size=300), json_value.map(lambda v: json.dumps(v).encode())))
def test_strokes_file_of_anything(tmp_path_factory, data):
    from usdanim.sketch.strokes import load_strokes

    f = tmp_path_factory.mktemp("strokes") / "s.json"
    f.write_bytes(data)
    with pytest.raises(UsdanimError) as caught:
        load_strokes(f)
    _one_line_naming(caught.value, f)


@FUZZ
@given(text=st.one_of(st.text(max_size=200), st.lists(st.lists(numbers, max_size=5), max_size=5).map(
    lambda rows: "\n".join(" ".join(repr(v) for v in r) for r in rows))))  # fmt: skip
def test_pose_and_intrinsics_text(tmp_path_factory, text):
    from usdanim.scan.reader import read_intrinsics, read_matrix

    f = tmp_path_factory.mktemp("pose") / "0.txt"
    f.write_text(text, encoding="utf-8", errors="surrogatepass") if text.isprintable() else f.write_bytes(
        text.encode("utf-8", "replace"))  # fmt: skip
    for reader in (lambda p: read_matrix(p, "pose"), read_intrinsics):
        try:
            reader(f)
        except UsdanimError as exc:
            _one_line_naming(exc, f)


def _png(width: int, height: int, depth: int, colour: int, payload: bytes) -> bytes:
    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    header = struct.pack(">IIBBBBB", width, height, depth, colour, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(payload)) + chunk(b"IEND", b"")


images = st.one_of(
    st.binary(max_size=400),
    st.builds(
        _png,
        st.integers(0, 40),
        st.integers(0, 40),
        st.sampled_from([1, 8, 16]),
        st.sampled_from([0, 2, 3, 4, 6]),
        st.binary(max_size=2000),
    ),  # fmt: skip
    st.binary(min_size=1, max_size=200).map(lambda b: b"\xff\xd8\xff\xe0" + b),
)


@FUZZ
@given(data=images, suffix=st.sampled_from([".png", ".jpg"]))
def test_depth_colour_and_mask_images(tmp_path_factory, data, suffix):
    from usdanim.scan.images import read_color, read_image

    f = tmp_path_factory.mktemp("img") / f"0{suffix}"
    f.write_bytes(data)
    for reader in (read_image, lambda p: read_color(p, 64, 48)):
        try:
            reader(f)
        except UsdanimError as exc:
            _one_line_naming(exc, f)


@FUZZ
@given(label=json_value, mask=images)
def test_detection_files(tmp_path_factory, label, mask):
    from usdanim.scan.detections import read_detections

    folder = tmp_path_factory.mktemp("pred")
    (folder / "0_label.json").write_text(json.dumps(label))
    (folder / "0_mask.png").write_bytes(mask)
    try:
        read_detections(folder / "0_label.json", folder / "0_mask.png")
    except UsdanimError as exc:
        message = str(exc)
        assert "\n" not in message and ("0_label.json" in message or "0_mask.png" in message), message


@FUZZ
@given(
    data=st.one_of(
        st.binary(max_size=300),
        st.text(max_size=300).map(
            lambda t: f'<?xml version="1.0"?><Gesture Name="{t[:8]}" NumPts="3">{t}</Gesture>'.encode(
                "utf-8", "replace"
            )
        ),
    )
)
def test_template_xml(tmp_path_factory, data):
    from usdanim.sketch.gesture_xml import read_gesture

    f = tmp_path_factory.mktemp("xml") / "jump-01.xml"
    f.write_bytes(data)
    try:
        read_gesture(f)
    except UsdanimError as exc:
        _one_line_naming(exc, f)


STAGE_TEXTS = st.one_of(
    st.binary(max_size=200),
    st.text(max_size=200).map(lambda t: ("#usda 1.0\n" + t).encode("utf-8", "replace")),
    st.just(b'#usda 1.0\n(\n    subLayers = [@missing.usda@]\n)\ndef Xform "World" {}\n'),
    st.just(b'#usda 1.0\ndef Xform "NotWorld" {}\n'),
    st.just(b"PXR-USDC" + b"\x00" * 40),
)


@settings(max_examples=max(10, EXAMPLES // 4), deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])  # fmt: skip
@given(data=STAGE_TEXTS, command=st.sampled_from(["check", "cat", "diff", "preview", "sketch", "blender"]))
def test_stages_handed_to_commands(tmp_path_factory, capsys, data, command):
    from usdanim.cli import main

    folder = tmp_path_factory.mktemp("stage")
    stage = folder / "scene.usda"
    stage.write_bytes(data)
    strokes = folder / "s.json"
    strokes.write_text(json.dumps(_valid_strokes()))
    args = {"check": [str(stage)], "cat": [str(stage)], "diff": [str(stage), str(stage)],
            "preview": [str(stage), "-o", str(folder / "p.png")], "sketch": [str(stage), str(strokes)],
            "blender": [str(stage)]}[command]  # fmt: skip
    code = main([command, *args])
    err = capsys.readouterr().err.strip().splitlines()
    assert code in (0, 1), (code, err)
    if code == 1:
        assert err and (err[-1].startswith("usdanim: error:") or err[-1].endswith("problems")), err
        assert "Traceback" not in "\n".join(err)
    assert not (folder / "p.png").exists() or code == 0
    assert not (folder / "shots").exists() or code == 0


def test_regression_huge_coordinates_are_one_line_not_a_traceback(tmp_path):
    """Found by hand beside the fuzzing: points of ±1e308 px overflowed the $1 normalisation into an empty
    ranking, and ``usdanim sketch`` died with an IndexError."""
    from usdanim.sketch.recognize import MotionRecognizer, NoMatchError
    from usdanim.sketch.strokes import load_strokes

    doc = _valid_strokes()
    doc["strokes"][0]["points"] = [[1e308, 1e308], [-1e308, 1e308], [0.0, -1e308]]
    f = tmp_path / "s.json"
    f.write_text(json.dumps(doc))
    with pytest.raises(UsdanimError) as caught:
        load_strokes(f)
    _one_line_naming(caught.value, f)
    with pytest.raises(NoMatchError):  # the recognizer alone, given such points, says it matches nothing
        MotionRecognizer().classify(np.array([[0.0, 0.0], [1e200, 3e200], [2e200, 0.0]]), "stroke 0")
