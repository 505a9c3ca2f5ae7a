"""Compiled loops behind ``FreeSpace``: points tested against every kept depth frame in one pass (numba), where a
numpy pass per frame cost ~90 µs of overhead each, tens of thousands of times a build. Each loop releases the GIL
(the proxies are made on threads). The arithmetic is ``FreeSpace``'s own, in its order, in float64.

Arrays: points (n, 3) stage frame, metres; depths (f, h, w) uint16 in 1/scale metres (0 none); world_to_cam
(f, 4, 4); K (3, 3); silhouettes (f, h, ceil(w / 8)) uint8, bits packed along each row, the first pixel the highest.
"""

from __future__ import annotations

import numba
import numpy as np

from ..jit import leaf

NEAREST = 0.1  # m: a point nearer the camera than this is not in view


@leaf
def _pixel(px: float, py: float, pz: float, m: np.ndarray, K: np.ndarray, h: int, w: int) -> tuple:
    """One point in one frame's camera: (x, y, z, column u, row v, in view: z > NEAREST and inside the image)."""
    x = m[0, 0] * px + m[0, 1] * py + m[0, 2] * pz + m[0, 3]
    y = m[1, 0] * px + m[1, 1] * py + m[1, 2] * pz + m[1, 3]
    z = m[2, 0] * px + m[2, 1] * py + m[2, 2] * pz + m[2, 3]
    if not z > NEAREST:
        return x, y, z, 0, 0, False
    u = int(np.rint(K[0, 0] * x / z + K[0, 2]))
    v = int(np.rint(K[1, 1] * y / z + K[1, 2]))
    return x, y, z, u, v, 0 <= u < w and 0 <= v < h


@leaf
def _on_silhouette(silhouettes: np.ndarray, k: int, u: int, v: int) -> bool:
    return (silhouettes[k, v, u >> 3] >> (7 - (u & 7))) & 1 == 1


@numba.njit(cache=True, nogil=True)
def seen_free(points: np.ndarray, depths: np.ndarray, world_to_cam: np.ndarray, K: np.ndarray, scale: float,
              margin: float) -> np.ndarray:  # fmt: skip
    """(n,) bool: some frame saw past the point: its depth there (float32 metres) farther than the point + margin."""
    f, h, w = depths.shape
    free = np.zeros(len(points), dtype=np.bool_)
    for i in range(len(points)):
        for k in range(f):
            _, _, z, u, v, ok = _pixel(points[i, 0], points[i, 1], points[i, 2], world_to_cam[k], K, h, w)
            if ok:
                d = np.float32(depths[k, v, u] / scale)
                if d > 0 and z < d - margin:
                    free[i] = True
                    break
    return free


@numba.njit(cache=True, nogil=True)
def seen_past(points: np.ndarray, depths: np.ndarray, world_to_cam: np.ndarray, K: np.ndarray, scale: float,
              silhouettes: np.ndarray, margin: float, occluded: float,
              at_silhouettes: bool) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """((n,) frames that have the point in view with a depth there, not more than ``occluded`` in front of it (and,
    unless ``at_silhouettes``, the point not on one of their silhouettes); (n,) of those, frames whose depth
    there is farther than the point + ``margin``), float64 counts."""
    f, h, w = depths.shape
    view = np.zeros(len(points))
    past = np.zeros(len(points))
    for k in range(f):
        for i in range(len(points)):
            _, _, z, u, v, ok = _pixel(points[i, 0], points[i, 1], points[i, 2], world_to_cam[k], K, h, w)
            if not ok:
                continue
            d = np.float32(depths[k, v, u] / scale)
            if not d > 0 or (not at_silhouettes and _on_silhouette(silhouettes, k, u, v)) or not d > z - occluded:
                continue
            view[i] += 1.0
            if z < d - margin:
                past[i] += 1.0
    return view, past


@numba.njit(cache=True, nogil=True)
def offsets(points: np.ndarray, normals: np.ndarray, depths: np.ndarray, world_to_cam: np.ndarray, K: np.ndarray,
            scale: float, silhouettes: np.ndarray, occluded: float, min_cos: float,
            at_silhouettes: bool) -> np.ndarray:  # fmt: skip
    """(f, n) float32: per frame and point, how far in front of the surface the frame saw along the point's
    outward normal (``FreeSpace.surface_offsets``); NaN where the frame does not face it within acos ``min_cos``,
    does not see it, has no depth there, or (unless ``at_silhouettes``) it falls on the frame's silhouette."""
    f, h, w = depths.shape
    out = np.full((f, len(points)), np.nan, dtype=np.float32)
    for k in range(f):
        m = world_to_cam[k]
        for i in range(len(points)):
            x, y, z, u, v, ok = _pixel(points[i, 0], points[i, 1], points[i, 2], m, K, h, w)
            if not ok:
                continue
            dist = np.sqrt(x * x + y * y + z * z)
            nx, ny, nz = normals[i, 0], normals[i, 1], normals[i, 2]
            cx = nx * m[0, 0] + ny * m[0, 1] + nz * m[0, 2]
            cy = nx * m[1, 0] + ny * m[1, 1] + nz * m[1, 2]
            cz = nx * m[2, 0] + ny * m[2, 1] + nz * m[2, 2]
            cos = -(x * cx + y * cy + z * cz) / max(dist, 1e-9)
            if not cos > min_cos or (not at_silhouettes and _on_silhouette(silhouettes, k, u, v)):
                continue
            d = depths[k, v, u] / scale
            along = (d - z) * dist / z * cos  # the ray's excess, along the outward direction
            if d > 0 and along > -occluded:
                out[k, i] = along
    return out


@numba.njit(cache=True, nogil=True)
def silhouettes(depths: np.ndarray, scale: float, jump: float, growth: float) -> np.ndarray:
    """(f, h, ceil(w / 8)) uint8, bits packed along each row as ``np.packbits`` packs them: the pixels of each depth
    image (f, h, w; 1/scale metres) next to a 4-neighbour nearer or farther by more than ``jump`` + ``growth`` · z²
    (z the farther of the two, metres; 5 cm at 1 m, 35 cm at 4 m with the build's, over the depth noise's growth) or
    next to one without depth; both pixels of a jump are on it. In float32, as numpy computes it on the images."""
    f, h, w = depths.shape
    out = np.zeros((f, h, (w + 7) // 8), dtype=np.uint8)
    s, j, g = np.float32(scale), np.float32(jump), np.float32(growth)
    for k in range(f):
        for y in range(h):
            for x in range(w):
                a = np.float32(depths[k, y, x]) / s
                for dy, dx in ((0, 1), (1, 0)):
                    yy, xx = y + dy, x + dx
                    if yy >= h or xx >= w:
                        continue
                    b = np.float32(depths[k, yy, xx]) / s
                    far = max(a, b)
                    if abs(a - b) > j + g * far * far or a == 0 or b == 0:
                        out[k, y, x >> 3] |= np.uint8(0x80 >> (x & 7))
                        out[k, yy, xx >> 3] |= np.uint8(0x80 >> (xx & 7))
    return out
