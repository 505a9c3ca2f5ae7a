"""Which instances hold a voxel: the instance map's look-up from voxel key to instances, so that a frame's view of
the instances comes from its own depth (a few lookups per cell) and not from projecting every voxel they hold.

Voxels are kept in bricks of 4 x 4 x 4, and bricks in tiles of 8 x 8 x 8 (64 cm at 2 cm voxels). An
open-addressing hash table (linear probing, at most half full, tile keys spread by splitmix64's finaliser) gives
each tile present its number; a tile is a dense (512,) int32 block of its bricks' numbers, or ``_NEAR`` for a brick
beside a present one (of its 26 neighbours) and ``_FAR`` for the rest. A brick's number is its block of rows in
numpy arrays of owners. A compiled loop (numba) walks a frame's cells in image order, so that neighbouring cells'
voxels fall in the tile just looked up (kept, not probed again), and a brick's answer is one read in a 2 KB block
that the cells beside it read too. A cell whose surface voxel's brick is ``_FAR`` has no voxel held within a brick
of it, and its other two voxels are not looked up (half a frame's cells, on the walls and floor).
Each brick also keeps which of its voxels are held (a bit each) and the owners' row its held voxels share where
they all have the same (a brick once mixed stays so), so that a voxel's own row (32 B with its counts) is read only
in a mixed brick: 2,100 of a frame's 11,300 look-ups on a 236-frame room.
In the build the TSDF streams tens of MB between two frames, so each frame's walk finds little in the cache and
should read as few places as it can. Before the tiles, a table of bricks beside a present one (a hash probe per
brick a frame met, 3,800 a frame, each seldom in the cache) took the walk over the 231 frames of a living room
0.20-0.21 s alone and 0.33-0.41 s in the build, where the tiles take 0.13-0.14 and 0.19-0.28.
A lookup is O(1) whatever the scan holds (a 3,000-frame scan holds hundreds of thousands of voxels). Earlier
ways, on one frame's 57,000 lookups: a sorted array searched, 3x longer at 300,000 voxels and growing with the
scan; Open3D's ``core.HashMap``, 2-7 ms; a table of single voxels probed in vectorised numpy rounds, 2.5 ms and as
much again to pick each cell's owners; that table compiled, 1.7-2.1 ms (its keys spread by the hash, so each
lookup missed the cache); a hash table of bricks, 1.1-1.6 ms with the keys' computation.

Each voxel keeps up to ``OWNERS`` instances, those whose detections saw it most often. One owner is not enough:
a table's masks bleed onto the vase on it in a few frames; with the vase's voxels the table's alone, each later
vase detection met only the table there and started a new instance (1,800 fragments over 3,000 frames).
"""

from __future__ import annotations

import numba
import numpy as np

from ..jit import leaf
from .instance import ray_key

OWNERS = 4
BRICK = 64  # voxels in a brick: 4 along each axis of the packed key (``instance.voxel_keys``)
TILE = 512  # bricks in a tile: 8 along each axis
_LOW = (3 << 42) | (3 << 21) | 3  # a key's place in its brick; the rest of its bits are the brick's key
_TILE_LOW = (31 << 42) | (31 << 21) | 31  # a key's place in its tile; the rest of its bits are the tile's key
_EMPTY = -1  # keys are non-negative; no owner is -1 too
_MIXED = -2  # a brick's held voxels have different owners
_EMPTY_ROW = np.array([_EMPTY] * OWNERS + [0] * OWNERS, dtype=np.int32)  # a voxel no instance holds
_NEAR = -1  # a tile's entry for a brick beside a present one (or -2, _FAR), where it is not itself present
_FAR = -2
# a brick's key plus each of these: the keys of the bricks beside it and its own (indices 4 apart along an axis)
_NEIGHBOURS = np.array([(a << 42) + (b << 21) + c for a in (-4, 0, 4) for b in (-4, 0, 4) for c in (-4, 0, 4)])


