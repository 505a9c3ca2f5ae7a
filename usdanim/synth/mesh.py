"""Flatten a ``Room`` into one triangle mesh with per-face ownership, the form the renderer and ground truth use."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .layout import Room


@dataclass
class RoomMesh:
    """One mesh of the whole room, room frame (Y-up, metres).

    vertices: (n, 3) float64. faces: (m, 3) int64. face_material: (m,) int32 into ``materials``.
    face_owner: (m,) int32, the index of the owning element in ``owners`` (structure first, then objects).
    owners: list of (label, kind) with kind ``"structure"`` or ``"object"``; object k of the room has the
    instance id ``k + 1``. owner_faces: (len(owners), 2) int64, first face and face count of each owner
    (faces of one owner are contiguous).
    """

    vertices: np.ndarray
    faces: np.ndarray
    face_material: np.ndarray
    face_owner: np.ndarray
    owners: list[tuple[str, str]]
    owner_faces: np.ndarray

    def instance_of_owner(self) -> np.ndarray:
        """(len(owners),) int32: 0 for structure, 1..N for objects in order."""
        ids = np.zeros(len(self.owners), dtype=np.int32)
        k = 0
        for i, (_, kind) in enumerate(self.owners):
            if kind == "object":
                k += 1
                ids[i] = k
        return ids


def room_mesh(room: Room) -> RoomMesh:
    """Concatenate every part of every element of ``room``."""
    verts, faces, mats, owner_of_face = [], [], [], []
    owners: list[tuple[str, str]] = []
    owner_faces = []
    offset = 0
    face_count = 0
    elements = [(o, "structure") for o in room.structure] + [(o, "object") for o in room.objects]
    for index, (element, kind) in enumerate(elements):
        owners.append((element.label, kind))
        first = face_count
        for part in element.parts:
            verts.append(part.vertices)
            faces.append(part.faces + offset)
            mats.append(np.full(len(part.faces), part.material, dtype=np.int32))
            owner_of_face.append(np.full(len(part.faces), index, dtype=np.int32))
            offset += len(part.vertices)
            face_count += len(part.faces)
        owner_faces.append((first, face_count - first))
    return RoomMesh(
        np.vstack(verts),
        np.vstack(faces).astype(np.int64),
        np.concatenate(mats),
        np.concatenate(owner_of_face),
        owners,
        np.array(owner_faces, dtype=np.int64),
    )
