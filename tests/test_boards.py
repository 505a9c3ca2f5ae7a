"""Board thickness from the depth frames: a seat's or a table top's underside is in no frame, its edges are."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from depth_views import SCANNET_K, depth_view, free_space

from usdanim.open3d_lib import open3d
from usdanim.proxies.boards import board_tops, edge_thickness, part_thickness
from usdanim.proxies.object_proxy import ProxyOptions, make_proxy, sample_faces
from usdanim.reconstruction.raycast import raycasting_scene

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


def test_material_behind_a_thin_part_stops_at_its_far_side():
    """A 2.5 cm lamp pole seen all round takes the 4 cm of a one-sided part behind each of its sides (on synth
    scans 3 cm poles came out 7-10 cm thick): behind each side the material stops at the pole's other side. A board
    seen from above only keeps the prior, and a 4 cm leg, no thinner than it, too."""
    from usdanim.proxies.boards import to_far_side

    pole = trimesh.creation.box(extents=(0.025, 1.0, 0.025))
    leg = trimesh.creation.box(extents=(0.04, 1.0, 0.04))
    leg.apply_translation([1.0, 0.0, 0.0])
    board = trimesh.creation.box(extents=(0.4, 0.02, 0.4))
    board.apply_translation([-1.0, 0.0, 0.0])
    mesh = trimesh.util.concatenate([pole, leg, board])
    points, normals = sample_faces(np.asarray(mesh.vertices), np.asarray(mesh.faces), 0.01)
    keep = ~((points[:, 0] < -0.5) & (normals[:, 1] < 0.5))  # of the board, only its top
    points, normals = points[keep], normals[keep]
    thickness = to_far_side(points, normals, np.full(len(points), 0.04))
    sides = (np.abs(normals[:, 1]) < 0.1) & (np.abs(points[:, 1]) < 0.45)  # the sides, clear of the ends
    on_pole = sides & (np.abs(points[:, 0]) < 0.1)
    assert np.mean(np.abs(thickness[on_pole] - 0.025) < 0.001) > 0.99  # all but points at its very corners
    assert np.all(thickness[sides & (points[:, 0] > 0.5)] == 0.04)
    assert np.all(thickness[points[:, 0] < -0.5] == 0.04)


def _far_side_by_kd_tree(points: np.ndarray, normals: np.ndarray, thickness: np.ndarray) -> np.ndarray:
    """``to_far_side`` as it was before its compiled loop: a k-d tree of the thinned points queried depth by depth
    for the nearest eight within ``FAR_SIDE_ACROSS`` (the reference the compiled loop must equal)."""
    from scipy.spatial import cKDTree

    import usdanim.proxies.boards as b

    sub = b.thin_index(points, b.FAR_SIDE_SPACING)
    near, near_normals = points[sub], normals[sub]
    tree = cKDTree(near)
    k = list(range(1, min(8, len(near)) + 1))
    far = np.full(len(points), np.inf)
    for depth in np.arange(b.FAR_SIDE_STEP, float(thickness.max()) + 1e-9, b.FAR_SIDE_STEP):
        open_ = np.isinf(far) & (depth <= thickness + 1e-9)
        p, n = points[open_], normals[open_]
        distance, j = tree.query(p - depth * n, k=k, distance_upper_bound=b.FAR_SIDE_ACROSS)
        found = np.isfinite(distance)
        j = np.where(found, j, 0)
        along = -np.einsum("nkc,nc->nk", near[j] - p[:, None, :], n)
        back = found & (np.einsum("nkc,nc->nk", near_normals[j], n) < b.FAR_SIDE_FACING) & (along > 0.005)
        far[open_] = np.where(back, along, np.inf).min(axis=1)
    return np.where(far <= thickness - b.FAR_SIDE_THINNER, far, thickness)


def test_the_far_side_loop_is_the_k_d_tree_search():
    """The compiled far-side search gives what the k-d tree's nearest eight gave, point for point, on a scanned
    chair-like object (noisy samples, turned off the axes, thicknesses of 2-6 cm): where more than eight thinned
    points lie within reach of the line, only the nearest eight count (looking through twelve fails this test)."""
    from usdanim.proxies.boards import to_far_side

    rng = np.random.default_rng(7)
    parts = _seat(0.05, turn_deg=23.0) + [trimesh.creation.box(extents=(0.03, 0.6, 0.2))]
    mesh = trimesh.util.concatenate(parts)
    points, normals = sample_faces(np.asarray(mesh.vertices), np.asarray(mesh.faces), 0.008)
    points = points + rng.normal(0.0, 0.002, points.shape)
    thickness = rng.choice([0.02, 0.04, 0.06], len(points))
    got, want = to_far_side(points, normals, thickness), _far_side_by_kd_tree(points, normals, thickness)
    assert np.mean(got < thickness) > 0.2  # the far side found behind many points, not only the prior kept
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


def test_a_lamps_pole_is_as_thin_as_scanned(monkeypatch):
    """The proxy of a 3 cm pole on a base, seen all round: its cross-section is the pole's (9 cm², measured 9),
    where with 4 cm of material behind each side it was 25 cm²."""
    import usdanim.proxies.boards as boards
    from usdanim.commands.evaluation import _occupancy

    pole = trimesh.creation.box(extents=(0.03, 1.0, 0.03))
    pole.apply_translation([0.012, 0.53, -0.007])
    base = trimesh.creation.box(extents=(0.25, 0.03, 0.25))
    base.apply_translation([0.012, 0.015, -0.007])
    mesh = trimesh.util.concatenate([pole, base])
    around = np.radians(np.arange(0, 360, 45))
    views = free_space([depth_view([mesh], [2.0 * np.sin(a), 1.5, 2.0 * np.cos(a)], [0.0, 0.5, 0.0]) for a in around])
    points, normals = sample_faces(np.asarray(mesh.vertices), np.asarray(mesh.faces), 0.01)
    step = 0.0025
    grid = np.stack(np.meshgrid(np.arange(-0.15, 0.15, step), [0.6], np.arange(-0.15, 0.15, step)), -1).reshape(-1, 3)

    def section() -> float:
        proxy = make_proxy(points, ProxyOptions(0.05, 500), FLOOR, views, normals)
        return float(_occupancy(proxy.mesh, grid).sum() * step * step)

    assert section() < 1.3 * 0.03 * 0.03
    monkeypatch.setattr(boards, "FAR_SIDE_THINNER", 1.0)  # never the far side
    assert section() > 2 * 0.03 * 0.03
