"""Round objects (a vase, a bin, a pot) completed as surfaces of revolution about a vertical axis: a depth camera
sees such a thing from one side, and its hidden side mirrors the seen one all round. Stage frame (+Y up), metres."""

from __future__ import annotations

import manifold3d as m3
import numpy as np

from .free_space import FreeSpace

SEGMENTS = 32  # around a solid of revolution
SEEN_THROUGH = 0.2  # a section whose completed ring the frames saw through this much of is not round all round:
THROUGH = 0.05  # m, the frames facing a point of the ring saw this far past it
GEOMETRIC_STEPS = 5  # Gauss-Newton steps of ``circle_centre`` on the points' distances


def vertical_axis(points: np.ndarray, normals: np.ndarray, min_radial: float = 0.8,
                  min_span: float = np.radians(120)) -> np.ndarray | None:  # fmt: skip
    """(2,) x, z of the vertical axis that the side of a round object turns about, or None when the object is not
    round: the point nearest (least squares) to every side point's normal line in the X-Z plane, accepted when at
    least ``min_radial`` of the side normals point away from it (cos > 0.9: most of a bin's or a vase's do, few of
    a box's, a chair's or a table's) and the side points span at least ``min_span`` around it.

    points, normals: (n, 3); side points are those whose normal is within 60° of horizontal.
    """
    side = np.abs(normals[:, 1]) < 0.5
    if side.sum() < 30:
        return None
    p = points[side][:, [0, 2]]
    n = normals[side][:, [0, 2]]
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    across = np.eye(2)[None] - n[:, :, None] * n[:, None, :]  # (m, 2, 2) projectors across each normal line
    a, b = across.sum(axis=0), np.einsum("mij,mj->i", across, p)
    if np.linalg.eigvalsh(a)[0] < 0.1 * len(p):  # normals nearly parallel: a flat side, no axis
        return None
    centre = np.linalg.solve(a, b)
    return centre if round_about(points, normals, centre, min_radial, min_span) else None


def round_about(points: np.ndarray, normals: np.ndarray, centre: np.ndarray, min_radial: float = 0.8,
                min_span: float = np.radians(120)) -> bool:  # fmt: skip
    """Whether the side of points (n, 3; normals (n, 3)) turns about the vertical axis through ``centre`` (x, z):
    ``vertical_axis``' test of the axis it fits, and of one found elsewhere (a lamp shade's top band, whose own fit
    a stray patch pulls 5 cm off, about the axis of the bands below it)."""
    side = np.abs(normals[:, 1]) < 0.5
    if side.sum() < 30:
        return False
    out = points[side][:, [0, 2]] - centre
    radius = np.linalg.norm(out, axis=1)
    n = normals[side][:, [0, 2]]
    n = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-9)
    if np.mean(np.einsum("ij,ij->i", n, out / np.maximum(radius, 1e-9)[:, None]) > 0.9) < min_radial:
        return False
    angle = np.sort(np.arctan2(out[:, 1], out[:, 0]))
    return bool(2 * np.pi - np.max(np.diff(np.concatenate([angle, angle[:1] + 2 * np.pi]))) >= min_span)


