"""Collision proxies: every object's scan surface → voxels → one watertight manifold → a face budget.

0. The voxel grid turns about the vertical to square with the object's sides (``object_yaw``).
1. Voxelize the object's surface points at ``voxel`` (default 5 cm), and the material a part's thickness behind
   them; fill the inside: unseen space that the object shuts in (``enclosed``), or for boxy furniture every voxel
   of its hull that no depth frame saw through (space carving); nothing behind the floor or a wall.
2. One box per run of voxels along x, exactly on the voxel grid (no half-voxel shift from the scan).
3. Union of all boxes with manifold3d (boxes overlap by 10 µm so that no two only touch), vertices snapped back to
   the voxel grid, rebuilt as a manifold (which drops the 10 µm slivers).
4. Fitted to the scan: each flat facet of that voxel surface moves inward onto the scanned surface facing its way
   (``facet_offsets``), so a 3 cm leg in 5 cm voxels is 3 cm thick again; an unseen underside sits a part's
   thickness below the seen top. Then cut to the convex hull of what is known to be the object (``trim_to_hull``).
5. Simplified: first losslessly (coplanar faces merge), then, over the face budget, by quadric edge collapse, and
   only if that fails to stay closed, with growing tolerance.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import manifold3d as m3
import numpy as np
from scipy import ndimage

from .mesh import TriMesh

EPS = 1e-5
STRUCTURE_MARGIN = 0.02  # m: object points this close to the floor or a wall are taken for that floor or wall


@dataclass(frozen=True)
class ProxyOptions:
    voxel_size: float = 0.05
    face_budget: int = 500
    voxel_size_limit: float = 0.05  # coarsest retry is 4 × this
    fit_surface: bool = True  # move the voxel solid's facets onto the scanned surface (sub-voxel fit)
    solid_inside: bool = False  # every unseen voxel of the box is solid (boxy furniture), not only shut-in space
    # assumed thickness (m) of a part scanned from one side only: table tops, seats, shelves are 2-6 cm; None keeps
    # such a part's unseen side on the voxel face
    one_sided_thickness: float | None = 0.04


@dataclass
class Proxy:
    """A watertight proxy. mesh: stage frame. tolerance: simplification tolerance used (m). seconds: time."""

    mesh: TriMesh
    voxels: int
    tolerance: float
    seconds: float
    genus: int


class ProxyError(ValueError):
    """An object has too little geometry for a proxy (the build logs it and goes on)."""


def sample_faces(vertices: np.ndarray, faces: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Points on triangles and the unit normal of the face each lies on: every face's corners plus barycentric
    samples, so that no face is sparser than ``spacing``. Returns ((n, 3) points, (n, 3) normals)."""
    tri = vertices[faces]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area2 = np.linalg.norm(cross, axis=1)
    normal = cross / np.maximum(area2, 1e-20)[:, None]
    n = np.clip(np.ceil(0.5 * area2 / (spacing * spacing) * 2), 1, 20000).astype(int)
    rng = np.random.default_rng(0)
    reps = np.repeat(np.arange(len(faces)), n)
    w = rng.dirichlet(np.ones(3), size=len(reps))
    samples = np.einsum("nk,nkd->nd", w, tri[reps])
    points = np.vstack([tri.reshape(-1, 3), samples])
    normals = np.vstack([np.repeat(normal, 3, axis=0), normal[reps]])
    return points, normals


