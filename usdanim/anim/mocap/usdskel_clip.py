"""UsdSkel animations (``.usd``, ``.usda``, ``.usdc``, ``.usdz``) into a :class:`Capture`, and a UsdSkel
character's skeleton for retargeting onto it.

The skeleton's rest transforms (or, where absent, its bind transforms made local) are the rest pose; the prims
above the skeleton (a glTF export's ``Z_UP`` transform, say) and the stage's metersPerUnit are folded into the
roots so that positions are metres in the stage's world. Joints the animation leaves out keep their rest pose.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pxr import Gf, Usd, UsdGeom, UsdSkel

from ...errors import InputError
from .capture import Capture


@dataclass
class UsdSkeleton:
    """A character's skeleton: joint paths (J,), names (last path element), parents (J,), rest local
    rotations (J, 4) and translations (J, 3) in the stage's units, and the prim paths of the Skeleton and its
    SkelRoot. ``root_world`` (4, 4) is the row-vector matrix from the skeleton's space to the world (stage
    units); ``meters_per_unit`` the stage's."""

    paths: tuple[str, ...]
    names: tuple[str, ...]
    parents: np.ndarray
    rest_rotations: np.ndarray
    rest_translations: np.ndarray
    skeleton_path: str
    skel_root_path: str
    root_world: np.ndarray
    meters_per_unit: float


def _open(path: Path) -> Usd.Stage:
    if not path.is_file():
        raise InputError(path, "no such file")
    try:
        stage = Usd.Stage.Open(str(path))
    except Exception as err:  # pxr raises Tf errors of its own type
        raise InputError(path, f"not a USD file USD can open ({str(err).splitlines()[0][:120]})") from None
    if stage is None:
        raise InputError(path, "not a USD file USD can open")
    return stage


def _skeleton_prim(path: Path, stage: Usd.Stage) -> UsdSkel.Skeleton:
    skeletons = [UsdSkel.Skeleton(p) for p in stage.Traverse() if p.IsA(UsdSkel.Skeleton)]
    if not skeletons:
        raise InputError(path, "has no UsdSkel Skeleton")
    return skeletons[0]


def _decompose(matrices) -> tuple[np.ndarray, np.ndarray]:
    rots, trans = [], []
    for m in matrices:
        m = Gf.Matrix4d(m)
        t = m.ExtractTranslation()
        q = m.RemoveScaleShear().ExtractRotationQuat()
        rots.append([*q.GetImaginary(), q.GetReal()])
        trans.append([t[0], t[1], t[2]])
    return np.array(rots, dtype=np.float64), np.array(trans, dtype=np.float64)


def read_skeleton(path: str | Path, relative_to_asset: bool = False) -> tuple[Usd.Stage, UsdSkeleton]:
    """The first Skeleton of the file at ``path`` (the stage is returned too: keep it while using prims).
    ``relative_to_asset``: ``skel_root_path`` becomes the asset's top prim above the SkelRoot (its default
    prim: what a reference to the asset brings along, materials included)."""
    path = Path(path)
    stage = _open(path)
    skel = _skeleton_prim(path, stage)
    joints = [str(j) for j in (skel.GetJointsAttr().Get() or [])]
    if not joints:
        raise InputError(path, f"{skel.GetPath()} lists no joints")
    topology = UsdSkel.Topology(joints)
    ok, why = topology.Validate()
    if not ok:
        raise InputError(path, f"{skel.GetPath()}: joint hierarchy is invalid ({why})")
    parents = np.array(topology.GetParentIndices(), dtype=int)
    rest = skel.GetRestTransformsAttr().Get()
    if rest is None or len(rest) != len(joints):
        bind = skel.GetBindTransformsAttr().Get()
        if bind is None or len(bind) != len(joints):
            raise InputError(path, f"{skel.GetPath()} has neither rest nor bind transforms for its joints")
        bind = [Gf.Matrix4d(m) for m in bind]
        rest = [bind[i] if p < 0 else bind[i] * bind[p].GetInverse() for i, p in enumerate(parents)]
    rot, trans = _decompose(rest)
    mpu = UsdGeom.GetStageMetersPerUnit(stage) or 1.0
    xf = np.array(UsdGeom.Xformable(skel.GetPrim()).ComputeLocalToWorldTransform(Usd.TimeCode.Default()))
    root = skel.GetPrim()
    while root and not root.IsA(UsdSkel.Root):
        root = root.GetParent()
    if relative_to_asset:
        if not root:
            raise InputError(path, f"{skel.GetPath()} is not under a SkelRoot")
        while root.GetParent() and not root.GetParent().IsPseudoRoot():
            root = root.GetParent()
    names = tuple(j.split("/")[-1] for j in joints)
    return stage, UsdSkeleton(tuple(joints), names, parents, rot, trans, str(skel.GetPath()),
                              str(root.GetPath()) if root else "", xf, float(mpu))  # fmt: skip


