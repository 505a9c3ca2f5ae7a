"""TSDF fusion: thin parts seen from both sides keep their thickness."""

from __future__ import annotations

import dataclasses

import numpy as np
import trimesh
from depth_views import K, ring_of_views

from usdanim.scan.reader import Frame
from usdanim.scene.fusion import FusionOptions, TsdfFusion
from usdanim.scene.raycast import distances_to_mesh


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
