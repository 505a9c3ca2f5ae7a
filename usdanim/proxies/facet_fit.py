"""Sub-voxel fit of a voxel proxy: its flat facets moved onto the scanned surface, then cut to the hull of what is
known to be the object. Stage frame, metres."""

from __future__ import annotations

import manifold3d as m3
import numpy as np
from scipy import ndimage

from ..geometry import TriMesh
from .free_space import FreeSpace
from .voxel_fill import shadows, thin_out

# A facet moves when this share of it saw the surface. Much higher, half-seen facets (a chair's back, a bin's side)
# stay on the voxel face; much lower, a few stray points move a facet.
SEEN_SHARE = 0.2
# Carving by the depth frames (``_carve``)
CARVE_MIN_FRAMES = 3  # frames that face and see a sample point, at least
CARVE_SAMPLES = 64  # per facet, at most
CARVE_MIN_FACES = 4  # smaller facets (the steps of a round thing's staircase) stay
CARVE_DEPTH = 0.6  # voxel: at most this much deeper than the scan put the facet
CARVE_MIN_HITS = 8  # samples on the object (not beside it) per facet, at least, and at least this share of them
CARVE_MIN_SHARE = 0.25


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
    thickness: float | np.ndarray | None = None,
    min_points: int = 5,
    free_space: FreeSpace | None = None,
    ground: float | None = None,
) -> list[tuple[np.ndarray, np.ndarray]]:
    """How far each flat facet of the voxel solid's surface moves inward to sit on the scanned surface.

    A facet is a 4-connected region of voxel faces on one grid plane, facing one way. Its offset is the median,
    over the voxels behind it, of how deep inside the voxel the scanned surface facing the same way lies
    (``_voxel_extents``), if at least a third of those voxels hold ``min_points`` such points. A facet that saw
    no surface of its own (a seat's or a table top's underside) takes, given ``thickness``, the surface seen from
    the other side pushed back by that thickness; otherwise it stays (a filled inside). Given the depth frames
    (``free_space``), a facet goes deeper where they saw its surface deeper than the fused mesh has it, and takes
    the thickness prior where no frame saw a surface at all (``_carve``). At most 0.9 voxel: a 3 cm table leg in a
    5 cm voxel gets its 3 cm back, and no voxel is emptied.

    Returns, per axis: (labels (.., n_axis + 1, ..) int per face position along that axis (position p lies
    between voxels p - 1 and p): facet index or 0; offsets (facets + 1,) metres, signed along the axis).
    """
    evidence = [_voxel_extents(solid.shape, origin, voxel, points, normals, min_points)]
    if thickness is not None:  # the far side of one-sided thin parts, facing away from the seen side
        far = points - np.reshape(thickness, (-1, 1)) * normals
        evidence.append(_voxel_extents(solid.shape, origin, voxel, far, -normals, min_points))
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
            medians = []  # per evidence: the real surface, then the thickness prior
            scanned = None  # the faces whose voxel behind holds the facet's own scanned surface
            for lo, hi in evidence:
                # depth of the surface inside the voxel behind each face, as a fraction of the voxel
                extent = np.pad(1.0 - hi[axis] if outward == 1 else lo[axis], pad, constant_values=np.nan)
                behind = np.take(extent, behind_index[outward], axis=axis)
                median = _group_quantile(behind.ravel(), comp.ravel(), n)
                seen = np.bincount(comp[np.isfinite(behind) & (comp > 0)], minlength=n + 1)
                median[seen < size * SEEN_SHARE] = np.nan
                if scanned is None:
                    scanned = np.where(np.isfinite(behind) & np.isfinite(median)[comp], comp, 0)
                medians.append(np.clip(median[1:], 0.0, 0.9))
            move = medians[0]
            if free_space is not None and n:
                deeper, unseen = _carve(np.nan_to_num(move), scanned, axis, outward, origin, voxel, free_space)
                move = np.minimum(move + deeper, 0.9)
                if len(medians) > 1:  # fused where no frame saw a surface (past a thin board's far side)
                    move = np.where(unseen & np.isfinite(medians[1]), medians[1], move)
            for prior in medians[1:]:  # the thickness prior where it saw none
                move = np.where(np.isnan(move), prior, move)
            move = np.nan_to_num(move, nan=0.0)
            if axis == 1 and outward == -1 and ground is not None and n:
                move = _not_off_the_ground(move, comp, origin[1], voxel, ground)
            offsets.append(-outward * move * voxel)
            labels[comp > 0] = comp[comp > 0] + count
            count += n
        out.append((labels, np.concatenate(offsets)))
    return out


