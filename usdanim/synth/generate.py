"""Write a complete synthetic scan folder (ScanNet export layout) with ground truth.

Layout written under OUT (see README "Scan folder" and "Ground truth"):
``color/<i>.jpg`` 1296×968, ``depth/<i>.png`` 640×480 uint16 mm, ``pose/<i>.txt`` camera-to-pose-frame 4×4,
``intrinsic/intrinsic_{color,depth}.txt``, ``prediction/<i>_{label.json,mask.png}``, ``ground_truth/``.
"""

from __future__ import annotations

import json
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import __version__
from ..atomic import write_text
from ..objects.instance import voxel_keys
from ..progress import track
from ..scan.images import write_image
from .bedroom import make_bedroom
from .camera_path import camera_walk
from .detections import DetectorNoise, detect
from .layout import make_room
from .mesh import room_mesh
from .ply import write_mesh_ply, write_points_ply
from .render import RoomRenderer
from .sensor import DepthSensor

COLOR_SIZE = (1296, 968)
DEPTH_SIZE = (640, 480)
K_COLOR = np.array([[1169.62, 0.0, 646.30], [0.0, 1167.11, 489.93], [0.0, 0.0, 1.0]])
K_COLOR_HALF = np.array(
    [
        [K_COLOR[0, 0] / 2, 0.0, (K_COLOR[0, 2] + 0.5) / 2 - 0.5],
        [0.0, K_COLOR[1, 1] / 2, (K_COLOR[1, 2] + 0.5) / 2 - 0.5],
        [0.0, 0.0, 1.0],
    ]
)
K_DEPTH = np.array([[577.59, 0.0, 318.91], [0.0, 578.73, 242.68], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class SynthOptions:
    """Options of ``usdanim synth``."""

    seed: int = 0
    frames: int = 300
    invalid_every: int = 60  # about one frame in this many gets an all -inf pose, as raw ScanNet has
    room: str = "living"  # a key of ROOMS


# Room types: seed -> Room. The living room is the one the proxy rules were first tuned on; the others keep them honest.
ROOMS = {"living": make_room, "bedroom": make_bedroom}


def room_to_pose(seed: int) -> np.ndarray:
    """(4, 4) rigid map from the room frame (Y-up, floor y = 0) to the scan's pose frame (Z-up-ish, tilted)."""
    rng = np.random.default_rng(seed + 104729)
    y_up_to_z_up = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], dtype=np.float64)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    angle = np.deg2rad(rng.uniform(3.0, 12.0))
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    tilt = np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)
    yaw = rng.uniform(-np.pi, np.pi)
    c, s = np.cos(yaw), np.sin(yaw)
    spin = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    m = np.eye(4)
    m[:3, :3] = tilt @ spin @ y_up_to_z_up
    m[:3, 3] = rng.uniform(-3.0, 3.0, 3)
    return m


def _matrix_text(m: np.ndarray) -> str:
    return "\n".join(" ".join(f"{v:.9g}" for v in row) for row in m) + "\n"


def _intrinsic_text(k: np.ndarray) -> str:
    m = np.eye(4)
    m[:3, :3] = k
    return "\n".join(" ".join(f"{v:.6f}" for v in row) for row in m) + "\n"


