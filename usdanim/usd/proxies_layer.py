"""``layers/proxies.usda``: collision meshes (guide purpose, UsdPhysics collision) of the objects and the room."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from pxr import UsdGeom, UsdPhysics, Vt

from ..geometry import TriMesh
from .layers import create_layer, define_triangle_mesh, stage_for, typeless_to_over
from .layout import CONVEX_FAMILY, OBJECTS, ROOM, object_convex_path, object_proxy_path

if TYPE_CHECKING:  # the steps' data types, for annotations only: usd/ imports no step
    from ..proxies.convex import ConvexPieces
    from ..proxies.object_proxy import Proxy
    from ..proxies.room_proxies import RoomPart


def _define_proxy_mesh(stage, path: str, mesh: TriMesh, approximation: str) -> UsdGeom.Mesh:
    usd_mesh = define_triangle_mesh(stage, path, mesh.vertices, mesh.faces)
    usd_mesh.CreatePurposeAttr(UsdGeom.Tokens.guide)
    prim = usd_mesh.GetPrim()
    UsdPhysics.CollisionAPI.Apply(prim).CreateCollisionEnabledAttr(True)
    UsdPhysics.MeshCollisionAPI.Apply(prim).CreateApproximationAttr(approximation)
    return usd_mesh


def _define_convex_body(stage, name: str, convex: ConvexPieces) -> None:
    """``<name>_convex``: the pieces as one mesh, each a GeomSubset ``piece_nn`` (family ``convexPiece``) of its
    faces; a kinematic rigid body (held in place until a user turns ``physics:kinematicEnabled`` off) whose collider
    is that convex decomposition. The triangle proxy beside it then stops colliding (it stays for ray casting), so
    an engine sees each object once."""
    offsets = np.cumsum([0] + [len(p.vertices) for p in convex.pieces])
    vertices = np.concatenate([p.vertices for p in convex.pieces])
    faces = np.concatenate([p.faces + offsets[k] for k, p in enumerate(convex.pieces)])
    mesh = _define_proxy_mesh(stage, object_convex_path(name), TriMesh(vertices, faces),
                              UsdPhysics.Tokens.convexDecomposition)  # fmt: skip
    prim = mesh.GetPrim()
    body = UsdPhysics.RigidBodyAPI.Apply(prim)
    body.CreateRigidBodyEnabledAttr(True)
    body.CreateKinematicEnabledAttr(True)
    first = 0
    for k, piece in enumerate(convex.pieces):
        subset = UsdGeom.Subset.Define(stage, f"{object_convex_path(name)}/piece_{k:02d}")
        subset.CreateElementTypeAttr(UsdGeom.Tokens.face)
        subset.CreateFamilyNameAttr(CONVEX_FAMILY)
        subset.CreateIndicesAttr(Vt.IntArray.FromNumpy(np.arange(first, first + len(piece.faces), dtype=np.int32)))
        first += len(piece.faces)
    prim.SetCustomDataByKey("usdanim:convexIoU", round(convex.iou, 3))
    UsdPhysics.CollisionAPI(stage.GetPrimAtPath(object_proxy_path(name))).CreateCollisionEnabledAttr(False)


def write_proxies_layer(path: str | Path, proxies: dict[str, Proxy], room: list[RoomPart],
                        convex: dict[str, ConvexPieces] | None = None) -> None:  # fmt: skip
    """``/World/Objects/<name>/<name>_proxy`` per object and ``/World/Room/<Floor|Wall_nn|Ceiling>``; every mesh
    watertight, ``purpose = "guide"``, CollisionAPI and MeshCollisionAPI (triangle mesh: approximation none).
    With ``convex`` (``build --dynamic-objects``), also ``<name>_convex`` per object (``_define_convex_body``)."""
    layer = create_layer(path, "proxies")
    stage = stage_for(layer)
    stage.OverridePrim("/World")
    for name in sorted(proxies):
        stage.OverridePrim(f"{OBJECTS}/{name}")
        mesh = _define_proxy_mesh(stage, object_proxy_path(name), proxies[name].mesh, UsdPhysics.Tokens.none)
        prim = mesh.GetPrim()
        prim.SetCustomDataByKey("usdanim:voxels", proxies[name].voxels)
        if proxies[name].boards:
            prim.SetCustomDataByKey("usdanim:boards", proxies[name].boards)
        prim.SetCustomDataByKey("usdanim:genus", proxies[name].genus)
        if convex and name in convex and convex[name].pieces:
            _define_convex_body(stage, name, convex[name])
    UsdGeom.Scope.Define(stage, ROOM)
    for part in room:
        _define_proxy_mesh(stage, f"{ROOM}/{part.name}", part.mesh, UsdPhysics.Tokens.none)
    typeless_to_over(layer)
    layer.Save()
