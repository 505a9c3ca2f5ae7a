"""``layers/objects.usda``: one Xform per object instance with semantic labels, and its scan faces as subsets."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from pxr import Kind, Sdf, Usd, UsdGeom, UsdSemantics, Vt

from .layers import create_layer, stage_for, typeless_to_over
from .layout import OBJECT_FAMILY, OBJECTS, SCAN_MESH

if TYPE_CHECKING:  # the steps' data types, for annotations only: usd/ imports no step
    from ..objects.scene_objects import SceneObject


def write_objects_layer(path: str | Path, objects: list[SceneObject]) -> None:
    """``/World/Objects/<label>_<nn>`` (kind component, LabelsAPI ``class``, ``userProperties:semanticClass``,
    customData score / labels / framesSeen) and GeomSubsets (family ``object``) of ``/World/Scan/Mesh``."""
    layer = create_layer(path, "objects")
    stage = stage_for(layer)
    stage.OverridePrim("/World")
    UsdGeom.Scope.Define(stage, OBJECTS)
    mesh_prim = stage.OverridePrim(SCAN_MESH)
    for obj in objects:
        xform = UsdGeom.Xform.Define(stage, f"{OBJECTS}/{obj.name}")
        prim = xform.GetPrim()
        Usd.ModelAPI(prim).SetKind(Kind.Tokens.component)
        labels = UsdSemantics.LabelsAPI.Apply(prim, "class")
        labels.CreateLabelsAttr().Set(Vt.TokenArray([obj.label]))
        prim.CreateAttribute("userProperties:semanticClass", Sdf.ValueTypeNames.String, custom=True).Set(obj.label)
        prim.SetCustomData({
            "usdanim:score": round(obj.score, 4),
            "usdanim:labels": {k: round(v, 4) for k, v in obj.distribution.items()},
            "usdanim:framesSeen": obj.frames,
        })  # fmt: skip
        lo, hi = obj.points.min(axis=0), obj.points.max(axis=0)
        prim.CreateAttribute("usdanim:boundsMin", Sdf.ValueTypeNames.Float3, custom=True).Set(
            tuple(round(float(v), 4) for v in lo)
        )
        prim.CreateAttribute("usdanim:boundsMax", Sdf.ValueTypeNames.Float3, custom=True).Set(
            tuple(round(float(v), 4) for v in hi))  # fmt: skip
        subset = UsdGeom.Subset.Define(stage, f"{SCAN_MESH}/{obj.name}")
        subset.CreateElementTypeAttr(UsdGeom.Tokens.face)
        subset.CreateFamilyNameAttr(OBJECT_FAMILY)
        subset.CreateIndicesAttr(Vt.IntArray.FromNumpy(np.asarray(obj.faces, dtype=np.int32)))
        subset.GetPrim().CreateAttribute("usdanim:object", Sdf.ValueTypeNames.String, custom=True).Set(
            f"{OBJECTS}/{obj.name}"
        )
    UsdGeom.Subset.SetFamilyType(UsdGeom.Imageable(mesh_prim), OBJECT_FAMILY, UsdGeom.Tokens.nonOverlapping)
    typeless_to_over(layer)
    layer.Save()
