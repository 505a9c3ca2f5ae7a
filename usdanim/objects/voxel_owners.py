"""Which instance holds a voxel: the instance map's look-up from voxel key to instance, so that a frame's view of
the instances comes from its own depth (a few lookups per cell) and not from projecting every voxel they hold.

An open-addressing hash table in numpy arrays (linear probing, at most half full, keys spread by splitmix64's
finaliser): a lookup is O(1) whatever the scan holds (a 3,000-frame scan holds millions of voxels), vectorised
over a frame's cells. A sorted array searched for one frame's 57,000 lookups took 3x longer at 300,000 voxels and
grows with the scan; Open3D's ``core.HashMap`` took 2-7 ms for the same lookups, varying from call to call.
"""

from __future__ import annotations

import numpy as np

_EMPTY = -1  # voxel keys are non-negative (packed offset indices)


class VoxelOwners:
    """Voxel key → the lowest index of an instance holding it."""

    def __init__(self, bits: int = 16) -> None:
        self._bits = bits
        self._keys = np.full(1 << bits, _EMPTY, dtype=np.int64)
        self._owners = np.zeros(1 << bits, dtype=np.int64)
        self._n = 0

    def __len__(self) -> int:
        return self._n

    def add(self, keys: np.ndarray, owner: int) -> None:
        """Keys (n,) int64, unique, now held by instance ``owner``."""
        slot = self._find(keys)
        held = slot >= 0
        self._owners[slot[held]] = np.minimum(self._owners[slot[held]], owner)
        new = keys[~held]
        if len(new):
            self._insert(new, np.full(len(new), owner, dtype=np.int64))

    def lowest(self, queries: np.ndarray) -> np.ndarray:
        """(n,) int64: the lowest index of an instance holding each query key, -1 where none holds it."""
        slot = self._find(queries)
        return np.where(slot >= 0, self._owners[np.maximum(slot, 0)], -1)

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

    def _insert(self, keys: np.ndarray, owners: np.ndarray) -> None:
        """Keys (n,) unique and absent."""
        if 2 * (self._n + len(keys)) > len(self._keys):
            self._grow(self._n + len(keys))
        todo = np.arange(len(keys))
        slot = self._home(keys)
        mask = (1 << self._bits) - 1
        while len(todo):
            free = np.nonzero(self._keys[slot] == _EMPTY)[0]
            slots, first = np.unique(slot[free], return_index=True)  # one key per free slot this round
            winners = free[first]
            self._keys[slots], self._owners[slots] = keys[todo[winners]], owners[todo[winners]]
            lost = np.ones(len(todo), dtype=bool)
            lost[winners] = False
            todo, slot = todo[lost], (slot[lost] + 1) & mask
        self._n += len(keys)

    def _grow(self, n: int) -> None:
        full = self._keys != _EMPTY
        keys, owners = self._keys[full], self._owners[full]
        while 2 * n > 1 << self._bits:
            self._bits += 1
        self._keys = np.full(1 << self._bits, _EMPTY, dtype=np.int64)
        self._owners = np.zeros(1 << self._bits, dtype=np.int64)
        self._n = 0
        self._insert(keys, owners)
