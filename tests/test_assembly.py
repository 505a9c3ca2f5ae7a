"""Board assemblies: a bookcase's proxy as one box per board (``usdanim.proxies.assembly``)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from depth_views import depth_view, free_space, visible
from test_proxies import FLOOR, _box, _iou, _is_closed, _shelf, _volume_in

from usdanim.commands.build import BuildOptions, proxy_options
from usdanim.proxies.object_proxy import ProxyOptions, make_proxy, sample_faces

TOPS = (0.075, 0.5, 0.95, 1.4, 1.8)  # board tops (m): the last above the cameras


def _scan(parts, wall_z: float, lost=None, eye_height: float = 1.5):
    """What seven cameras at ``eye_height`` in front of a bookcase (its ``parts``, standing before a wall at
    ``wall_z``) see of it: (surface points, their normals, the depth frames); ``lost``: a part whose points the
    fused mesh does not have (the depth frames still see it)."""
    shelf = trimesh.util.concatenate(parts)
    scene = [shelf, _box([-3, 0, wall_z - 0.1], [3, 2.5, wall_z]), _box([-3, -0.1, -3], [3, 0.0, 3])]
    around = np.radians(np.linspace(-50, 50, 7))
    views = [depth_view(scene, [2.4 * np.sin(a), eye_height, 2.4 * np.cos(a)], [0.0, 0.9, 0.0]) for a in around]
    pts, normals = sample_faces(np.asarray(shelf.vertices), np.asarray(shelf.faces), 0.01)
    keep = visible(pts, views)
    if lost is not None:
        lo, hi = lost.bounds
        keep &= ~np.all((pts >= lo - 0.003) & (pts <= hi + 0.003), axis=1)
    return pts[keep], normals[keep], free_space(views)


def _bookcase(t: float = 0.025):
    parts = _shelf(boards=TOPS, t=t)
    wall_z = -0.165 - 0.01
    return parts, wall_z, [FLOOR, (np.array([0.0, 0.0, 1.0]), wall_z)]


@pytest.mark.parametrize("t", [0.018, 0.025])
def test_bookcase_proxy_is_a_box_per_board(t):
    """A bookcase of ``t`` m boards before a wall: as boards its proxy has volume IoU 0.90 / 0.96 with it (measured),
    its 5 cm voxel proxy 0.79 / 0.71; closed, within budget, nothing in the wall, every part of it there."""
    parts, wall_z, blockers = _bookcase(t)
    pts, normals, frames = _scan(parts, wall_z)
    proxy = make_proxy(pts, ProxyOptions(boards=True), blockers, frames, normals)
    voxels = make_proxy(pts, ProxyOptions(), blockers, frames, normals)
    truth = trimesh.boolean.union(parts, engine="manifold")
    assert proxy.boards >= len(parts) and proxy.voxels == 0 and voxels.boards == 0
    assert _is_closed(proxy.mesh) and len(proxy.mesh.faces) <= 500
    assert proxy.mesh.vertices[:, 2].min() >= wall_z - 1e-6
    assert all(_volume_in(proxy.mesh, part) > 0.8 for part in parts)
    iou = _iou(proxy.mesh, truth)
    assert iou > 0.85 and iou > _iou(voxels.mesh, truth) + 0.08


def test_top_board_the_fused_mesh_lost_is_found_by_its_edge_in_the_depth_frames():
    """The top board, above the cameras, is missing from the fused mesh (the frames saw its 2.5 cm front edge, 1.5
    pixels tall): the depth frames' profile up the open front finds it, and all of it is in the proxy (IoU 0.93;
    where the profile missed it, as before its rows between edge and open space were allowed for, it was not there
    at all: 0.87)."""
    parts, wall_z, blockers = _bookcase()
    top = parts[-1]
    pts, normals, frames = _scan(parts, wall_z, lost=top)
    lo, hi = top.bounds
    assert not np.any(np.all((pts > lo - 0.002) & (pts < hi + 0.002), axis=1))  # nothing of it among the points
    proxy = make_proxy(pts, ProxyOptions(boards=True), blockers, frames, normals)
    assert proxy.boards > 0
    assert _volume_in(proxy.mesh, top) > 0.9
    assert _iou(proxy.mesh, trimesh.boolean.union(parts, engine="manifold")) > 0.88


def test_an_object_not_built_of_boards_keeps_its_voxel_proxy():
    """A 'shelf' that is a solid drum (a round side all round): its faces are no boards and cover too little of it,
    so its proxy is the voxel proxy, the same as without ``boards``."""
    drum = trimesh.creation.cylinder(radius=0.3, height=0.8, sections=48)
    drum.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    drum.apply_translation([0.0, 0.4, 0.0])
    around = np.radians(np.arange(0, 360, 45))
    views = [depth_view([drum], [2.0 * np.sin(a), 1.5, 2.0 * np.cos(a)], [0.0, 0.4, 0.0]) for a in around]
    pts, normals = sample_faces(np.asarray(drum.vertices), np.asarray(drum.faces), 0.01)
    keep = visible(pts, views)
    frames = free_space(views)
    with_boards = make_proxy(pts[keep], ProxyOptions(boards=True), [FLOOR], frames, normals[keep])
    without = make_proxy(pts[keep], ProxyOptions(), [FLOOR], frames, normals[keep])
    assert with_boards.boards == 0 and with_boards.voxels > 0
    assert np.array_equal(with_boards.mesh.vertices, without.mesh.vertices)
    assert np.array_equal(with_boards.mesh.faces, without.mesh.faces)


@pytest.mark.parametrize("label,boards", [("Bookcase", True), ("bookshelves", True), ("shelf", True),
                                          ("chair", False), ("cabinet", False)])  # fmt: skip
def test_bookcases_and_shelves_are_built_as_boards(label, boards):
    assert proxy_options(BuildOptions(), label).boards is boards


def test_proxies_layer_says_which_proxies_are_boards(tmp_path):
    """``usdanim:boards`` (the box count) on a board assembly's proxy prim, not on a voxel proxy's."""
    from pxr import Usd

    from usdanim.usd.proxies_layer import write_proxies_layer

    parts, wall_z, blockers = _bookcase()
    pts, normals, frames = _scan(parts, wall_z)
    proxies = {"shelf_00": make_proxy(pts, ProxyOptions(boards=True), blockers, frames, normals),
               "shelf_01": make_proxy(pts, ProxyOptions(), blockers, frames, normals)}  # fmt: skip
    write_proxies_layer(tmp_path / "proxies.usda", proxies, [])
    stage = Usd.Stage.Open(str(tmp_path / "proxies.usda"))
    boards = stage.GetPrimAtPath("/World/Objects/shelf_00/shelf_00_proxy").GetCustomDataByKey("usdanim:boards")
    assert boards == proxies["shelf_00"].boards >= 8
    assert stage.GetPrimAtPath("/World/Objects/shelf_01/shelf_01_proxy").GetCustomDataByKey("usdanim:boards") is None


def test_boards_go_where_the_depth_frames_saw_them_not_where_the_fusion_put_them():
    """TSDF fusion puts a thin board's top 2-4 mm under where the frames saw it (synth bookcases; the frames within
    1 mm of the true tops), and below the fused tops the edges read that much thin: here every fused top is 4 mm
    low. The boards' thickness is read from where the frames saw the tops, and the boards are put there."""
    from usdanim.proxies.boards import board_thickness, measured_boards

    parts, wall_z, blockers = _bookcase()
    pts, normals, frames = _scan(parts, wall_z)
    low = pts - np.where(normals[:, 1:2] > 0.9, [0.0, 0.004, 0.0], 0.0)
    fused = [m for _, m in measured_boards(low, normals, 0.025, frames)]
    assert fused and all(abs(m - 0.021) < 0.0015 for m in fused)  # what the fused tops give: 4 mm thin
    assert abs(board_thickness(low, normals, 0.025, frames) - 0.025) < 0.0015
    proxy = make_proxy(low, ProxyOptions(boards=True), blockers, frames, normals)
    assert proxy.boards > 0
    boards = [p for p in parts if p.extents[1] < 0.03]  # the horizontal boards
    assert len(boards) == len(TOPS) and all(_volume_in(proxy.mesh, b) > 0.9 for b in boards)
    assert _iou(proxy.mesh, trimesh.boolean.union(parts, engine="manifold")) > 0.9


