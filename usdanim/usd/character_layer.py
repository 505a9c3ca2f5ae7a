"""A shot's animation layer for a user's own character: the character asset (its top prim, holding the SkelRoot
and its materials) referenced, not copied, under ``/World/Avatar``, its joint names kept, and our SkelAnimation
bound to its Skeleton."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, Vt

from .layers import create_layer, stage_for, typeless_to_over
from .layout import AVATAR

ANIM_NAME = "UsdanimAnim"


def character_prim_path(skel_root_path: str) -> str:
    """Where the character asset's top prim lands: ``/World/Avatar/<its name>``."""
    return f"{AVATAR}/{Sdf.Path(skel_root_path).name}"


def write_character_layer(path: str | Path, character: Path, skel_root_path: str, skeleton_path: str,
                          joints: tuple[str, ...], rotations: np.ndarray, translations: np.ndarray,
                          meters_per_unit: float, final_dir: Path | None = None) -> None:  # fmt: skip
    """rotations (F, J, 4) quaternions (x, y, z, w) and translations (F, J, 3) in the character's skeleton
    space and units; the reference is written relative to ``final_dir`` (the folder the layer ends up in,
    its own by default) when it can be."""
    path = Path(path)
    layer = create_layer(path, "animation")
    frames = len(rotations)
    layer.startTimeCode = 0
    layer.endTimeCode = frames - 1
    stage = stage_for(layer)
    stage.OverridePrim("/World")
    avatar = UsdGeom.Xform.Define(stage, AVATAR)
    if abs(meters_per_unit - 1.0) > 1e-9:  # the character's units into the stage's metres
        avatar.AddScaleOp().Set(Gf.Vec3f(*(3 * [float(meters_per_unit)])))
    try:
        ref = os.path.relpath(character.resolve(), (final_dir or path.parent).resolve())
    except ValueError:  # another drive
        ref = str(character.resolve())
    holder = character_prim_path(skel_root_path)
    prim = stage.DefinePrim(holder)
    prim.GetReferences().AddReference(Sdf.Reference(ref.replace(os.sep, "/"), Sdf.Path(skel_root_path)))
    skel_in_shot = holder + skeleton_path[len(skel_root_path) :]
    animation = UsdSkel.Animation.Define(stage, f"{holder}/{ANIM_NAME}")
    animation.CreateJointsAttr(Vt.TokenArray(list(joints)))
    rot_attr = animation.CreateRotationsAttr()
    trans_attr = animation.CreateTranslationsAttr()
    scale_attr = animation.CreateScalesAttr()
    scales = Vt.Vec3hArray.FromNumpy(np.ones((len(joints), 3), dtype=np.float16))
    for f in range(frames):
        rot_attr.Set(Vt.QuatfArray.FromNumpy(rotations[f].astype(np.float32)), Usd.TimeCode(f))
        trans_attr.Set(Vt.Vec3fArray.FromNumpy(translations[f].astype(np.float32)), Usd.TimeCode(f))
        scale_attr.Set(scales, Usd.TimeCode(f))
    skel = stage.OverridePrim(skel_in_shot)
    UsdSkel.BindingAPI.Apply(skel).CreateAnimationSourceRel().SetTargets([animation.GetPath()])
    typeless_to_over(layer)
    # the referencing prim must stay a def (an over of nothing would not compose); the rest are overs
    layer.GetPrimAtPath(holder).specifier = Sdf.SpecifierDef
    layer.Save()
