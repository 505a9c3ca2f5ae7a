"""``usdanim eval``'s metrics on inputs whose answers are known by hand: every "meets the goal" test relies on them."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from usdanim.commands.evaluation import (
    floor_metrics,
    mesh_metrics,
    object_metrics,
    proxy_metrics,
    transfer_instances,
    volume_iou,
)
from usdanim.geometry import TriMesh


def _square(lo: float = 0.0, hi: float = 1.0, y: float = 0.0, n: int = 20) -> TriMesh:
    """The square [lo, hi]² in the X–Z plane at height y, as a grid of triangles (so that vertices lie inside)."""
    x, z = np.meshgrid(np.linspace(lo, hi, n + 1), np.linspace(0.0, 1.0, n + 1), indexing="ij")
    vertices = np.column_stack([x.ravel(), np.full(x.size, y), z.ravel()])
    k = np.arange(n * (n + 1)).reshape(n, n + 1)[:, :n].ravel()
    faces = np.concatenate([np.column_stack([k, k + n + 1, k + 1]), np.column_stack([k + 1, k + n + 1, k + n + 2])])
    return TriMesh(vertices, faces.astype(np.int64))


def _cube(lo, size) -> TriMesh:
    box = trimesh.creation.box(extents=size)
    box.apply_translation(np.asarray(lo, float) + np.asarray(size, float) / 2)
    return TriMesh(np.asarray(box.vertices, float), np.asarray(box.faces, np.int64))


def _observed(n: int = 20000) -> np.ndarray:
    rng = np.random.default_rng(0)
    return np.column_stack([rng.uniform(0, 1, n), np.zeros(n), rng.uniform(0, 1, n)])


def test_mesh_metrics_of_a_shifted_and_of_a_half_reconstruction():
    truth, observed = _square(), _observed()
    shifted = mesh_metrics(_square(y=0.02), truth, observed)
    assert shifted["accuracy_mean_m"] == pytest.approx(0.02, abs=1e-6)
    assert shifted["completeness_mean_m"] == pytest.approx(0.02, abs=1e-6)
    assert shifted["precision"] == shifted["recall"] == shifted["fscore"] == 1.0
    assert mesh_metrics(_square(y=0.02), truth, observed, tau=0.01)["fscore"] == 0.0
    # the left half only: what is there is exact; the right half's points lie (x - 0.5) from its edge
    half = mesh_metrics(_square(0.0, 0.5, n=10), truth, observed)
    assert half["accuracy_mean_m"] == pytest.approx(0.0, abs=1e-6) and half["precision"] == 1.0
    assert half["completeness_mean_m"] == pytest.approx(0.5 * 0.25, abs=0.005)
    assert half["recall"] == pytest.approx(0.55, abs=0.01)  # x < 0.5 + tau
    assert half["fscore"] == pytest.approx(2 * 0.55 / 1.55, abs=0.01)


def test_floor_metrics_give_the_tilt_and_the_height_left():
    """A stage 3° off the true floor's normal, its floor 2 cm above the true one."""
    a = np.radians(3.0)
    m = np.eye(4)
    m[:3, :3] = [[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]]
    summary = {"floor": {"normal": [0.0, 1.0, 0.0], "point": [0.0, -1.4, 0.0]}}
    m[1, 3] = 1.4 * np.cos(a) + 0.02  # the true floor point lands 2 cm above y = 0
    got = floor_metrics(m, summary)
    assert got["floor_normal_error_deg"] == pytest.approx(3.0, abs=1e-6)
    assert got["floor_height_error_m"] == pytest.approx(0.02, abs=1e-9)


