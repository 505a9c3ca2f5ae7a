"""Write the scene's layers: ``scene.usda`` (root), ``layers/scan.usdc`` and ``layers/planes.usda``.

Stage frame: Y-up, metres, floor at y = 0. Colours are written linear (USD's displayColor convention).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from pxr import Gf, Kind, Sdf, Usd, UsdGeom, Vt

from ..geometry import TriMesh
from .layers import bind_material, create_layer, define_triangle_mesh, preview_material, stage_for, typeless_to_over
from .layout import (
    OBJECTS,
    PLANE_FAMILY,
    SCAN_MATERIAL,
    SCAN_MESH,
    SCAN_TO_STAGE_KEY,
    SCAN_XFORM,
    SCENE_LAYERS_STRONGEST_FIRST,
    WORLD,
    object_scan_path,
)

if TYPE_CHECKING:  # the steps' data types, for annotations only: usd/ imports no step
    from ..reconstruction.planes import Plane


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    """sRGB-encoded 0..1 values to linear 0..1, float64. In float64 whatever the input: numpy's float32 power takes
    SIMD paths by the CPU's features (AVX-512 or not), and they differ in the last bit, which the layer would show."""
    c = np.clip(np.asarray(c, dtype=np.float64), 0.0, 1.0)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def _define_world(stage: Usd.Stage) -> None:
    world = UsdGeom.Xform.Define(stage, WORLD)
    Usd.ModelAPI(world.GetPrim()).SetKind(Kind.Tokens.assembly)


def scan_parts(n_faces: int, objects: Sequence[tuple[str, np.ndarray]]) -> list[tuple[str, np.ndarray]]:
    """(mesh path, the scan mesh's face indices it holds) of each part of the scan: ``/World/Scan/Mesh`` the room's
    (every face no object has), then each object's own (``objects``: name, face indices), in order."""
    taken = np.zeros(n_faces, dtype=bool)
    for _, faces in objects:
        taken[np.asarray(faces, dtype=np.int64)] = True
    parts = [(SCAN_MESH, np.nonzero(~taken)[0])]
    return parts + [(object_scan_path(name), np.sort(np.asarray(faces, dtype=np.int64))) for name, faces in objects
                    if len(faces)]  # fmt: skip


def write_scan_layer(path: str | Path, mesh: TriMesh, parts: Sequence[tuple[str, np.ndarray]] | None = None) -> None:
    """The fused mesh in ``parts`` (``scan_parts``; default one part, ``/World/Scan/Mesh``): each a mesh of its
    faces with vertex normals and vertex displayColor (linear), bound to a preview material that shows that colour
    (``/World/Looks/ScanColour``). An object's part lies under its prim (``/World/Objects/bed_00/bed_00_scan``)."""
    layer = create_layer(path, "scan")
    stage = stage_for(layer)
    _define_world(stage)
    UsdGeom.Xform.Define(stage, SCAN_XFORM)
    material = preview_material(stage, SCAN_MATERIAL)
    for part_path, faces in parts or [(SCAN_MESH, np.arange(len(mesh.faces)))]:
        part = mesh.submesh(faces)
        if part_path != SCAN_MESH:
            if not stage.GetPrimAtPath(OBJECTS):
                UsdGeom.Scope.Define(stage, OBJECTS)
            UsdGeom.Xform.Define(stage, part_path.rsplit("/", 1)[0])
        usd_mesh = define_triangle_mesh(stage, part_path, part.vertices, part.faces)
        usd_mesh.CreateOrientationAttr(UsdGeom.Tokens.rightHanded)
        if part.normals is not None:
            usd_mesh.CreateNormalsAttr(Vt.Vec3fArray.FromNumpy(part.normals.astype(np.float32)))
            usd_mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
        if part.colors is not None:
            color = usd_mesh.CreateDisplayColorPrimvar(UsdGeom.Tokens.vertex)
            color.Set(Vt.Vec3fArray.FromNumpy(srgb_to_linear(part.colors).astype(np.float32)))
        bind_material(usd_mesh.GetPrim(), material)
    typeless_to_over(layer)
    layer.Save()


def plane_subset_names(planes: Sequence[Plane]) -> list[str]:
    """Subset name per plane: ``floor`` for floor planes (one subset), ``wall_00``, ``horizontal_03``, ..."""
    counters: dict[str, int] = {}
    names = []
    for plane in planes:
        if plane.label == "floor":
            names.append("floor")
            continue
        k = counters.get(plane.label, 0)
        counters[plane.label] = k + 1
        names.append(f"{plane.label}_{k:02d}")
    return names