@dataclass
class FreeSpace:
    """What the depth camera saw through: a subset of the scan's frames, to tell empty space from unseen space.

    depths: (n, h, w) uint16 in 1/depth_scale metres (0 none). world_to_cam: (n, 4, 4) from the stage frame.
    K: (3, 3) of the depth camera.
    """

    depths: np.ndarray
    world_to_cam: np.ndarray
    K: np.ndarray
    depth_scale: float = 1000.0

    def seen_free(self, points: np.ndarray, margin: float) -> np.ndarray:
        """(n,) bool: some frame saw past the point (its depth there is farther than the point + margin)."""
        free = np.zeros(len(points), dtype=bool)
        h, w = self.depths.shape[1:]
        for depth, m in zip(self.depths, self.world_to_cam, strict=True):
            p = points @ m[:3, :3].T + m[:3, 3]
            z = p[:, 2]
            ok = z > 0.1
            u = np.round(self.K[0, 0] * p[:, 0] / np.where(ok, z, 1) + self.K[0, 2]).astype(np.int64)
            v = np.round(self.K[1, 1] * p[:, 1] / np.where(ok, z, 1) + self.K[1, 2]).astype(np.int64)
            ok &= (u >= 0) & (u < w) & (v >= 0) & (v < h)
            d = np.zeros(len(points), dtype=np.float32)
            d[ok] = depth[v[ok], u[ok]] / self.depth_scale
            free |= ok & (d > 0) & (z < d - margin)
        return free


def _main_cluster(ijk: np.ndarray, min_share: float = 0.1) -> np.ndarray:
    """(n,) bool: the points (voxel indices ``ijk``) in 26-connected clusters holding at least ``min_share`` of
    them (stray faces that the object subset picked up far from the object are dropped)."""
    lo = ijk.min(axis=0)
    shape = tuple(ijk.max(axis=0) - lo + 1)
    if np.prod(shape) > 50_000_000:
        return np.ones(len(ijk), dtype=bool)
    occ = np.zeros(shape, dtype=bool)
    occ[tuple((ijk - lo).T)] = True
    labels, n = ndimage.label(occ, structure=np.ones((3, 3, 3)))
    if n <= 1:
        return np.ones(len(ijk), dtype=bool)
    point_label = labels[tuple((ijk - lo).T)]
    share = np.bincount(point_label, minlength=n + 1) / len(ijk)
    return share[point_label] >= min_share


