"""``layers/proxies.usda``: collision meshes (guide purpose, UsdPhysics collision) of the objects and the room."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from pxr import UsdGeom, UsdPhysics

from ..geometry import TriMesh
from .layers import create_layer, define_triangle_mesh, stage_for, typeless_to_over
from .layout import OBJECTS, ROOM, object_proxy_path

if TYPE_CHECKING:  # the steps' data types, for annotations only: usd/ imports no step
    from ..proxies.object_proxy import Proxy
    from ..proxies.room_proxies import RoomPart


def _define_proxy_mesh(stage, path: str, mesh: TriMesh, approximation: str) -> UsdGeom.Mesh:
    usd_mesh = define_triangle_mesh(stage, path, mesh.vertices, mesh.faces)
    usd_mesh.CreatePurposeAttr(UsdGeom.Tokens.guide)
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
        mesh = _define_proxy_mesh(stage, object_proxy_path(name), proxies[name].mesh, UsdPhysics.Tokens.none)
        prim = mesh.GetPrim()
        prim.SetCustomDataByKey("usdanim:voxels", proxies[name].voxels)
        if proxies[name].boards:
            prim.SetCustomDataByKey("usdanim:boards", proxies[name].boards)
        prim.SetCustomDataByKey("usdanim:genus", proxies[name].genus)
    UsdGeom.Scope.Define(stage, ROOM)
    for part in room:
        _define_proxy_mesh(stage, f"{ROOM}/{part.name}", part.mesh, UsdPhysics.Tokens.none)
    typeless_to_over(layer)
    layer.Save()