def test_transfer_instances_takes_the_nearest_true_face_within_reach():
    truth = [_cube([0, 0, 0], [0.5, 0.5, 0.5]), _cube([2, 0, 0], [0.5, 0.5, 0.5]), _square(-3, -2)]
    offsets = np.cumsum([0] + [len(t.vertices) for t in truth])
    mesh = TriMesh(np.concatenate([t.vertices for t in truth]),
                   np.concatenate([t.faces + offsets[k] for k, t in enumerate(truth)]))  # fmt: skip
    instance = np.concatenate([np.full(len(t.faces), k) for k, t in zip((1, 2, 0), truth, strict=True)])
    near = _cube([0.01, 0, 0], [0.5, 0.5, 0.5])  # 1 cm off the first object
    far = _cube([2.1, 0, 0], [0.5, 0.5, 0.5])  # 10 cm off the second: too far to be it
    recon = TriMesh(np.concatenate([near.vertices, far.vertices]),
                    np.concatenate([near.faces, far.faces + len(near.vertices)]))  # fmt: skip
    got = transfer_instances(recon, mesh, instance)
    assert got[: len(near.faces)].tolist() == [1] * len(near.faces)
    assert set(got[len(near.faces) :].tolist()) <= {0, 2} and (got[len(near.faces) :] == 0).sum() >= 4


def test_object_metrics_match_greedily_at_half_iou_and_count_labels():
    truth_faces = np.zeros(300, dtype=np.int64)
    truth_faces[0:100], truth_faces[100:200], truth_faces[200:220] = 1, 2, 3  # object 3: 20 faces, unseen
    summary = {"objects": [{"id": 1, "label": "chair"}, {"id": 2, "label": "table"}, {"id": 3, "label": "vase"}]}
    predicted = {
        "chair_00": ("chair", np.arange(0, 80)),  # IoU 0.8 with object 1
        "sofa_00": ("sofa", np.arange(100, 170)),  # IoU 0.7 with object 2, the wrong label
        "chair_01": ("chair", np.arange(60, 100)),  # IoU 0.4 with object 1 (taken anyway): unmatched
        "box_00": ("box", np.arange(230, 260)),  # on structure only
    }
    got = object_metrics(predicted, truth_faces, summary)
    assert (got["predicted"], got["true_seen"], got["matched"]) == (4, 2, 2)
    assert got["precision"] == 0.5 and got["recall"] == 1.0 and got["label_accuracy"] == 0.5
    assert got["mean_iou"] == pytest.approx((0.8 + 0.7) / 2)
    assert got["unmatched_predictions"] == ["box_00", "chair_01"] and got["missed"] == []
    alone = object_metrics({"chair_01": predicted["chair_01"]}, truth_faces, summary)
    assert alone["matched"] == 0 and alone["missed"] == ["chair (1)", "table (2)"]


def test_volume_iou_exact_and_sampled():
    a, b = _cube([0, 0, 0], [1, 1, 1]), _cube([0.5, 0, 0], [1, 1, 1])
    assert volume_iou(a, b) == pytest.approx(1 / 3, abs=1e-6)
    # a truth of two overlapping parts counts their union once: [0, 1.5] × 1 × 1 against [0, 1]³
    parts = _cube([0, 0, 0], [1, 1, 1]), _cube([0.5, 0, 0], [1, 1, 1])
    truth = TriMesh(np.concatenate([p.vertices for p in parts]), np.concatenate([parts[0].faces, parts[1].faces + 8]))
    assert volume_iou(a, truth) == pytest.approx(1 / 1.5, abs=1e-6)
    # a proxy with an open face: sampled on the grid instead, within a grid step of the exact answer
    open_a = TriMesh(a.vertices, a.faces[2:])
    assert volume_iou(open_a, b, step=0.02) == pytest.approx(1 / 3, abs=0.05)


def test_proxy_metrics_of_a_grown_cube():
    """A 1 m cube against itself grown 10 % about its centre: IoU 1 / 1.1³, its surface 5 cm (to 8.7 cm at the
    corners) off the truth's."""
    truth = _cube([0, 0, 0], [1, 1, 1])
    grown = TriMesh((truth.vertices - 0.5) * 1.1 + 0.5, truth.faces)
    same = proxy_metrics(truth, truth, 0.05)
    assert same["volume_iou"] == pytest.approx(1.0) and same["p95_distance_m"] < 1e-6
    got = proxy_metrics(grown, truth, 0.05)
    assert got["volume_iou"] == pytest.approx(1 / 1.1**3, abs=1e-6)
    assert 0.05 - 1e-6 <= got["p95_distance_m"] < 0.05 * np.sqrt(3)
    assert got["p95_distance_voxels"] == pytest.approx(got["p95_distance_m"] / 0.05)
