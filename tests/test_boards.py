"""Board thickness from the depth frames: a seat's or a table top's underside is in no frame, its edges are."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from depth_views import SCANNET_K, depth_view, free_space

from usdanim.open3d_lib import open3d
from usdanim.scene.boards import board_tops, edge_thickness, part_thickness
from usdanim.scene.proxies import ProxyOptions, make_proxy, sample_faces
from usdanim.scene.raycast import raycasting_scene

FLOOR = [(np.array([0.0, 1.0, 0.0]), 0.0)]


def _seat(thickness: float, turn_deg: float = 0.0, top: float = 0.45) -> list[trimesh.Trimesh]:
    """A 44 cm square board with its top at ``top`` on four 4 cm legs, turned about +Y."""
    parts = [trimesh.creation.box(extents=(0.44, thickness, 0.44))]
    parts[0].apply_translation([0.0, top - thickness / 2, 0.0])
    leg_height = top - thickness
    for sx in (-1, 1):
        for sz in (-1, 1):
            leg = trimesh.creation.box(extents=(0.04, leg_height, 0.04))
            leg.apply_translation([sx * 0.19, leg_height / 2, sz * 0.19])
            parts.append(leg)
    turn = trimesh.transformations.rotation_matrix(np.radians(turn_deg), [0, 1, 0])
    for p in parts:
        p.apply_transform(turn)
    return parts


def _views(parts, count: int = 12):
    """The depth frames of ScanNet-like cameras 1.5 m round the seat on its floor at 1.3 m, looking at it, as a
    person walking round it."""
    around = np.radians(np.arange(count) * 360 / count + 7)
    eyes = [[1.5 * np.cos(a), 1.3, 1.5 * np.sin(a)] for a in around]
    floor = trimesh.creation.box(extents=(6.0, 0.02, 6.0))
    floor.apply_translation([0.0, -0.01, 0.0])
    scene = [*parts, floor]
    return free_space([depth_view(scene, eye, [0.0, 0.35, 0.0], SCANNET_K) for eye in eyes], SCANNET_K)


def _seen_surface(parts) -> tuple[np.ndarray, np.ndarray]:
    """Surface points and normals of the parts without the faces turned down (no frame sees an underside)."""
    points, normals = [], []
    for p in parts:
        pts, nrm = sample_faces(np.asarray(p.vertices), np.asarray(p.faces), 0.01)
        keep = nrm[:, 1] > -0.5
        points.append(pts[keep])
        normals.append(nrm[keep])
    return np.vstack(points), np.vstack(normals)


@pytest.mark.parametrize("thickness", [0.02, 0.05, 0.07])
def test_edge_thickness_is_where_the_frames_stop_seeing_the_edge(thickness):
    """Each sample column is first moved onto the edge (the board here is turned 4° off the grid it is measured
    in, as a table whose heading came out a few degrees off), then the edge ends where the frames see past it."""
    parts = _seat(thickness, turn_deg=4.0)
    points, normals = _seen_surface(parts)
    tops = board_tops(points, normals)
    assert len(tops) == 1
    _, top, lo, hi = tops[0]
    assert top == pytest.approx(0.45, abs=1e-6)
    measured = edge_thickness(_views(parts), top, lo, hi)
    assert measured == pytest.approx(thickness, abs=0.004)


def test_seat_proxy_underside_is_its_measured_thickness_under_the_top():
    """A 5 cm seat seen from above and its sides: its unseen underside goes 5 cm under the top, not the 4 cm part
    thickness assumed without depth frames; things that are not boards keep that assumption."""
    parts = _seat(0.05)
    points, normals = _seen_surface(parts)
    fs = _views(parts)
    thickness = part_thickness(points, normals, 0.04, fs)
    on_top = (normals[:, 1] > 0.8) & (points[:, 1] > 0.44)
    assert np.allclose(thickness[on_top], 0.05, atol=0.004) and np.all(thickness[~on_top] == 0.04)
    seat = (points[:, 1] > 0.35) & (np.abs(points[:, 0]) < 0.3)  # the seat and the tops of its legs
    proxy = make_proxy(points[seat], ProxyOptions(0.05, 500), FLOOR, fs, normals[seat])
    bottom = _underside(proxy.mesh, [0.07, 0.03])
    assert bottom == pytest.approx(0.40, abs=0.006)
    assumed = make_proxy(points[seat], ProxyOptions(0.05, 500), FLOOR, None, normals[seat])
    assert _underside(assumed.mesh, [0.07, 0.03]) == pytest.approx(0.41, abs=0.006)


def _underside(mesh, at) -> float:
    """The lowest height where a vertical ray at X-Z ``at`` meets the mesh."""
    ray = np.array([[at[0], -1.0, at[1], 0.0, 1.0, 0.0]], dtype=np.float32)
    t_hit = raycasting_scene([mesh]).cast_rays(open3d().core.Tensor(ray))["t_hit"].numpy()
    return float(t_hit[0]) - 1.0


@pytest.mark.parametrize("width, depth", [(0.8, 0.33), (0.45, 0.4)])
def test_shelf_board_thickness_from_its_front_edge_between_side_panels(width, depth):
    """A shelf board's ends are flush with the side panels it stands between, which the frames see on down past
    its underside: only its front edge ends (2.5 cm), and the ends have no say (on a narrow, deep shelf they are
    most of its outline, and with them the edge seemed to run on: the 4 cm prior stood)."""
    t = 0.025
    parts = [trimesh.creation.box(extents=(t, 1.2, depth)) for _ in range(2)]
    for p, x in zip(parts, (-width / 2 + t / 2, width / 2 - t / 2), strict=True):
        p.apply_translation([x, 0.6, 0.0])
    parts.append(trimesh.creation.box(extents=(width - 2 * t, 1.2, t)))
    parts[-1].apply_translation([0.0, 0.6, -depth / 2 + t / 2])
    for top in (0.3, 0.7):
        board = trimesh.creation.box(extents=(width - 2 * t, t, depth - t))
        board.apply_translation([0.0, top - t / 2, t / 2])
        parts.append(board)
    floor = trimesh.creation.box(extents=(6.0, 0.02, 6.0))
    floor.apply_translation([0.0, -0.01, 0.0])
    around = np.radians(np.linspace(-70, 70, 9))
    eyes = [[1.5 * np.sin(a), 1.3, 1.5 * np.cos(a)] for a in around]  # in front, above the boards
    fs = free_space([depth_view([*parts, floor], eye, [0.0, 0.5, 0.0], SCANNET_K) for eye in eyes], SCANNET_K)
    points, normals = _seen_surface(parts[-2:])
    tops = sorted(board_tops(points, normals), key=lambda top: top[1])
    assert [round(top[1], 3) for top in tops] == [0.3, 0.7]
    for _, top, lo, hi in tops:
        assert edge_thickness(fs, top, lo, hi) == pytest.approx(t, abs=0.004)