def circle_centre(points: np.ndarray, normals: np.ndarray, centre: np.ndarray, spacing: float,
                  reach: float = 0.05, inlier: float = 0.02) -> np.ndarray:  # fmt: skip
    """(2,) x, z of the vertical axis of a round thing's side points (n, 3; normals (n, 3) within 60° of horizontal)
    by their positions: one centre and a radius per ``spacing`` height band (at least 3 points), fitted in the
    algebraic form |p|² = 2 c · p + k_b (Kasa), then without the points more than ``inlier`` (m) off their band's
    circle, by ``GEOMETRIC_STEPS`` Gauss-Newton steps on their distances (the algebraic fit's radii come out short
    on an arc). ``centre`` (x, z; from the side normals, ``vertical_axis``) is kept where the fit is underdetermined
    or lands over ``reach`` (m) from it. The normals' lines of a fused thin shell seen from one side cross off its
    axis by centimetres, where the circle through its points is within millimetres; a solid round thing's do not,
    and its fused surface, shifted towards the cameras, shifts the circle through it by a few millimetres, so
    ``make_proxy`` takes this for round sections only."""
    side = np.abs(normals[:, 1]) < 0.5
    p = points[side][:, [0, 2]]
    band = np.floor(points[side, 1] / spacing).astype(np.int64)
    keep = np.ones(len(p), dtype=bool)
    fit = centre
    for last in (False, True):
        bands, counts = np.unique(band[keep], return_counts=True)
        keep &= np.isin(band, bands[counts >= 3])
        bands = bands[counts >= 3]
        if keep.sum() < len(bands) + 10:
            return centre
        index = np.searchsorted(bands, band[keep])
        q = p[keep]
        a = np.zeros((len(q), 2 + len(bands)))
        a[:, :2] = 2.0 * q
        a[np.arange(len(q)), 2 + index] = 1.0
        solution, _, rank, _ = np.linalg.lstsq(a, (q * q).sum(axis=1), rcond=None)
        if rank < a.shape[1]:  # all on one line: no circle
            return centre
        fit = solution[:2]
        radius = np.sqrt(np.maximum(solution[2:] + fit @ fit, 0.0))
        for _ in range(GEOMETRIC_STEPS if last else 0):  # on the inliers: the algebraic fit's radii come out short
            out = q - fit
            dist = np.maximum(np.linalg.norm(out, axis=1), 1e-9)
            a[:, :2] = -out / dist[:, None]
            a[np.arange(len(q)), 2 + index] = -1.0
            step = np.linalg.lstsq(a, -(dist - radius[index]), rcond=None)[0]
            fit, radius = fit + step[:2], radius + step[2:]
        if not last:
            at = np.searchsorted(bands, band)
            ring = np.where(np.isin(band, bands), radius[np.minimum(at, len(bands) - 1)], np.nan)
            keep = np.abs(np.linalg.norm(p - fit, axis=1) - ring) <= inlier  # nan: False
    return fit if np.linalg.norm(fit - centre) <= reach else centre


