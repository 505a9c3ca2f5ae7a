"""``FreeSpace``'s compiled loops (``proxies.frame_tests``) answer what the plain per-frame computation answers, bit
for bit: every proxy rule that asks what the frames saw through rests on them."""

from __future__ import annotations

import numpy as np
import trimesh
from depth_views import free_space, ring_of_views


def _per_frame(fs, points: np.ndarray, normals: np.ndarray) -> dict[str, tuple[np.ndarray, ...]]:
    """The questions ``FreeSpace`` answers, asked one frame at a time in numpy (how it was computed before the
    compiled loops): seen free (margin 3 cm), the seen-past share (2 cm) with and without silhouettes, and the
    surface offsets' per-frame residuals."""
    n = len(points)
    free = np.zeros(n, dtype=bool)
    view, past = np.zeros((2, n)), np.zeros((2, n))
    residual = np.full((len(fs.depths), n), np.nan, dtype=np.float32)
    h, w = fs.depths.shape[1:]
    for k, (depth, m) in enumerate(zip(fs.depths, fs.world_to_cam, strict=True)):
        p = points @ m[:3, :3].T + m[:3, 3]
        z = p[:, 2]
        ok = z > 0.1
        u = np.round(fs.K[0, 0] * p[:, 0] / np.where(ok, z, 1) + fs.K[0, 2]).astype(np.int64)
        v = np.round(fs.K[1, 1] * p[:, 1] / np.where(ok, z, 1) + fs.K[1, 2]).astype(np.int64)
        ok &= (u >= 0) & (u < w) & (v >= 0) & (v < h)
        d = np.zeros(n, dtype=np.float32)
        d[ok] = depth[v[ok], u[ok]] / fs.depth_scale
        has = ok & (d > 0)
        free |= has & (z < d - 0.03)
        off = np.zeros(n, dtype=bool)
        off[ok] = (fs.silhouettes[k][v[ok], u[ok] >> 3] >> (7 - (u[ok] & 7)).astype(np.uint8)) & 1 == 0
        for j, counted in enumerate((has, has & off)):
            counted = counted & (d > z - 0.05)
            view[j] += counted
            past[j] += counted & (z < d - 0.02)
        dist = np.linalg.norm(p, axis=1)
        cos = -np.einsum("ij,ij->i", p, normals @ m[:3, :3].T) / np.maximum(dist, 1e-9)
        facing = ok & (cos > 0.3) & off
        d64 = np.zeros(n)
        d64[facing] = depth[v[facing], u[facing]] / fs.depth_scale
        along = (d64 - z) * dist / np.where(facing, z, 1) * cos
        facing &= (d64 > 0) & (along > -0.05)
        residual[k, facing] = along[facing]
    share = tuple(np.where(view[j] > 0, past[j] / np.maximum(view[j], 1), 0.0) for j in range(2))
    return {"free": (free,), "share": share, "residual": (residual,)}


def _silhouette(depth: np.ndarray, scale: float) -> np.ndarray:
    """(h, w) bool, in numpy: the pixels next to a 4-neighbour nearer or farther by more than the jump, or to one
    without depth (how ``FreeSpace`` found them before the compiled loop)."""
    from usdanim.proxies.free_space import SILHOUETTE_GROWTH, SILHOUETTE_JUMP

    d = depth.astype(np.float32) / scale
    out = np.zeros(d.shape, dtype=bool)
    for a, b, lo, hi in ((d[:-1], d[1:], out[:-1], out[1:]), (d[:, :-1], d[:, 1:], out[:, :-1], out[:, 1:])):
        far = np.maximum(a, b)
        edge = (np.abs(a - b) > SILHOUETTE_JUMP + SILHOUETTE_GROWTH * far * far) | (a == 0) | (b == 0)
        lo |= edge
        hi |= edge
    return out


def test_the_compiled_free_space_loops_match_the_per_frame_computation():
    box = trimesh.creation.box([0.6, 0.8, 0.5])
    box.apply_translation([0.0, 0.4, 0.0])
    views = ring_of_views([box], [0.0, 0.4, 0.0], radius=1.6, height=1.2, count=9)
    fs = free_space(views)
    want_silhouettes = np.stack([np.packbits(_silhouette(d, fs.depth_scale), axis=1) for d in fs.depths])
    assert np.array_equal(fs.silhouettes, want_silhouettes)
    assert 0.02 < np.unpackbits(fs.silhouettes, axis=2).mean() < 0.9  # round the box (and the empty space round it)
    rng = np.random.default_rng(3)
    points = rng.uniform([-0.6, -0.1, -0.6], [0.6, 1.0, 0.6], (4000, 3))  # in, on, beside and behind the box
    normals = rng.normal(size=(4000, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    want = _per_frame(fs, points, normals)
    free = fs.seen_free(points, 0.03)
    assert np.array_equal(free, want["free"][0])
    assert 0.2 < free.mean() < 0.9  # the box hides some points and not others: the test can tell
    assert np.array_equal(fs.seen_past_share(points, 0.02), want["share"][0])
    assert np.array_equal(fs.seen_past_share(points, 0.02, at_silhouettes=False), want["share"][1])
    residual = want["residual"][0]
    offset, count = fs.surface_offsets(points, normals)
    assert np.array_equal(count, np.count_nonzero(np.isfinite(residual), axis=0))
    seen = count > 0
    assert seen.mean() > 0.2
    assert np.array_equal(offset[seen], np.nanmedian(residual[:, seen], axis=0).astype(np.float64))
    assert np.isnan(offset[~seen]).all()