def write_planes_layer(path: str | Path, planes: Sequence[Plane], face_plane: np.ndarray,
                       parts: Sequence[tuple[str, np.ndarray]] | None = None) -> None:  # fmt: skip
    """GeomSubsets (family ``plane``, non-overlapping) of each part of the scan (``scan_parts``; default the one
    ``/World/Scan/Mesh``) that holds faces of the plane; every floor plane in ``floor``. A table's top is a subset
    of the table's own scan mesh.

    Each subset carries ``usdanim:class`` (token) and its plane (the whole plane's, on every part it spans):
    ``usdanim:normal`` (float3, unit, stage frame), ``usdanim:offset`` (float, normal · p = offset, metres) and
    ``usdanim:area`` (float, m²).
    """
    layer = create_layer(path, "planes")
    stage = stage_for(layer)
    names = plane_subset_names(planes)
    groups: dict[str, list[int]] = {}
    for index, name in enumerate(names):
        groups.setdefault(name, []).append(index)
    for part_path, part_faces in parts or [(SCAN_MESH, np.arange(len(face_plane)))]:
        local_plane = np.asarray(face_plane)[part_faces]
        if not np.any(local_plane >= 0):
            continue
        mesh_prim = stage.OverridePrim(part_path)
        _plane_subsets(stage, part_path, planes, groups, local_plane)
        UsdGeom.Subset.SetFamilyType(UsdGeom.Imageable(mesh_prim), PLANE_FAMILY, UsdGeom.Tokens.nonOverlapping)
    typeless_to_over(layer)
    layer.Save()


def _plane_subsets(stage: Usd.Stage, mesh_path: str, planes: Sequence[Plane], groups: dict[str, list[int]],
                   face_plane: np.ndarray) -> None:  # fmt: skip
    for name, members in groups.items():
        faces = np.sort(np.concatenate([np.nonzero(face_plane == i)[0] for i in members])).astype(np.int32)
        if not len(faces):
            continue
        subset = UsdGeom.Subset.Define(stage, f"{mesh_path}/{name}")
        subset.CreateElementTypeAttr(UsdGeom.Tokens.face)
        subset.CreateFamilyNameAttr(PLANE_FAMILY)
        subset.CreateIndicesAttr(Vt.IntArray.FromNumpy(faces))
        area = sum(planes[i].area for i in members)
        if name == "floor":
            normal, offset = np.array([0.0, 1.0, 0.0]), 0.0
        else:
            normal, offset = planes[members[0]].normal, planes[members[0]].offset
        prim = subset.GetPrim()
        prim.CreateAttribute("usdanim:class", Sdf.ValueTypeNames.Token, custom=True).Set(planes[members[0]].label)
        prim.CreateAttribute("usdanim:normal", Sdf.ValueTypeNames.Float3, custom=True).Set(
            Gf.Vec3f(*[round(float(v), 5) for v in normal])
        )
        prim.CreateAttribute("usdanim:offset", Sdf.ValueTypeNames.Float, custom=True).Set(round(float(offset), 5))
        prim.CreateAttribute("usdanim:area", Sdf.ValueTypeNames.Float, custom=True).Set(round(float(area), 4))


def write_root(path: str | Path, scan_to_stage: np.ndarray, present: Sequence[str], options: dict) -> None:
    """``scene.usda``: sublayers ``present`` (in contract order, strongest first), ``/World`` (assembly), and
    ``usdanim:scanToStage`` (Gf.Matrix4d, row vectors: p_stage = [p, 1] · M) with the options used."""
    extra = {
        SCAN_TO_STAGE_KEY: Gf.Matrix4d(np.asarray(scan_to_stage, dtype=np.float64).T.tolist()),
        "usdanim:options": {k: options[k] for k in sorted(options)},
    }
    layer = create_layer(path, "build", extra)
    world = Sdf.PrimSpec(layer.pseudoRoot, WORLD.strip("/"), Sdf.SpecifierDef, "Xform")
    world.SetInfo("kind", Kind.Tokens.assembly)
    layer.subLayerPaths = [p for p in SCENE_LAYERS_STRONGEST_FIRST if p in present]
    layer.Save()
