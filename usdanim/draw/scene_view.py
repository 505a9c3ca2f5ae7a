"""What the page renders of the stage: the scan mesh (thinned for the browser, colours in sRGB), the collision
proxies, the objects' labels, and the view the 3D canvas opens on.

Meshes go to the page as one binary blob each (little-endian): ``b"UAM1"``, uint32 vertex count V, uint32 face
count F, float32 positions (V, 3), uint8 RGBA colours (V, 4), uint32 indices (F, 3). Stage frame, metres.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import fast_simplification
import numpy as np

from ..commands.demo_strokes import corner_camera
from ..geometry import TriMesh
from ..sketch.strokes import Camera

DISPLAY_FACES = 150_000  # the still view: a GPU browser draws this many faces at once
MOVING_FACES = 30_000  # while the view orbits: software WebGL (no GPU) draws this many within ~60 ms


@dataclass(frozen=True)
class DisplayMesh:
    """positions (V, 3) float32, stage frame; colours (V, 4) uint8 sRGB + alpha; faces (F, 3) uint32."""

    positions: np.ndarray
    colours: np.ndarray
    faces: np.ndarray

    def to_bytes(self) -> bytes:
        head = b"UAM1" + struct.pack("<II", len(self.positions), len(self.faces))
        return b"".join([
            head,
            np.ascontiguousarray(self.positions, dtype="<f4").tobytes(),
            np.ascontiguousarray(self.colours, dtype=np.uint8).tobytes(),
            np.ascontiguousarray(self.faces, dtype="<u4").tobytes(),
        ])  # fmt: skip


def linear_to_srgb(c: np.ndarray) -> np.ndarray:
    """Linear colours (..., 3) in 0..1 → sRGB uint8 (displayColor is linear; the screen wants sRGB)."""
    c = np.clip(np.asarray(c, dtype=np.float64), 0.0, 1.0)
    s = np.where(c <= 0.0031308, 12.92 * c, 1.055 * c ** (1 / 2.4) - 0.055)
    return np.round(s * 255).astype(np.uint8)


def display_scan(mesh: TriMesh, max_faces: int = DISPLAY_FACES) -> DisplayMesh:
    """The scan mesh for the page: quadric-decimated to ``max_faces`` (fast-simplification), each kept vertex
    coloured by the mean of the vertices collapsed into it."""
    points = mesh.vertices.astype(np.float32)
    faces = mesh.faces.astype(np.int32)
    colours = mesh.colors if mesh.colors is not None else np.full((len(points), 3), 0.6, dtype=np.float32)
    if len(faces) > max_faces:
        _, _, collapses = fast_simplification.simplify(points, faces, 1 - max_faces / len(faces), return_collapses=True)
        points, faces, mapping = fast_simplification.replay_simplification(points, faces, collapses)
        counts = np.bincount(mapping, minlength=len(points)).astype(np.float64)[:, None]
        summed = np.stack([np.bincount(mapping, colours[:, c], minlength=len(points)) for c in range(3)], 1)
        colours = summed / np.maximum(counts, 1)
    rgba = np.concatenate([linear_to_srgb(colours), np.full((len(points), 1), 255, np.uint8)], 1)
    return DisplayMesh(points.astype(np.float32), rgba, faces.astype(np.uint32))


def display_proxies(meshes: list[tuple[str, TriMesh]]) -> DisplayMesh:
    """Every collision proxy in one mesh: objects' in tan, the room's (floor, walls) in grey, half transparent."""
    positions, colours, faces = [], [], []
    offset = 0
    for root, m in meshes:
        room = root.endswith("/Room")
        positions.append(m.vertices.astype(np.float32))
        colours.append(np.tile([170, 170, 170, 90] if room else [214, 160, 90, 200], (len(m.vertices), 1)))
        faces.append(m.faces + offset)
        offset += len(m.vertices)
    if not positions:
        return DisplayMesh(np.zeros((0, 3), np.float32), np.zeros((0, 4), np.uint8), np.zeros((0, 3), np.uint32))
    return DisplayMesh(np.vstack(positions), np.vstack(colours).astype(np.uint8), np.vstack(faces).astype(np.uint32))


def object_labels(proxies: dict[str, TriMesh], labels: dict[str, str]) -> list[dict]:
    """Each object's name, label and the point above its proxy's top centre where the page writes its label."""
    out = []
    for name in sorted(proxies):
        v = proxies[name].vertices
        top = [float((v[:, 0].min() + v[:, 0].max()) / 2), float(v[:, 1].max() + 0.08),
               float((v[:, 2].min() + v[:, 2].max()) / 2)]  # fmt: skip
        out.append({"name": name, "label": labels.get(name, name), "anchor": [round(x, 4) for x in top]})
    return out


def opening_view(floor: TriMesh | None, scan: TriMesh, size: tuple[int, int] = (1280, 720)) -> Camera:
    """The 3D view the page opens on: the demo's camera, 2.4 m up in a corner of the floor looking at its centre
    (the scan's bounds when the stage has no floor proxy), at ``size`` pixels."""
    pts = floor.vertices if floor is not None and len(floor.vertices) else scan.vertices
    cam = corner_camera(pts[:, [0, 2]].min(0), pts[:, [0, 2]].max(0))
    sx, sy = size[0] / cam.image_size[0], size[1] / cam.image_size[1]
    K = cam.K.copy()
    K[0] *= sx
    K[1] *= sy
    return Camera(K, cam.camera_to_world, size)


def camera_json(camera: Camera) -> dict:
    """A camera as the strokes file writes it (with its image size)."""
    return {"intrinsics": camera.K.tolist(), "camera_to_world": camera.camera_to_world.tolist(),
            "image_size": [int(camera.image_size[0]), int(camera.image_size[1])]}  # fmt: skip
