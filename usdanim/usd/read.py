"""Read back what the build wrote: the scan mesh, the scan-to-stage matrix, the plane and object subsets."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import numpy as np
from pxr import Usd, UsdGeom, UsdPhysics

from ..errors import InputError
from ..geometry import TriMesh
from .layout import OBJECTS, ROOM, SCAN_MESH, SCAN_TO_STAGE_KEY, object_proxy_path, object_scan_path

T = TypeVar("T")


def usd_error_text(exc: Exception) -> str:
    """The human part of a pxr error ("Error in '...' at line N in file F : 'what'") → what."""
    text = " ".join(str(exc).split())
    return text.rsplit(" : ", 1)[-1].strip("'") if " : " in text else text


def open_usd(path: str | Path, opener: Callable[[str], T | None], missing: str, unreadable: str) -> T:
    """``opener(path)`` (``Usd.Stage.Open``, ``Sdf.Layer.FindOrOpen``); ``InputError`` naming the file with
    ``missing`` when it does not exist, with ``unreadable`` (and pxr's reason) when ``opener`` fails or finds
    nothing."""
    path = Path(path)
    if not path.exists():
        raise InputError(path, missing)
    try:
        opened = opener(str(path))
    except Exception as exc:  # pxr raises Tf.ErrorException
        raise InputError(path, f"{unreadable} ({usd_error_text(exc)})") from None
    if opened is None:
        raise InputError(path, unreadable)
    return opened


def open_stage(path: str | Path) -> Usd.Stage:
    """Open a stage; ``InputError`` naming the file when it is missing or not USD."""
    return open_usd(path, Usd.Stage.Open, "stage does not exist", "not a readable USD stage")


def scan_to_stage(stage: Usd.Stage) -> np.ndarray:
    """(4, 4) column-vector rigid map from the scan's pose frame to the stage (p_stage = M · [p, 1])."""
    data = stage.GetRootLayer().customLayerData
    if SCAN_TO_STAGE_KEY not in data:
        raise InputError(stage.GetRootLayer().realPath, f"customLayerData has no {SCAN_TO_STAGE_KEY}")
    return np.array(data[SCAN_TO_STAGE_KEY], dtype=np.float64).T


def _part_prims(stage: Usd.Stage) -> list[Usd.Prim]:
    """The mesh prims of the fused scan: ``/World/Scan/Mesh`` (the room) first, then each object's own
    ``<name>_scan`` mesh in the order of ``/World/Objects``."""
    prim = stage.GetPrimAtPath(SCAN_MESH)
    if not prim or not prim.IsA(UsdGeom.Mesh):
        raise InputError(stage.GetRootLayer().realPath, f"no mesh at {SCAN_MESH}")
    prims = [prim]
    root = stage.GetPrimAtPath(OBJECTS)
    if root:
        for obj in root.GetChildren():
            part = stage.GetPrimAtPath(object_scan_path(obj.GetName()))
            if part and part.IsA(UsdGeom.Mesh):
                prims.append(part)
    return prims


def _face_offsets(stage: Usd.Stage) -> list[tuple[Usd.Prim, int, int]]:
    """(part prim, index of its first face in ``scan_mesh``, its face count), without reading points or colours."""
    out, offset = [], 0
    for prim in _part_prims(stage):
        n = len(UsdGeom.Mesh(prim).GetFaceVertexCountsAttr().Get() or [])
        out.append((prim, offset, n))
        offset += n
    return out


def scan_parts(stage: Usd.Stage) -> list[tuple[Usd.Prim, TriMesh]]:
    """The parts of the fused scan as meshes, stage frame, in ``_part_prims`` order."""
    return [(p, _scan_part(stage, p)) for p in _part_prims(stage)]


def scan_mesh(stage: Usd.Stage) -> TriMesh:
    """The whole fused scan (the room's mesh, then every object's, in ``scan_parts`` order) as one triangle mesh in
    the stage frame (colours as authored, linear). Face indices of ``subsets`` and ``objects`` refer to it."""
    return TriMesh.concatenate([m for _, m in scan_parts(stage)])


def _scan_part(stage: Usd.Stage, prim: Usd.Prim) -> TriMesh:
    mesh = UsdGeom.Mesh(prim)
    points = np.asarray(mesh.GetPointsAttr().Get(), dtype=np.float64)
    counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get())
    indices = np.asarray(mesh.GetFaceVertexIndicesAttr().Get(), dtype=np.int64)
    if len(counts) and not np.all(counts == 3):
        raise InputError(stage.GetRootLayer().realPath, f"{prim.GetPath()} is not a triangle mesh")
    colors = mesh.GetDisplayColorPrimvar().Get()
    normals = mesh.GetNormalsAttr().Get()
    return TriMesh(
        points,
        indices.reshape(-1, 3),
        None if colors is None else np.asarray(colors, dtype=np.float32),
        None if normals is None else np.asarray(normals, dtype=np.float32),
    )


