"""One 3D object instance as the instance map holds it: voxel keys with how often each was seen, label scores,
the frames and detections that saw it; and the voxel keys themselves (int64, ±10 km at 1 cm)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numba
import numpy as np

from ..jit import leaf

_STATE = ("voxels", "counts", "detections")


@dataclass
class Instance:
    """voxels: sorted unique int64 voxel keys; counts: in how many of its detections each voxel was seen.
    version: bumped whenever its voxels, counts or detections are set (what ``cached`` results are keyed on)."""

    id: int
    voxels: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    counts: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    scores: dict[str, float] = field(default_factory=dict)
    frames: set[int] = field(default_factory=set)
    detections: int = 0
    version: int = 0
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    def __setattr__(self, name: str, value) -> None:
        if name in _STATE:
            object.__setattr__(self, "version", getattr(self, "version", 0) + 1)
        object.__setattr__(self, name, value)

    def add_voxels(self, keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One detection's voxel keys: each voxel's count goes up by one, new voxels come in at count one; returns
        the detection's unique keys (sorted) and their counts now."""
        self.voxels, self.counts, unique, counts = _merged(self.voxels, self.counts, np.sort(keys))
        return unique, counts

    def cached(self, key: tuple, make: Callable[[], object]):
        """``make()``, computed once per state of the instance (its voxels, counts and detections) and ``key``."""
        state = (self.version, *key)
        if state not in self._cache:
            if len(self._cache) > 8:
                self._cache.clear()
            self._cache[state] = make()
        return self._cache[state]

    def core(self, fraction: float) -> np.ndarray:
        """Voxel keys seen in at least ``fraction`` of its detections (and twice): without mask bleeding."""
        return self.voxels[self.counts >= max(2.0, fraction * self.detections)]

    def core_or_all(self, fraction: float, at_least: int = 1) -> np.ndarray:
        """Its ``core``, or all its voxels where the core has fewer than ``at_least`` (an instance seen once has
        none yet); sorted."""

        def make() -> np.ndarray:
            core = self.core(fraction)
            return core if len(core) >= at_least else self.voxels

        return self.cached(("core", fraction, at_least), make)

    def bounds(self, fraction: float, at_least: int = 1) -> np.ndarray:
        """(2, 3) int64 lowest and highest voxel indices of ``core_or_all(fraction, at_least)``."""
        return self.cached(("bounds", fraction, at_least),
                           lambda: key_bounds(self.core_or_all(fraction, at_least)))  # fmt: skip

    def voxel_bounds(self) -> np.ndarray:
        """(2, 3) int64 lowest and highest indices of all its voxels."""
        return self.cached(("voxel bounds",), lambda: key_bounds(self.voxels))

    def distribution(self) -> dict[str, float]:
        total = sum(self.scores.values())
        return {k: v / total for k, v in sorted(self.scores.items(), key=lambda kv: (-kv[1], kv[0]))}

    @property
    def label(self) -> str:
        return next(iter(self.distribution()))


@numba.njit(cache=True, nogil=True)
def _merged(voxels: np.ndarray, counts: np.ndarray, keys: np.ndarray) -> tuple:
    """``Instance.add_voxels`` in one pass over its sorted ``voxels`` (n,) and ``counts`` (n,) and the detection's
    sorted ``keys`` (m,), repeats allowed: (voxels, counts) after it, (the unique keys, their counts after it)."""
    out_v = np.empty(len(voxels) + len(keys), dtype=np.int64)
    out_c = np.empty(len(voxels) + len(keys), dtype=np.int64)
    unique = np.empty(len(keys), dtype=np.int64)
    unique_c = np.empty(len(keys), dtype=np.int64)
    i = n = u = 0
    for j in range(len(keys)):
        if j > 0 and keys[j] == keys[j - 1]:
            continue
        while i < len(voxels) and voxels[i] < keys[j]:
            out_v[n], out_c[n] = voxels[i], counts[i]
            i += 1
            n += 1
        seen = i < len(voxels) and voxels[i] == keys[j]
        out_v[n], out_c[n] = keys[j], counts[i] + 1 if seen else 1
        i += 1 if seen else 0
        unique[u], unique_c[u] = keys[j], out_c[n]
        n += 1
        u += 1
    rest = len(voxels) - i
    out_v[n : n + rest], out_c[n : n + rest] = voxels[i:], counts[i:]
    return out_v[: n + rest].copy(), out_c[: n + rest].copy(), unique[:u].copy(), unique_c[:u].copy()


