"""The strokes file: schema validation with JSON paths in the message, and conversion to plain data."""

from __future__ import annotations

import json

import numpy as np
import pytest

from usdanim.errors import InputError
from usdanim.sketch.strokes import load_strokes, schema, stroke_set_to_json

CAMERA = {
    "intrinsics": [[800, 0, 640], [0, 800, 360], [0, 0, 1]],
    "camera_to_world": [[1, 0, 0, 0], [0, -1, 0, 1.5], [0, 0, -1, 4], [0, 0, 0, 1]],
}


def _doc(**changes):
    doc = {
        "format": "usdanim.strokes",
        "version": 1,
        "image_size": [1280, 720],
        "camera": CAMERA,
        "strokes": [
            {"points": [[10, 20, 0], [30, 40, 16], [50, 45, 33]]},
            {"points": [[1, 2], [3, 4]], "motion": "jump"},
        ],
    }
    doc.update(changes)
    return doc


def _write(tmp_path, doc):
    p = tmp_path / "strokes.json"
    p.write_text(json.dumps(doc))
    return p


def test_valid_file_loads(tmp_path):
    s = load_strokes(_write(tmp_path, _doc()))
    assert s.image_size == (1280, 720) and len(s.strokes) == 2
    a, b = s.strokes
    assert a.points.shape == (3, 2) and np.allclose(a.times_ms, [0, 16, 33])
    assert b.times_ms is None and b.motion == "jump"
    origin, dirs = a.camera.rays(np.array([[640, 360]]))
    assert np.allclose(origin, [0, 1.5, 4]) and np.allclose(dirs[0], [0, 0, -1])


def test_round_trip(tmp_path):
    s = load_strokes(_write(tmp_path, _doc()))
    again = load_strokes(_write(tmp_path, stroke_set_to_json(s)))
    assert np.allclose(again.strokes[0].points, s.strokes[0].points) and again.strokes[1].motion == "jump"


@pytest.mark.parametrize(
    "change, where",
    [
        ({"format": "svg"}, "$.format"),
        ({"strokes": [{"points": [[1, 2]]}]}, "$.strokes[0].points"),
        ({"strokes": [{"points": [[1, 2], [3, "x"]]}]}, "$.strokes[0].points[1][1]"),
        ({"strokes": [{"points": [[1, 2], [3, 4]], "motion": "dance"}]}, "$.strokes[0].motion"),
        (
            {"camera": {"intrinsics": [[1, 0, 0], [0, 1, 0]], "camera_to_world": CAMERA["camera_to_world"]}},
            "$.camera.intrinsics",
        ),  # fmt: skip
        ({"image_size": [1280]}, "$.image_size"),
    ],
)
def test_problems_name_the_json_path(tmp_path, change, where):
    with pytest.raises(InputError) as err:
        load_strokes(_write(tmp_path, _doc(**change)))
    assert str(err.value).startswith(str(tmp_path / "strokes.json") + ": " + where), str(err.value)


def test_non_rigid_camera_and_bad_json(tmp_path):
    cam = {
        "intrinsics": CAMERA["intrinsics"],
        "camera_to_world": [[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]],
    }
    with pytest.raises(InputError, match=r"\$\.camera\.camera_to_world: not a rigid"):
        load_strokes(_write(tmp_path, _doc(camera=cam)))
    p = tmp_path / "broken.json"
    p.write_text("{ nope")
    with pytest.raises(InputError, match="broken.json: not JSON"):
        load_strokes(p)


def test_schema_file_is_the_one_in_schemas(tmp_path):
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    assert schema() == json.loads((root / "schemas" / "strokes.schema.json").read_text())


def test_nearly_orthonormal_camera_from_a_real_pose_file_is_accepted_and_cleaned(tmp_path):
    # 7-Scenes pose files are orthonormal to ~1.5e-4 only
    c = np.array(CAMERA["camera_to_world"], dtype=float)
    c[:3, :3] *= 1.0002
    s = load_strokes(_write(tmp_path, _doc(camera={"intrinsics": CAMERA["intrinsics"], "camera_to_world": c.tolist()})))
    r = s.camera.camera_to_world[:3, :3]
    assert np.allclose(r @ r.T, np.eye(3), atol=1e-12) and np.linalg.det(r) > 0
    mirrored = np.array(CAMERA["camera_to_world"], dtype=float)
    mirrored[:3, 0] *= -1
    with pytest.raises(InputError, match="mirroring"):
        load_strokes(
            _write(tmp_path, _doc(camera={"intrinsics": CAMERA["intrinsics"], "camera_to_world": mirrored.tolist()}))
        )