class VoxelOwners:
    """Voxel key → up to ``OWNERS`` (instance, detections of it that saw the voxel)."""

    def __init__(self, bits: int = 8) -> None:
        self._bits = bits  # the table of tiles has 2^bits slots: tile key, its number
        self._table = np.full((1 << bits, 2), _EMPTY, dtype=np.int64)
        self._tiles = np.full((0, TILE), _FAR, dtype=np.int32)  # per tile, each brick's number, _NEAR or _FAR
        self._n_tiles = 0
        self._rows, self._held, self._shared = _columns(0)
        self._bricks = 0
        self._n = 0

    def __len__(self) -> int:
        return self._n

    def update(self, keys: np.ndarray, counts: np.ndarray, owner: int) -> None:
        """Instance ``owner`` has now seen each of ``keys`` (n,) int64, unique, in ``counts`` (n,) detections: it
        takes its own column, else an empty one, else that of the least seen owner if it has seen the voxel more."""
        keys = np.ascontiguousarray(keys, np.int64)
        self._claim(keys)
        before = self._bricks
        rows, added, self._bricks = _rows_adding(self._table, self._bits, self._tiles, keys, self._bricks)
        if len(added):
            near = (added[:, None] + _NEIGHBOURS[None, :]).ravel()
            self._claim(near)
            _mark_near(self._table, self._bits, self._tiles, near)
        if self._bricks > len(self._held):
            grown = _columns(max(self._bricks, 2 * len(self._held)))
            grown[0][: before * BRICK] = self._rows[: before * BRICK]
            grown[1][: len(self._held)], grown[2][: len(self._held)] = self._held, self._shared
            self._rows, self._held, self._shared = grown
        self._rows[before * BRICK : self._bricks * BRICK] = _EMPTY_ROW  # the new bricks' voxels
        self._n += _update(self._rows, self._held, self._shared, rows, np.ascontiguousarray(counts, np.int32), owner)

    def owners(self, queries: np.ndarray) -> np.ndarray:
        """(n, OWNERS) int32: the instances holding each query key, -1 in the columns of none."""
        rows = _find(self._table, self._bits, self._tiles, np.ascontiguousarray(queries, np.int64))
        return self._rows[rows, :OWNERS]  # an absent key's row -1 is the last row, always empty

    def first_held(self, queries: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For (r, n) query keys, n places with r keys each in order of preference: the owners of each place's
        first key that has any, as (place, instance) pairs ((m,) int64 each, by place, then column)."""
        queries = np.ascontiguousarray(queries, np.int64)
        return _first_held(self._table, self._bits, self._tiles, self._rows, queries)

    def seen_along(self, z: np.ndarray, rays: np.ndarray, inverse_length: np.ndarray, offsets: np.ndarray,
                   pose: np.ndarray, voxel: float) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
        """``first_held`` of the keys of the points at depth ``z`` (n,) float64 (0: none, skipped) along camera
        ``rays`` (n, 2; x/z, y/z) moved by each of ``offsets`` (r,) metres along the ray (``inverse_length`` (n,):
        1 / the ray's length at z = 1), brought to the world by ``pose`` (4, 4) as ``instance.ray_voxel_keys``
        does: (place, instance) pairs, places indexing z."""
        z, rays, inverse_length, offsets, pose = (np.ascontiguousarray(a, np.float64)
                                                  for a in (z, rays, inverse_length, offsets, pose))  # fmt: skip
        skip = bool(np.abs(offsets).max(initial=0.0) <= voxel)  # each key then within a brick of the first's
        return _seen_along(self._rows, self._held, self._shared, self._table, self._bits, self._tiles, skip, z,
                           rays, inverse_length, offsets, pose, float(voxel))  # fmt: skip

    def _claim(self, keys: np.ndarray) -> None:
        """A tile, all _FAR, for each of ``keys`` (n,) whose tile is absent."""
        done = 0
        while True:
            done, self._n_tiles = _claimed(self._table, self._bits, keys, done, self._n_tiles)
            if done == len(keys):
                break
            self._bits += 1
            self._table = _rehashed(self._table, self._bits)
        if self._n_tiles > len(self._tiles):
            grown = np.full((max(self._n_tiles, 2 * len(self._tiles)), TILE), _FAR, dtype=np.int32)
            grown[: len(self._tiles)] = self._tiles
            self._tiles = grown


def _rehashed(table: np.ndarray, bits: int) -> np.ndarray:
    """A (2^bits, 2) table of (key, value) rows holding the rows ``table`` holds."""
    held = table[table[:, 0] != _EMPTY]
    out = np.full((1 << bits, 2), _EMPTY, dtype=np.int64)
    _insert(out, bits, held[:, 0], held[:, 1])
    return out


def _columns(bricks: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Room for ``bricks``: (bricks * BRICK + 1, 2 * OWNERS) int32, a row per voxel (and an empty last row) of its
    owners, then how many of each one's detections saw it (one cache line holds both for two voxels); per brick,
    (bricks,) uint64 which of its voxels are held (bit ``_local``), and (bricks, OWNERS) int32 the owners that all
    its held voxels share, ``_MIXED`` in column 0 where they differ. A brick's rows are set (``_EMPTY_ROW``) when
    it is numbered, so that growing writes only the rows in use: setting every row of the room, and copying the
    old room whole, took 35-60 ms in the build where the rows grew to 10,400 bricks (21 MB) for a living room's
    6,900."""
    rows = np.empty((bricks * BRICK + 1, 2 * OWNERS), dtype=np.int32)
    rows[-1] = _EMPTY_ROW
    return rows, np.zeros(bricks, dtype=np.uint64), np.full((bricks, OWNERS), _EMPTY, dtype=np.int32)


@leaf
def _home(key: int, bits: int) -> int:
    """The slot a key's probe starts at: the top ``bits`` of splitmix64's finaliser of it."""
    x = np.uint64(key)
    x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    x = x ^ (x >> np.uint64(31))
    return np.int64(x >> np.uint64(64 - bits))


@leaf
def _probe(table: np.ndarray, bits: int, key: int) -> int:
    """The slot of a (2^bits, 2) table of (key, value) rows (a row's key and value in one cache line) holding
    ``key``, else the empty slot where its probe ends (where it would go)."""
    mask = (1 << bits) - 1
    slot = _home(key, bits)
    while table[slot, 0] != _EMPTY and table[slot, 0] != key:
        slot = (slot + 1) & mask
    return slot


@leaf
def _local(key: int) -> int:
    """A key's row within its brick, 0..63."""
    return ((key >> 38) & 48) | ((key >> 19) & 12) | (key & 3)


@leaf
def _in_tile(key: int) -> int:
    """A key's brick's place within its tile, 0..511."""
    return ((key >> 38) & 448) | ((key >> 20) & 56) | ((key >> 2) & 7)


@leaf
def _tile(table: np.ndarray, bits: int, key: int) -> int:
    """The number of the tile holding a key's brick, -1 where it is absent."""
    return table[_probe(table, bits, key & ~_TILE_LOW), 1]  # an empty slot's value is -1


@leaf
def _number(tiles: np.ndarray, t: int, key: int) -> int:
    """The number of a key's brick, ``_NEAR`` or ``_FAR``, from its tile's number ``t`` (-1 absent: ``_FAR``)."""
    return tiles[t, _in_tile(key)] if t >= 0 else _FAR


@numba.njit(cache=True, nogil=True)
def _claimed(table: np.ndarray, bits: int, keys: np.ndarray, start: int, tiles: int) -> tuple:
    """Number the absent tiles of ``keys[start:]`` (n,) from ``tiles`` on, into ``table`` while it stays at most
    half full: (the keys done, the tiles now)."""
    last = -1
    for i in range(start, len(keys)):
        tile = keys[i] & ~_TILE_LOW
        if tile == last:
            continue
        last = tile
        slot = _probe(table, bits, tile)
        if table[slot, 0] == _EMPTY:
            if 2 * (tiles + 1) > len(table):
                return i, tiles
            table[slot, 0], table[slot, 1] = tile, tiles
            tiles += 1
    return len(keys), tiles


@numba.njit(cache=True, nogil=True)
def _find(table: np.ndarray, bits: int, tiles: np.ndarray, queries: np.ndarray) -> np.ndarray:
    """(n,) int64 row of each query key, -1 where its brick is absent."""
    out = np.full(len(queries), -1, dtype=np.int64)
    for i in range(len(queries)):
        b = _number(tiles, _tile(table, bits, queries[i]), queries[i])
        if b >= 0:
            out[i] = b * BRICK + _local(queries[i])
    return out


@leaf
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
def _first_held(table: np.ndarray, bits: int, tiles: np.ndarray, owners: np.ndarray, queries: np.ndarray) -> tuple:
    """``VoxelOwners.first_held``."""
    places = np.empty(queries.shape[1] * OWNERS, dtype=np.int64)
    held = np.empty_like(places)
    m = 0
    for i in range(queries.shape[1]):
        for r in range(queries.shape[0]):
            key = queries[r, i]
            b = _number(tiles, _tile(table, bits, key), key)
            if b < 0:
                continue
            before = m
            m = _emit(owners, b * BRICK + _local(key), i, places, held, m)
            if m > before:
                break
    return places[:m], held[:m]


@numba.njit(cache=True, nogil=True)
def _seen_along(owners: np.ndarray, held: np.ndarray, shared: np.ndarray, table: np.ndarray, bits: int,
                tiles: np.ndarray, skip: bool, z: np.ndarray, rays: np.ndarray, inverse_length: np.ndarray,
                offsets: np.ndarray, pose: np.ndarray, voxel: float) -> tuple:  # fmt: skip
    """``VoxelOwners.seen_along``; ``skip``: a cell whose first key's brick is not near a present one is passed
    over (its other keys are within a brick of the first)."""
    places = np.empty(len(z) * OWNERS, dtype=np.int64)
    found = np.empty_like(places)
    last = np.full(len(offsets), -1, dtype=np.int64)  # the tile each offset's key fell in at the last cell
    tile = np.full(len(offsets), -1, dtype=np.int64)  # and its number, -1 absent
    m = 0
    if not len(offsets):
        return places[:0], found[:0]
    first = np.empty(len(z), dtype=np.int64)  # each cell's first key, in a loop of its own: the walk 4-8 % faster
    for i in range(len(z)):
        first[i] = ray_key(rays[i, 0], rays[i, 1], z[i] + offsets[0] * inverse_length[i], pose, voxel)
    for i in range(len(z)):
        if not z[i] > 0:
            continue
        for r in range(len(offsets)):
            key = first[i] if r == 0 else ray_key(rays[i, 0], rays[i, 1], z[i] + offsets[r] * inverse_length[i],
                                                  pose, voxel)  # fmt: skip
            if key & ~_TILE_LOW != last[r]:
                last[r], tile[r] = key & ~_TILE_LOW, _tile(table, bits, key)
            b = _number(tiles, tile[r], key)
            if skip and r == 0 and b == _FAR:
                break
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
def _rows_adding(table: np.ndarray, bits: int, tiles: np.ndarray, keys: np.ndarray, bricks: int) -> tuple:
    """(n,) int64 row of each key, its brick numbered where absent (its tile is present); the bricks added ((a,)
    int64 keys); and the bricks now."""
    rows = np.empty(len(keys), dtype=np.int64)
    added = np.empty(len(keys), dtype=np.int64)
    a = 0
    last, t = -1, -1
    for i in range(len(keys)):
        key = keys[i]
        if key & ~_TILE_LOW != last:
            last, t = key & ~_TILE_LOW, _tile(table, bits, key)
        place = _in_tile(key)
        if tiles[t, place] < 0:
            tiles[t, place] = bricks
            bricks += 1
            added[a] = key & ~_LOW
            a += 1
        rows[i] = tiles[t, place] * BRICK + _local(key)
    return rows, added[:a].copy(), bricks


@numba.njit(cache=True, nogil=True)
def _mark_near(table: np.ndarray, bits: int, tiles: np.ndarray, keys: np.ndarray) -> None:
    """Each of ``keys``' bricks that is _FAR (in a present tile) is now _NEAR."""
    last, t = -1, -1
    for key in keys:
        if key & ~_TILE_LOW != last:
            last, t = key & ~_TILE_LOW, _tile(table, bits, key)
        if _number(tiles, t, key) == _FAR:
            tiles[t, _in_tile(key)] = _NEAR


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


@leaf
def _share(table: np.ndarray, row: int, held: np.ndarray, shared: np.ndarray) -> None:
    """After voxel ``row``'s owners changed: its brick's ``held`` bit, and its ``shared`` owners, the voxel's own
    where no other voxel of the brick is held, ``_MIXED`` where they now differ (a mixed brick stays so: its
    voxels' rows are read instead, as they would be where it was never shared)."""
    brick, bit = row // BRICK, np.uint64(1) << np.uint64(row % BRICK)
    if held[brick] | bit == bit:  # no other voxel of the brick is held
        for c in range(OWNERS):
            shared[brick, c] = table[row, c]
    elif shared[brick, 0] != _MIXED:
        for c in range(OWNERS):
            if table[row, c] != shared[brick, c]:
                shared[brick, 0] = _MIXED
                break
    held[brick] |= bit


@numba.njit(cache=True, nogil=True)
def _insert(table: np.ndarray, bits: int, keys: np.ndarray, values: np.ndarray) -> None:
    """Put ``keys`` (n,), unique and absent, with ``values`` (n,) into a (2^bits, 2) table of (key, value) rows
    (it has room)."""
    for i in range(len(keys)):
        slot = _probe(table, bits, keys[i])  # absent: the empty slot its probe ends at
        table[slot, 0], table[slot, 1] = keys[i], values[i]
