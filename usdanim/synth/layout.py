"""Procedural furnished room: walls, floor, ceiling and a seeded layout of furniture and small objects.

Everything is in the room frame: Y-up, metres, floor at y = 0, the room spanning x in [0, W], z in [0, D].
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .shapes import SceneObject, box, cylinder, footprint, rectangles_overlap

# Texture kinds understood by the renderer.
PLAIN, WOOD, FABRIC, PAINT, PLANKS = range(5)


@dataclass(frozen=True)
class Material:
    """Albedo (linear RGB in 0..1) and a procedural texture kind."""

    rgb: tuple[float, float, float]
    texture: int


@dataclass
class Room:
    """The whole synthetic room.

    size: (W, H, D) metres. structure: floor / walls / ceiling as ``SceneObject``s labelled ``floor``, ``wall``,
    ``ceiling`` (never objects). objects: furniture and small objects. materials: table indexed by ``Part.material``.
    """

    size: tuple[float, float, float]
    structure: list[SceneObject] = field(default_factory=list)
    objects: list[SceneObject] = field(default_factory=list)
    materials: list[Material] = field(default_factory=list)

    def add_material(self, rgb: tuple[float, float, float], texture: int) -> int:
        self.materials.append(Material(tuple(float(c) for c in rgb), texture))  # type: ignore[arg-type]
        return len(self.materials) - 1


def _jitter_rgb(rng: np.random.Generator, base: tuple[float, float, float], amount: float = 0.08):
    return tuple(float(np.clip(c + rng.uniform(-amount, amount), 0.03, 0.95)) for c in base)


def _table(rng, room: Room, center, yaw, size) -> SceneObject:
    w, d, h = size
    wood = room.add_material(_jitter_rgb(rng, (0.45, 0.28, 0.15)), WOOD)
    obj = SceneObject("table", walkable=True)
    top = 0.04
    obj.parts.append(box([center[0], h - top / 2, center[1]], [w, top, d], yaw, wood))
    leg = 0.05
    for sx in (-1, 1):
        for sz in (-1, 1):
            local = np.array([sx * (w / 2 - 0.06), sz * (d / 2 - 0.06)])
            c, s = np.cos(yaw), np.sin(yaw)
            off = np.array([c * local[0] + s * local[1], -s * local[0] + c * local[1]])
            obj.parts.append(
                box([center[0] + off[0], (h - top) / 2, center[1] + off[1]], [leg, h - top, leg], yaw, wood)
            )
    return obj


def _chair(rng, room: Room, center, yaw, material: int) -> SceneObject:
    obj = SceneObject("chair", walkable=True)
    seat_h, seat = 0.45, 0.44
    c, s = np.cos(yaw), np.sin(yaw)

    def at(lx, lz):
        return np.array([center[0] + c * lx + s * lz, center[1] - s * lx + c * lz])

    p = at(0, 0)
    obj.parts.append(box([p[0], seat_h - 0.025, p[1]], [seat, 0.05, seat], yaw, material))
    back = at(0, -seat / 2 + 0.025)
    obj.parts.append(box([back[0], seat_h + 0.25, back[1]], [seat, 0.45, 0.04], yaw, material))
    for sx in (-1, 1):
        for sz in (-1, 1):
            q = at(sx * (seat / 2 - 0.03), sz * (seat / 2 - 0.03))
            obj.parts.append(box([q[0], (seat_h - 0.05) / 2, q[1]], [0.04, seat_h - 0.05, 0.04], yaw, material))
    return obj


def _sofa(rng, room: Room, center, yaw, size) -> SceneObject:
    w, d = size
    fabric = room.add_material(_jitter_rgb(rng, (0.25, 0.32, 0.45), 0.12), FABRIC)
    obj = SceneObject("sofa", walkable=True)
    c, s = np.cos(yaw), np.sin(yaw)

    def at(lx, lz):
        return np.array([center[0] + c * lx + s * lz, center[1] - s * lx + c * lz])

    arm = 0.18
    p = at(0, 0.05)
    obj.parts.append(box([p[0], 0.21, p[1]], [w - 2 * arm, 0.42, d - 0.1], yaw, fabric))
    b = at(0, -d / 2 + 0.1)
    obj.parts.append(box([b[0], 0.42, b[1]], [w, 0.84, 0.2], yaw, fabric))
    for sx in (-1, 1):
        a = at(sx * (w / 2 - arm / 2), 0.05)
        obj.parts.append(box([a[0], 0.31, a[1]], [arm, 0.62, d - 0.1], yaw, fabric))
    return obj


def _bed(rng, room: Room, center, yaw, size) -> SceneObject:
    w, d = size  # w across, d along the bed
    frame = room.add_material(_jitter_rgb(rng, (0.55, 0.40, 0.28)), WOOD)
    sheet = room.add_material(_jitter_rgb(rng, (0.85, 0.84, 0.80), 0.05), FABRIC)
    obj = SceneObject("bed", walkable=True)
    c, s = np.cos(yaw), np.sin(yaw)

    def at(lx, lz):
        return np.array([center[0] + c * lx + s * lz, center[1] - s * lx + c * lz])

    p = at(0, 0.04)
    obj.parts.append(box([p[0], 0.15, p[1]], [w, 0.3, d - 0.08], yaw, frame))
    m = at(0, 0.05)
    obj.parts.append(box([m[0], 0.42, m[1]], [w - 0.06, 0.24, d - 0.14], yaw, sheet))
    h = at(0, -d / 2 + 0.04)
    obj.parts.append(box([h[0], 0.5, h[1]], [w, 1.0, 0.08], yaw, frame))
    return obj


def _shelf(rng, room: Room, center, yaw, size) -> SceneObject:
    w, d, h = size
    wood = room.add_material(_jitter_rgb(rng, (0.62, 0.50, 0.36)), WOOD)
    obj = SceneObject("shelf")
    c, s = np.cos(yaw), np.sin(yaw)

    def at(lx, lz):
        return np.array([center[0] + c * lx + s * lz, center[1] - s * lx + c * lz])

    t = 0.025
    for sx in (-1, 1):
        q = at(sx * (w / 2 - t / 2), 0)
        obj.parts.append(box([q[0], h / 2, q[1]], [t, h, d], yaw, wood))
    q = at(0, -d / 2 + t / 2)
    obj.parts.append(box([q[0], h / 2, q[1]], [w - 2 * t, h, t], yaw, wood))
    levels = 4
    for k in range(levels + 1):
        y = 0.05 + k * (h - 0.05 - t) / levels + t / 2
        q = at(0, t / 2)
        obj.parts.append(box([q[0], y, q[1]], [w - 2 * t, t, d - t], yaw, wood))
    return obj


def _cabinet(rng, room: Room, center, yaw, size) -> SceneObject:
    w, d, h = size
    paint = room.add_material(_jitter_rgb(rng, (0.80, 0.78, 0.72), 0.1), PLAIN)
    metal = room.add_material((0.2, 0.2, 0.22), PLAIN)
    obj = SceneObject("cabinet", walkable=True)
    c, s = np.cos(yaw), np.sin(yaw)

    def at(lx, lz):
        return np.array([center[0] + c * lx + s * lz, center[1] - s * lx + c * lz])

    obj.parts.append(box([center[0], h / 2, center[1]], [w, h, d], yaw, paint))
    for sx in (-1, 1):
        q = at(sx * 0.08, d / 2 + 0.01)
        obj.parts.append(box([q[0], h * 0.75, q[1]], [0.02, 0.12, 0.03], yaw, metal))
    return obj


def _platform(rng, room: Room, center, yaw, size) -> SceneObject:
    w, d, h = size
    mat = room.add_material(_jitter_rgb(rng, (0.60, 0.45, 0.30)), PLANKS)
    obj = SceneObject("box", walkable=True)
    obj.parts.append(box([center[0], h / 2, center[1]], [w, h, d], yaw, mat))
    return obj


# (x, z) size of each small object's footprint at yaw 0 (books: the largest of a turned stack)
SMALL_FOOTPRINT = {"vase": (0.2, 0.2), "books": (0.3, 0.24), "monitor": (0.56, 0.17)}


def _place_on(rng, top: tuple[np.ndarray, float, float, float], kind: str,
              taken: list[np.ndarray]) -> tuple[np.ndarray, float] | None:  # fmt: skip
    """A base point (x, y, z) and yaw for a small object of ``kind`` standing wholly on ``top`` (centre (x, y, z),
    width, depth, yaw), 2 cm in from its edges and clear of the footprints already ``taken`` (which it joins);
    None when 50 tries find no room."""
    centre, w, d, top_yaw = top
    c, s = np.cos(top_yaw), np.sin(top_yaw)
    to_local = np.array([[c, -s], [s, c]])  # inverse of footprint's rotation
    for _ in range(50):
        lx, lz = rng.uniform(-w / 2, w / 2), rng.uniform(-d / 2, d / 2)
        base = centre + np.array([c * lx + s * lz, 0.0, -s * lx + c * lz])
        yaw = float(rng.uniform(0, np.pi))
        quad = footprint(base[[0, 2]], SMALL_FOOTPRINT[kind], yaw)
        local = (quad - centre[[0, 2]]) @ to_local.T
        inside = np.all(np.abs(local) <= np.array([w / 2 - 0.02, d / 2 - 0.02]))
        if inside and not any(rectangles_overlap(quad, other, 0.02) for other in taken):
            taken.append(quad)
            return base, yaw
    return None


def _small(rng, room: Room, kind: str, base: np.ndarray, yaw: float | None = None) -> SceneObject:
    """A small object standing on the surface point ``base`` (x, y, z), turned by ``yaw`` (random if None)."""
    x, y, z = base
    yaw = float(rng.uniform(0, np.pi)) if yaw is None else yaw
    if kind == "vase":
        mat = room.add_material(_jitter_rgb(rng, (0.7, 0.3, 0.2), 0.2), PLAIN)
        r = float(rng.uniform(0.07, 0.1))
        return SceneObject("vase", [cylinder([x, y, z], r, float(rng.uniform(0.22, 0.32)), mat, 16, r * 0.6)])
    if kind == "books":
        parts = []
        yy = y
        for _ in range(int(rng.integers(3, 6))):
            mat = room.add_material(tuple(rng.uniform(0.1, 0.8, 3)), PLAIN)
            t = float(rng.uniform(0.03, 0.05))
            parts.append(box([x, yy + t / 2, z], [0.24, t, 0.17], yaw + float(rng.uniform(-0.2, 0.2)), mat))
            yy += t
        return SceneObject("book", parts)
    if kind == "monitor":
        dark = room.add_material((0.05, 0.05, 0.06), PLAIN)
        return SceneObject(
            "monitor",
            [box([x, y + 0.01, z], [0.2, 0.02, 0.16], yaw, dark),
             box([x, y + 0.08, z], [0.04, 0.14, 0.04], yaw, dark),
             box([x, y + 0.30, z], [0.55, 0.32, 0.04], yaw, dark)],
        )  # fmt: skip
    if kind == "bin":
        mat = room.add_material(_jitter_rgb(rng, (0.3, 0.5, 0.3), 0.2), PLAIN)
        return SceneObject("trash can", [cylinder([x, y, z], 0.14, 0.36, mat, 16, 0.16)])
    if kind == "lamp":
        metal = room.add_material((0.25, 0.25, 0.25), PLAIN)
        shade = room.add_material(_jitter_rgb(rng, (0.9, 0.85, 0.7), 0.05), FABRIC)
        return SceneObject(
            "lamp",
            [cylinder([x, y, z], 0.14, 0.03, metal, 12),
             cylinder([x, y + 0.03, z], 0.015, 1.25, metal, 8),
             cylinder([x, y + 1.25, z], 0.22, 0.28, shade, 16, 0.13)],
        )  # fmt: skip
    if kind == "backpack":
        mat = room.add_material(_jitter_rgb(rng, (0.6, 0.15, 0.12), 0.15), FABRIC)
        return SceneObject("backpack", [box([x, y + 0.22, z], [0.32, 0.44, 0.2], yaw, mat)])
    raise ValueError(f"unknown small object kind {kind!r}")


def _structure(rng, room: Room) -> None:
    W, H, D = room.size
    t = 0.1
    floor = room.add_material(_jitter_rgb(rng, (0.55, 0.40, 0.26)), PLANKS)
    wall = room.add_material(_jitter_rgb(rng, (0.85, 0.83, 0.78), 0.06), PAINT)
    ceiling = room.add_material((0.92, 0.92, 0.9), PAINT)
    room.structure.append(SceneObject("floor", [box([W / 2, -t / 2, D / 2], [W + 2 * t, t, D + 2 * t], 0, floor)]))
    room.structure.append(
        SceneObject("ceiling", [box([W / 2, H + t / 2, D / 2], [W + 2 * t, t, D + 2 * t], 0, ceiling)])
    )
    room.structure.append(SceneObject("wall", [box([W / 2, H / 2, -t / 2], [W, H, t], 0, wall)]))
    room.structure.append(SceneObject("wall", [box([W / 2, H / 2, D + t / 2], [W, H, t], 0, wall)]))
    room.structure.append(SceneObject("wall", [box([-t / 2, H / 2, D / 2], [t, H, D + 2 * t], 0, wall)]))
    room.structure.append(SceneObject("wall", [box([W + t / 2, H / 2, D / 2], [t, H, D + 2 * t], 0, wall)]))


class _Floorplan:
    """Footprints placed so far, to reject overlapping placements."""

    def __init__(self, size: tuple[float, float, float], keep_clear: np.ndarray) -> None:
        self.W, _, self.D = size
        self.keep_clear = keep_clear
        self.quads: list[np.ndarray] = []

    def fits(self, quad: np.ndarray, margin: float = 0.12, tall: bool = False) -> bool:
        """Whether ``quad`` lies in the room, clear of placed footprints (and of the camera walk if ``tall``)."""
        if quad[:, 0].min() < 0.02 or quad[:, 1].min() < 0.02:
            return False
        if quad[:, 0].max() > self.W - 0.02 or quad[:, 1].max() > self.D - 0.02:
            return False
        if tall and rectangles_overlap(quad, self.keep_clear, margin):
            return False
        return not any(rectangles_overlap(quad, q, margin) for q in self.quads)

    def add(self, quad: np.ndarray) -> None:
        self.quads.append(quad)


def _against_wall(rng, plan: _Floorplan, w: float, d: float, tries: int = 200, tall: bool = False):
    """Centre (x, z) and yaw of a w × d footprint with its back against a random wall, facing into the room."""
    for _ in range(tries):
        side = int(rng.integers(4))
        gap = 0.02
        if side == 0:  # back to z = 0 wall, facing +z
            cx, cz, yaw = rng.uniform(w / 2, plan.W - w / 2), d / 2 + gap, 0.0
        elif side == 1:  # back to z = D
            cx, cz, yaw = rng.uniform(w / 2, plan.W - w / 2), plan.D - d / 2 - gap, np.pi
        elif side == 2:  # back to x = 0, facing +x
            cx, cz, yaw = d / 2 + gap, rng.uniform(w / 2, plan.D - w / 2), np.pi / 2
        else:  # back to x = W, facing -x
            cx, cz, yaw = plan.W - d / 2 - gap, rng.uniform(w / 2, plan.D - w / 2), -np.pi / 2
        quad = footprint(np.array([cx, cz]), (w, d), yaw)
        if plan.fits(quad, tall=tall):
            plan.add(quad)
            return np.array([cx, cz]), float(yaw)
    return None


def _free_spot(rng, plan: _Floorplan, w: float, d: float, tries: int = 300, tall: bool = False):
    for _ in range(tries):
        yaw = float(rng.uniform(-np.pi, np.pi))
        c = np.array([rng.uniform(0.3, plan.W - 0.3), rng.uniform(0.3, plan.D - 0.3)])
        quad = footprint(c, (w, d), yaw)
        if plan.fits(quad, margin=0.25, tall=tall):
            plan.add(quad)
            return c, yaw
    return None


def camera_region(size: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    """Centre (x, z) and semi-axes (a, b) of the ellipse the camera walks along."""
    W, _, D = size
    return np.array([W / 2, D / 2]), np.array([0.22 * W, 0.22 * D])


def empty_room(rng: np.random.Generator, size: tuple[float, float, float]) -> tuple[Room, _Floorplan]:
    """A room of ``size`` (W, H, D) with its floor, walls and ceiling, and the floor plan furniture is placed on,
    which keeps the camera's walk clear of anything that reaches up to the camera (shelves, lamps, a wardrobe)."""
    room = Room(size)
    _structure(rng, room)
    centre, axes = camera_region(room.size)
    keep = footprint(centre, (2 * axes[0] + 0.2, 2 * axes[1] + 0.2), 0.0)
    return room, _Floorplan(room.size, keep)


