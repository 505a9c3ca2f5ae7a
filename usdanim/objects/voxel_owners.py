"""Which instances hold a voxel: the instance map's look-up from voxel key to instances, so that a frame's view of
the instances comes from its own depth (a few lookups per cell) and not from projecting every voxel they hold.

An open-addressing hash table in numpy arrays (linear probing, at most half full, keys spread by splitmix64's
finaliser): a lookup is O(1) whatever the scan holds (a 3,000-frame scan holds hundreds of thousands of voxels),
vectorised over a frame's cells. A sorted array searched for one frame's 57,000 lookups took 3x longer at 300,000
voxels and grows with the scan; Open3D's ``core.HashMap`` took 2-7 ms for the same lookups, varying from call to
call.

Each voxel keeps up to ``OWNERS`` instances, those whose detections saw it most often. One owner is not enough:
a table's masks bleed onto the vase on it in a few frames; with the vase's voxels the table's alone, each later
vase detection met only the table there and started a new instance (1,800 fragments over 3,000 frames).
"""

from __future__ import annotations

import numpy as np

OWNERS = 4
_EMPTY = -1  # voxel keys are non-negative (packed offset indices); no owner is -1 too


class VoxelOwners:
    """Voxel key → up to ``OWNERS`` (instance, detections of it that saw the voxel)."""

    def __init__(self, bits: int = 16) -> None:
        self._bits = bits
        self._keys = np.full(1 << bits, _EMPTY, dtype=np.int64)
        self._owners, self._counts = _columns(bits)
        self._n = 0

    def __len__(self) -> int:
        return self._n

    def update(self, keys: np.ndarray, counts: np.ndarray, owner: int) -> None:
        """Instance ``owner`` has now seen each of ``keys`` (n,) int64, unique, in ``counts`` (n,) detections."""
        slot = self._find(keys)
        if (slot < 0).any():
            self._insert(keys[slot < 0])
            slot = self._find(keys)  # all of them again: the table may have grown, every slot moved
        owners, known = self._owners[slot], self._counts[slot]  # (n, OWNERS)
        mine = owners == owner
        held = mine.any(axis=1)
        # its own column, else an empty one, else the least seen if this instance has seen the voxel more
        column = np.where(held, np.argmax(mine, 1), np.argmin(np.where(owners == _EMPTY, -1, known), 1))
        rows = np.arange(len(keys))
        take = held | (owners[rows, column] == _EMPTY) | (counts > known[rows, column])
        self._owners[slot[take], column[take]] = owner
        self._counts[slot[take], column[take]] = counts[take]

    def owners(self, queries: np.ndarray) -> np.ndarray:
        """(n, OWNERS) int32: the instances holding each query key, -1 in the columns of none."""
        return self._owners[self._find(queries)]  # an absent key's slot -1 is the last row, always empty

    def _home(self, keys: np.ndarray) -> np.ndarray:
        x = keys.astype(np.uint64)
        x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        x = x ^ (x >> np.uint64(31))
        return (x >> np.uint64(64 - self._bits)).astype(np.int64)

    def _find(self, keys: np.ndarray) -> np.ndarray:
        """(n,) int64 slot of each key, -1 where absent."""
        out = np.full(len(keys), -1, dtype=np.int64)
        todo = np.arange(len(keys))
        slot = self._home(keys)
        mask = (1 << self._bits) - 1
        while len(todo):
            there = self._keys[slot]
            hit = there == keys[todo]
            out[todo[hit]] = slot[hit]
            go = ~hit & (there != _EMPTY)
            todo, slot = todo[go], (slot[go] + 1) & mask
        return out

    def _insert(self, keys: np.ndarray) -> None:
        """Place keys (n,), unique and absent, with no owners yet."""
        if 2 * (self._n + len(keys)) > len(self._keys):
            self._grow(self._n + len(keys))
        todo = np.arange(len(keys))
        slot = self._home(keys)
        mask = (1 << self._bits) - 1
        while len(todo):
            free = self._keys[slot] == _EMPTY
            self._keys[slot[free]] = keys[todo[free]]  # keys wanting one slot: one of them gets it
            placed = self._keys[slot] == keys[todo]  # (where a key lands does not change what a lookup answers)
            todo, slot = todo[~placed], (slot[~placed] + 1) & mask
        self._n += len(keys)

    def _grow(self, n: int) -> None:
        full = self._keys != _EMPTY
        keys, owners, counts = self._keys[full], self._owners[:-1][full], self._counts[:-1][full]
        while 2 * n > 1 << self._bits:
            self._bits += 1
        self._keys = np.full(1 << self._bits, _EMPTY, dtype=np.int64)
        self._owners, self._counts = _columns(self._bits)
        self._n = 0
        self._insert(keys)
        slot = self._find(keys)
        self._owners[slot], self._counts[slot] = owners, counts


def _columns(bits: int) -> tuple[np.ndarray, np.ndarray]:
    """(owners, counts), (2^bits + 1, OWNERS) int32 each: one row per slot and an empty last row."""
    return np.full((1 + (1 << bits), OWNERS), _EMPTY, dtype=np.int32), np.zeros((1 + (1 << bits), OWNERS), np.int32)
