"""Mirror symmetry of furniture: the parts no depth frame saw (a chair's far legs, behind its near legs and its
seat in every frame; a shelf's side panel in the shadow of the rest, or seen in glimpses) mirror the parts they did
see. Object's own frame (its sides along x and z, ``+Y`` up), metres."""

from __future__ import annotations

import numpy as np

from ..geometry import distinct_rows
from .free_space import FreeSpace
from .point_grid import PointGrid
from .voxel_fill import main_cluster, thin_out

NEAR = 0.02  # m: a mirrored point this close to a scanned one agrees with it
# Share of the mirrored points that agree, at least, for a plane of symmetry: a chair agrees well across, and not
# front to back (its back); a table a little less (strays of the chairs pushed under it). Points are thinned to
# ``SPACING``: the planes are found in a third of the time of 1 cm points, as well
MIN_AGREEMENT = 0.7
SEARCH = 0.15  # the plane is looked for within this share of the object's extent either side of its middle
COARSE, STEP = 0.02, 0.005  # m: between candidate planes, first and round the best of those
SPACING = 0.02  # m: the points are thinned to this spacing to find the plane
PROBES = 2000  # of them mirrored, at most
MIN_POINTS = 5  # mirrored points per voxel, at least: a few stray images make a speck, not a part
# the mirror images moved onto what the depth frames saw of them (``_plane_correction``)
FACING = 0.7  # |normal · axis| over this: an image facing along the mirror's axis
REFINE_REACH = 0.05  # m: surfaces seen this near an image, at most
REFINE_MIN = 20  # images that some frame saw a surface near, at least
# of the images, at least this share more lie where no frame saw past them once moved, or they stay: a shelf's
# mirrored side a few centimetres inside it, where the frames saw through, moves; a chair's leg a centimetre off
# what the frames glimpsed of it gains little by moving and would lose more than it gains
REFINE_GAIN = 0.08


def mirror_plane(sample: np.ndarray, grid: PointGrid, axis: int) -> tuple[float, float]:
    """The vertical plane of symmetry across ``axis`` (0: x, 2: z) of an object's points thinned to ``SPACING``
    (``sample`` (n, 3), and their ``grid``, cells ``NEAR`` wide): (its offset along the axis (m), the share of the
    points whose mirror image lies within ``NEAR`` of a point), the best of the planes within ``SEARCH`` of the
    middle of the points' 1-99 % extent: ``COARSE`` apart, then ``STEP`` apart round the best; at most ``PROBES`` of
    the points mirrored (evenly through them)."""
    probes = sample[:: max(1, len(sample) // PROBES)]
    lo, hi = np.percentile(sample[:, axis], [1, 99])
    middle, reach = 0.5 * (lo + hi), SEARCH * (hi - lo)

    def best_of(offsets: np.ndarray, best: tuple[float, float]) -> tuple[float, float]:
        for offset in offsets:
            mirrored = probes.copy()
            mirrored[:, axis] = 2 * offset - probes[:, axis]
            agreement = float(np.mean(grid.within(mirrored, NEAR)))
            if agreement > best[1] + 1e-9:
                best = (float(offset), agreement)
        return best

    best = best_of(np.arange(middle - reach, middle + reach + 1e-9, COARSE), (middle, 0.0))
    return best_of(np.arange(best[0] - COARSE + STEP, best[0] + COARSE - 1e-9, STEP), best)


def _plane_correction(images: np.ndarray, normals: np.ndarray, axis: int, free_space: FreeSpace) -> float:
    """How far along ``axis`` (m) the mirror images (k, 3; normals (k, 3)) of an object's points go to lie where the
    depth frames saw their surface: the median, over the images facing along the axis (``FACING``) that some frames
    saw a surface within ``REFINE_REACH`` of (``FreeSpace.surface_offsets``), of that surface's offset along the
    axis; 0 where under ``REFINE_MIN`` such images. A shelf's side panel the frames saw in glimpses only (holes at
    grazing incidence) has its plane of symmetry found from its boards' ends, a centimetre off, which puts the
    mirrored panel inside the shelf, where the frames saw through."""
    facing = np.nonzero(np.abs(normals[:, axis]) > FACING)[0]
    facing = facing[:: max(1, len(facing) // PROBES)]
    if len(facing) < REFINE_MIN:
        return 0.0
    offset, _ = free_space.surface_offsets(images[facing], normals[facing])
    seen = np.isfinite(offset) & (np.abs(offset) < REFINE_REACH)
    if seen.sum() < REFINE_MIN:
        return 0.0
    return float(np.median(-offset[seen] * normals[facing[seen], axis]))


def mirrored_unseen(points: np.ndarray, normals: np.ndarray, free_space: FreeSpace,
                    voxel: float) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """The mirror images (k, 3; normals (k, 3)) of an object's points (n, 3; normals (n, 3)) across each vertical
    plane of symmetry of its main part (``mirror_plane`` across x, then z; ``MIN_AGREEMENT``) that land more than a
    ``voxel`` from every scanned point (nearer, they add nothing the voxels lack, and would pull the fitted facets
    off the scan), moved along the axis onto what the depth frames saw of them (``_plane_correction``), where no
    depth frame saw past them (``free_space``, by half a voxel or 3 cm), at least ``MIN_POINTS`` to a voxel: a
    chair's hidden legs, not a second back in front of its seat, which the frames saw through."""
    added_points, added_normals = [np.zeros((0, 3))], [np.zeros((0, 3))]
    main = main_cluster(np.floor(points / voxel).astype(np.int64))  # not stray faces of something beside it
    points, normals = points[main], normals[main]
    if len(points) == 0:
        return added_points[0], added_normals[0]
    grid = PointGrid(points, voxel)
    sample = thin_out(points, SPACING)
    sample_grid = PointGrid(sample, NEAR)
    for axis in (0, 2):
        offset, agreement = mirror_plane(sample, sample_grid, axis)
        if agreement < MIN_AGREEMENT:
            continue
        mirrored = points.copy()
        mirrored[:, axis] = 2 * offset - points[:, axis]
        turned = normals.copy()
        turned[:, axis] = -normals[:, axis]
        new = ~grid.within(mirrored, voxel)
        margin = max(0.5 * voxel, 0.03)
        images = mirrored[new]  # a copy
        kept = ~free_space.seen_free(images, margin)
        shift = _plane_correction(images, turned[new], axis, free_space)
        if shift != 0.0:  # taken where the plane was off: the images then lie where the frames saw past them
            images[:, axis] += shift
            kept_moved = ~free_space.seen_free(images, margin)
            if kept_moved.sum() - kept.sum() >= REFINE_GAIN * len(images):
                mirrored[:, axis] += shift
                kept = kept_moved
        new[new] = kept
        _, owner, count = distinct_rows(np.floor(mirrored[new] / voxel).astype(np.int64), True, True)
        new[new] = count[owner.ravel()] >= MIN_POINTS
        added_points.append(mirrored[new])
        added_normals.append(turned[new])
    return np.vstack(added_points), np.vstack(added_normals)
