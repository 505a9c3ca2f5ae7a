"""Drop small spheres onto a built stage's collision proxies in a real physics engine (PyBullet: the proxies as
static triangle meshes) and compare where they come to rest with the synth scan's true surfaces.

    python tests/physics_drop.py OUT SCAN [--convex]   (a build OUT of the synth scan SCAN; --convex: the
                                                       objects' convex pieces of build --dynamic-objects)
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

RADIUS = 0.02  # m
DROP = 0.3  # m above the true surface


def _true_scene(scan: Path, to_stage: np.ndarray):
    """The true room in the stage frame, its ceiling left out (a ray from above would stop there): a ray caster
    giving the first surface under (x, z) and the instance it belongs to (0 = room structure)."""
    from usdanim.open3d_lib import open3d
    from usdanim.synth.ply import read_ply

    o3d = open3d()
    gt = json.loads((scan / "ground_truth" / "scene.json").read_text())
    ply = read_ply(scan / "ground_truth" / "mesh.ply")
    vertices = ply["vertices"].astype(np.float64) @ to_stage[:3, :3].T + to_stage[:3, 3]
    faces = ply["faces"].astype(np.int64)
    keep = np.ones(len(faces), dtype=bool)
    for part in gt["structure"]:
        if part["label"] == "ceiling":
            keep[part["faces"][0] : part["faces"][0] + part["faces"][1]] = False
    ids = np.nonzero(keep)[0]
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(vertices.astype(np.float32)), o3d.core.Tensor(faces[keep].astype(np.uint32)))

    def first_under(xz: np.ndarray, top: float = 5.0) -> tuple[np.ndarray, np.ndarray]:
        rays = np.hstack(
            [np.column_stack([xz[:, 0], np.full(len(xz), top), xz[:, 1]]), np.tile([0, -1, 0], (len(xz), 1))]
        )
        hit = scene.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))
        prim = np.minimum(hit["primitive_ids"].numpy().astype(np.int64), len(ids) - 1)
        return top - hit["t_hit"].numpy(), ply["instance"][ids[prim]]

    return gt, vertices, faces, first_under


def drop_points(scan: Path, to_stage: np.ndarray, per_side: int = 5) -> list[tuple[str, np.ndarray, float]]:
    """(label, (x, z), true surface height) over every walkable object's top and the floor: points on a grid
    where the true surface is flat over the sphere's width and belongs to that object, and where the depth frames
    saw it (``observed_points``: a proxy cannot be asked to hold up what no frame saw)."""
    from scipy.spatial import cKDTree

    from usdanim.synth.ply import read_ply

    gt, vertices, faces, first_under = _true_scene(scan, to_stage)
    observed = read_ply(scan / "ground_truth" / "observed_points.ply")["vertices"].astype(np.float64)
    seen = cKDTree(observed @ to_stage[:3, :3].T + to_stage[:3, 3])
    ring = np.array([[0, 0], [RADIUS, 0], [-RADIUS, 0], [0, RADIUS], [0, -RADIUS]])
    out = []

    def consider(label: str, instance: int, grid: np.ndarray) -> None:
        for p in grid:
            h, owner = first_under(p + ring)
            if not (np.all(np.isfinite(h)) and np.ptp(h) < 0.005 and owner[0] == instance):
                continue
            if len(seen.query_ball_point([p[0], h[0], p[1]], 0.03)) >= 3:
                out.append((label, p, float(h[0])))

    for obj in gt["objects"]:
        if obj["walkable"]:
            first, count = obj["faces"]
            xz = vertices[faces[first : first + count].ravel()][:, [0, 2]]
            lo, hi = xz.min(axis=0) + 0.05, xz.max(axis=0) - 0.05
            axes = [np.linspace(lo[k], hi[k], per_side) for k in range(2)]
            consider(obj["label"], obj["id"], np.stack(np.meshgrid(*axes), -1).reshape(-1, 2))
    lo, hi = vertices[:, [0, 2]].min(axis=0) + 0.3, vertices[:, [0, 2]].max(axis=0) - 0.3
    axes = [np.linspace(lo[k], hi[k], 2 * per_side) for k in range(2)]
    consider("floor", 0, np.stack(np.meshgrid(*axes), -1).reshape(-1, 2))
    return out


def convex_pieces(stage) -> dict[str, list[np.ndarray]]:
    """Object name → the points of each piece of its ``<name>_convex`` mesh (``build --dynamic-objects``)."""
    from pxr import UsdGeom

    out = {}
    for prim in stage.Traverse():
        if prim.GetName().endswith("_convex") and prim.IsA(UsdGeom.Mesh):
            mesh = UsdGeom.Mesh(prim)
            points = np.array(mesh.GetPointsAttr().Get(), dtype=np.float64)
            faces = np.array(mesh.GetFaceVertexIndicesAttr().Get()).reshape(-1, 3)
            subsets = UsdGeom.Subset.GetGeomSubsets(mesh, familyName="convexPiece")
            out[prim.GetParent().GetName()] = [points[np.unique(faces[np.array(s.GetIndicesAttr().Get())])]
                                               for s in subsets]  # fmt: skip
    return out


def settle(stage_path: Path, points: list[tuple[str, np.ndarray, float]], seconds: float = 3.0,
           convex: bool = False) -> np.ndarray:  # fmt: skip
    """Where each sphere, dropped ``DROP`` above its point onto the stage's collision proxies (static triangle
    meshes; with ``convex``, the objects' convex pieces instead, as convex hulls), comes to rest: (n, 3) centres,
    stage frame."""
    import pybullet as pb

    from usdanim.usd.read import collision_meshes, open_stage

    stage = open_stage(stage_path)
    client = pb.connect(pb.DIRECT)
    try:
        pb.setGravity(0, -9.81, 0, physicsClientId=client)  # the stage is Y-up
        shapes = []
        for root, mesh in collision_meshes(stage):
            if not (convex and root.endswith("Objects")):
                indices = mesh.faces.ravel().tolist()
                shapes.append(pb.createCollisionShape(pb.GEOM_MESH, vertices=mesh.vertices.tolist(), indices=indices,
                                                      physicsClientId=client))  # fmt: skip
        if convex:  # a mesh shape given no indices is its points' convex hull
            shapes += [pb.createCollisionShape(pb.GEOM_MESH, vertices=piece.tolist(), physicsClientId=client)
                       for pieces in convex_pieces(stage).values() for piece in pieces]  # fmt: skip
        for shape in shapes:
            body = pb.createMultiBody(0, shape, physicsClientId=client)
            pb.changeDynamics(body, -1, lateralFriction=1.0, restitution=0.0, physicsClientId=client)
        sphere = pb.createCollisionShape(pb.GEOM_SPHERE, radius=RADIUS, physicsClientId=client)
        bodies = []
        for _, p, h in points:
            b = pb.createMultiBody(0.05, sphere, basePosition=[p[0], h + DROP, p[1]], physicsClientId=client)
            pb.changeDynamics(b, -1, lateralFriction=1.0, restitution=0.0, rollingFriction=0.01,
                              spinningFriction=0.01, physicsClientId=client)  # fmt: skip
            bodies.append(b)
        for _ in range(int(seconds * 240)):
            pb.stepSimulation(physicsClientId=client)
        return np.array([pb.getBasePositionAndOrientation(b, physicsClientId=client)[0] for b in bodies])
    finally:
        pb.disconnect(client)


def main(out: Path, scan: Path, convex: bool = False) -> None:
    from usdanim.usd.read import open_stage, scan_to_stage

    stage_path = out / "scene.usda"
    points = drop_points(scan, scan_to_stage(open_stage(stage_path)))
    rest = settle(stage_path, points, convex=convex)
    errors = rest[:, 1] - RADIUS - np.array([h for _, _, h in points])
    for label in sorted({lb for lb, _, _ in points}):
        e = errors[[lb == label for lb, _, _ in points]]
        print(f"{label}: {len(e)} spheres, |rest - true top| max {np.abs(e).max() * 100:.1f} cm, "
              f"within 2 cm {np.mean(np.abs(e) < 0.02):.0%}")  # fmt: skip
    print(f"all: {len(errors)} spheres, {np.sum(np.abs(errors) >= 0.02)} off by 2 cm or more, "
          f"{np.sum(rest[:, 1] < -0.05)} under the floor")  # fmt: skip


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]), "--convex" in sys.argv[3:])
