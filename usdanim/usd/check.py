"""``usdanim check``: every UsdValidation validator plus our contract (../shared/DESIGN.md).

Each problem is one line ``<prim or layer>: <what is wrong>``.
"""

from __future__ import annotations

import numpy as np
from pxr import Kind, Sdf, Usd, UsdGeom, UsdSemantics, UsdSkel, UsdValidation

from .character_layer import ANIM_NAME
from .layout import AVATAR, OBJECTS, TIME_CODES_PER_SECOND, WORLD


def usd_validation(stage: Usd.Stage) -> list[str]:
    """Every registered UsdValidation validator (the ones that ship with usd-core)."""
    registry = UsdValidation.ValidationRegistry()
    # packaging validators judge .usdz archives, not a folder of layers
    validators = [v for v in registry.GetOrLoadAllValidators()
                  if "Package" not in v.GetMetadata().name and "Usdz" not in v.GetMetadata().name]  # fmt: skip
    errors = UsdValidation.ValidationContext(validators).Validate(stage)
    out = []
    for e in errors:
        sites = [str(s.GetPrim().GetPath()) if s.IsPrim() else str(s.GetLayer().identifier) if s.GetLayer() else ""
                 for s in e.GetSites()]  # fmt: skip
        out.append(f"{', '.join(sites) or 'stage'}: {e.GetName()}: {e.GetMessage()}")
    return out


def _layers(stage: Usd.Stage) -> list[Sdf.Layer]:
    return [layer for layer in stage.GetLayerStack(includeSessionLayers=False)]


def contract(stage: Usd.Stage) -> list[str]:
    """Our contract: metadata of every layer, /World, meshes, skinning, semantic labels."""
    out: list[str] = []
    for layer in _layers(stage):
        name = layer.identifier
        if layer.pseudoRoot.GetInfo("upAxis") != "Y":
            out.append(f"{name}: upAxis is not Y")
        if layer.pseudoRoot.GetInfo("metersPerUnit") != 1.0:
            out.append(f"{name}: metersPerUnit is not 1")
        if layer.timeCodesPerSecond != TIME_CODES_PER_SECOND:
            out.append(f"{name}: timeCodesPerSecond is {layer.timeCodesPerSecond:g}, not 30")
        if layer.defaultPrim != "World":
            out.append(f"{name}: defaultPrim is not World")
    world = stage.GetPrimAtPath(WORLD)
    if not world or not world.IsA(UsdGeom.Xform):
        out.append(f"{WORLD}: missing or not an Xform")
    elif Usd.ModelAPI(world).GetKind() != Kind.Tokens.assembly:
        out.append(f"{WORLD}: kind is not assembly")
    for prim in stage.Traverse():
        path = str(prim.GetPath())
        if prim.IsA(UsdGeom.Mesh):
            mesh = UsdGeom.Mesh(prim)
            counts = mesh.GetFaceVertexCountsAttr().Get()
            indices = mesh.GetFaceVertexIndicesAttr().Get()
            points = mesh.GetPointsAttr().Get()
            if counts is None or indices is None or points is None:
                out.append(f"{path}: mesh without points or topology")
                continue
            ok, why = UsdGeom.Mesh.ValidateTopology(indices, counts, len(points))
            if not ok:
                out.append(f"{path}: {why}")
            if prim.HasAPI(UsdSkel.BindingAPI):
                out += _skinning(prim, len(points))
        if prim.GetParent() and str(prim.GetParent().GetPath()) == OBJECTS:
            labels = UsdSemantics.LabelsAPI(prim, "class").GetLabelsAttr().Get() if prim.HasAPI(
                UsdSemantics.LabelsAPI, "class") else None  # fmt: skip
            if not labels:
                out.append(f"{path}: no semantics:labels:class")
            if not prim.GetAttribute("userProperties:semanticClass").Get():
                out.append(f"{path}: no userProperties:semanticClass")
            name = prim.GetName()
            if not (prim.GetChild(f"{name}_scan") or prim.GetChild(f"{name}_proxy")):
                out.append(f"{path}: neither its scan faces ({name}_scan) nor its proxy ({name}_proxy)")
        if prim.IsA(UsdGeom.Subset):
            subset = UsdGeom.Subset(prim)
            parent = prim.GetParent()
            n_faces = len(UsdGeom.Mesh(parent).GetFaceVertexCountsAttr().Get() or []) if parent.IsA(UsdGeom.Mesh) else 0
            idx = np.asarray(subset.GetIndicesAttr().Get() or [], dtype=np.int64)
            if len(idx) and (idx.min() < 0 or idx.max() >= n_faces):
                out.append(f"{path}: subset indices outside the mesh's {n_faces} faces")
    return out


