"""Which instances hold a voxel: the instance map's look-up from voxel key to instances, so that a frame's view of
the instances comes from its own depth (a few lookups per cell) and not from projecting every voxel they hold.

Voxels are kept in bricks of 4 x 4 x 4: an open-addressing hash table (linear probing, at most half full, brick
keys spread by splitmix64's finaliser) gives each brick present its row block in numpy arrays of owners, and a
compiled loop (numba) walks a frame's cells in image order, so that neighbouring cells' voxels fall in the brick
just looked up (kept, not probed again), and a cell on the walls, in no instance's brick, costs at most a probe for
each of its three voxels. The bricks take twice the memory of a table of single voxels (22 against 10.5 MB for
the 122,000 voxels of a 236-frame room). A second table holds the bricks beside a present one (its 26 neighbours
and itself): a cell whose surface voxel's brick is not among them has no voxel held within a brick of it, and its
other two voxels are not looked up (half a frame's cells, on the walls and floor). Each frame's walk keeps the
bricks it meets in 1,024 slots by a hash of their key, both answers with each, so that the next row of cells, in
the bricks of this one, probes neither table again: on a 236-frame room 0.87-0.90 ms a frame where it took 1.45
(1.11-1.46 against 1.49-1.69 in alternating runs on a busier machine).
In the build the TSDF streams tens of MB between two frames, so each frame's walk finds little in the cache, and
it reads as few places as it can: the table of the bricks beside a present one also gives a present brick's
number (its key and number in one cache line: one probe answers both), and each brick keeps which of its voxels
are held (a bit each) and the owners' row its held voxels share where they all have the same (a brick once mixed
stays so). A voxel's own row (32 B with its counts, of 22 MB on a 236-frame room) is read only in a mixed
brick: 2,100 of a frame's 11,300 look-ups there, where every one was; the walk over 236 frames in the build took
0.36-0.45 s where it took 0.61-0.70.
A lookup is O(1) whatever the scan holds (a 3,000-frame scan holds hundreds of thousands of voxels). Earlier
ways, on one frame's 57,000 lookups: a sorted array searched, 3x longer at 300,000 voxels and growing with the
scan; Open3D's ``core.HashMap``, 2-7 ms; a table of single voxels probed in vectorised numpy rounds, 2.5 ms and as
much again to pick each cell's owners; that table compiled, 1.7-2.1 ms (its keys spread by the hash, so each
lookup missed the cache); these bricks, 1.1-1.6 ms with the keys' computation.

Each voxel keeps up to ``OWNERS`` instances, those whose detections saw it most often. One owner is not enough:
a table's masks bleed onto the vase on it in a few frames; with the vase's voxels the table's alone, each later
vase detection met only the table there and started a new instance (1,800 fragments over 3,000 frames).
"""

from __future__ import annotations

import numba
import numpy as np

from .instance import ray_key

OWNERS = 4
BRICK = 64  # voxels in a brick: 4 along each axis of the packed key (``instance.voxel_keys``)
_LOW = (3 << 42) | (3 << 21) | 3  # a key's place in its brick; the rest of its bits are the brick's key
_EMPTY = -1  # keys are non-negative; no owner is -1 too
_MIXED = -2  # a brick's held voxels have different owners
_FAR = -2  # a brick's number in a frame's walk where it is not near a present one
# a brick's key plus each of these: the keys of the bricks beside it and its own (indices 4 apart along an axis)
_NEIGHBOURS = np.array([(a << 42) + (b << 21) + c for a in (-4, 0, 4) for b in (-4, 0, 4) for c in (-4, 0, 4)])
_MET = 10  # a frame's walk keeps the bricks it meets in 2^_MET slots, by a hash (a newer one takes its slot)


