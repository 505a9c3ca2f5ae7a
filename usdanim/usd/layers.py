"""One way to create and save layers: every layer gets defaultPrim, upAxis, metersPerUnit, time codes and
provenance (tool version and step), so that no writer can forget them."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade, Vt

from .. import __version__
from .layout import TIME_CODES_PER_SECOND


def create_layer(path: str | Path, step: str, extra: dict | None = None) -> Sdf.Layer:
    """A new, empty layer at ``path`` with the contract's metadata. ``step`` names the pipeline step."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    layer = Sdf.Layer.CreateNew(str(path))
    if layer is None:
        raise OSError(f"{path}: cannot create USD layer")
    layer.defaultPrim = "World"
    layer.timeCodesPerSecond = TIME_CODES_PER_SECOND
    layer.framesPerSecond = TIME_CODES_PER_SECOND
    data = {"usdanim:version": __version__, "usdanim:step": step}
    data.update(extra or {})
    layer.customLayerData = data
    # upAxis and metersPerUnit are stage metadata; author them on the layer's pseudo-root.
    layer.pseudoRoot.SetInfo(UsdGeom.Tokens.upAxis, UsdGeom.Tokens.y)
    layer.pseudoRoot.SetInfo(UsdGeom.Tokens.metersPerUnit, 1.0)
    return layer


def stage_for(layer: Sdf.Layer) -> Usd.Stage:
    """A stage editing ``layer`` (no session layer), for the UsdGeom authoring API."""
    return Usd.Stage.Open(layer, Usd.Stage.LoadNone)


def define_triangle_mesh(stage: Usd.Stage, path: str, vertices: np.ndarray, faces: np.ndarray) -> UsdGeom.Mesh:
    """A ``Mesh`` of triangles (float32 points, no subdivision, extent authored)."""
    mesh = UsdGeom.Mesh.Define(stage, path)
    points = np.asarray(vertices, dtype=np.float32)
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(points))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(faces), 3, dtype=np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(np.asarray(faces, dtype=np.int32).ravel()))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    lo, hi = points.min(axis=0), points.max(axis=0)
    mesh.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*lo.tolist()), Gf.Vec3f(*hi.tolist())]))
    return mesh


def preview_material(stage: Usd.Stage, path: str, colour: tuple[float, float, float] | None = None,
                     roughness: float = 0.9) -> UsdShade.Material:  # fmt: skip
    """A ``UsdPreviewSurface`` material at ``path``, its diffuse colour the mesh's ``displayColor`` primvar (through a
    ``UsdPrimvarReader_float3``), or the linear ``colour`` when given. Blender's importer makes it a Principled BSDF
    fed by the mesh's colour attribute, so Material Preview and renders show the scan's colours."""
    parent = stage.GetPrimAtPath(path.rsplit("/", 1)[0])
    if not parent:
        UsdGeom.Scope.Define(stage, path.rsplit("/", 1)[0])
    material = UsdShade.Material.Define(stage, path)
    surface = UsdShade.Shader.Define(stage, f"{path}/Surface")
    surface.CreateIdAttr("UsdPreviewSurface")
    diffuse = surface.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f)
    if colour is None:
        reader = UsdShade.Shader.Define(stage, f"{path}/DisplayColor")
        reader.CreateIdAttr("UsdPrimvarReader_float3")
        reader.CreateInput("varname", Sdf.ValueTypeNames.String).Set("displayColor")
        reader.CreateInput("fallback", Sdf.ValueTypeNames.Float3).Set(Gf.Vec3f(0.5, 0.5, 0.5))
        diffuse.ConnectToSource(reader.ConnectableAPI(), "result", UsdShade.AttributeType.Output,
                                Sdf.ValueTypeNames.Float3)  # fmt: skip
    else:
        diffuse.Set(Gf.Vec3f(*colour))
    surface.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(roughness)
    material.CreateSurfaceOutput().ConnectToSource(surface.ConnectableAPI(), "surface")
    return material


def bind_material(prim: Usd.Prim, material: UsdShade.Material) -> None:
    UsdShade.MaterialBindingAPI.Apply(prim).Bind(material)


def typeless_to_over(layer: Sdf.Layer, path: str = "/World") -> None:
    """Prims this layer only adds to (no type here) become ``over``s, never re-definitions: UsdGeom's Define
    turns missing ancestors into typeless ``def``s."""

    def visit(spec: Sdf.PrimSpec | None) -> None:
        if spec is None:
            return
        if not spec.typeName:
            spec.specifier = Sdf.SpecifierOver
        for child in spec.nameChildren:
            visit(child)

    visit(layer.GetPrimAtPath(path))
