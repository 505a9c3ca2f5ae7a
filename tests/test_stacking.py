"""What stands on what: an object's faces that belong to another standing on it."""

from __future__ import annotations

import numpy as np
import trimesh

from usdanim.proxies.object_proxy import sample_faces
from usdanim.proxies.stacking import foot, standing_on_it


def _box(lo, hi) -> trimesh.Trimesh:
    box = trimesh.creation.box(extents=np.subtract(hi, lo))
    box.apply_translation(np.add(lo, hi) / 2)
    return box


def _surface(mesh: trimesh.Trimesh, spacing: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    return sample_faces(np.asarray(mesh.vertices), np.asarray(mesh.faces), spacing)


def _cylinder(x: float, z: float, y0: float, y1: float, r: float) -> trimesh.Trimesh:
    c = trimesh.creation.cylinder(radius=r, height=y1 - y0, sections=24)
    c.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    c.apply_translation([x, (y0 + y1) / 2, z])
    return c


def test_a_vase_foot_the_table_took_in_is_the_vases():
    """A table whose masks took in the lowest 6 cm of a vase standing on it, and a book lying flat on it beside the
    vase: those faces of the vase go from the table (and nothing of the table itself); the vase stands on the table
    top, the table on the floor."""
    top = _box([-0.6, 0.70, -0.4], [0.6, 0.74, 0.4])
    legs = [_box([x - 0.02, 0.0, z - 0.02], [x + 0.02, 0.70, z + 0.02]) for x in (-0.55, 0.55) for z in (-0.35, 0.35)]
    table_pts, table_n = _surface(trimesh.util.concatenate([top, *legs]))
    vase = _cylinder(0.2, 0.1, 0.74, 1.0, 0.08)
    vase_pts, vase_n = _surface(vase)
    ring = _surface(_cylinder(0.2, 0.1, 0.74, 0.80, 0.08))
    side = np.abs(ring[1][:, 1]) < 0.5  # the picked-up faces: its side's foot, not its bottom
    top_round = (np.hypot(table_pts[:, 0] - 0.2, table_pts[:, 2] - 0.1) < 0.15) & (table_pts[:, 1] > 0.739)
    # the vase's own faces: its side and top, and the table top round its foot that its masks took in
    vase_all = (np.vstack([vase_pts[vase_n[:, 1] > -0.5], table_pts[top_round]]),
                np.vstack([vase_n[vase_n[:, 1] > -0.5], table_n[top_round]]))  # fmt: skip
    table = (np.vstack([table_pts, ring[0][side]]), np.vstack([table_n, ring[1][side]]))
    on_table = foot(*vase_all)
    assert on_table is not None and abs(on_table.height - 0.74) < 0.005 and abs(on_table.top - 1.0) < 0.005
    assert foot(table_pts, table_n) is None  # on the floor
    drop = standing_on_it(table[0], [on_table])
    picked = np.arange(len(table[0])) >= len(table_pts)
    # all of them over a centimetre above the top (the lowest centimetre lies in the top's own voxels)
    assert drop[picked & (table[0][:, 1] > 0.75)].all() and not drop[~picked].any()


def test_a_chair_back_a_backpack_leans_on_stays_the_chairs():
    """A backpack on a chair's seat, leaning on its back: the back rises above the backpack and reaches past its
    sides, so it stays the chair's; a strip of the backpack's side that the chair took in, 8 cm from the back, goes
    (one touching the back would be of one cluster with it, and stay)."""
    seat = _box([-0.22, 0.43, -0.22], [0.22, 0.47, 0.22])
    back = _box([-0.22, 0.47, 0.18], [0.22, 0.95, 0.22])
    chair_pts, chair_n = _surface(trimesh.util.concatenate([seat, back]))
    pack = _box([-0.15, 0.47, -0.02], [0.15, 0.85, 0.18])
    pack_pts, pack_n = _surface(pack)
    under = (np.abs(chair_pts[:, 0]) < 0.2) & (chair_pts[:, 2] > -0.05) & (chair_pts[:, 2] < 0.2)
    under &= chair_n[:, 1] > 0.9  # the seat round its foot
    strip = (pack_pts[:, 0] < -0.149) & (pack_pts[:, 1] < 0.6) & (pack_pts[:, 2] < 0.1)
    backpack = (np.vstack([pack_pts[pack_n[:, 1] > -0.5], chair_pts[under]]),
                np.vstack([pack_n[pack_n[:, 1] > -0.5], chair_n[under]]))  # fmt: skip
    on_seat = foot(*backpack)
    assert on_seat is not None and abs(on_seat.height - 0.47) < 0.005
    chair = np.vstack([chair_pts, pack_pts[strip]])
    drop = standing_on_it(chair, [on_seat])
    picked = np.arange(len(chair)) >= len(chair_pts)
    assert drop[picked & (chair[:, 1] > 0.48)].all() and not drop[~picked].any()