def _not_off_the_ground(move: np.ndarray, comp: np.ndarray, low: float, voxel: float, ground: float) -> np.ndarray:
    """The upward moves (``move``: (n,) fractions of a voxel) of the downward facets (``comp``: labels 1..n of their
    faces at positions along +Y, position p at height ``low`` + p · ``voxel``) that lie within half a voxel above
    the ``ground`` (m: the floor or table top a boxy object, solid down to it, stands on) or below it, kept from
    lifting them off it: no frame sees under it; the faces facing down that the fused mesh has there are the
    undersides of a stack's overhanging books and the fusion's bias, which would lift its bottom centimetres off
    the table. Not for what is open underneath: a bookcase's lowest board a few centimetres over the floor."""
    at = np.nonzero(comp)
    height = np.zeros(len(move) + 1)
    height[comp[at]] = low + at[1] * voxel
    plane = height[1:]
    near = plane < ground + 0.5 * voxel
    return np.where(near, np.minimum(move, np.maximum(0.0, (ground - plane) / voxel)), move)


def _carve(move: np.ndarray, comp: np.ndarray, axis: int, outward: int, origin: np.ndarray, voxel: float,
           free_space: FreeSpace) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """What the depth frames say of each facet's fitted plane (``move``: (n,) fractions of a voxel inward):
    ((n,) how much deeper (fraction of a voxel, at most ``CARVE_DEPTH``) they saw its surface, (n,) bool: no frame
    saw a surface there). The fused mesh puts a thin board's far side, seen from fewer frames, 1-2 cm out, and
    where no frame faced it at all, a surface at the TSDF's truncation behind the seen side (a 4 cm chair back
    fuses 6 cm thick); it rounds legs.

    Per facet (``comp``: labels 1..n of its faces at positions along ``axis`` between voxels p - 1 and p, facing
    ``outward`` ±1; only the faces in front of its own scanned surface; facets of ``CARVE_MIN_FACES`` or more), up
    to ``CARVE_SAMPLES`` points on its plane and each one's median depth-frame offset in front of the surface
    (``FreeSpace.surface_offsets``). Those within reach (not passing beside the object: a vase's narrow top is not
    judged by the part of its facet beside it) move it by their median if there are enough of them; if there are
    not, the facet was seen through or never faced."""
    n = len(move)
    deeper = np.zeros(n)
    unseen = np.zeros(n, dtype=bool)
    idx = np.array(np.nonzero(comp)).T  # (f, 3) face positions
    label = comp[tuple(idx.T)]
    big = np.bincount(label, minlength=n + 1) >= CARVE_MIN_FACES
    idx, label = idx[big[label]], label[big[label]]
    if len(label) == 0:
        return deeper, unseen
    corners = np.array([[a, b] for a in (0.25, 0.75) for b in (0.25, 0.75)])  # 4 samples per face
    others = [a for a in range(3) if a != axis]
    idx = np.repeat(idx, 4, axis=0).astype(float)
    idx[:, others] += np.tile(corners, (len(label), 1))
    label = np.repeat(label, 4)
    order = np.lexsort((np.arange(len(label)) * 7919 % 104729, label))  # a deterministic spread within each facet
    idx, label = idx[order], label[order]
    first = np.searchsorted(label, label)
    keep = np.arange(len(label)) - first < CARVE_SAMPLES
    idx, label = idx[keep], label[keep]
    points = origin + idx * voxel
    points[:, axis] -= outward * move[label - 1] * voxel  # on the facet's fitted plane
    direction = np.zeros((len(label), 3))
    direction[:, axis] = outward
    offset, count = free_space.surface_offsets(points, direction)
    reach = CARVE_DEPTH * voxel
    hits = (count >= CARVE_MIN_FRAMES) & (offset < reach)  # the others pass beside the object, or no frame faced
    samples = np.bincount(label, minlength=n + 1)
    on = np.bincount(label[hits], minlength=n + 1)
    confirmed = (on >= np.maximum(CARVE_MIN_HITS, CARVE_MIN_SHARE * samples)) & (samples > 0)
    for c in np.nonzero(confirmed)[0]:
        deeper[c - 1] = float(np.clip(np.median(offset[hits & (label == c)]), 0.0, reach)) / voxel
    unseen[:] = ~confirmed[1:] & (samples[1:] > 0)
    return deeper, unseen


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
                points: np.ndarray, normals: np.ndarray, thickness: float | np.ndarray | None,
                free_space: FreeSpace | None = None, ground: float | None = None) -> m3.Manifold:  # fmt: skip
    """The voxel union with its facets moved onto the scan (``facet_offsets``); the union itself when the moved
    surface is not a valid manifold or lost most of the volume (never seen on our scans: a guard)."""
    mesh = manifold_to_mesh(manifold)
    offsets = facet_offsets(solid, origin, voxel, points, normals, thickness, free_space=free_space, ground=ground)
    fitted = snap_to_facets(mesh, origin, voxel, offsets)
    result = mesh_to_manifold(fitted.vertices, fitted.faces)
    if result is None or result.volume() < 0.1 * manifold.volume():
        return manifold
    return result