def _skinning(prim: Usd.Prim, n_points: int) -> list[str]:
    path = str(prim.GetPath())
    binding = UsdSkel.BindingAPI(prim)
    indices_pv, weights_pv = binding.GetJointIndicesPrimvar(), binding.GetJointWeightsPrimvar()
    if not indices_pv or not weights_pv:
        return [f"{path}: skinned mesh without jointIndices / jointWeights"]
    k = indices_pv.GetElementSize()
    indices = np.asarray(indices_pv.Get(), dtype=np.int64)
    weights = np.asarray(weights_pv.Get(), dtype=np.float64)
    out = []
    if weights_pv.GetElementSize() != k:
        out.append(f"{path}: jointIndices and jointWeights element sizes differ")
    if indices_pv.GetInterpolation() == UsdGeom.Tokens.vertex and len(indices) != n_points * k:
        out.append(f"{path}: jointIndices has {len(indices)} values, not {n_points} points × {k}")
    if len(weights) != len(indices):
        out.append(f"{path}: jointWeights has {len(weights)} values, jointIndices {len(indices)}")
        return out
    if k > 4:
        out.append(f"{path}: {k} influences per vertex (at most 4)")
    per = indices.reshape(-1, k)
    w = weights.reshape(-1, k)
    dup = np.zeros(len(per), dtype=bool)
    for a in range(k):
        for b in range(a + 1, k):  # a zero-weight pad (glTF exports) is no second listing
            dup |= (per[:, a] == per[:, b]) & (w[:, a] > 0) & (w[:, b] > 0)
    if dup.any():
        out.append(f"{path}: {int(dup.sum())} vertices list a joint twice")
    skel = binding.GetInheritedSkeleton()
    if skel:
        n_joints = len(skel.GetJointsAttr().Get() or [])
        if len(per) and (per.min() < 0 or per.max() >= n_joints):
            out.append(f"{path}: joint indices outside the skeleton's {n_joints} joints")
    else:
        out.append(f"{path}: no skeleton bound")
    if len(w) and np.abs(w.sum(axis=1) - 1).max() > 1e-3:
        out.append(f"{path}: joint weights do not sum to 1")
    return out


def referenced_assets(stage: Usd.Stage) -> list[str]:
    """Prim paths under /World/Avatar that reference a user's character asset (its content is theirs)."""
    avatar = stage.GetPrimAtPath(AVATAR)
    if not avatar:
        return []
    return [str(p.GetPath()) for p in avatar.GetChildren() if p.HasAuthoredReferences()]


def check_split(stage: Usd.Stage) -> tuple[list[str], list[str]]:
    """(problems in our layers, problems inside a referenced character asset: the user's, reported only)."""
    problems = usd_validation(stage) + contract(stage)
    assets = referenced_assets(stage)
    ours = [p for p in problems if not any(a + "/" in p for a in assets) or f"/{ANIM_NAME}" in p]
    return ours, [p for p in problems if p not in ours]


def check(stage: Usd.Stage) -> list[str]:
    return check_split(stage)[0]