def solid_voxels(points: np.ndarray, voxel: float, blockers: list[tuple[np.ndarray, float]],
                 free_space: FreeSpace | None = None, normals: np.ndarray | None = None,
                 solid_inside: bool = False, depth_behind: float | None = None) -> tuple:  # fmt: skip
    """Occupancy of the voxels holding ``points`` (n, 3) and, given their ``normals``, of the voxels
    ``depth_behind`` (default half a voxel) behind them (every seen surface has material under it: a table top
    seen only from above keeps its thickness when its top lies near a voxel's lower face), plus the unseen space
    shut in by the object (``enclosed``) or, with ``solid_inside``, every voxel within the hull of the points and
    their shadows on the floor and near walls that no camera saw through (space carving), except what lies behind
    the floor or a wall. Points within ``STRUCTURE_MARGIN`` of the floor or a wall are dropped first.

    blockers: planes (unit normal pointing into the room, offset: n · p = d). Without ``free_space`` only
    cavities enclosed by the occupied voxels are filled. Returns (solid (X, Y, Z) bool, origin (3,) of voxel
    (0, 0, 0)'s corner).
    """
    on_structure = np.zeros(len(points), dtype=bool)  # faces of the floor or a wall that the object picked up
    for normal, offset in blockers:
        on_structure |= points @ normal - offset < STRUCTURE_MARGIN
    if on_structure.all():
        on_structure[:] = False
    points = points[~on_structure]
    normals = None if normals is None else normals[~on_structure]
    ijk = np.floor(points / voxel).astype(np.int64)
    keep = _main_cluster(ijk)
    ijk = ijk[keep]
    if normals is not None:
        depth = 0.5 * voxel if depth_behind is None else depth_behind
        behind = np.floor((points[keep] - depth * normals[keep]) / voxel).astype(np.int64)
        ijk = np.unique(np.vstack([ijk, behind]), axis=0)
    lo = ijk.min(axis=0) - 1
    idx = ijk - lo
    shape = tuple(idx.max(axis=0) + 2)
    occ = np.zeros(shape, dtype=bool)
    occ[tuple(idx.T)] = True
    origin = lo * voxel
    centres = np.stack(np.meshgrid(*[origin[a] + (np.arange(shape[a]) + 0.5) * voxel for a in range(3)],
                                   indexing="ij"), -1)  # fmt: skip
    blocked = np.zeros(shape, dtype=bool)
    for normal, offset in blockers:
        blocked |= centres @ normal < offset + 0.25 * voxel
    inbox = np.zeros(shape, dtype=bool)
    inbox[1:-1, 1:-1, 1:-1] = True
    if free_space is not None:
        flat = centres.reshape(-1, 3)
        candidates = (inbox & ~occ & ~blocked).ravel()
        free = np.zeros(flat.shape[0], dtype=bool)
        free[candidates] = free_space.seen_free(flat[candidates], max(0.5 * voxel, 0.03))
        unseen = inbox & ~occ & ~blocked & ~free.reshape(shape)
        if solid_inside:  # the hull of the points and their shadows on the floor and on walls within 0.6 m
            body = points
            ext = [body]
            for normal, offset in blockers:
                d = body @ normal - offset
                near = d < 0.6
                ext.append(body[near] - (d[near] - 0.25 * voxel)[:, None] * normal)
            inside = unseen & within_hull(centres, np.vstack(ext), 0.5 * voxel)
        else:
            inside = unseen & enclosed(unseen, occ | blocked)
        return (occ | inside) & ~blocked, origin
    # no depth frames: fill the cavities that the occupied voxels, the floor and the walls close off
    labels, _ = ndimage.label(~(occ | blocked))
    edge = np.concatenate([labels[[0, -1]].ravel(), labels[:, [0, -1]].ravel(), labels[:, :, [0, -1]].ravel()])
    cavity = (labels > 0) & ~np.isin(labels, np.unique(edge))
    return (occ | (cavity & inbox)) & ~blocked, origin


def within_hull(centres: np.ndarray, points: np.ndarray, spacing: float) -> np.ndarray:
    """(X, Y, Z) bool: the voxel centres (X, Y, Z, 3) inside the convex hull of ``points`` (n, 3), so that a box
    turned 45° to the grid does not fill the corners of its axis-aligned box; all True when the points span no
    volume."""
    from scipy.spatial import Delaunay, QhullError

    try:
        cells = np.unique(np.round(points / spacing).astype(np.int64), axis=0, return_index=True)[1]
        hull = Delaunay(points[cells])
    except (QhullError, ValueError):
        return np.ones(centres.shape[:3], dtype=bool)
    return (hull.find_simplex(centres.reshape(-1, 3)) >= 0).reshape(centres.shape[:3])


def enclosed(unseen: np.ndarray, surface: np.ndarray, min_share: float = 0.6) -> np.ndarray:
    """(X, Y, Z) bool: the unseen voxels whose connected unseen region is shut in by ``surface`` (scanned voxels,
    floor, walls) over at least ``min_share`` of its boundary; the rest of its boundary is seen-free space or the
    object box's edge.

    A cabinet's or a box's inside (seen from the front, top and sides, on the floor, perhaps one side missed) is
    shut in over 80-100 % of its boundary; the space under a chair seat or a table top only above and below
    (about 40 %), as the sides between the legs are open.
    """
    labels, n = ndimage.label(unseen)
    if n == 0:
        return unseen
    total = np.zeros(n + 1)
    shut = np.zeros(n + 1)
    for axis in range(3):
        for step in (1, -1):
            neighbour_unseen = np.roll(unseen, -step, axis)
            neighbour_surface = np.roll(surface, -step, axis)
            edge = [slice(None)] * 3
            edge[axis] = -1 if step == 1 else 0
            neighbour_unseen[tuple(edge)] = False  # no wrap-around: the box's edge is open
            neighbour_surface[tuple(edge)] = False
            face = unseen & ~neighbour_unseen
            total += np.bincount(labels[face], minlength=n + 1)
            shut += np.bincount(labels[face & neighbour_surface], minlength=n + 1)
    share = shut / np.maximum(total, 1)
    keep = share >= min_share
    keep[0] = False
    return keep[labels]