def trim_to_hull(
    manifold: m3.Manifold,
    points: np.ndarray,
    normals: np.ndarray,
    thickness: float | np.ndarray,
    cast_on: list[tuple[np.ndarray, float]],
    voxel: float,
) -> m3.Manifold:
    """The proxy cut to the convex hull of what is known to be the object: its points, the material a part's
    thickness behind them and (boxy furniture) their shadows on the planes ``cast_on`` (floor, walls it stands
    against; none for other objects). Voxel corners that stick out past a round
    object's sides go; nothing scanned is lost. The proxy itself when the cut loses too much."""
    known = [points, points - np.reshape(thickness, (-1, 1)) * normals, shadows(points, cast_on, voxel)]
    known = thin_out(np.vstack(known), 0.01)
    hull = m3.Manifold.hull_points(np.ascontiguousarray(known, dtype=np.float64))
    cut = manifold ^ hull
    if cut.status() != m3.Error.NoError or cut.is_empty() or cut.volume() < 0.3 * manifold.volume():
        return manifold
    return cut


def mesh_to_manifold(vertices: np.ndarray, faces: np.ndarray) -> m3.Manifold | None:
    """A manifold3d solid from vertices (n, 3) and triangles (m, 3), coincident vertices merged first; None when
    they do not make a non-empty manifold."""
    mesh = m3.Mesh(np.ascontiguousarray(vertices, dtype=np.float32), np.ascontiguousarray(faces, dtype=np.uint32))
    mesh.merge()
    result = m3.Manifold(mesh)
    if result.status() != m3.Error.NoError or result.is_empty():
        return None
    return result


def manifold_to_mesh(manifold: m3.Manifold) -> TriMesh:
    """A manifold3d solid as a plain triangle mesh (float64 vertices)."""
    mesh = manifold.to_mesh()
    return TriMesh(
        np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3], np.asarray(mesh.tri_verts, dtype=np.int64)
    )
