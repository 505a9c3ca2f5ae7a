"""``layers/proxies.usda``: collision meshes (guide purpose, UsdPhysics collision) of the objects and the room."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, UsdGeom, UsdPhysics, Vt

from ..scene.mesh import TriMesh
from ..scene.proxies import Proxy
from ..scene.room_proxies import RoomPart
from .layers import create_layer, stage_for
from .layout import OBJECTS, ROOM


def _define_proxy_mesh(stage, path: str, mesh: TriMesh, approximation: str) -> UsdGeom.Mesh:
    usd_mesh = UsdGeom.Mesh.Define(stage, path)
    points = mesh.vertices.astype(np.float32)
    usd_mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(points))
    usd_mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(mesh.faces), 3, dtype=np.int32)))
    usd_mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(mesh.faces.astype(np.int32).ravel()))
    usd_mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    usd_mesh.CreatePurposeAttr(UsdGeom.Tokens.guide)
    lo, hi = points.min(axis=0), points.max(axis=0)
    usd_mesh.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*lo.tolist()), Gf.Vec3f(*hi.tolist())]))
    prim = usd_mesh.GetPrim()
    UsdPhysics.CollisionAPI.Apply(prim).CreateCollisionEnabledAttr(True)
    UsdPhysics.MeshCollisionAPI.Apply(prim).CreateApproximationAttr(approximation)
    return usd_mesh


def write_proxies_layer(path: str | Path, proxies: dict[str, Proxy], room: list[RoomPart]) -> None:
    """``/World/Objects/<name>/Proxy`` per object and ``/World/Room/<Floor|Wall_nn|Ceiling>``; every mesh
    watertight, ``purpose = "guide"``, CollisionAPI and MeshCollisionAPI (triangle mesh: approximation none)."""
    layer = create_layer(path, "proxies")
    stage = stage_for(layer)
    stage.OverridePrim("/World")
    for name in sorted(proxies):
        stage.OverridePrim(f"{OBJECTS}/{name}")
        mesh = _define_proxy_mesh(stage, f"{OBJECTS}/{name}/Proxy", proxies[name].mesh, UsdPhysics.Tokens.none)
        prim = mesh.GetPrim()
        prim.SetCustomDataByKey("usdanim:voxels", proxies[name].voxels)
        prim.SetCustomDataByKey("usdanim:genus", proxies[name].genus)
    UsdGeom.Scope.Define(stage, ROOM)
    for part in room:
        _define_proxy_mesh(stage, f"{ROOM}/{part.name}", part.mesh, UsdPhysics.Tokens.none)
    _typeless_to_over(layer.GetPrimAtPath("/World"))
    layer.Save()


def _typeless_to_over(spec: Sdf.PrimSpec) -> None:
    """Prims this layer only adds to (no type here) are ``over``s, never re-definitions."""
    if spec is None:
        return
    if not spec.typeName:
        spec.specifier = Sdf.SpecifierOver
    for child in spec.nameChildren:
        _typeless_to_over(child)