def _band_profile(points: np.ndarray, normals: np.ndarray, centre: np.ndarray,
                  spacing: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """A round thing's profile about the vertical axis through ``centre`` (x, z): per ``spacing`` height band that
    holds at least 3 side points (points (n, 3), normals (n, 3) within 60° of horizontal), lowest first, ((k,) its
    index (band b spans [b, b + 1) · spacing), (k,) the median radius of its side points, (k,) the median vertical
    component of their normals, clipped to ±0.5)."""
    side = np.abs(normals[:, 1]) < 0.5
    p, n = points[side], normals[side]
    radius = np.linalg.norm(p[:, [0, 2]] - centre, axis=1)
    band = np.floor(p[:, 1] / spacing).astype(np.int64)
    bands, counts = np.unique(band, return_counts=True)
    bands = bands[counts >= 3]
    radii = np.array([np.median(radius[band == b]) for b in bands])
    tilts = np.array([np.clip(np.median(n[band == b, 1]), -0.5, 0.5) for b in bands])
    return bands, radii, tilts


def revolved_side(points: np.ndarray, normals: np.ndarray, centre: np.ndarray, spacing: float,
                  free_space: FreeSpace | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """The whole solid of revolution about the vertical axis through ``centre`` (x, z): per height band of
    ``spacing``, a ring at the median radius of the band's side points, its normals tilted as theirs (a tapered
    vase), and the disc inside it on a ``spacing`` grid (a lamp's shade, open below and above, is a solid for
    collisions). Points that a depth frame saw through (``free_space``) are left out: the hidden side is only
    completed where nothing says it is empty. Returns (ring points (k, 3), their normals (k, 3), inside (m, 3))."""
    out_p, out_n, out_in = [np.zeros((0, 3))], [np.zeros((0, 3))], [np.zeros((0, 3))]
    for b, r, tilt in zip(*_band_profile(points, normals, centre, spacing), strict=True):
        steps = max(16, int(np.ceil(2 * np.pi * r / spacing)))
        a = np.arange(steps) * (2 * np.pi / steps)
        y = (b + 0.5) * spacing
        out_p.append(np.stack([centre[0] + r * np.cos(a), np.full(steps, y), centre[1] + r * np.sin(a)], axis=1))
        h = np.sqrt(1.0 - tilt * tilt)
        out_n.append(np.stack([h * np.cos(a), np.full(steps, tilt), h * np.sin(a)], axis=1))
        g = np.arange(-r, r + 1e-9, spacing)
        gx, gz = (m.ravel() for m in np.meshgrid(g, g))
        disc = gx * gx + gz * gz < (r - 0.5 * spacing) ** 2
        out_in.append(np.stack([centre[0] + gx[disc], np.full(disc.sum(), y), centre[1] + gz[disc]], axis=1))
    ring_p, ring_n, inside = np.vstack(out_p), np.vstack(out_n), np.vstack(out_in)
    if free_space is not None and len(ring_p):
        empty = free_space.seen_free(ring_p, max(spacing, 0.03))
        ring_p, ring_n = ring_p[~empty], ring_n[~empty]
    if free_space is not None and len(inside):
        inside = inside[~free_space.seen_free(inside, max(spacing, 0.03))]
    return ring_p, ring_n, inside


def round_sections(points: np.ndarray, normals: np.ndarray, height: float = 0.1,
                   agree: float = 0.03) -> list[tuple[np.ndarray, np.ndarray]]:  # fmt: skip
    """The round sections of an object that is not round as a whole (a lamp's shade on its pole): per ``height``
    band of the points (n, 3; normals (n, 3)), the band's own ``vertical_axis``; runs of adjacent round bands whose
    axes lie within ``agree`` (m) of their median are one section. Returns [(which points (n,) bool, centre (2,)
    x, z)], lowest first."""
    if len(points) == 0:
        return []
    band = np.floor((points[:, 1] - points[:, 1].min()) / height).astype(np.int64)
    found = {int(b): vertical_axis(points[band == b], normals[band == b]) for b in np.unique(band)}
    runs: list[list[int]] = []
    for b in sorted(k for k, c in found.items() if c is not None):
        if runs and runs[-1][-1] == b - 1:
            runs[-1].append(b)
        else:
            runs.append([b])
    out = []
    for run in runs:
        run = [b for b in run if b in found]  # a run that the section below grew over is no section again
        if not run:
            continue
        centres = np.array([found[b] for b in run])
        centre = np.median(centres, axis=0)
        keep = [b for b, c in zip(run, centres, strict=True) if np.linalg.norm(c - centre) <= agree]
        if not keep:
            continue
        centre = np.median(np.array([found[b] for b in keep]), axis=0)
        for step in (-1, 1):  # the bands next to the section that are round about its axis, though not by their own
            b = (min(keep) if step < 0 else max(keep)) + step
            while b in found and b not in keep and round_about(points[band == b], normals[band == b], centre):
                keep.append(b)
                b += step
        for b in keep:
            del found[b]
        out.append((np.isin(band, keep), centre))
    return out


def revolved_solid(points: np.ndarray, normals: np.ndarray, centre: np.ndarray, spacing: float,
                   free_space: FreeSpace | None = None) -> tuple[m3.Manifold, float, float] | None:  # fmt: skip
    """The solid of revolution about the vertical axis through ``centre`` (x, z) whose profile is the median radius
    of the side points (n, 3; normals (n, 3)) per ``spacing`` height band, between the lowest and the highest band:
    a round thing's own surface, where voxels make a staircase of it whose facets, fitted to the median of a
    curved surface, cut into it (a lamp's shade: 0.67 by voxels). Returns (solid, bottom, top height) or None with
    fewer than two bands, or where the frames facing its ring saw more than ``THROUGH`` past over
    ``SEEN_THROUGH`` of the points of it they saw (``FreeSpace.surface_offsets``: a median over frames, where a
    single frame's noise or silhouette pixel sees past a point on the surface)."""
    bands, radii, _ = _band_profile(points, normals, centre, spacing)
    if len(bands) < 2:
        return None
    bottom, top = float(bands[0] * spacing), float((bands[-1] + 1) * spacing)
    profile = [[0.0, bottom], [radii[0], bottom]]
    profile += [[r, (b + 0.5) * spacing] for r, b in zip(radii, bands, strict=True)]
    profile += [[radii[-1], top], [0.0, top]]
    if free_space is not None:
        a = np.arange(SEGMENTS) * (2 * np.pi / SEGMENTS)
        out = np.stack([np.cos(a), np.zeros(SEGMENTS), np.sin(a)], axis=1)
        axis = np.array([centre[0], 0.0, centre[1]])
        rings = [axis + r * out + [0.0, (b + 0.5) * spacing, 0.0] for r, b in zip(radii, bands, strict=True)]
        ring = np.concatenate(rings)
        offset, count = free_space.surface_offsets(ring, np.tile(out, (len(bands), 1)))
        seen = count >= 3
        if seen.any() and np.mean(offset[seen] > THROUGH) > SEEN_THROUGH:
            return None
    solid = m3.Manifold.revolve(m3.CrossSection([np.asarray(profile, dtype=np.float64)]), SEGMENTS)
    solid = solid.rotate([-90.0, 0.0, 0.0]).translate([float(centre[0]), 0.0, float(centre[1])])  # its axis +Y
    if solid.is_empty() or solid.status() != m3.Error.NoError:
        return None
    return solid, bottom, top
