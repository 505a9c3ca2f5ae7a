"""The collision proxies in a real physics engine (PyBullet): small spheres dropped over every walkable object's
top and the floor, where the depth frames saw them, come to rest on the proxies within 2 cm of the true surface
(synth ground truth), and none falls through."""

from __future__ import annotations

import numpy as np
import pytest
from physics_drop import RADIUS, convex_pieces, drop_points, settle

from usdanim.geometry import TriMesh
from usdanim.usd.read import open_stage, scan_to_stage


def test_spheres_rest_on_the_proxies_at_the_true_surfaces(built_scene, synth_scan):
    pytest.importorskip("pybullet")
    stage_path = built_scene / "scene.usda"
    points = drop_points(synth_scan, scan_to_stage(open_stage(stage_path)))
    labels = {label for label, _, _ in points}
    assert len(points) >= 60 and {"floor", "table", "chair"} <= labels, labels
    rest = settle(stage_path, points)
    errors = rest[:, 1] - RADIUS - np.array([h for _, _, h in points])
    off = [(label, np.round(p, 2).tolist(), round(float(e), 3)) for (label, p, _), e in zip(points, errors, strict=True)
           if abs(e) >= 0.02]  # fmt: skip
    assert off == []
    assert np.all(rest[:, 1] > -0.05)  # none through the floor


def _table(legs: float = 0.7, top: float = 0.04, size: float = 1.0) -> TriMesh:
    """A watertight table (top and four legs, metres, Y-up): concave, so one hull would fill under its top."""
    import manifold3d as m3

    parts = [m3.Manifold.cube([size, top, size * 0.6]).translate([0, legs, 0])]
    for x in (0.0, size - 0.06):
        for z in (0.0, size * 0.6 - 0.06):
            parts.append(m3.Manifold.cube([0.06, legs + 0.001, 0.06]).translate([x, 0, z]))
    mesh = m3.Manifold.batch_boolean(parts, m3.OpType.Add).to_mesh()
    return TriMesh(np.asarray(mesh.vert_properties[:, :3], dtype=np.float64), np.asarray(mesh.tri_verts, np.int64))


def test_convex_pieces_are_convex_cover_the_proxy_and_repeat():
    import manifold3d as m3

    from usdanim.proxies.convex import convex_pieces

    table = _table()
    first, again = convex_pieces(table), convex_pieces(table)
    assert len(first.pieces) >= 5  # a top and four legs at least: one hull would fill the space under the top
    for piece in first.pieces:  # each piece is its own hull
        solid = m3.Manifold(m3.Mesh(piece.vertices.astype(np.float32), piece.faces.astype(np.uint32)))
        hull = m3.Manifold.hull_points(piece.vertices)
        assert solid.volume() == pytest.approx(hull.volume(), rel=0.01)
    table_volume = 1.0 * 0.04 * 0.6 + 4 * 0.06 * 0.06 * 0.7
    union = m3.Manifold.batch_boolean([m3.Manifold.hull_points(p.vertices) for p in first.pieces], m3.OpType.Add)
    assert union.volume() == pytest.approx(table_volume, rel=0.1)
    assert first.iou >= 0.9
    assert [p.vertices.tolist() for p in first.pieces] == [p.vertices.tolist() for p in again.pieces]


def test_a_crash_in_coacd_costs_the_pieces_not_the_build(monkeypatch):
    """CoACD crashes on some proxies (a segmentation fault on a lamp's): where it dies on the proxy as it is, its
    own remeshing gives the pieces; where it dies on that too, the proxy's hull is the one piece. The process
    goes on either way and says at which concavity it crashed."""
    import os
    import signal

    from usdanim.proxies import convex

    real = convex._coacd

    def crashing(vertices, faces, options):
        if options["preprocess_mode"] == "off" or crash_always:
            os.kill(os.getpid(), signal.SIGSEGV)
        return real(vertices, faces, options)

    monkeypatch.setattr(convex, "_coacd", crashing)
    table = _table()
    crash_always = False
    remeshed = convex.convex_pieces(table)
    assert remeshed.crashed == 0.05 and 2 <= len(remeshed.pieces) <= convex.REMESHED_HULLS
    assert remeshed.iou > 0.6
    crash_always = True
    hull = convex.convex_pieces(table)
    assert hull.crashed == 0.05 and len(hull.pieces) == 1
    table_volume = 1.0 * 0.04 * 0.6 + 4 * 0.06 * 0.06 * 0.7
    assert hull.iou == pytest.approx(table_volume / (1.0 * 0.741 * 0.6), rel=0.02)  # the box round the table


@pytest.mark.slow
def test_dynamic_objects_build_convex_bodies_that_hold_spheres(synth_scan, built_scene, tmp_path):
    """``build --dynamic-objects``: every object also gets a convex decomposition (one mesh, a GeomSubset per
    piece, approximation convexDecomposition, a kinematic rigid body) whose pieces, as convex hulls in PyBullet,
    hold the dropped spheres within 2 cm of the true tops; the triangle proxies stay the same, not colliding."""
    pytest.importorskip("pybullet")
    from pxr import UsdGeom, UsdPhysics

    from usdanim.cli import main
    from usdanim.usd.read import collision_meshes

    out = tmp_path / "dynamic"
    assert main(["build", str(synth_scan), "-o", str(out), "--dynamic-objects"]) == 0
    stage, plain = open_stage(out / "scene.usda"), open_stage(built_scene / "scene.usda")
    objects = [p for p in stage.GetPrimAtPath("/World/Objects").GetChildren()]
    assert objects and len(convex_pieces(stage)) == len(objects)
    for obj in objects:
        name = obj.GetName()
        convex, proxy = obj.GetChild(f"{name}_convex"), obj.GetChild(f"{name}_proxy")
        assert UsdPhysics.MeshCollisionAPI(convex).GetApproximationAttr().Get() == "convexDecomposition"
        body = UsdPhysics.RigidBodyAPI(convex)
        assert body.GetRigidBodyEnabledAttr().Get() and body.GetKinematicEnabledAttr().Get()
        assert UsdPhysics.CollisionAPI(proxy).GetCollisionEnabledAttr().Get() is False
        mesh = UsdGeom.Mesh(convex)
        subsets = UsdGeom.Subset.GetGeomSubsets(mesh, familyName="convexPiece")
        faces = np.sort(np.concatenate([np.array(s.GetIndicesAttr().Get()) for s in subsets]))
        assert faces.tolist() == list(range(len(mesh.GetFaceVertexCountsAttr().Get())))  # a partition
    mine, theirs = collision_meshes(stage), collision_meshes(plain)
    assert [(r, m.vertices.tolist()) for r, m in mine] == [(r, m.vertices.tolist()) for r, m in theirs]
    points = drop_points(synth_scan, scan_to_stage(stage))
    rest = settle(out / "scene.usda", points, convex=True)
    errors = rest[:, 1] - RADIUS - np.array([h for _, _, h in points])
    assert np.abs(errors).max() < 0.02 and np.all(rest[:, 1] > -0.05)
