"""The collision proxies in a real physics engine (PyBullet): small spheres dropped over every walkable object's
top and the floor, where the depth frames saw them, come to rest on the proxies within 2 cm of the true surface
(synth ground truth), and none falls through."""

from __future__ import annotations

import numpy as np
import pytest
from physics_drop import RADIUS, drop_points, settle

from usdanim.usd.read import open_stage, scan_to_stage


def test_spheres_rest_on_the_proxies_at_the_true_surfaces(built_scene, synth_scan):
    pytest.importorskip("pybullet")
    stage_path = built_scene / "scene.usda"
    points = drop_points(synth_scan, scan_to_stage(open_stage(stage_path)))
    labels = {label for label, _, _ in points}
    assert len(points) >= 60 and {"floor", "table", "chair"} <= labels, labels
    rest = settle(stage_path, points)
    errors = rest[:, 1] - RADIUS - np.array([h for _, _, h in points])
    off = [(label, np.round(p, 2).tolist(), round(float(e), 3)) for (label, p, _), e in zip(points, errors, strict=True)
           if abs(e) >= 0.02]  # fmt: skip
    assert off == []
    assert np.all(rest[:, 1] > -0.05)  # none through the floor