class VoxelOwners:
    """Voxel key → up to ``OWNERS`` (instance, detections of it that saw the voxel)."""

    def __init__(self, bits: int = 12) -> None:
        self._bits = bits  # the brick table has 2^bits slots: brick key, its first row in the owners' rows
        self._table = np.full((1 << bits, 2), _EMPTY, dtype=np.int64)
        self._rows, self._held, self._shared = _columns(0)
        self._bricks = 0
        self._n = 0
        self._near_bits = bits  # the table of the bricks beside a present one (and those), 2^near_bits slots
        self._near = np.full((1 << bits, 2), _EMPTY, dtype=np.int64)  # brick key, its number (-1 absent)
        self._near_n = 0

    def __len__(self) -> int:
        return self._n

    def update(self, keys: np.ndarray, counts: np.ndarray, owner: int) -> None:
        """Instance ``owner`` has now seen each of ``keys`` (n,) int64, unique, in ``counts`` (n,) detections: it
        takes its own column, else an empty one, else that of the least seen owner if it has seen the voxel more."""
        keys = np.ascontiguousarray(keys, np.int64)
        if 2 * (self._bricks + len(keys)) > len(self._table):
            self._bits = _half_full(self._bricks + len(keys), self._bits)
            self._table = _rehashed(self._table, self._bits)
        first = self._bricks
        rows, added, self._bricks = _rows_adding(self._table, self._bits, keys, self._bricks)
        if len(added):
            self._add_near(added, np.arange(first, self._bricks))
        if self._bricks > len(self._held):
            grown = _columns(max(self._bricks, 2 * len(self._held)))
            grown[0][: len(self._rows) - 1] = self._rows[:-1]  # the always empty last row stays last
            grown[1][: len(self._held)], grown[2][: len(self._held)] = self._held, self._shared
            self._rows, self._held, self._shared = grown
        self._n += _update(self._rows, self._held, self._shared, rows, np.ascontiguousarray(counts, np.int32), owner)

    def owners(self, queries: np.ndarray) -> np.ndarray:
        """(n, OWNERS) int32: the instances holding each query key, -1 in the columns of none."""
        rows = _find(self._table, self._bits, np.ascontiguousarray(queries, np.int64))
        return self._rows[rows, :OWNERS]  # an absent key's row -1 is the last row, always empty

    def first_held(self, queries: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For (r, n) query keys, n places with r keys each in order of preference: the owners of each place's
        first key that has any, as (place, instance) pairs ((m,) int64 each, by place, then column)."""
        queries = np.ascontiguousarray(queries, np.int64)
        return _first_held(self._table, self._rows, self._bits, queries)

    def seen_along(self, z: np.ndarray, rays: np.ndarray, inverse_length: np.ndarray, offsets: np.ndarray,
                   pose: np.ndarray, voxel: float) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
        """``first_held`` of the keys of the points at depth ``z`` (n,) float64 (0: none, skipped) along camera
        ``rays`` (n, 2; x/z, y/z) moved by each of ``offsets`` (r,) metres along the ray (``inverse_length`` (n,):
        1 / the ray's length at z = 1), brought to the world by ``pose`` (4, 4) as ``instance.ray_voxel_keys``
        does: (place, instance) pairs, places indexing z."""
        z, rays, inverse_length, offsets, pose = (np.ascontiguousarray(a, np.float64)
                                                  for a in (z, rays, inverse_length, offsets, pose))  # fmt: skip
        skip = bool(np.abs(offsets).max(initial=0.0) <= voxel)  # each key then within a brick of the first's
        return _seen_along(self._rows, self._held, self._shared, self._near, self._near_bits, skip, z, rays,
                           inverse_length, offsets, pose, float(voxel))  # fmt: skip

    def _add_near(self, bricks: np.ndarray, numbers: np.ndarray) -> None:
        """New ``bricks`` (n,) keys, with their ``numbers`` (n,), and their 26 neighbours into the table of the
        bricks beside a present one."""
        keys = (bricks[:, None] + _NEIGHBOURS[None, :]).ravel()
        if 2 * (self._near_n + len(keys)) > len(self._near):
            self._near_bits = _half_full(self._near_n + len(keys), self._near_bits)
            self._near = _rehashed(self._near, self._near_bits)
        self._near_n += _insert(self._near, self._near_bits, keys, np.full(len(keys), _EMPTY, dtype=np.int64))
        _insert(self._near, self._near_bits, bricks, numbers)


def _rehashed(table: np.ndarray, bits: int) -> np.ndarray:
    """A (2^bits, 2) table of (key, value) rows holding the rows ``table`` holds."""
    held = table[table[:, 0] != _EMPTY]
    out = np.full((1 << bits, 2), _EMPTY, dtype=np.int64)
    _insert(out, bits, held[:, 0], held[:, 1])
    return out


def _half_full(n: int, bits: int) -> int:
    """The fewest bits, ``bits`` or more, of a table of 2^bits slots that ``n`` keys fill at most half."""
    while 2 * n > 1 << bits:
        bits += 1
    return bits


def _columns(bricks: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Room for ``bricks``: (bricks * BRICK + 1, 2 * OWNERS) int32, a row per voxel (and an empty last row) of its
    owners, then how many of each one's detections saw it (one cache line holds both for two voxels); per brick,
    (bricks,) uint64 which of its voxels are held (bit ``_local``), and (bricks, OWNERS) int32 the owners that all
    its held voxels share, ``_MIXED`` in column 0 where they differ."""
    rows = np.zeros((bricks * BRICK + 1, 2 * OWNERS), dtype=np.int32)
    rows[:, :OWNERS] = _EMPTY
    return rows, np.zeros(bricks, dtype=np.uint64), np.full((bricks, OWNERS), _EMPTY, dtype=np.int32)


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
    """The slot of a (2^bits, 2) table of (key, value) rows (a row's key and value in one cache line) holding
    ``key``, else the empty slot where its probe ends (where it would go)."""
    mask = (1 << bits) - 1
    slot = _home(key, bits)
    while table[slot, 0] != _EMPTY and table[slot, 0] != key:
        slot = (slot + 1) & mask
    return slot


@numba.njit(cache=True, nogil=True, inline="always")
def _met_slot(brick: int) -> int:
    """A brick's slot among the 2^_MET that a pass keeps the bricks it met in (Fibonacci hashing)."""
    return np.int64((np.uint64(brick) * np.uint64(0x9E3779B97F4A7C15)) >> np.uint64(64 - _MET))


@numba.njit(cache=True, nogil=True, inline="always")
def _local(key: int) -> int:
    """A key's row within its brick, 0..63."""
    return ((key >> 38) & 48) | ((key >> 19) & 12) | (key & 3)


@numba.njit(cache=True, nogil=True, inline="always")
def _block(table: np.ndarray, bits: int, brick: int) -> int:
    """The first row of the brick with key ``brick``, -1 where it is absent."""
    return table[_probe(table, bits, brick), 1]  # an empty slot's value is -1


@numba.njit(cache=True, nogil=True)
def _find(table: np.ndarray, bits: int, queries: np.ndarray) -> np.ndarray:
    """(n,) int64 row of each query key, -1 where its brick is absent."""
    out = np.full(len(queries), -1, dtype=np.int64)
    for i in range(len(queries)):
        block = _block(table, bits, queries[i] & ~_LOW)
        if block >= 0:
            out[i] = block + _local(queries[i])
    return out


@numba.njit(cache=True, nogil=True, inline="always")
def _emit(owners: np.ndarray, row: int, place: int, places: np.ndarray, held: np.ndarray, m: int) -> int:
    """Append the owners of ``row`` (its first ``OWNERS`` columns) as (place, owner) pairs at ``m``; returns the new
    ``m``, unchanged where the voxel has none (owners fill their columns in order)."""
    for c in range(OWNERS):
        if owners[row, c] == _EMPTY:
            break
        places[m], held[m] = place, owners[row, c]
        m += 1
    return m


@numba.njit(cache=True, nogil=True)
def _first_held(table: np.ndarray, owners: np.ndarray, bits: int, queries: np.ndarray) -> tuple:
    """``VoxelOwners.first_held``."""
    places = np.empty(queries.shape[1] * OWNERS, dtype=np.int64)
    held = np.empty_like(places)
    m, last, block = 0, -1, -1
    for i in range(queries.shape[1]):
        for r in range(queries.shape[0]):
            key = queries[r, i]
            if key & ~_LOW != last:
                last = key & ~_LOW
                block = _block(table, bits, last)
            if block < 0:
                continue
            before = m
            m = _emit(owners, block + _local(key), i, places, held, m)
            if m > before:
                break
    return places[:m], held[:m]


@numba.njit(cache=True, nogil=True)
def _seen_along(owners: np.ndarray, held: np.ndarray, shared: np.ndarray, near: np.ndarray, near_bits: int,
                skip: bool, z: np.ndarray, rays: np.ndarray, inverse_length: np.ndarray, offsets: np.ndarray,
                pose: np.ndarray, voxel: float) -> tuple:  # fmt: skip
    """``VoxelOwners.seen_along``; ``skip``: a cell whose first key's brick is not ``near`` a present one is passed
    over (its other keys are within a brick of the first)."""
    places = np.empty(len(z) * OWNERS, dtype=np.int64)
    found = np.empty_like(places)
    last = np.full(len(offsets), -1, dtype=np.int64)  # the brick each offset's key fell in at the last cell
    number = np.full(len(offsets), -1, dtype=np.int64)  # and that brick's number, -1 absent, _FAR not near
    met = np.full(1 << _MET, -1, dtype=np.int64)  # bricks met, by a hash of their key: the brick, its number
    met_number = np.empty(1 << _MET, dtype=np.int64)
    m = 0
    for i in range(len(z)):
        if not z[i] > 0:
            continue
        for r in range(len(offsets)):
            key = ray_key(rays[i, 0], rays[i, 1], z[i] + offsets[r] * inverse_length[i], pose, voxel)
            brick = key & ~_LOW
            if brick != last[r]:
                last[r] = brick
                h = _met_slot(brick)
                if met[h] != brick:  # a present brick is near itself: one probe answers both
                    slot = _probe(near, near_bits, brick)
                    met[h], met_number[h] = brick, near[slot, 1] if near[slot, 0] != _EMPTY else _FAR
                number[r] = met_number[h]
            if skip and r == 0 and number[0] == _FAR:
                break
            b = number[r]
            local = _local(key)
            if b < 0 or not (held[b] >> np.uint64(local)) & np.uint64(1):
                continue
            if shared[b, 0] != _MIXED:  # the brick's row, not the voxel's, which is seldom in the cache
                m = _emit(shared, b, i, places, found, m)
            else:
                m = _emit(owners, b * BRICK + local, i, places, found, m)
            break
    return places[:m], found[:m]


@numba.njit(cache=True, nogil=True)
def _rows_adding(table: np.ndarray, bits: int, keys: np.ndarray, bricks: int) -> tuple:
    """(n,) int64 row of each key, its brick added where absent (the table has room); the bricks added ((a,) int64
    keys); and the bricks now."""
    rows = np.empty(len(keys), dtype=np.int64)
    added = np.empty(len(keys), dtype=np.int64)
    a = 0
    last, block = -1, -1
    for i in range(len(keys)):
        brick = keys[i] & ~_LOW
        if brick != last:
            last = brick
            slot = _probe(table, bits, brick)
            if table[slot, 0] == _EMPTY:
                table[slot, 0], table[slot, 1] = brick, bricks * BRICK
                bricks += 1
                added[a] = brick
                a += 1
            block = table[slot, 1]
        rows[i] = block + _local(keys[i])
    return rows, added[:a].copy(), bricks


@numba.njit(cache=True, nogil=True)
def _update(table: np.ndarray, held: np.ndarray, shared: np.ndarray, rows: np.ndarray, counts: np.ndarray,
            owner: int) -> int:  # fmt: skip
    """``VoxelOwners.update`` at each key's row of ``table`` (owners, then counts: ``_columns``), and the ``held``
    and ``shared`` of the bricks whose owners changed; returns how many keys were new."""
    new = 0
    for i in range(len(rows)):
        row = rows[i]
        new += table[row, 0] == _EMPTY
        column = -1
        for c in range(OWNERS):  # its own column
            if table[row, c] == owner:
                column = c
                break
        if column < 0:  # else the first empty one, else the least seen (the first of those)
            column, least = 0, np.iinfo(np.int64).max
            for c in range(OWNERS):
                score = -1 if table[row, c] == _EMPTY else table[row, OWNERS + c]
                if score < least:
                    column, least = c, score
            if table[row, column] != _EMPTY and counts[i] <= table[row, OWNERS + column]:
                continue
        if table[row, column] != owner:
            table[row, column] = owner
            _share(table, row, held, shared)
        table[row, OWNERS + column] = counts[i]
    return new


@numba.njit(cache=True, nogil=True, inline="always")
def _share(table: np.ndarray, row: int, held: np.ndarray, shared: np.ndarray) -> None:
    """After voxel ``row``'s owners changed: its brick's ``held`` bit, and its ``shared`` owners, the voxel's own
    where no other voxel of the brick is held, ``_MIXED`` where they now differ (a mixed brick stays so: its
    voxels' rows are read instead, as they would be where it was never shared)."""
    brick, bit = row // BRICK, np.uint64(1) << np.uint64(row % BRICK)
    if held[brick] | bit == bit:  # no other voxel of the brick is held
        shared[brick] = table[row, :OWNERS]
    elif shared[brick, 0] != _MIXED:
        for c in range(OWNERS):
            if table[row, c] != shared[brick, c]:
                shared[brick, 0] = _MIXED
                break
    held[brick] |= bit


@numba.njit(cache=True, nogil=True)
def _insert(table: np.ndarray, bits: int, keys: np.ndarray, values: np.ndarray) -> int:
    """Put ``keys`` (n,) with ``values`` (n,) into a (2^bits, 2) table of (key, value) (it has room) where absent,
    and their value where they are present and it is not -1; returns how many keys were absent."""
    added = 0
    for i in range(len(keys)):
        slot = _probe(table, bits, keys[i])
        if table[slot, 0] == _EMPTY:
            table[slot, 0] = keys[i]
            added += 1
        if values[i] != _EMPTY:
            table[slot, 1] = values[i]
    return added
