"""TSDF fusion of RGB-D frames into a coloured triangle mesh with Open3D's tensor ``VoxelBlockGrid``."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..geometry import TriMesh
from ..open3d_lib import open3d
from ..scan.reader import Frame
from .mesh_cleanup import clean_mesh


@dataclass(frozen=True)
class FusionOptions:
    """TSDF parameters: voxel size (m), block resolution (voxels per block edge), truncation (voxels), device."""

    voxel_size: float = 0.02
    block_resolution: int = 8
    # Blocks (8³ voxels of 20 bytes: 10 KB each) the hash map holds from the start. On the CPU it grows as the scan
    # needs (the 236-frame synth room fills 7,742; 60,000 cost 0.45 s and 600 MB to allocate, for the same mesh);
    # on CUDA room for a large scan, as Open3D's CUDA map has overflowed rather than grown.
    block_count: int = 12000
    cuda_block_count: int = 60000
    depth_max: float = 5.0
    # TSDF truncation (voxels): 3 × 2 cm = 6 cm, over twice the depth noise at 4 m. Beyond a board's thickness,
    # the views of one side write 'behind the surface' into the space past its other side: a 4 cm board seen from
    # both sides fuses 5.6 cm thick at 3, 8 cm at 4, 13 cm at Open3D's default 8 (tests/test_fusion.py); the whole
    # room's mesh is more accurate at 3 too.
    trunc_voxels: float = 3.0
    device: str = "CPU:0"
    # Components of fewer faces are dropped as floating noise (at 2 cm voxels 200 faces are about 0.04 m2). A fixed
    # count, not a share of the room: a lamp shade over a pole too thin to fuse is a component of its own, a few
    # hundred faces however large the room, and a share of a large room's faces would drop it.
    min_component_faces: int = 200


class TsdfFusion:
    """Incremental TSDF integration in the scan's pose frame."""

    def __init__(self, K: np.ndarray, options: FusionOptions = FusionOptions()) -> None:
        o3d = open3d()
        self.o3d = o3d
        self.options = options
        self.device = open3d_device(options.device)
        self.K = o3d.core.Tensor(np.asarray(K, dtype=np.float64))
        self.grid = o3d.t.geometry.VoxelBlockGrid(
            attr_names=("tsdf", "weight", "color"),
            attr_dtypes=(o3d.core.float32, o3d.core.float32, o3d.core.float32),
            attr_channels=((1), (1), (3)),
            voxel_size=options.voxel_size,
            block_resolution=options.block_resolution,
            block_count=options.cuda_block_count
            if self.device.get_type() == o3d.core.Device.CUDA
            else options.block_count,
            device=self.device,
        )
        self.frames = 0

    def integrate(self, frame: Frame) -> None:
        """Integrate one frame: uint16 depth, uint8 RGB colour (any size, with its own K), pose.

        Colour is sampled by projecting each voxel with the colour camera's K, so the colour camera's different
        field of view and centre are honoured.
        """
        o3d = self.o3d
        depth = o3d.t.geometry.Image(np.ascontiguousarray(frame.depth_raw[..., None])).to(self.device)
        color = o3d.t.geometry.Image(np.ascontiguousarray(frame.color)).to(self.device)
        extrinsic = o3d.core.Tensor(np.linalg.inv(frame.pose))
        depth_max = self.options.depth_max
        scale = float(frame.depth_scale)
        trunc = float(self.options.trunc_voxels)
        blocks = self.grid.compute_unique_block_coordinates(depth, self.K, extrinsic, scale, depth_max, trunc)
        k_color = self.o3d.core.Tensor(np.asarray(frame.K_color, dtype=np.float64))
        self.grid.integrate(blocks, depth, color, self.K, k_color, extrinsic, scale, depth_max, trunc)
        self.frames += 1

    def extract(self) -> TriMesh:
        """Marching-cubes mesh with vertex colours and normals, clean and in canonical order
        (``mesh_cleanup.clean_mesh``: small floating components removed)."""
        # Surfaces must be seen by 3 frames (noise rejection), fewer for short scans.
        weight_threshold = float(min(3, max(1, self.frames // 20)))
        mesh = self.grid.extract_triangle_mesh(weight_threshold=weight_threshold).cpu()
        if mesh.triangle.indices.shape[0] == 0:
            raise ValueError("TSDF fusion produced an empty mesh (no depth in range?)")
        return clean_mesh(
            mesh.vertex.positions.numpy(),
            mesh.triangle.indices.numpy().astype(np.int64),
            mesh.vertex.colors.numpy(),
            self.options.min_component_faces,
        )


def open3d_device(name: str):
    """Open3D's device ``name`` (``CPU:0``, ``CUDA:0``), or one line saying why it cannot be used."""
    import re

    o3d = open3d()
    if name.upper().startswith("CUDA"):
        if not o3d._build_config.get("BUILD_CUDA_MODULE"):
            raise InputError(None, f"--device {name}: this Open3D is a CPU-only build (pip install open3d, not "
                                   "open3d-cpu, on Linux x86_64)")  # fmt: skip
        if o3d.core.cuda.device_count() == 0:
            raise InputError(None, f"--device {name}: Open3D finds no CUDA device here (an NVIDIA GPU and its "
                                   "driver are needed; --device CPU:0 works everywhere)")  # fmt: skip
    try:
        device = o3d.core.Device(name)
        o3d.core.Tensor([0], device=device)
    except RuntimeError as exc:
        reason = re.sub(r"\x1b\[[0-9;]*m", "", str(exc)).strip().splitlines()[-1]
        raise InputError(None, f"--device {name}: not available ({reason})") from None
    return device


def fuse(frames: Iterable[Frame], K: np.ndarray, options: FusionOptions = FusionOptions()) -> TriMesh:
    """Integrate every frame, then extract the mesh."""
    fusion = TsdfFusion(K, options)
    for frame in frames:
        fusion.integrate(frame)
    return fusion.extract()
