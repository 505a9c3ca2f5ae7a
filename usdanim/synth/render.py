"""Ray-cast renderer of the synthetic room: shaded colour images, true depth and per-pixel ownership.

Cameras use OpenCV axes (x right, y down, z forward); poses are camera-to-room 4×4; K is 3×3 in pixels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..open3d_lib import open3d
from ..reconstruction.raycast import raycasting_scene
from .layout import FABRIC, PAINT, PLANKS, WOOD, Material
from .mesh import RoomMesh


@dataclass
class Hits:
    """Ray-cast result of one view, images of shape (h, w).

    depth: float32 metres along the optical axis (inf where no hit). face: int64 face index (-1: none).
    points: (h, w, 3) float32 room frame. normals: (h, w, 3) float32 unit, facing the camera.
    cos_incidence: float32 |cos| between ray and surface normal.
    """

    depth: np.ndarray
    face: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    cos_incidence: np.ndarray


def _hash01(ix: np.ndarray, iy: np.ndarray, iz: np.ndarray, salt: int = 0) -> np.ndarray:
    """Deterministic pseudo-random values in [0, 1) from integer lattice coordinates."""
    h = (ix.astype(np.int64) * 73856093) ^ (iy.astype(np.int64) * 19349663) ^ (iz.astype(np.int64) * 83492791)
    h = (h ^ (h >> 13)) * 1274126177 + salt * 2654435761
    h = h ^ (h >> 16)
    return (h & 0xFFFF).astype(np.float32) / 65536.0


def _sine_noise(p: np.ndarray, scale: float, salt: int = 0) -> np.ndarray:
    """Cheap smooth pseudo-noise in [0, 1] at points p (..., 3): a sum of three skewed sines."""
    phase = np.float32(salt * 1.618)
    a = np.sin(scale * (p[..., 0] * 1.00 + p[..., 1] * 0.37 + p[..., 2] * 0.61) + phase)
    b = np.sin(scale * (p[..., 0] * -0.53 + p[..., 1] * 1.13 + p[..., 2] * 0.29) * 1.7 + 2 * phase)
    c = np.sin(scale * (p[..., 0] * 0.21 + p[..., 1] * -0.47 + p[..., 2] * 1.07) * 2.9 + 3 * phase)
    return (0.5 + (a + 0.6 * b + 0.35 * c) / 3.9).astype(np.float32)


def _cell_noise(p: np.ndarray, scale: float, salt: int = 0) -> np.ndarray:
    """Per-cell random values in [0, 1) on a lattice of pitch 1/scale (fabric and paint speckle)."""
    i = np.floor(p * scale).astype(np.int64)
    return _hash01(i[..., 0], i[..., 1], i[..., 2], salt)


def upsample2x(image: np.ndarray) -> np.ndarray:
    """Bilinear 2× upsampling of (h, w, c) float32 with pixel centres at integers: (2h, 2w, c)."""

    def along(a: np.ndarray, axis: int) -> np.ndarray:
        prev = np.concatenate([np.take(a, [0], axis), np.take(a, range(a.shape[axis] - 1), axis)], axis)
        nxt = np.concatenate([np.take(a, range(1, a.shape[axis]), axis), np.take(a, [-1], axis)], axis)
        even, odd = 0.75 * a + 0.25 * prev, 0.75 * a + 0.25 * nxt
        out = np.stack([even, odd], axis=axis + 1)
        shape = list(a.shape)
        shape[axis] *= 2
        return out.reshape(shape)

    return along(along(image.astype(np.float32), 0), 1)


class RoomRenderer:
    """Casts rays into one ``RoomMesh``; reuses one Open3D ``RaycastingScene`` for every view."""

    def __init__(self, mesh: RoomMesh, materials: list[Material], size: tuple[float, float, float]) -> None:
        o3d = open3d()
        self.mesh = mesh
        self.size = size
        self._o3d = o3d
        self.scene = raycasting_scene([mesh])
        self.albedo = np.array([m.rgb for m in materials], dtype=np.float32)
        self.texture = np.array([m.texture for m in materials], dtype=np.int32)
        W, H, D = size
        self.lights = np.array([[W * 0.5, H - 0.25, D * 0.5], [W * 0.2, H - 0.3, D * 0.8]], dtype=np.float32)

    def cast(self, K: np.ndarray, cam_to_room: np.ndarray, width: int, height: int) -> Hits:
        """Cast one ray per pixel centre of a pinhole camera."""
        o3d = self._o3d
        extrinsic = np.linalg.inv(cam_to_room)
        # Open3D puts pixel centres at u + 0.5; OpenCV (our convention) at integer u: shift the principal point.
        K = np.array(K, dtype=np.float64)
        K[0, 2] += 0.5
        K[1, 2] += 0.5
        rays = o3d.t.geometry.RaycastingScene.create_rays_pinhole(
            o3d.core.Tensor(K), o3d.core.Tensor(extrinsic), width, height
        )
        result = self.scene.cast_rays(rays)
        r = rays.numpy()
        t = result["t_hit"].numpy()  # rays' directions are K^-1 [u, v, 1] in room axes: t is z-depth
        face = result["primitive_ids"].numpy().astype(np.int64)
        miss = ~np.isfinite(t)
        face[miss] = -1
        points = r[..., :3] + r[..., 3:] * np.where(miss, 0.0, t)[..., None]
        normals = result["primitive_normals"].numpy()
        d = r[..., 3:] / np.linalg.norm(r[..., 3:], axis=-1, keepdims=True)
        cos = np.sum(normals * d, axis=-1)
        normals = np.where((cos > 0)[..., None], -normals, normals)
        return Hits(
            t.astype(np.float32),
            face,
            points.astype(np.float32),
            normals.astype(np.float32),
            np.abs(cos).astype(np.float32),
        )

    def shade(self, hits: Hits, rng: np.random.Generator, upsample: bool = False) -> np.ndarray:
        """(h, w, 3) uint8 sRGB image: textured albedo, two soft point lights, ambient, vignette, sensor noise.

        With ``upsample`` the image is returned at twice the resolution (bilinear), (2h, 2w, 3).
        """
        face = hits.face
        hit = face >= 0
        mat = np.zeros(face.shape, dtype=np.int32)
        mat[hit] = self.mesh.face_material[face[hit]]
        albedo = self.albedo[mat]
        kind = self.texture[mat]
        p = hits.points
        n = hits.normals
        # Procedural textures modulate the albedo.
        grain = _sine_noise(p * np.array([1.0, 8.0, 1.0], dtype=np.float32), 7.0, 1)
        fine = _cell_noise(p, 120.0, 2)
        mod = np.ones(face.shape, dtype=np.float32)
        plank_axis = np.where(np.abs(n[..., 1]) > 0.7, p[..., 0], p[..., 1])
        plank = np.floor(plank_axis / 0.14).astype(np.int64)
        plank_tint = 0.82 + 0.3 * _hash01(plank, plank * 3 + 1, plank * 7 + 2, 3)
        seam = (np.abs((plank_axis / 0.14) - np.round(plank_axis / 0.14)) < 0.03).astype(np.float32)
        mod = np.where(kind == PLANKS, plank_tint * (0.85 + 0.25 * grain) * (1 - 0.35 * seam), mod)
        mod = np.where(kind == WOOD, 0.8 + 0.35 * grain, mod)
        mod = np.where(kind == FABRIC, 0.85 + 0.25 * fine, mod)
        mod = np.where(kind == PAINT, 0.93 + 0.1 * _sine_noise(p, 3.0, 4) + 0.04 * fine, mod)
        albedo = albedo * mod[..., None]
        # Lighting: ambient plus two point lights with inverse-square-ish falloff (no shadows).
        light = np.full(face.shape, 0.28, dtype=np.float32)
        for li, lp in enumerate(self.lights):
            to = lp - p
            dist = np.linalg.norm(to, axis=-1)
            lam = np.clip(np.sum(n * to, axis=-1) / np.maximum(dist, 1e-6), 0.0, 1.0)
            light += (0.9 if li == 0 else 0.45) * lam / (1.0 + 0.12 * dist * dist)
        # Ambient occlusion cue: darker near the floor and in corners of the room.
        W, H, D = self.size
        edge = np.minimum.reduce([p[..., 0], W - p[..., 0], p[..., 2], D - p[..., 2], H - p[..., 1]])
        light *= 0.75 + 0.25 * np.clip(edge / 0.4, 0.0, 1.0)
        linear = albedo * light[..., None]
        linear[~hit] = 0.0
        h, w = face.shape
        v, u = np.mgrid[0:h, 0:w].astype(np.float32)
        r2 = ((u - w / 2) / (w / 2)) ** 2 + ((v - h / 2) / (h / 2)) ** 2
        linear *= (1.0 - 0.22 * r2)[..., None]
        srgb = np.clip(linear, 0.0, 1.0) ** (1 / 2.2)
        if upsample:
            srgb = upsample2x(srgb)
        srgb += rng.standard_normal(srgb.shape, dtype=np.float32) * np.float32(0.012)
        return (np.clip(srgb, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
