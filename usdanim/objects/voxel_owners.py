"""Which instances hold a voxel: the instance map's look-up from voxel key to instances, so that a frame's view of
the instances comes from its own depth (a few lookups per cell) and not from projecting every voxel they hold.

An open-addressing hash table (linear probing, at most half full, keys spread by splitmix64's finaliser) in numpy
arrays, probed by compiled loops (numba): a lookup is O(1) whatever the scan holds (a 3,000-frame scan holds
hundreds of thousands of voxels). A sorted array searched for one frame's 57,000 lookups took 3x longer at 300,000
voxels and grows with the scan; Open3D's ``core.HashMap`` took 2-7 ms for the same lookups, varying from call to
call; the same table probed in vectorised numpy rounds, 2.5 ms and as much again to pick each cell's owners;
compiled, both in one pass, 1.7 ms.

Each voxel keeps up to ``OWNERS`` instances, those whose detections saw it most often. One owner is not enough:
a table's masks bleed onto the vase on it in a few frames; with the vase's voxels the table's alone, each later
vase detection met only the table there and started a new instance (1,800 fragments over 3,000 frames).
"""

from __future__ import annotations

import numba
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
        """Instance ``owner`` has now seen each of ``keys`` (n,) int64, unique, in ``counts`` (n,) detections: it
        takes its own column, else an empty one, else that of the least seen owner if it has seen the voxel more."""
        if 2 * (self._n + len(keys)) > len(self._keys):
            self._grow(self._n + len(keys))
        self._n += _update(self._keys, self._owners, self._counts, self._bits, np.ascontiguousarray(keys, np.int64),
                           np.ascontiguousarray(counts, np.int32), owner)  # fmt: skip

    def owners(self, queries: np.ndarray) -> np.ndarray:
        """(n, OWNERS) int32: the instances holding each query key, -1 in the columns of none."""
        slots = _find(self._keys, self._bits, np.ascontiguousarray(queries, np.int64))
        return self._owners[slots]  # an absent key's slot -1 is the last row, always empty

    def first_held(self, queries: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For (r, n) query keys, n places with r keys each in order of preference: the owners of each place's
        first key that has any, as (place, instance) pairs ((m,) int64 each, by place, then column)."""
        return _first_held(self._keys, self._owners, self._bits, np.ascontiguousarray(queries, np.int64))

    def _grow(self, n: int) -> None:
        full = self._keys != _EMPTY
        keys, owners, counts = self._keys[full], self._owners[:-1][full], self._counts[:-1][full]
        while 2 * n > 1 << self._bits:
            self._bits += 1
        self._keys = np.full(1 << self._bits, _EMPTY, dtype=np.int64)
        self._owners, self._counts = _columns(self._bits)
        _place(self._keys, self._owners, self._counts, self._bits, keys, owners, counts)


def _columns(bits: int) -> tuple[np.ndarray, np.ndarray]:
    """(owners, counts), (2^bits + 1, OWNERS) int32 each: one row per slot and an empty last row."""
    return np.full((1 + (1 << bits), OWNERS), _EMPTY, dtype=np.int32), np.zeros((1 + (1 << bits), OWNERS), np.int32)


@numba.njit(cache=True, nogil=True, inline="always")
def _home(key: int, bits: int) -> int:
    """The slot a key's probe starts at: the top ``bits`` of splitmix64's finaliser of it."""
    x = np.uint64(key)
    x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    x = x ^ (x >> np.uint64(31))
    return np.int64(x >> np.uint64(64 - bits))


@numba.njit(cache=True, nogil=True, inline="always")
def _probe(table: np.ndarray, bits: int, key: int) -> int:
    """The slot holding ``key``, else the empty slot where its probe ends (where it would go)."""
    mask = (1 << bits) - 1
    slot = _home(key, bits)
    while table[slot] != _EMPTY and table[slot] != key:
        slot = (slot + 1) & mask
    return slot


@numba.njit(cache=True, nogil=True)
def _find(table: np.ndarray, bits: int, queries: np.ndarray) -> np.ndarray:
    """(n,) int64 slot of each query key, -1 where absent."""
    out = np.full(len(queries), -1, dtype=np.int64)
    for i in range(len(queries)):
        slot = _probe(table, bits, queries[i])
        if table[slot] != _EMPTY:
            out[i] = slot
    return out


@numba.njit(cache=True, nogil=True)
def _first_held(table: np.ndarray, owners: np.ndarray, bits: int, queries: np.ndarray) -> tuple:
    """``VoxelOwners.first_held``."""
    places = np.empty(queries.shape[1] * owners.shape[1], dtype=np.int64)
    held = np.empty_like(places)
    m = 0
    for i in range(queries.shape[1]):
        for r in range(queries.shape[0]):
            slot = _probe(table, bits, queries[r, i])
            if table[slot] == _EMPTY or owners[slot, 0] == _EMPTY:  # owners fill their columns in order
                continue
            for c in range(owners.shape[1]):
                if owners[slot, c] != _EMPTY:
                    places[m], held[m] = i, owners[slot, c]
                    m += 1
            break
    return places[:m], held[:m]


@numba.njit(cache=True, nogil=True)
def _update(table: np.ndarray, owners: np.ndarray, known: np.ndarray, bits: int, keys: np.ndarray,
            counts: np.ndarray, owner: int) -> int:  # fmt: skip
    """``VoxelOwners.update`` on a table with room for ``keys``; returns how many keys were new."""
    new = 0
    for i in range(len(keys)):
        slot = _probe(table, bits, keys[i])
        if table[slot] == _EMPTY:
            table[slot] = keys[i]
            new += 1
        column = -1
        for c in range(owners.shape[1]):  # its own column
            if owners[slot, c] == owner:
                column = c
                break
        if column < 0:  # else the first empty one, else the least seen (the first of those)
            column, least = 0, np.iinfo(np.int64).max
            for c in range(owners.shape[1]):
                score = -1 if owners[slot, c] == _EMPTY else known[slot, c]
                if score < least:
                    column, least = c, score
            if owners[slot, column] != _EMPTY and counts[i] <= known[slot, column]:
                continue
        owners[slot, column] = owner
        known[slot, column] = counts[i]
    return new


@numba.njit(cache=True, nogil=True)
def _place(table: np.ndarray, owners: np.ndarray, known: np.ndarray, bits: int, keys: np.ndarray,
           rows: np.ndarray, counts: np.ndarray) -> None:  # fmt: skip
    """Put ``keys`` (n,), unique and absent, into an empty table with their owners' rows (n, OWNERS) each."""
    for i in range(len(keys)):
        slot = _probe(table, bits, keys[i])  # absent: the empty slot its probe ends at
        table[slot] = keys[i]
        owners[slot] = rows[i]
        known[slot] = counts[i]
