"""Completion by a twin (``proxies.repeats``) refuses a twin that contradicts what the depth frames saw of the object
itself: a bedroom's wardrobe and nightstands are all labelled cabinet, and the wardrobe is no nightstand's twin."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from depth_views import depth_view, free_space, visible

import usdanim.proxies.repeats as repeats
from usdanim.proxies.object_proxy import ProxyOptions, make_proxy, sample_faces

FLOOR = (np.array([0.0, 1.0, 0.0]), 0.0)
WALL = (np.array([0.0, 0.0, 1.0]), -1.0)  # the wall's face at z = -1, the room on its +z side
BOXY = ProxyOptions(solid_inside=True, against_wall=True)


def _box(lo, hi) -> trimesh.Trimesh:
    box = trimesh.creation.box(extents=np.subtract(hi, lo))
    box.apply_translation(np.add(lo, hi) / 2)
    return box


@pytest.fixture(scope="module")
def bedroom():
    """A nightstand (0.45 x 0.55 x 0.40 m) against the wall seen from the front at its own height (its front and
    sides, its top grazing), another one like it 1.5 m along seen whole from above, and a wardrobe (1.2 x 2.0 x
    0.6 m) seen from across the room: (the cases as {name: (points, normals, proxy)}, the FreeSpace, the meshes)."""
    stand = _box([-0.225, 0.0, -0.98], [0.225, 0.55, -0.58])
    other = _box([-1.725, 0.0, -0.98], [-1.275, 0.55, -0.58])
    wardrobe = _box([1.0, 0.0, -0.98], [2.2, 2.0, -0.38])
    room = [_box([-3, 0, -1.1], [3, 2.6, -1.0]), _box([-3, -0.1, -3], [3, 0, 3])]
    meshes = [stand, other, wardrobe, *room]
    views = [depth_view(meshes, [x, 0.45, 0.6], [0.3 * x, 0.35, -0.8]) for x in (-0.8, -0.3, 0.3, 0.8)]
    views += [depth_view(meshes, [-1.5 + dx, 1.5, 0.2], [-1.5, 0.2, -0.8]) for dx in (-0.6, 0.0, 0.6)]
    views += [depth_view(meshes, [1.6 + dx, 1.4, 1.0], [1.6, 1.0, -0.7]) for dx in (-0.8, 0.0, 0.8)]
    fs = free_space(views)
    made = {}
    for name, mesh in (("stand", stand), ("other", other), ("wardrobe", wardrobe)):
        pts, normals = sample_faces(np.asarray(mesh.vertices), np.asarray(mesh.faces), 0.01)
        keep = visible(pts, views)
        made[name] = (pts[keep], normals[keep], make_proxy(pts[keep], BOXY, [FLOOR, WALL], fs, normals[keep]))
    return made, fs, {"stand": stand, "other": other}


def test_a_twin_that_fills_what_the_frames_saw_empty_round_the_object_is_refused(bedroom, monkeypatch):
    """Even laying every one of the nightstand's seen points on itself (the share asked of a placement set to 0 so
    that only this check decides), the wardrobe brought over fills the space the frames saw empty over the
    nightstand's top and beside it (measured 0.44 of it), and is refused; the nightstand like it, placed on it, fills
    none of it (the nightstand keeps its box either way: seen on three sides, it needs no twin)."""
    made, fs, meshes = bedroom
    pts, normals, own = made["stand"]
    shares = []
    real = repeats.filled

    def measured(probes, placed, other):
        shares.append(real(probes, placed, other))
        return shares[-1]

    monkeypatch.setattr(repeats, "MIN_SHARE", 0.0)
    monkeypatch.setattr(repeats, "filled", measured)
    wardrobe = made["wardrobe"][2]
    assert repeats.completed_by_twin(own, pts, normals, [wardrobe], fs, [FLOOR, WALL], 0.05, 500) is None
    assert shares and min(shares) > 3 * repeats.MAX_PROBES_FILLED
    monkeypatch.setattr(repeats, "MIN_SHARE", 0.65)
    shares.clear()
    done = repeats.completed_by_twin(own, pts, normals, [made["other"][2]], fs, [FLOOR, WALL], 0.05, 500)
    assert shares and min(shares) < 0.5 * repeats.MAX_PROBES_FILLED  # its best placement contradicts nothing
    box = meshes["stand"].bounds
    for mesh in [own.mesh] + ([done.mesh] if done is not None else []):  # seen well enough not to need it, or so
        assert np.all(np.abs(mesh.vertices.min(axis=0) - box[0]) < 0.03)
        assert np.all(np.abs(mesh.vertices.max(axis=0) - box[1]) < 0.03)


def test_a_twin_brought_onto_a_thing_on_a_table_does_not_go_into_the_table():
    """A stack of books 11 cm tall on a table top, seen from above on its top and two sides, and another stack 15 cm
    tall seen whole: laid on the taller one, the small stack's top goes onto its top, which would put the taller
    one's foot 4 cm into the table (the small stack's proxy went from 0.78 to 0.57 volume IoU so, in a synth
    bedroom). Whatever the completion keeps, nothing of it lies under the table top."""
    top = 0.75
    table = _box([-1.0, top - 0.04, -0.6], [1.0, top, 0.6])
    small = _box([-0.12, top, -0.085], [0.12, top + 0.11, 0.085])
    tall = _box([0.48, top, -0.085], [0.72, top + 0.15, 0.085])
    meshes = [table, small, tall, _box([-3, -0.1, -3], [3, 0, 3])]
    views = [depth_view(meshes, [0.3 * np.cos(a), 1.5, 0.9 * np.sin(a)], [0.3 * np.cos(a), top, 0.0])
             for a in np.radians(np.arange(20.0, 161.0, 20.0))]  # fmt: skip
    fs = free_space(views)
    made = {}
    for name, mesh in (("small", small), ("tall", tall)):
        pts, normals = sample_faces(np.asarray(mesh.vertices), np.asarray(mesh.faces), 0.01)
        keep = visible(pts, views) & (pts[:, 1] > top + 0.005)
        rim = np.stack(np.meshgrid(np.arange(-0.2, 0.2, 0.01), np.arange(-0.15, 0.15, 0.01)), -1).reshape(-1, 2)
        centre = mesh.bounds.mean(axis=0)
        rim = np.column_stack([rim[:, 0] + centre[0], np.full(len(rim), top), rim[:, 1] + centre[2]])
        rim = rim[~np.all(np.abs(rim[:, [0, 2]] - centre[[0, 2]]) < [0.12, 0.085], axis=1)]  # the table round it
        pts, normals = np.vstack([pts[keep], rim]), np.vstack([normals[keep], np.tile([0.0, 1.0, 0.0], (len(rim), 1))])
        made[name] = (pts, normals, make_proxy(pts, ProxyOptions(), [FLOOR], fs, normals))
    pts, normals, own = made["small"]
    done = repeats.completed_by_twin(own, pts, normals, [made["tall"][2]], fs, [FLOOR], 0.05, 500)
    assert own.mesh.vertices[:, 1].min() > top - 1e-3
    assert done is None or done.mesh.vertices[:, 1].min() > top - 1e-3