def _boxes(solid: np.ndarray, origin: np.ndarray, voxel: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """(lo, hi) corners of the solid voxels merged into runs along x. Voxel (i, j, k) spans exactly
    [origin + (i, j, k) · voxel, origin + (i + 1, j + 1, k + 1) · voxel]: the cubes sit on the voxels that hold the
    scan points, with no half-voxel shift."""
    boxes = []
    edges = np.diff(np.pad(solid.astype(np.int8), ((1, 1), (0, 0), (0, 0))), axis=0)
    for j, k in zip(*np.nonzero(solid.any(axis=0)), strict=True):
        starts = np.nonzero(edges[:, j, k] == 1)[0]
        stops = np.nonzero(edges[:, j, k] == -1)[0]
        for start, stop in zip(starts, stops, strict=True):
            lo = origin + np.array([start, j, k]) * voxel
            hi = origin + np.array([stop, j + 1, k + 1]) * voxel
            boxes.append((lo, hi))
    return boxes


def _group_quantile(values: np.ndarray, groups: np.ndarray, n: int, q: float = 0.5,
                    min_count: int = 1) -> np.ndarray:  # fmt: skip
    """(n + 1,) the ``q`` quantile (nearest rank) of ``values`` per group label 1..n, NaN where a group has fewer
    than ``min_count`` finite values; label 0 is ignored."""
    out = np.full(n + 1, np.nan)
    keep = (groups > 0) & np.isfinite(values)
    if not keep.any():
        return out
    g, v = groups[keep], values[keep]
    order = np.lexsort((v, g))
    g, v = g[order], v[order]
    labels, starts, counts = np.unique(g, return_index=True, return_counts=True)
    ok = counts >= min_count
    rank = starts + np.round(q * (counts - 1)).astype(np.int64)
    out[labels[ok]] = v[rank[ok]]
    return out


def _voxel_extents(solid_shape: tuple[int, ...], origin: np.ndarray, voxel: float, points: np.ndarray,
                   normals: np.ndarray, min_points: int) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """(3, X, Y, Z) each: per voxel and axis, where the scanned surface facing -axis (low) and +axis (high) lies
    inside the voxel, as a fraction of it (0 = its low face, 1 = its high face): the median position of the points
    on faces turned towards -axis, and of those turned towards +axis (an outer percentile would carry the fused
    surface's noise outward: chairs and tables fitted 1-2 IoU points worse). NaN where fewer than ``min_points``
    face that way: a seat scanned only from above has no bottom to fit."""
    ijk = np.floor((points - origin) / voxel).astype(np.int64)
    inside = np.all((ijk >= 0) & (ijk < solid_shape), axis=1)
    ijk, points, normals = ijk[inside], points[inside], normals[inside]
    rel = (points - origin) / voxel - ijk
    cell = np.ravel_multi_index(ijk.T, solid_shape) + 1
    size = int(np.prod(solid_shape))
    lo = np.full((3, size), np.nan)
    hi = np.full((3, size), np.nan)
    for axis in range(3):
        for out, sign in ((lo, -1), (hi, 1)):
            facing = sign * normals[:, axis] > 0.5
            values = _group_quantile(rel[facing, axis], cell[facing], size, 0.5, min_points)
            out[axis] = values[1:]
    return lo.reshape(3, *solid_shape), hi.reshape(3, *solid_shape)


def facet_offsets(
    solid: np.ndarray,
    origin: np.ndarray,
    voxel: float,
    points: np.ndarray,
    normals: np.ndarray,
    thickness: float | None = None,
    min_points: int = 5,
) -> list[tuple[np.ndarray, np.ndarray]]:
    """How far each flat facet of the voxel solid's surface moves inward to sit on the scanned surface.

    A facet is a 4-connected region of voxel faces on one grid plane, facing one way. Its offset is the median,
    over the voxels behind it, of how deep inside the voxel the scanned surface facing the same way lies
    (``_voxel_extents``), if at least a third of those voxels hold ``min_points`` such points. A facet that saw
    no surface of its own (a seat's or a table top's underside) takes, given ``thickness``, the surface seen from
    the other side pushed back by that thickness; otherwise it stays (a filled inside). At most 0.9 voxel: a 3 cm
    table leg in a 5 cm voxel gets its 3 cm back, and no voxel is emptied.

    Returns, per axis: (labels (.., n_axis + 1, ..) int per face position along that axis (position p lies
    between voxels p - 1 and p): facet index or 0; offsets (facets + 1,) metres, signed along the axis).
    """
    evidence = [_voxel_extents(solid.shape, origin, voxel, points, normals, min_points)]
    if thickness is not None:  # the far side of one-sided thin parts, facing away from the seen side
        evidence.append(_voxel_extents(solid.shape, origin, voxel, points - thickness * normals, -normals, min_points))
    out = []
    for axis in range(3):
        pad = [(1, 1) if a == axis else (0, 0) for a in range(3)]
        s = np.pad(solid, pad)
        below = np.take(s, np.arange(s.shape[axis] - 1), axis=axis)
        above = np.take(s, np.arange(1, s.shape[axis]), axis=axis)
        labels = np.zeros(below.shape, dtype=np.int64)
        offsets = [np.zeros(1)]
        count = 0
        structure = ndimage.generate_binary_structure(3, 1)
        structure[tuple(0 if a == axis else 1 for a in range(3))] = False  # 4-connected within each plane only
        structure[tuple(2 if a == axis else 1 for a in range(3))] = False
        behind_index = {1: np.arange(s.shape[axis] - 1), -1: np.arange(1, s.shape[axis])}
        for outward in (1, -1):
            faces = below & ~above if outward == 1 else ~below & above
            comp, n = ndimage.label(faces, structure=structure)
            size = np.bincount(comp.ravel(), minlength=n + 1)
            move = np.full(n + 1, np.nan)
            for lo, hi in evidence:  # real surface first, then the thickness prior where it saw none
                # depth of the surface inside the voxel behind each face, as a fraction of the voxel
                extent = np.pad(1.0 - hi[axis] if outward == 1 else lo[axis], pad, constant_values=np.nan)
                behind = np.take(extent, behind_index[outward], axis=axis)
                median = _group_quantile(behind.ravel(), comp.ravel(), n)
                seen = np.bincount(comp[np.isfinite(behind) & (comp > 0)], minlength=n + 1)
                median[seen < size / 3] = np.nan
                move = np.where(np.isnan(move), median, move)
            move = np.clip(np.nan_to_num(move[1:], nan=0.0), 0.0, 0.9)
            offsets.append(-outward * move * voxel)
            labels[comp > 0] = comp[comp > 0] + count
            count += n
        out.append((labels, np.concatenate(offsets)))
    return out


def snap_to_facets(mesh: TriMesh, origin: np.ndarray, voxel: float,
                   facets: list[tuple[np.ndarray, np.ndarray]]) -> TriMesh:  # fmt: skip
    """Move the vertices of a voxel-grid mesh (vertices on grid corners, faces axis-aligned) by their facets'
    offsets: along each axis, a vertex takes the mean offset of its faces normal to that axis. Facets move as
    planes, so they stay flat and the simplifier still merges them."""
    v = mesh.vertices
    g = (v - origin) / voxel
    tri = v[mesh.faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    axis = np.argmax(np.abs(normal), axis=1)
    centroid = (g[mesh.faces]).mean(axis=1)
    moved = v.copy()
    for a in range(3):
        labels, offsets = facets[a]
        sel = np.nonzero(axis == a)[0]
        if len(sel) == 0:
            continue
        cell = np.floor(centroid[sel]).astype(np.int64)
        cell[:, a] = np.round(centroid[sel, a]).astype(np.int64)  # the face's plane position
        cell = np.clip(cell, 0, np.array(labels.shape) - 1)
        facet = labels[tuple(cell.T)]
        shift = offsets[facet] * (facet > 0)
        total = np.zeros(len(v))
        count = np.zeros(len(v))
        for corner in range(3):
            np.add.at(total, mesh.faces[sel, corner], shift)
            np.add.at(count, mesh.faces[sel, corner], 1)
        has = count > 0
        moved[has, a] += total[has] / count[has]
    return TriMesh(moved, mesh.faces)


def fit_to_scan(manifold: m3.Manifold, solid: np.ndarray, origin: np.ndarray, voxel: float,
                points: np.ndarray, normals: np.ndarray, thickness: float | None) -> m3.Manifold:  # fmt: skip
    """The voxel union with its facets moved onto the scan (``facet_offsets``); the union itself when the moved
    surface is not a valid manifold or lost most of the volume (never seen on our scans: a guard)."""
    mesh = manifold_to_mesh(manifold)
    fitted = snap_to_facets(mesh, origin, voxel, facet_offsets(solid, origin, voxel, points, normals, thickness))
    candidate = m3.Mesh(np.array(fitted.vertices, dtype=np.float32, order="C"),
                        np.array(fitted.faces, dtype=np.uint32, order="C"))  # fmt: skip
    candidate.merge()
    result = m3.Manifold(candidate)
    if result.status() != m3.Error.NoError or result.is_empty() or result.volume() < 0.1 * manifold.volume():
        return manifold
    return result


def trim_to_hull(
    manifold: m3.Manifold,
    points: np.ndarray,
    normals: np.ndarray,
    blockers: list[tuple[np.ndarray, float]],
    options: ProxyOptions,
) -> m3.Manifold:
    """The proxy cut to the convex hull of what is known to be the object: its points, the material a part's
    thickness behind them, and (boxy furniture) their shadows on the floor and near walls. Voxel corners that stick
    out past a round object's sides go; nothing scanned is lost. The proxy itself when the cut loses too much."""
    t = options.one_sided_thickness or 0.5 * options.voxel_size
    known = [points, points - t * normals]
    if options.solid_inside:
        for normal, offset in blockers:
            d = points @ normal - offset
            near = d < 0.6
            known.append(points[near] - (d[near] - 0.25 * options.voxel_size)[:, None] * normal)
    known = np.vstack(known)
    known = known[np.unique(np.round(known / 0.01).astype(np.int64), axis=0, return_index=True)[1]]
    hull = m3.Manifold.hull_points(np.ascontiguousarray(known, dtype=np.float64))
    cut = manifold ^ hull
    if cut.status() != m3.Error.NoError or cut.is_empty() or cut.volume() < 0.3 * manifold.volume():
        return manifold
    return cut


def manifold_to_mesh(manifold: m3.Manifold) -> TriMesh:
    """A manifold3d solid as a plain triangle mesh (float64 vertices)."""
    mesh = manifold.to_mesh()
    return TriMesh(
        np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3], np.asarray(mesh.tri_verts, dtype=np.int64)
    )


def union_of_boxes(boxes: list[tuple[np.ndarray, np.ndarray]], quantum: float) -> m3.Manifold:
    """One manifold from the boxes (each grown by 10 µm), snapped back to the ``quantum`` grid and rebuilt.
    Box corners must lie on that grid."""
    cubes = [m3.Manifold.cube((hi - lo + 2 * EPS).tolist()).translate((lo - EPS).tolist()) for lo, hi in boxes]
    union = m3.Manifold.batch_boolean(cubes, m3.OpType.Add)
    mesh = union.to_mesh()
    vertices = np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3]
    snapped = np.round(vertices / quantum) * quantum
    faces = np.array(mesh.tri_verts, dtype=np.uint32, order="C", copy=True)
    snapped_mesh = m3.Mesh(np.array(snapped, dtype=np.float32, order="C"), faces)
    snapped_mesh.merge()  # coincident vertices after snapping become one
    rebuilt = m3.Manifold(snapped_mesh)
    if rebuilt.status() != m3.Error.NoError or rebuilt.is_empty():
        return union  # snapping made it non-manifold (rare): keep the exact union
    return rebuilt