def make_room(seed: int) -> Room:
    """A furnished room whose layout, sizes and colours depend only on ``seed``."""
    rng = np.random.default_rng(seed)
    W, H, D = float(rng.uniform(4.2, 6.0)), float(rng.uniform(2.5, 2.85)), float(rng.uniform(4.2, 6.2))
    room, plan = empty_room(rng, (W, H, D))

    # Wall furniture first (large), then free-standing pieces.
    if rng.random() < 0.5:
        w, d = float(rng.uniform(1.7, 2.2)), float(rng.uniform(0.8, 0.95))
        spot = _against_wall(rng, plan, w, d)
        if spot:
            room.objects.append(_sofa(rng, room, spot[0], spot[1], (w, d)))
    else:
        w, d = float(rng.uniform(1.3, 1.6)), float(rng.uniform(1.9, 2.1))
        spot = _against_wall(rng, plan, w, d)
        if spot:
            room.objects.append(_bed(rng, room, spot[0], spot[1], (w, d)))
    tops: list[tuple[np.ndarray, float, float, float]] = []  # for small objects: centre (x, y, z), w, d, yaw
    if rng.random() < 0.5:
        size = (float(rng.uniform(0.8, 1.2)), 0.35, float(rng.uniform(1.6, 1.9)))
        spot = _against_wall(rng, plan, size[0], size[1], tall=True)
        if spot:
            room.objects.append(_shelf(rng, room, spot[0], spot[1], size))
    else:
        size = (float(rng.uniform(0.8, 1.2)), 0.45, float(rng.uniform(0.8, 0.95)))
        spot = _against_wall(rng, plan, size[0], size[1])
        if spot:
            room.objects.append(_cabinet(rng, room, spot[0], spot[1], size))
            tops.append((np.array([spot[0][0], size[2], spot[0][1]]), size[0], size[1], spot[1]))

    # Table with chairs: placed beside the camera walk, chairs pulled out around it.
    chair_mat = room.add_material(_jitter_rgb(rng, (0.35, 0.22, 0.12)), WOOD)
    tw, td, th = float(rng.uniform(1.1, 1.6)), float(rng.uniform(0.7, 0.9)), float(rng.uniform(0.72, 0.78))
    n_chairs = int(rng.integers(2, 5))
    for _ in range(300):
        yaw = float(rng.choice([0.0, np.pi / 2]) + rng.uniform(-0.15, 0.15))
        c = np.array([rng.uniform(0.5, W - 0.5), rng.uniform(0.5, D - 0.5)])
        quad = footprint(c, (tw + 1.1, td + 1.1), yaw)  # room for chairs
        if plan.fits(quad, margin=0.05):
            plan.add(quad)
            room.objects.append(_table(rng, room, c, yaw, (tw, td, th)))
            tops.append((np.array([c[0], th, c[1]]), tw, td, yaw))
            cs, sn = np.cos(yaw), np.sin(yaw)
            slots = [(0, td / 2 + 0.32, np.pi), (0, -td / 2 - 0.32, 0.0),
                     (tw / 2 + 0.32, 0, -np.pi / 2), (-tw / 2 - 0.32, 0, np.pi / 2)]  # fmt: skip
            for lx, lz, face in slots[:n_chairs]:
                p = np.array([c[0] + cs * lx + sn * lz, c[1] - sn * lx + cs * lz])
                room.objects.append(_chair(rng, room, p, yaw + face + float(rng.uniform(-0.25, 0.25)), chair_mat))
            break

    # The climbable platform, somewhere free.
    pw, pd, ph = float(rng.uniform(0.6, 1.0)), float(rng.uniform(0.6, 1.0)), float(rng.uniform(0.3, 0.5))
    spot = _free_spot(rng, plan, pw, pd)
    if spot:
        room.objects.append(_platform(rng, room, spot[0], spot[1], (pw, pd, ph)))

    # Small objects: on the table / cabinet and on the floor.
    kinds_on_top = list(rng.permutation(["vase", "books", "monitor"]))
    for top in tops:
        taken: list[np.ndarray] = []
        for kind in kinds_on_top[: int(rng.integers(1, 3))]:
            placed = _place_on(rng, top, kind, taken)
            if placed:
                room.objects.append(_small(rng, room, kind, *placed))
        kinds_on_top = kinds_on_top[1:] + kinds_on_top[:1]
    for kind in list(rng.permutation(["bin", "lamp", "backpack"]))[: int(rng.integers(1, 3))]:
        spot = _free_spot(rng, plan, 0.45, 0.45, tall=kind == "lamp")
        if spot:
            room.objects.append(_small(rng, room, kind, np.array([spot[0][0], 0.0, spot[0][1]])))
    return room