def subsets(stage: Usd.Stage, family: str) -> dict[str, np.ndarray]:
    """Name → face indices (of ``scan_mesh``'s whole scan) of the GeomSubsets in ``family`` of every part of the
    scan; a plane that spans several parts (a table's top and the room's faces beside it) is one entry."""
    out: dict[str, list[np.ndarray]] = {}
    for prim, offset, _ in _face_offsets(stage):
        for subset in UsdGeom.Subset.GetGeomSubsets(UsdGeom.Imageable(prim), UsdGeom.Tokens.face, family):
            local = np.asarray(subset.GetIndicesAttr().Get(), dtype=np.int64)
            out.setdefault(subset.GetPrim().GetName(), []).append(local + offset)
    return {name: np.sort(np.concatenate(parts)) for name, parts in out.items()}


def objects(stage: Usd.Stage) -> dict[str, tuple[str, np.ndarray]] | None:
    """Object name → (label, indices of its faces in ``scan_mesh``), or None when the stage has no objects layer."""
    root = stage.GetPrimAtPath(OBJECTS)
    if not root:
        return None
    faces = {prim.GetParent().GetName(): np.arange(offset, offset + n)
             for prim, offset, n in _face_offsets(stage) if prim.GetPath() != SCAN_MESH}  # fmt: skip
    out = {}
    for prim in root.GetChildren():
        label = prim.GetAttribute("userProperties:semanticClass").Get()
        out[prim.GetName()] = (str(label), faces.get(prim.GetName(), np.zeros(0, dtype=np.int64)))
    return out


def triangle_mesh(prim: Usd.Prim) -> TriMesh:
    """A triangle Mesh prim's points and faces as authored (our meshes are in the stage frame, untransformed)."""
    mesh = UsdGeom.Mesh(prim)
    points = np.asarray(mesh.GetPointsAttr().Get(), dtype=np.float64)
    return TriMesh(points, np.asarray(mesh.GetFaceVertexIndicesAttr().Get(), dtype=np.int64).reshape(-1, 3))


def proxy_mesh(stage: Usd.Stage, name: str) -> TriMesh | None:
    """The collision proxy of object ``name`` (stage frame), or None."""
    prim = stage.GetPrimAtPath(object_proxy_path(name))
    return triangle_mesh(prim) if prim else None


def collision_meshes(stage: Usd.Stage) -> list[tuple[str, TriMesh]]:
    """(root path, mesh) of every triangle-mesh collision proxy under /World/Objects and /World/Room (not the
    convex decompositions of ``build --dynamic-objects``, which stand for the same surfaces)."""
    out = []
    for root in (OBJECTS, ROOM):
        prim = stage.GetPrimAtPath(root)
        if prim:
            out += [(root, triangle_mesh(p)) for p in Usd.PrimRange(prim) if p.IsA(UsdGeom.Mesh)
                    and p.HasAPI(UsdPhysics.CollisionAPI) and not _convex(p)]  # fmt: skip
    return out


def _convex(prim: Usd.Prim) -> bool:
    approximation = UsdPhysics.MeshCollisionAPI(prim).GetApproximationAttr().Get()
    return approximation not in (None, UsdPhysics.Tokens.none)