def fold_world(sk: UsdSkeleton, rot: np.ndarray, trans: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Local transforms (F, J, 4) / (F, J, 3) in the skeleton's space and stage units → the same with the roots
    in world axes and every translation in metres (a uniform scale above the skeleton folded in)."""
    from scipy.spatial.transform import Rotation as R

    m = sk.root_world
    scale = float(np.cbrt(abs(np.linalg.det(m[:3, :3])))) or 1.0
    lin = m[:3, :3] / scale  # row vectors: p_world = p @ m[:3, :3] + m[3, :3]
    world_rot = R.from_matrix(lin.T)
    rot, trans = rot.copy(), trans * scale * sk.meters_per_unit
    for i in np.flatnonzero(sk.parents < 0):
        rot[:, i] = (world_rot * R.from_quat(rot[:, i])).as_quat()
        trans[:, i] = trans[:, i] @ lin + m[3, :3] * sk.meters_per_unit
    return rot, trans


def read_usd_clip(path: str | Path) -> Capture:
    """The SkelAnimation that the file's first Skeleton plays (its ``skel:animationSource``, else the first
    SkelAnimation in the file), sampled at every time code from the stage's start to its end."""
    path = Path(path)
    stage, sk = read_skeleton(path)
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath(sk.skeleton_path))
    anim_prim = None
    source = UsdSkel.BindingAPI(skel.GetPrim()).GetAnimationSourceRel().GetTargets()
    if source:
        anim_prim = stage.GetPrimAtPath(source[0])
    if anim_prim is None or not anim_prim.IsA(UsdSkel.Animation):
        anims = [p for p in stage.Traverse() if p.IsA(UsdSkel.Animation)]
        if not anims:
            raise InputError(path, "has a Skeleton but no SkelAnimation")
        anim_prim = anims[0]
    anim = UsdSkel.Animation(anim_prim)
    anim_joints = [str(j) for j in (anim.GetJointsAttr().Get() or [])]
    index = {j: i for i, j in enumerate(sk.paths)}
    missing = [j for j in anim_joints if j not in index]
    if missing:
        raise InputError(path, f"{anim_prim.GetPath()} animates joint {missing[0]!r} the skeleton lacks")
    times = sorted(set(anim.GetRotationsAttr().GetTimeSamples()) | set(anim.GetTranslationsAttr().GetTimeSamples()))
    if not times:
        raise InputError(path, f"{anim_prim.GetPath()} has no time samples: zero frames")
    start, end = int(np.floor(times[0])), int(np.ceil(times[-1]))
    n = end - start + 1
    cols = [index[j] for j in anim_joints]
    rot = np.repeat(sk.rest_rotations[None], n, axis=0)
    trans = np.repeat(sk.rest_translations[None], n, axis=0)
    for k, t in enumerate(range(start, end + 1)):
        q = anim.GetRotationsAttr().Get(Usd.TimeCode(t))
        if q is not None and len(q):
            if len(q) != len(cols):
                raise InputError(path, f"time {t}: {len(q)} rotations for {len(cols)} joints")
            rot[k, cols] = [[*x.GetImaginary(), x.GetReal()] for x in q]
        tr = anim.GetTranslationsAttr().Get(Usd.TimeCode(t))
        if tr is not None and len(tr):
            if len(tr) != len(cols):
                raise InputError(path, f"time {t}: {len(tr)} translations for {len(cols)} joints")
            trans[k, cols] = np.array(tr, dtype=np.float64)
    if not (np.isfinite(rot).all() and np.isfinite(trans).all()):
        raise InputError(path, f"{anim_prim.GetPath()}: NaN or infinite joint samples")
    rot /= np.linalg.norm(rot, axis=-1, keepdims=True)
    rest_rot, rest_trans = fold_world(sk, sk.rest_rotations[None], sk.rest_translations[None])
    rot, trans = fold_world(sk, rot, trans)
    fps = stage.GetTimeCodesPerSecond() or 24.0
    return Capture(sk.names, sk.parents, rest_trans[0], rest_rot[0], rot, trans, float(fps), str(path))