def object_yaw(normals: np.ndarray, min_concentration: float = 0.3) -> float:
    """The turn about the vertical (stage +Y, radians in (-π/4, π/4]) that squares an object's sides with the
    grid: the 4-fold circular mean of its near-horizontal surface normals' headings. 0 when the headings do not
    agree (round things: a vase, a lamp), so those stay on the room's axes."""
    horizontal = np.abs(normals[:, 1]) < 0.5
    if horizontal.sum() < 20:
        return 0.0
    heading = np.arctan2(normals[horizontal, 2], normals[horizontal, 0])
    mean = np.exp(4j * heading).mean()
    if abs(mean) < min_concentration:
        return 0.0
    return float(np.angle(mean) / 4)


def _yaw_matrix(theta: float) -> np.ndarray:
    """(3, 3) rotation about +Y by ``theta`` that takes a heading theta (in the X-Z plane, atan2(z, x)) to 0."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def make_proxy(
    points: np.ndarray,
    options: ProxyOptions = ProxyOptions(),
    blockers: list[tuple[np.ndarray, float]] | None = None,
    free_space: FreeSpace | None = None,
    normals: np.ndarray | None = None,
) -> Proxy:
    """The collision proxy of an object's surface points (n, 3), stage frame; with the points' surface normals
    (n, 3) its facets are fitted onto the scan (``ProxyOptions.fit_surface``) and its voxel grid is turned about
    the vertical to square with the object's sides (``object_yaw``): a monitor or a box standing at 30° to the walls
    is voxelized along its own faces, not as a staircase."""
    theta = object_yaw(normals) if normals is not None and options.fit_surface else 0.0
    if theta == 0.0:
        return _make_proxy(points, options, blockers, free_space, normals)
    r = _yaw_matrix(theta)  # stage -> object frame: p_obj = r @ p
    turn = np.eye(4)
    turn[:3, :3] = r.T  # object frame -> stage, for the cameras
    free = None
    if free_space is not None:
        free = dataclasses.replace(free_space, world_to_cam=free_space.world_to_cam @ turn)
    turned = [(r @ n, d) for n, d in (blockers or [])]
    proxy = _make_proxy(points @ r.T, options, turned, free, normals @ r.T)
    proxy.mesh = TriMesh(proxy.mesh.vertices @ r, proxy.mesh.faces)
    return proxy


def _make_proxy(
    points: np.ndarray,
    options: ProxyOptions,
    blockers: list[tuple[np.ndarray, float]] | None,
    free_space: FreeSpace | None,
    normals: np.ndarray | None,
) -> Proxy:
    start = time.perf_counter()
    if len(points) == 0:
        raise ProxyError("no points")
    v = options.voxel_size
    solid, origin = solid_voxels(points, v, blockers or [], free_space, normals if options.fit_surface else None,
                                 options.solid_inside, options.one_sided_thickness)  # fmt: skip
    if not solid.any():
        raise ProxyError("nothing solid left (all of it behind the floor or a wall)")
    boxes = _boxes(solid, origin, v)
    manifold = union_of_boxes(boxes, v)
    if options.fit_surface and normals is not None:
        manifold = fit_to_scan(manifold, solid, origin, v, points, normals, options.one_sided_thickness)
        manifold = trim_to_hull(manifold, points, normals, blockers or [], options)
    chosen, tolerance = None, 0.0
    lossless = manifold.simplify(1e-6)
    if lossless.num_tri() <= options.face_budget and closed_surface(manifold_to_mesh(lossless)):
        chosen, tolerance = lossless, 0.0
    else:
        chosen, tolerance = _decimate(lossless, options.face_budget)
    for tol in (0.1 * v, 0.25 * v, 0.5 * v, v, 1.5 * v, 2 * v, 3 * v):
        if chosen is not None:
            break
        candidate = manifold.simplify(tol)
        if candidate.num_tri() <= options.face_budget and closed_surface(manifold_to_mesh(candidate)):
            chosen, tolerance = candidate, tol
    if chosen is None and v < 4 * options.voxel_size_limit:
        # too detailed for the budget even when simplified: the same object on voxels twice as large
        coarser = dataclasses.replace(options, voxel_size=2 * v)
        proxy = _make_proxy(points, coarser, blockers, free_space, normals)
        proxy.seconds = time.perf_counter() - start
        return proxy
    if chosen is None:  # last resort: the convex hull (always closed, within budget for any voxel object)
        chosen, tolerance = m3.Manifold.batch_hull([manifold]), float("inf")
    return Proxy(manifold_to_mesh(chosen), int(solid.sum()), tolerance, time.perf_counter() - start, chosen.genus())


def _decimate(manifold: m3.Manifold, budget: int) -> tuple[m3.Manifold | None, float]:
    """Quadric edge collapse (fast-simplification) to just under ``budget`` triangles, rebuilt as a manifold;
    (None, 0) when the result is not a closed manifold within budget. Error-ordered collapse keeps thin parts (a
    table top, a chair leg) that a uniform tolerance large enough for the budget would flatten. The tolerance
    returned is the largest distance of the result's vertices from the surface before decimation (m)."""
    import fast_simplification

    mesh = manifold_to_mesh(manifold)
    target = 1.0 - 0.95 * budget / len(mesh.faces)
    vertices, faces = fast_simplification.simplify(mesh.vertices.astype(np.float32), mesh.faces.astype(np.int32),
                                                   target_reduction=target, agg=7)  # fmt: skip
    candidate = m3.Mesh(np.ascontiguousarray(vertices, dtype=np.float32), np.ascontiguousarray(faces, dtype=np.uint32))
    candidate.merge()
    result = m3.Manifold(candidate)
    if result.status() != m3.Error.NoError or result.is_empty() or result.num_tri() > budget:
        return None, 0.0
    out = manifold_to_mesh(result)
    if not closed_surface(out):
        return None, 0.0
    from ..open3d_lib import open3d

    o3d = open3d()
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(mesh.vertices.astype(np.float32)), o3d.core.Tensor(mesh.faces.astype(np.uint32))
    )
    deviation = scene.compute_distance(o3d.core.Tensor(out.vertices.astype(np.float32))).numpy()
    return result, float(deviation.max())


def closed_surface(mesh: TriMesh) -> bool:
    """Every edge has exactly two faces, used once in each direction: a closed, consistently oriented surface.
    (Parts that touch at a vertex or an edge keep their own vertices, as manifold3d writes them.)"""
    if len(mesh.faces) == 0:
        return False
    f = mesh.faces
    directed = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    if np.any(directed[:, 0] == directed[:, 1]):
        return False
    uniq, counts = np.unique(directed, axis=0, return_counts=True)
    if np.any(counts != 1):
        return False  # an edge used twice in one direction: non-manifold or inconsistent
    reverse = {tuple(e) for e in uniq[:, ::-1].tolist()}
    return all(tuple(e) in reverse for e in uniq.tolist())