_OFFSET = 1 << 20


def voxel_keys(points: np.ndarray, voxel: float) -> np.ndarray:
    """(n,) int64 keys of the voxels containing (n, 3) points (±10 km range at 1 cm)."""
    ijk = np.floor(points / voxel).astype(np.int64) + _OFFSET
    return (ijk[:, 0] << 42) | (ijk[:, 1] << 21) | ijk[:, 2]


@leaf
def ray_key(ray_x: float, ray_y: float, z: float, pose: np.ndarray, voxel: float) -> int:
    """The ``voxel_keys`` key of the point at depth ``z`` (metres, the camera's z) along the camera's ray
    (``ray_x``, ``ray_y``; x/z and y/z), brought to the world by ``pose`` (4, 4, camera to world)."""
    x, y = ray_x * z, ray_y * z
    i0 = np.int64(np.floor((pose[0, 0] * x + pose[0, 1] * y + pose[0, 2] * z + pose[0, 3]) / voxel))
    i1 = np.int64(np.floor((pose[1, 0] * x + pose[1, 1] * y + pose[1, 2] * z + pose[1, 3]) / voxel))
    i2 = np.int64(np.floor((pose[2, 0] * x + pose[2, 1] * y + pose[2, 2] * z + pose[2, 3]) / voxel))
    return ((i0 + _OFFSET) << 42) | ((i1 + _OFFSET) << 21) | (i2 + _OFFSET)


@numba.njit(cache=True, nogil=True)
def ray_voxel_keys(rays: np.ndarray, depths: np.ndarray, pose: np.ndarray, voxel: float) -> np.ndarray:
    """(r, n) int64 ``ray_key`` of the points at ``depths`` (r, n; z in the camera, metres) along the camera's
    ``rays`` (n, 2; x/z and y/z), brought to the world by ``pose`` (4, 4, camera to world)."""
    out = np.empty(depths.shape, dtype=np.int64)
    for r in range(depths.shape[0]):
        for i in range(depths.shape[1]):
            out[r, i] = ray_key(rays[i, 0], rays[i, 1], depths[r, i], pose, voxel)
    return out


def key_ijk(keys: np.ndarray) -> np.ndarray:
    """(n, 3) int64 voxel indices of int64 keys."""
    return np.stack([(keys >> 42) & 0x1FFFFF, (keys >> 21) & 0x1FFFFF, keys & 0x1FFFFF], 1) - _OFFSET


def key_centres(keys: np.ndarray, voxel: float) -> np.ndarray:
    """(n, 3) voxel centres of int64 keys."""
    return (key_ijk(keys) + 0.5) * voxel


def key_bounds(keys: np.ndarray) -> np.ndarray:
    """(2, 3) int64 lowest and highest voxel indices of (n,) int64 keys, n > 0: ``key_ijk``'s least and greatest
    along each axis, in one compiled pass without its (n, 3) array (the merges ask for hundreds: 0.12 against
    1.9 ms for 40,000 keys)."""
    if not len(keys):
        raise ValueError("no bounds of no voxels")
    return _key_bounds(np.ascontiguousarray(keys, np.int64))


@numba.njit(cache=True, nogil=True)
def _key_bounds(keys: np.ndarray) -> np.ndarray:
    lo = np.full(3, np.iinfo(np.int64).max, dtype=np.int64)
    hi = np.full(3, np.iinfo(np.int64).min, dtype=np.int64)
    for key in keys:
        for axis in range(3):
            c = (key >> (42 - 21 * axis)) & 0x1FFFFF
            lo[axis], hi[axis] = min(lo[axis], c), max(hi[axis], c)
    out = np.empty((2, 3), dtype=np.int64)
    out[0], out[1] = lo - _OFFSET, hi - _OFFSET
    return out
