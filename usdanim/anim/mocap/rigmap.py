"""Which joint of a rig is which: a rig's joint names → the avatar's canonical (Mixamo-style) joint names.

Known naming families: Mixamo (``mixamorig:LeftUpLeg``), MotionBuilder / HumanIK (``Character1_LeftUpLeg``),
Reallusion CC/iClone (``CC_Base_L_Thigh``), CMU ASF (``lfemur``), and glTF-style chains (CesiumMan's
``leg_joint_L_1``…): a chain rule names the joints that match it in order of depth.
"""

from __future__ import annotations

import re

import numpy as np

from ...errors import InputError

CANONICAL = ("Hips", "Spine", "Spine1", "Spine2", "Neck", "Head",
             "LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand", "RightShoulder", "RightArm", "RightForeArm",
             "RightHand", "LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase", "RightUpLeg", "RightLeg", "RightFoot",
             "RightToeBase")  # fmt: skip
REQUIRED = ("Hips", "LeftUpLeg", "LeftLeg", "LeftFoot", "RightUpLeg", "RightLeg", "RightFoot", "Head",
            "LeftArm", "LeftForeArm", "LeftHand", "RightArm", "RightForeArm", "RightHand")  # fmt: skip

_SIDED = {"Shoulder", "Arm", "ForeArm", "Hand", "UpLeg", "Leg", "Foot", "ToeBase"}
_CC = {"hip": "Hips", "waist": "Spine", "spine01": "Spine1", "spine02": "Spine2", "necktwist01": "Neck",
       "head": "Head", "clavicle": "Shoulder", "upperarm": "Arm", "forearm": "ForeArm", "hand": "Hand",
       "thigh": "UpLeg", "calf": "Leg", "foot": "Foot", "toebase": "ToeBase"}  # fmt: skip
_CMU = {"hips": "Hips", "hip": "Hips", "root": "Hips", "lowerback": "Spine", "upperback": "Spine1",
        "thorax": "Spine2", "lowerneck": "Neck", "head": "Head", "clavicle": "Shoulder", "humerus": "Arm",
        "radius": "ForeArm", "hand": "Hand", "wrist": "Hand", "femur": "UpLeg", "tibia": "Leg", "foot": "Foot",
        "toes": "ToeBase"}  # fmt: skip
# glTF-style chains: a pattern (with a side group where sided) → canonical names down the chain
_CHAINS = [
    (r"(?:.*_)?torso_joint_\d+", ("Hips", "Spine", "Spine2")),
    (r"(?:.*_)?neck_joint_\d+", ("Neck", "Head")),
    (r"(?:.*_)?arm_joint_(L|R)(?:_.*)?", ("Arm", "ForeArm", "Hand")),
    (r"(?:.*_)?leg_joint_(L|R)_\d+", ("UpLeg", "Leg", "Foot", "ToeBase")),
]
_SIDE = {"l": "Left", "r": "Right", "left": "Left", "right": "Right"}


def _strip(name: str) -> str:
    name = name.split(":")[-1].split("|")[-1]
    return re.sub(r"^(mixamorig_?|character\d*_|bip\d*_?)", "", name, flags=re.IGNORECASE)


def _one(name: str) -> str | None:
    """The canonical name of one joint from its name alone, or None."""
    bare = _strip(name)
    for canon in CANONICAL:
        if bare.lower() == canon.lower():
            return canon
    cc = re.fullmatch(r"cc_base_(?:(l|r)_)?([a-z0-9]+)", name, flags=re.IGNORECASE)
    if cc:
        side, part = cc.group(1), _CC.get(cc.group(2).lower())
        if part and (part in _SIDED) == bool(side):
            return (_SIDE[side.lower()] + part) if side else part
    cmu = re.fullmatch(r"(l|r)?([a-z]+)", bare.lower())
    if cmu and cmu.group(2) in _CMU:
        side, part = cmu.group(1), _CMU[cmu.group(2)]
        if (part in _SIDED) == bool(side):
            return (_SIDE[side] + part) if side else part
    return None


def map_joints(names: tuple[str, ...], parents: np.ndarray, source: str = "") -> dict[str, int]:
    """Canonical name → joint index for every joint of the rig that can be told. Raises InputError naming
    ``source`` when a joint retargeting needs (hips, legs, arms, head) cannot be found."""
    found: dict[str, int] = {}
    for i, name in enumerate(names):
        canon = _one(name)
        if canon and canon not in found:
            found[canon] = i
    depth = np.zeros(len(names), dtype=int)
    for i, p in enumerate(parents):
        depth[i] = depth[p] + 1 if p >= 0 else 0
    for pattern, chain in _CHAINS:
        groups: dict[str, list[int]] = {}
        for i, name in enumerate(names):
            m = re.fullmatch(pattern, name, flags=re.IGNORECASE)
            if m:
                groups.setdefault(m.group(1).lower() if m.groups() else "", []).append(i)
        for side, members in groups.items():
            members.sort(key=lambda i: depth[i])
            for canon, i in zip(chain, members, strict=False):
                full = (_SIDE[side] + canon) if side else canon
                found.setdefault(full, i)
    missing = [c for c in REQUIRED if c not in found]
    if missing:
        raise InputError(source or None, f"cannot tell which joint is the {missing[0]} (known rigs: Mixamo, "
                                         "Character1_*, CC_Base_*, CMU, glTF-style names)")  # fmt: skip
    return found
