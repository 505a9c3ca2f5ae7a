"""TSDF fusion: thin parts seen from both sides keep their thickness."""

from __future__ import annotations

import dataclasses

import numpy as np
import trimesh
from depth_views import K, ring_of_views

from usdanim.reconstruction.fusion import FusionOptions, TsdfFusion
from usdanim.reconstruction.raycast import distances_to_mesh
from usdanim.scan.reader import Frame


def _fused_offset(options: FusionOptions) -> float:
    """95th percentile distance (m) from the fused surface to a 4 cm board (a chair back) seen from 16 views all
    round, over the board's inner part (away from its edges)."""
    board = trimesh.creation.box(extents=(1.0, 0.6, 0.04))
    board.apply_translation([0.0, 0.8, 0.0])
    fusion = TsdfFusion(K, options)
    for i, (depth, pose) in enumerate(ring_of_views([board], [0.0, 0.8, 0.0], 2.0, 1.4, 16)):
        grey = np.full((*depth.shape, 3), 128, dtype=np.uint8)
        fusion.integrate(Frame(i, str(i), depth, 1000.0, grey, K, K, pose))
    mesh = fusion.extract()
    inner = (np.abs(mesh.vertices[:, 0]) < 0.4) & (np.abs(mesh.vertices[:, 1] - 0.8) < 0.2)
    return float(np.percentile(distances_to_mesh(mesh.vertices[inner], board), 95))


def test_a_board_seen_from_both_sides_keeps_its_thickness():
    options = FusionOptions(min_component_faces=0)
    # measured 9 mm (a 5.6 cm board); with Open3D's default truncation of 8 voxels 8 cm (a ghost slab 20 cm thick)
    assert _fused_offset(options) < 0.012
    assert _fused_offset(dataclasses.replace(options, trunc_voxels=8.0)) > 0.04


def test_a_small_part_apart_from_the_rest_survives_in_a_large_room():
    # a lamp shade over a pole too thin to fuse is a mesh component of its own, of a few hundred faces: a share of
    # the room's faces (the first rule here, 0.2 %) dropped it wherever the room was large (synth seed 47: 966 faces
    # of 535,000, its lamp's proxy 0.06 volume IoU)
    room = trimesh.creation.box(extents=(5.0, 2.6, 5.0))
    room.apply_translation([0.0, 1.3, 0.0])
    shade = trimesh.creation.box(extents=(0.12, 0.12, 0.12))
    shade.apply_translation([0.0, 1.4, 0.0])
    fusion = TsdfFusion(K)
    for i, (depth, pose) in enumerate(ring_of_views([room, shade], [0.0, 1.4, 0.0], 1.2, 1.6, 24)):
        grey = np.full((*depth.shape, 3), 128, dtype=np.uint8)
        fusion.integrate(Frame(i, str(i), depth, 1000.0, grey, K, K, pose))
    mesh = fusion.extract()
    # the shade's sides and top (the cameras look down on it) are on the fused mesh, within 1.5 cm
    samples, _ = trimesh.sample.sample_surface_even(shade, 2000, seed=0)
    seen = samples[samples[:, 1] > 1.4 - 0.06 + 1e-3]
    assert np.mean(distances_to_mesh(seen, mesh) < 0.015) > 0.9


def test_the_block_map_grows_past_its_first_size_to_the_same_mesh():
    """A room whose surface needs more blocks than the hash map starts with (on the CPU it grows as it fills) gives
    the very mesh a map large enough from the start gives."""
    room = trimesh.creation.box(extents=(4.0, 2.6, 4.0))
    room.apply_translation([0.0, 1.3, 0.0])
    meshes, blocks = [], []
    for count in (64, 20000):
        fusion = TsdfFusion(K, FusionOptions(block_count=count))
        for i, (depth, pose) in enumerate(ring_of_views([room], [0.0, 1.3, 0.0], 0.5, 1.5, 8)):
            grey = np.full((*depth.shape, 3), 128, dtype=np.uint8)
            fusion.integrate(Frame(i, str(i), depth, 1000.0, grey, K, K, pose))
        meshes.append(fusion.extract())
        blocks.append(fusion.grid.hashmap().size())
    assert blocks[0] == blocks[1] > 64 * 10
    for name in ("vertices", "faces", "colors"):
        assert np.array_equal(getattr(meshes[0], name), getattr(meshes[1], name)), name


def _cuda_devices() -> int:
    from usdanim.open3d_lib import open3d

    o3d = open3d()
    return o3d.core.cuda.device_count() if o3d._build_config.get("BUILD_CUDA_MODULE") else 0


def test_a_cuda_device_that_is_not_there_is_one_line(synth_scan, tmp_path, capsys):
    """Where Open3D sees no CUDA device, ``--device CUDA:0`` is refused in one line, exit 1, nothing written."""
    import pytest

    from usdanim.cli import main

    if _cuda_devices():
        pytest.skip("a CUDA device is here: test_build_on_cuda_matches_the_cpu_build runs instead")
    assert main(["build", str(synth_scan), "-o", str(tmp_path / "out"), "--device", "CUDA:0"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["usdanim: error: --device CUDA:0: Open3D finds no CUDA device here (an NVIDIA GPU and its driver "
                   "are needed; --device CPU:0 works everywhere)"]  # fmt: skip
    assert not (tmp_path / "out").exists()


def test_build_on_cuda_matches_the_cpu_build(synth_scan, built_scene, tmp_path):
    """``--device CUDA:0`` end to end where a GPU is: the same room as on the CPU (faces within 1 %, every vertex
    within half a voxel of the CPU mesh) and the same objects."""
    import pytest

    if not _cuda_devices():
        pytest.skip("no CUDA device: Open3D (the PyPI wheel is built with CUDA on Linux x86_64) sees no GPU here")
    from usdanim.commands.build import BuildOptions, build
    from usdanim.usd.read import objects, open_stage, scan_mesh

    build(synth_scan, tmp_path / "gpu", BuildOptions(device="CUDA:0"))
    gpu, cpu = open_stage(tmp_path / "gpu" / "scene.usda"), open_stage(built_scene / "scene.usda")
    mesh_gpu, mesh_cpu = scan_mesh(gpu), scan_mesh(cpu)
    assert len(mesh_gpu.faces) == pytest.approx(len(mesh_cpu.faces), rel=0.01)
    assert distances_to_mesh(mesh_gpu.vertices, mesh_cpu).max() < 0.01
    assert sorted(label for label, _ in objects(gpu).values()) == sorted(label for label, _ in objects(cpu).values())


def test_open3d_comes_without_its_plotly_viewer_until_that_is_called():
    """Importing Open3D (every build) leaves its plotly viewer, dash and Flask unimported, 0.4 s; the viewer still
    works when called."""
    import subprocess
    import sys

    script = (
        "import sys\n"
        "from usdanim.open3d_lib import open3d\n"
        "o3d = open3d()\n"
        "viewer = {'dash', 'flask', 'plotly'} & set(sys.modules)\n"
        "assert not viewer, sorted(viewer)\n"
        "cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]]))\n"
        "print(type(o3d.visualization.get_plotly_fig([cloud])).__name__)\n"
    )
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "Figure"
