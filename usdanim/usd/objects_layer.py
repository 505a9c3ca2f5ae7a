"""``layers/objects.usda``: one Xform per object instance with semantic labels (its scan faces are a mesh of its
own, ``<name>_scan``, in the scan layer)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from pxr import Kind, Sdf, Usd, UsdGeom, UsdSemantics, Vt

from .layers import create_layer, stage_for, typeless_to_over
from .layout import OBJECTS

if TYPE_CHECKING:  # the steps' data types, for annotations only: usd/ imports no step
    from ..objects.scene_objects import SceneObject


def write_objects_layer(path: str | Path, objects: list[SceneObject]) -> None:
    """``/World/Objects/<label>_<nn>`` (kind component, LabelsAPI ``class``, ``userProperties:semanticClass``,
    customData score / labels / framesSeen, bounds)."""
    layer = create_layer(path, "objects")
    stage = stage_for(layer)
    stage.OverridePrim("/World")
    UsdGeom.Scope.Define(stage, OBJECTS)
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
    typeless_to_over(layer)
    layer.Save()
