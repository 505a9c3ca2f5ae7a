"""A shot: ``shots/NAME.usda`` (root over ``../scene.usda``), ``shots/NAME/strokes.usda`` (the strokes and
their 3D trajectories) and ``shots/NAME/animation.usda`` (SkelRoot, Skeleton, SkelAnimation, skinned Body)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, Vt

from .layers import bind_material, create_layer, define_triangle_mesh, preview_material, stage_for, typeless_to_over
from .layout import AVATAR, BODY_MATERIAL, SKETCH, TIME_CODES_PER_SECOND

if TYPE_CHECKING:  # the steps' data types, for annotations only: usd/ imports no step
    from ..anim.compose import Animation
    from ..anim.skeleton import Body, Skeleton


@dataclass
class StrokeRecord:
    """What the strokes layer keeps of a stroke: its 3D path (n, 3), screen points (m, 2), motion, score and
    the first and last frame of its motion."""

    path: np.ndarray
    screen: np.ndarray
    motion: str
    score: float
    frames: tuple[int, int]


def write_strokes_layer(path: str | Path, strokes: list[StrokeRecord]) -> None:
    layer = create_layer(path, "strokes")
    stage = stage_for(layer)
    stage.OverridePrim("/World")
    UsdGeom.Xform.Define(stage, SKETCH)
    for i, s in enumerate(strokes):
        curve = UsdGeom.BasisCurves.Define(stage, f"{SKETCH}/Stroke_{i:02d}")
        curve.CreateTypeAttr(UsdGeom.Tokens.linear)
        pts = s.path.astype(np.float32)
        curve.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts))
        curve.CreateCurveVertexCountsAttr(Vt.IntArray([len(pts)]))
        curve.CreateWidthsAttr(Vt.FloatArray([0.02]))
        curve.SetWidthsInterpolation(UsdGeom.Tokens.constant)
        curve.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*pts.min(0).tolist()), Gf.Vec3f(*pts.max(0).tolist())]))
        prim = curve.GetPrim()
        prim.CreateAttribute("usdanim:motion", Sdf.ValueTypeNames.Token, custom=True).Set(s.motion)
        prim.CreateAttribute("usdanim:screenPoints", Sdf.ValueTypeNames.Float2Array, custom=True).Set(
            Vt.Vec2fArray.FromNumpy(s.screen.astype(np.float32)))  # fmt: skip
        prim.CreateAttribute("usdanim:frameRange", Sdf.ValueTypeNames.Int2, custom=True).Set(Gf.Vec2i(*s.frames))
        prim.CreateAttribute("usdanim:score", Sdf.ValueTypeNames.Float, custom=True).Set(round(float(s.score), 4))
    typeless_to_over(layer)
    layer.Save()


def write_animation_layer(path: str | Path, skel: Skeleton, body: Body, anim: Animation) -> None:
    layer = create_layer(path, "animation")
    layer.startTimeCode = 0
    layer.endTimeCode = anim.frames - 1
    stage = stage_for(layer)
    stage.OverridePrim("/World")
    root = UsdSkel.Root.Define(stage, AVATAR)
    skeleton = UsdSkel.Skeleton.Define(stage, f"{AVATAR}/Skeleton")
    joints = Vt.TokenArray(skel.paths())
    skeleton.CreateJointsAttr(joints)
    rest = skel.rest_world()
    bind = [Gf.Matrix4d().SetTranslate(Gf.Vec3d(*p)) for p in rest.tolist()]
    local = [Gf.Matrix4d().SetTranslate(Gf.Vec3d(*o)) for o in skel.offsets.tolist()]
    skeleton.CreateBindTransformsAttr(Vt.Matrix4dArray(bind))
    skeleton.CreateRestTransformsAttr(Vt.Matrix4dArray(local))
    animation = UsdSkel.Animation.Define(stage, f"{AVATAR}/Anim")
    animation.CreateJointsAttr(joints)
    rot_attr = animation.CreateRotationsAttr()
    trans_attr = animation.CreateTranslationsAttr()
    scale_attr = animation.CreateScalesAttr()
    scales = Vt.Vec3hArray.FromNumpy(np.ones((len(skel.names), 3), dtype=np.float16))
    offsets = skel.offsets.astype(np.float32)
    for f in range(anim.frames):
        translations = offsets.copy()
        translations[0] = anim.root[f]
        rot_attr.Set(Vt.QuatfArray.FromNumpy(anim.rotations[f].astype(np.float32)), Usd.TimeCode(f))
        trans_attr.Set(Vt.Vec3fArray.FromNumpy(translations), Usd.TimeCode(f))
        scale_attr.Set(scales, Usd.TimeCode(f))
    binding = UsdSkel.BindingAPI.Apply(skeleton.GetPrim())
    binding.CreateAnimationSourceRel().SetTargets([animation.GetPath()])
    mesh = define_triangle_mesh(stage, f"{AVATAR}/Body", body.points, body.faces)
    body_colour = (0.85, 0.45, 0.2)
    mesh.CreateDisplayColorPrimvar(UsdGeom.Tokens.constant).Set(Vt.Vec3fArray([Gf.Vec3f(*body_colour)]))
    bind_material(mesh.GetPrim(), preview_material(stage, BODY_MATERIAL, body_colour, roughness=0.6))
    # the body's extent over the whole shot (its rest extent would be wrong once it moves)
    lo, hi = anim.root.min(axis=0) - 1.2, anim.root.max(axis=0) + 1.2
    mesh.GetExtentAttr().Set(Vt.Vec3fArray([Gf.Vec3f(*lo.tolist()), Gf.Vec3f(*hi.tolist())]))
    mesh_binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    mesh_binding.CreateSkeletonRel().SetTargets([skeleton.GetPath()])
    k = body.joint_indices.shape[1]
    mesh_binding.CreateJointIndicesPrimvar(False, k).Set(Vt.IntArray.FromNumpy(body.joint_indices.ravel()))
    mesh_binding.CreateJointWeightsPrimvar(False, k).Set(Vt.FloatArray.FromNumpy(body.joint_weights.ravel()))
    mesh_binding.CreateGeomBindTransformAttr(Gf.Matrix4d(1.0))
    UsdSkel.BindingAPI.Apply(root.GetPrim())
    typeless_to_over(layer)
    layer.Save()


def write_shot_root(path: str | Path, frames: int, strokes_file: str, animation_file: str, extra: dict) -> None:
    layer = create_layer(path, "sketch", extra)
    layer.framesPerSecond = TIME_CODES_PER_SECOND
    layer.startTimeCode = 0
    layer.endTimeCode = max(frames - 1, 0)
    layer.subLayerPaths = [animation_file, strokes_file, "../scene.usda"]
    layer.Save()