def synthesize(out: str | Path, options: SynthOptions = SynthOptions()) -> dict:
    """Render the room of ``options.seed`` into the scan folder ``out``; return the ground-truth summary."""
    out = Path(out)
    if options.frames < 1:
        raise ValueError("--frames must be at least 1")
    if options.room not in ROOMS:
        raise ValueError(f"--room must be one of {', '.join(ROOMS)}, not {options.room!r}")
    room = ROOMS[options.room](options.seed)
    mesh = room_mesh(room)
    renderer = RoomRenderer(mesh, room.materials, room.size)
    sensor = DepthSensor()
    noise = DetectorNoise()
    poses = camera_walk(room.size, options.frames, options.seed)
    to_pose = room_to_pose(options.seed)
    rng = np.random.default_rng(options.seed + 31)
    n_invalid = max(1, options.frames // options.invalid_every) if options.frames >= 10 else 0
    invalid = (
        set(int(i) for i in rng.choice(np.arange(1, options.frames), n_invalid, replace=False)) if n_invalid else set()
    )

    for sub in ("color", "depth", "pose", "intrinsic", "prediction", "ground_truth"):
        (out / sub).mkdir(parents=True, exist_ok=True)
    write_text(out / "intrinsic" / "intrinsic_color.txt", _intrinsic_text(K_COLOR))
    write_text(out / "intrinsic" / "intrinsic_depth.txt", _intrinsic_text(K_DEPTH))

    def render_frame(i: int) -> np.ndarray:
        """Render, write and return the observed surface points (room frame) of frame ``i``."""
        frame_rng = np.random.default_rng([options.seed, i])
        pose_room = poses[i]
        # Colour is shaded at half resolution and upsampled (a real colour camera is that soft).
        hc = renderer.cast(K_COLOR_HALF, pose_room, COLOR_SIZE[0] // 2, COLOR_SIZE[1] // 2)
        color = renderer.shade(hc, frame_rng, upsample=True)
        owner = np.where(hc.face >= 0, mesh.face_owner[np.maximum(hc.face, 0)], -1).astype(np.int32)
        owner = np.repeat(np.repeat(owner, 2, axis=0), 2, axis=1)
        dets = detect(owner, mesh.owners, frame_rng, noise)
        hd = renderer.cast(K_DEPTH, pose_room, *DEPTH_SIZE)
        depth = sensor.measure(hd.depth, hd.cos_incidence, frame_rng)
        pose = to_pose @ pose_room
        pose_text = "\n".join(["-inf -inf -inf -inf"] * 4) + "\n" if i in invalid else _matrix_text(pose)
        write_text(out / "pose" / f"{i}.txt", pose_text)
        write_image(out / "color" / f"{i}.jpg", color)
        write_image(out / "depth" / f"{i}.png", depth)
        if dets is not None:
            label, mask = dets
            write_text(out / "prediction" / f"{i}_label.json", json.dumps(label))
            write_image(out / "prediction" / f"{i}_mask.png", mask)
        return hd.points[::4, ::4][depth[::4, ::4] > 0]

    renderer.cast(K_DEPTH, poses[0], 8, 8)  # builds the BVH before worker threads share the scene
    observed = FirstPerVoxel(0.01)
    with ThreadPoolExecutor(max_workers=2) as pool:
        for points in track(pool.map(render_frame, range(options.frames)), "synth: rendering frames",
                            total=options.frames):  # fmt: skip
            observed.add(points.astype(np.float64))
    return _write_ground_truth(out, options, room, mesh, to_pose, observed.points(), sorted(invalid))


class FirstPerVoxel:
    """The first point that fell in each ``size`` voxel, in the order they first came, over points added in
    batches: bounded by the surface seen, not by the frames (a long scan's per-frame points are not all kept)."""

    def __init__(self, size: float):
        self.size = size
        self._seen = np.zeros(0, dtype=np.int64)  # sorted voxel keys
        self._chunks: list[np.ndarray] = []

    def add(self, points: np.ndarray) -> None:
        """(n, 3) float64 points, room frame, metres."""
        unique, first = np.unique(voxel_keys(points, self.size), return_index=True)
        at = np.minimum(np.searchsorted(self._seen, unique), max(len(self._seen) - 1, 0))
        new = self._seen[at] != unique if len(self._seen) else np.ones(len(unique), dtype=bool)
        if new.any():
            self._chunks.append(points[np.sort(first[new])])
            fresh = unique[new]  # sorted: merged into the sorted keys without sorting them again
            self._seen = np.insert(self._seen, np.searchsorted(self._seen, fresh), fresh)

    def points(self) -> np.ndarray:
        return np.vstack(self._chunks) if self._chunks else np.zeros((0, 3))


def _write_ground_truth(
    out: Path, options: SynthOptions, room, mesh, to_pose: np.ndarray, observed_room: np.ndarray, invalid: list[int]
) -> dict:
    gt = out / "ground_truth"
    R, t = to_pose[:3, :3], to_pose[:3, 3]
    vertices_pose = mesh.vertices @ R.T + t
    albedo = np.array([m.rgb for m in room.materials])
    colors = np.zeros((len(mesh.vertices), 3), dtype=np.uint8)
    vcol = (albedo[mesh.face_material] ** (1 / 2.2) * 255).astype(np.uint8)
    colors[mesh.faces.ravel()] = np.repeat(vcol, 3, axis=0)
    instance_of_owner = mesh.instance_of_owner()
    write_mesh_ply(gt / "mesh.ply", vertices_pose, colors, mesh.faces, instance_of_owner[mesh.face_owner])
    observed_pose = observed_room @ R.T + t
    write_points_ply(gt / "observed_points.ply", observed_pose)

    def r(v, nd=6):
        return [round(float(x), nd) for x in np.ravel(v)]

    objects, structure = [], []
    for index, ((label, kind), (first, count)) in enumerate(zip(mesh.owners, mesh.owner_faces, strict=True)):
        faces = mesh.faces[first : first + count]
        pts = mesh.vertices[np.unique(faces)]
        entry = {"label": label, "faces": [int(first), int(count)],
                 "bounds_room": [r(pts.min(axis=0)), r(pts.max(axis=0))]}  # fmt: skip
        if kind == "object":
            entry = {"id": int(instance_of_owner[index]), **entry,
                     "walkable": bool(room.objects[int(instance_of_owner[index]) - 1].walkable)}  # fmt: skip
            objects.append(entry)
        else:
            structure.append(entry)
    up = R @ np.array([0.0, 1.0, 0.0])
    summary = {
        "format": "usdanim.ground_truth",
        "version": 1,
        "generator": f"usdanim {__version__}",
        "seed": options.seed,
        "room": options.room,
        "frames": options.frames,
        "invalid_frames": invalid,
        "room_size": r(room.size),
        "room_to_pose": [r(row, 9) for row in to_pose],
        "gravity": r(-up, 9),
        "floor": {"normal": r(up, 9), "point": r(t, 9)},
        "objects": objects,
        "structure": structure,
    }
    write_text(gt / "scene.json", json.dumps(summary, indent=1, sort_keys=True) + "\n")
    return summary