def test_the_back_reaches_up_to_the_top_board_only_the_depth_frames_saw():
    """The fused mesh has neither the top board (above the cameras) nor the back above 1.45 m (too few frames
    fused it): the top board is found by its edge in the depth frames, and the back goes on up to it through the
    space no frame saw through, not stopping at the highest of its points."""
    parts, wall_z, blockers = _bookcase()
    top, back = parts[-1], parts[2]
    upper = _box([back.bounds[0][0], 1.45, back.bounds[0][2]], back.bounds[1])
    pts, normals, frames = _scan(parts, wall_z, lost=top)
    lo, hi = upper.bounds
    keep = ~np.all((pts >= lo - [0, 0, 0.003]) & (pts <= hi + [0, 0, 0.003]), axis=1)
    pts, normals = pts[keep], normals[keep]
    proxy = make_proxy(pts, ProxyOptions(boards=True), blockers, frames, normals)
    assert proxy.boards > 0
    assert _volume_in(proxy.mesh, top) > 0.9 and _volume_in(proxy.mesh, upper) > 0.9


def test_a_side_panel_keeps_the_face_the_frames_saw_not_a_mirror_image_off_its_other_side():
    """Synth seed 19's right side panel: its outer face is in the fused mesh only as a strip along its front edge
    (the frames saw it there), its inner face over the upper part is a mirror image of the other panel's, 1.6 cm
    off into the compartments, which no frame saw. They are one board's two sides (they overlap along one side,
    over 90 % of the strip's width), and the board goes behind the face the frames saw, over both their extents;
    before, two boards, the larger behind the mirror image (bookcase 0.79 -> 0.81, seed 29's 0.80 -> 0.91)."""
    from usdanim.proxies.assembly import boards
    from usdanim.proxies.board_faces import Face

    t = 0.025
    inner = Face(0, -1, 0.359, np.array([0.0, 0.6, -0.14]), np.array([0.0, 1.2, 0.165]), 1000)
    outer = Face(0, 1, 0.4, np.array([0.0, 0.05, 0.12]), np.array([0.0, 1.0, 0.165]), 300, seen=True)
    made = boards([inner, outer], t)
    assert len(made) == 1
    board = made[0]
    assert board.face is outer
    assert np.allclose(board.lo, [0.4 - t, 0.05, -0.14]) and np.allclose(board.hi, [0.4, 1.2, 0.165])
    unseen = Face(0, 1, 0.4, outer.lo.copy(), outer.hi.copy(), 300)  # neither seen: the larger face's board
    assert boards([inner, unseen], t)[0].face is inner
