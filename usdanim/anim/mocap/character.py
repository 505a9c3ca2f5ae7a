"""A user's UsdSkel character driven by the shot: the avatar's composed animation retargeted onto the
character's own skeleton, sized by leg length.

The composition runs for the avatar on the paths magnified by 1 / ``ratio`` (``ratio``: the character's leg
length over the avatar's), then the avatar's joints are retargeted onto the character with its hips motion
scaled back by that ratio: the character walks the sketched paths at its own size, its planted feet held,
its air time the formula's. Output joint transforms are in the character's skeleton space and units, for a SkelAnimation
beside the referenced SkelRoot.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pxr import Usd
from scipy.spatial.transform import Rotation as R

from ..skeleton import ANKLE_HEIGHT, Skeleton, skeleton
from .capture import posed
from .retarget import Rig, leg_length, retarget
from .rigmap import map_joints
from .usdskel_clip import UsdSkeleton, fold_world, read_skeleton


@dataclass
class Character:
    """The character file, its skeleton (``skel_root_path``: the asset's top prim, what the shot references),
    the retargeting rig (roots in world axes, metres) and ``ratio`` = its leg length / the avatar's."""

    path: Path
    skeleton: UsdSkeleton
    rig: Rig
    ratio: float
    sole_lift: float = 0.0  # m to raise the hips so the character's soles, not its ankle joints, meet the ground


def load_character(path: str | Path) -> Character:
    """Read the character at ``path`` (.usd/.usda/.usdc/.usdz with a Skeleton under a SkelRoot). Raises
    InputError naming the file when it has no skeleton or its joints cannot be told apart."""
    path = Path(path)
    stage, sk = read_skeleton(path, relative_to_asset=True)
    map_joints(sk.names, sk.parents, str(path))
    rot, trans = fold_world(sk, sk.rest_rotations[None], sk.rest_translations[None])
    rig = Rig(sk.names, sk.parents, rot[0], trans[0])
    avatar = skeleton()
    ratio = leg_length(rig.rest_world()[1], map_joints(sk.names, sk.parents)) / leg_length(
        avatar.rest_world(), map_joints(avatar.names, avatar.parents))  # fmt: skip
    ankle = min(rig.rest_world()[1][map_joints(sk.names, sk.parents)[f"{s}Foot"], 1] for s in ("Left", "Right"))
    sole = _rest_mesh_bottom(stage, sk)
    lift = 0.0 if sole is None else (ankle - sole) - ANKLE_HEIGHT * ratio
    return Character(path, sk, rig, float(ratio), float(lift))


def _rest_mesh_bottom(stage, sk: UsdSkeleton) -> float | None:
    """Height (world, m) of the lowest point of the character's skinned mesh in its bind pose, or None."""
    from pxr import UsdGeom, UsdSkel

    root = stage.GetPrimAtPath(sk.skel_root_path)
    cache = UsdSkel.Cache()
    for prim in [p for p in stage.Traverse() if p.IsA(UsdSkel.Root) and p.GetPath().HasPrefix(root.GetPath())]:
        skel_root = UsdSkel.Root(prim)
        cache.Populate(skel_root, Usd.TraverseInstanceProxies())
        for binding in cache.ComputeSkelBindings(skel_root, Usd.TraverseInstanceProxies()):
            for target in binding.GetSkinningTargets():
                mesh_prim = target.GetPrim()
                points = np.asarray(UsdGeom.Mesh(mesh_prim).GetPointsAttr().Get() or [], dtype=np.float64)
                if not len(points):
                    continue
                bind = np.array(target.GetGeomBindTransform(), dtype=np.float64)
                p = np.hstack([points, np.ones((len(points), 1))]) @ bind @ sk.root_world
                return float(p[:, 1].min() * sk.meters_per_unit)
    return None


def drive(character: Character, skel: Skeleton, root: np.ndarray, rotations: np.ndarray):
    """The avatar's animation (root (F, 3), rotations (F, J, 4), composed on paths magnified by 1 / ratio) →
    the character's joint rotations (F, Jc, 4) and translations (F, Jc, 3), skeleton space, stage units."""
    _, pos = posed(skel.parents, skel.offsets, root, rotations)
    c_root, local = retarget(skel.names, skel.parents, pos, character.rig, "the avatar", skel.rest_world())
    c_root = c_root + [0.0, character.sole_lift, 0.0]
    sk = character.skeleton
    frames = len(root)
    translations = np.repeat(sk.rest_translations[None], frames, 0).astype(np.float64)
    m = sk.root_world
    scale = float(np.cbrt(abs(np.linalg.det(m[:3, :3])))) or 1.0
    lin = m[:3, :3] / scale
    to_skel = R.from_matrix(lin.T).inv()
    mpu = sk.meters_per_unit
    for i in np.flatnonzero(sk.parents < 0):
        local[:, i] = (to_skel * R.from_quat(local[:, i])).as_quat()
        world = c_root if i == 0 else None
        if world is None:  # another root: keep its rest place
            continue
        translations[:, i] = ((world - m[3, :3] * mpu) / (scale * mpu)) @ lin.T
    return local, translations
