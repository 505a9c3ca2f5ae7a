"""Procedural bedroom: a bed with a nightstand either side, a wardrobe, pictures on the walls, small things.

A layout unlike the living room's (``layout.make_room``): several objects share one label and differ in shape (the
wardrobe and the two nightstands are all ``cabinet``, as a detector names both), the nightstands are twins, and
pictures are thin boards flat on a wall. Room frame: Y-up, metres, floor at y = 0, x in [0, W], z in [0, D].
"""

from __future__ import annotations

import numpy as np

from .layout import (
    PLAIN,
    WOOD,
    Room,
    _against_wall,
    _bed,
    _cabinet,
    _free_spot,
    _jitter_rgb,
    _place_on,
    _small,
    empty_room,
)
from .shapes import SceneObject, box, footprint, rectangles_overlap


def _wardrobe(rng, room: Room, center, yaw, size) -> SceneObject:
    """A tall cabinet: its body, a cornice 2 cm proud of it on three sides, two doors' handles."""
    w, d, h = size
    wood = room.add_material(_jitter_rgb(rng, (0.58, 0.42, 0.30)), WOOD)
    metal = room.add_material((0.2, 0.2, 0.22), PLAIN)
    obj = SceneObject("cabinet")
    c, s = np.cos(yaw), np.sin(yaw)

    def at(lx, lz):
        return np.array([center[0] + c * lx + s * lz, center[1] - s * lx + c * lz])

    cornice = 0.06
    obj.parts.append(box([center[0], (h - cornice) / 2, center[1]], [w, h - cornice, d], yaw, wood))
    q = at(0, 0.01)
    obj.parts.append(box([q[0], h - cornice / 2, q[1]], [w + 0.04, cornice, d + 0.02], yaw, wood))
    for sx in (-1, 1):
        q = at(sx * 0.05, d / 2 + 0.015)
        obj.parts.append(box([q[0], h * 0.5, q[1]], [0.02, 0.3, 0.03], yaw, metal))
    return obj


def _picture(rng, room: Room, centre_xz, y: float, yaw: float, size) -> SceneObject:
    """A framed picture flat on a wall: ``centre_xz`` on the wall's face, ``yaw`` facing into the room."""
    w, h, depth = size
    frame = room.add_material(_jitter_rgb(rng, (0.3, 0.22, 0.15), 0.15), WOOD)
    c, s = np.cos(yaw), np.sin(yaw)
    centre = np.array([centre_xz[0] + s * depth / 2, y, centre_xz[1] + c * depth / 2])
    return SceneObject("picture", [box(centre, [w, h, depth], yaw, frame)])


def _wall_spot(rng, room: Room, wall: int, width: float) -> tuple[np.ndarray, float]:
    """A point (x, z) on the face of ``wall`` (0: z = 0, 1: z = D, 2: x = 0, 3: x = W) and the yaw facing out."""
    W, _, D = room.size
    if wall == 0:
        return np.array([rng.uniform(width / 2 + 0.1, W - width / 2 - 0.1), 0.0]), 0.0
    if wall == 1:
        return np.array([rng.uniform(width / 2 + 0.1, W - width / 2 - 0.1), D]), float(np.pi)
    if wall == 2:
        return np.array([0.0, rng.uniform(width / 2 + 0.1, D - width / 2 - 0.1)]), float(np.pi / 2)
    return np.array([W, rng.uniform(width / 2 + 0.1, D - width / 2 - 0.1)]), float(-np.pi / 2)


def make_bedroom(seed: int) -> Room:
    """A furnished bedroom whose layout, sizes and colours depend only on ``seed``."""
    rng = np.random.default_rng(seed + 7919)
    W, H, D = float(rng.uniform(3.8, 5.2)), float(rng.uniform(2.5, 2.8)), float(rng.uniform(4.0, 5.4))
    room, plan = empty_room(rng, (W, H, D))
    tops: list[tuple[np.ndarray, float, float, float]] = []

    # The wardrobe first: tall, it must keep clear of the camera's walk, which leaves fewer walls to it.
    ww, wd, wh = float(rng.uniform(1.0, 1.4)), float(rng.uniform(0.55, 0.6)), float(rng.uniform(1.9, 2.1))
    spot = _against_wall(rng, plan, ww, wd, tall=True)
    wardrobe = None
    if spot:
        room.objects.append(_wardrobe(rng, room, spot[0], spot[1], (ww, wd, wh)))
        wardrobe = footprint(spot[0], (ww, wd), spot[1])

    bw, bd = float(rng.uniform(1.3, 1.6)), float(rng.uniform(1.9, 2.1))
    stand = (float(rng.uniform(0.42, 0.5)), 0.4, float(rng.uniform(0.5, 0.6)))  # both nightstands alike
    bed_wall = None
    spot = _against_wall(rng, plan, bw + 2 * (stand[0] + 0.08), bd)  # room for a nightstand either side
    if spot:
        (cx, cz), yaw = spot
        room.objects.append(_bed(rng, room, np.array([cx, cz]), yaw, (bw, bd)))
        c, s = np.cos(yaw), np.sin(yaw)
        for sx in (-1, 1):
            lx, lz = sx * (bw / 2 + 0.04 + stand[0] / 2), -bd / 2 + stand[1] / 2 + 0.02
            p = np.array([cx + c * lx + s * lz, cz - s * lx + c * lz])
            room.objects.append(_cabinet(rng, room, p, yaw, stand))
            tops.append((np.array([p[0], stand[2], p[1]]), stand[0], stand[1], yaw))
        bed_wall = {0.0: 0, float(np.pi): 1, float(np.pi / 2): 2, float(-np.pi / 2): 3}[yaw]
        head = np.array([cx - s * bd / 2, cz - c * bd / 2])  # the bed's head, on the wall's face
        size = (float(rng.uniform(0.6, 0.9)), float(rng.uniform(0.4, 0.6)), float(rng.uniform(0.02, 0.03)))
        wall_face = head - 0.02 * np.array([s, c])  # _against_wall leaves 2 cm between furniture and wall
        room.objects.append(_picture(rng, room, wall_face, float(rng.uniform(1.35, 1.6)), yaw, size))

    # A second picture on another wall, not where the wardrobe stands against it (low furniture may be under it).
    others = [k for k in range(4) if k != bed_wall]
    for _ in range(50):
        size = (float(rng.uniform(0.4, 0.8)), float(rng.uniform(0.3, 0.6)), float(rng.uniform(0.02, 0.03)))
        point, yaw = _wall_spot(rng, room, int(rng.choice(others)), size[0])
        quad = footprint(point + 0.15 * np.array([np.sin(yaw), np.cos(yaw)]), (size[0], 0.3), yaw)
        if wardrobe is None or not rectangles_overlap(quad, wardrobe, 0.05):
            room.objects.append(_picture(rng, room, point, float(rng.uniform(1.3, 1.7)), yaw, size))
            break

    kinds = list(rng.permutation(["vase", "books", "books"]))
    for top, kind in zip(tops, kinds, strict=False):  # a nightstand may have no room for one
        placed = _place_on(rng, top, kind, [])
        if placed:
            room.objects.append(_small(rng, room, kind, *placed))
    for kind in list(rng.permutation(["bin", "backpack", "lamp"]))[: int(rng.integers(1, 3))]:
        spot = _free_spot(rng, plan, 0.45, 0.45, tall=kind == "lamp")
        if spot:
            room.objects.append(_small(rng, room, kind, np.array([spot[0][0], 0.0, spot[0][1]])))
    return room
