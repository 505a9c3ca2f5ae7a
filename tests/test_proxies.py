"""Collision proxies: watertight manifolds within the face budget, the layer contract, degenerate input."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from pxr import UsdGeom, UsdPhysics

from usdanim.evaluation import evaluate
from usdanim.scene.proxies import ProxyError, ProxyOptions, make_proxy, sample_faces
from usdanim.usd.read import open_stage


def _is_closed(mesh) -> bool:
    t = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)  # as written: touching parts keep own vertices
    return bool(t.is_watertight and t.is_winding_consistent and t.volume > 0)


def test_box_surface_becomes_a_tight_closed_proxy():
    box = trimesh.creation.box(extents=(0.8, 0.4, 0.6))
    box.apply_translation([0.0, 0.2, 0.0])
    pts = sample_faces(np.asarray(box.vertices), np.asarray(box.faces), 0.02)
    proxy = make_proxy(pts, ProxyOptions(0.05, 500), [(np.array([0.0, 1.0, 0.0]), 0.0)])
    assert _is_closed(proxy.mesh) and len(proxy.mesh.faces) <= 500 and proxy.genus == 0
    lo, hi = proxy.mesh.vertices.min(axis=0), proxy.mesh.vertices.max(axis=0)
    # the voxels that hold the surface: never more than one voxel beyond it, never inside it, floor respected
    assert np.all(lo <= [-0.4, 0.0, -0.3]) and np.all(lo >= [-0.45 - 1e-6, -1e-6, -0.35 - 1e-6])
    assert np.all(hi >= [0.4, 0.4, 0.3]) and np.all(hi <= [0.45 + 1e-6, 0.45 + 1e-6, 0.35 + 1e-6])
    # hollow surface, filled inside: the volume is the box's, give or take the voxel rounding
    assert trimesh.Trimesh(proxy.mesh.vertices, proxy.mesh.faces).volume == pytest.approx(0.8 * 0.4 * 0.6, rel=0.45)


def test_degenerate_objects_give_a_proxy_or_a_clear_skip():
    one = make_proxy(np.array([[0.01, 0.3, 0.02]]))
    assert _is_closed(one.mesh) and len(one.mesh.faces) == 12
    flat = np.random.default_rng(0).uniform([-0.3, 0.5, -0.3], [0.3, 0.5, 0.3], (500, 3))
    assert _is_closed(make_proxy(flat).mesh)
    with pytest.raises(ProxyError):
        make_proxy(np.zeros((0, 3)))
    with pytest.raises(ProxyError):  # entirely below the floor
        make_proxy(np.array([[0.0, -0.3, 0.0]]), blockers=[(np.array([0.0, 1.0, 0.0]), 0.0)])


def test_proxies_layer_contract_and_quality(built_scene, synth_scan):
    stage = open_stage(built_scene / "scene.usda")
    objects = stage.GetPrimAtPath("/World/Objects").GetChildren()
    proxies = [o.GetChild("Proxy") for o in objects if o.GetChild("Proxy")]
    room = stage.GetPrimAtPath("/World/Room").GetChildren()
    assert len(proxies) == len(objects) and {"Floor"} <= {p.GetName() for p in room}
    assert any(p.GetName().startswith("Wall_") for p in room)
    for prim in proxies + room:
        mesh = UsdGeom.Mesh(prim)
        assert mesh.GetPurposeAttr().Get() == UsdGeom.Tokens.guide
        assert prim.HasAPI(UsdPhysics.CollisionAPI) and prim.HasAPI(UsdPhysics.MeshCollisionAPI)
        assert mesh.GetExtentAttr().Get() is not None
        pts = np.asarray(mesh.GetPointsAttr().Get())
        faces = np.asarray(mesh.GetFaceVertexIndicesAttr().Get()).reshape(-1, 3)
        ok, _ = UsdGeom.Mesh.ValidateTopology(mesh.GetFaceVertexIndicesAttr().Get(),
                                              mesh.GetFaceVertexCountsAttr().Get(), len(pts))  # fmt: skip
        assert ok
        t = trimesh.Trimesh(pts, faces, process=False)
        assert t.is_watertight and t.is_winding_consistent and t.volume > 0, prim.GetPath()
    for prim in proxies:
        assert len(UsdGeom.Mesh(prim).GetFaceVertexCountsAttr().Get()) <= 500
    metrics = evaluate(built_scene, synth_scan)["proxies"]
    assert all(m["watertight"] and m["faces"] <= 500 for m in metrics.values())
    # bulky furniture is approximated (better with 300 frames, see the note); thin parts (legs, table tops) are
    # not, at 5 cm voxels
    bulky = [m for m in metrics.values() if m["true_object"].split(" (")[0] in ("sofa", "bed", "cabinet")]
    assert bulky and all(m["volume_iou"] >= 0.45 and m["p95_distance_voxels"] <= 4 for m in bulky), bulky
