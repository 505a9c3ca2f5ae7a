"""Deterministic binary PLY writing (little endian) for ground-truth meshes and point sets."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..atomic import write_bytes


def write_mesh_ply(
    path: str | Path, vertices: np.ndarray, colors: np.ndarray, faces: np.ndarray, face_instance: np.ndarray
) -> None:
    """Mesh PLY: vertex x y z (float32) red green blue (uchar); face vertex_indices (uchar count, int) and
    ``instance`` (int: 0 for room structure, k for object k)."""
    n, m = len(vertices), len(faces)
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment usdanim synth ground truth\n"
        f"element vertex {n}\nproperty float x\nproperty float y\nproperty float z\n"
        "property uchar red\nproperty uchar green\nproperty uchar blue\n"
        f"element face {m}\nproperty list uchar int vertex_indices\nproperty int instance\nend_header\n"
    )
    vtype = np.dtype([("p", "<f4", 3), ("c", "u1", 3)])
    v = np.empty(n, dtype=vtype)
    v["p"], v["c"] = vertices, colors
    ftype = np.dtype([("k", "u1"), ("i", "<i4", 3), ("inst", "<i4")])
    f = np.empty(m, dtype=ftype)
    f["k"], f["i"], f["inst"] = 3, faces, face_instance
    write_bytes(path, header.encode("ascii") + v.tobytes() + f.tobytes())


def write_points_ply(path: str | Path, points: np.ndarray) -> None:
    """Point PLY: vertex x y z float32."""
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment usdanim synth ground truth\n"
        f"element vertex {len(points)}\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
    )
    write_bytes(path, header.encode("ascii") + np.ascontiguousarray(points, dtype="<f4").tobytes())


def read_ply(path: str | Path) -> dict[str, np.ndarray]:
    """Read a PLY written by this module: ``vertices``, and ``colors``, ``faces``, ``instance`` if present."""
    data = Path(path).read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode("ascii").splitlines()
    counts = {line.split()[1]: int(line.split()[2]) for line in header if line.startswith("element")}
    has_color = any("red" in line for line in header)
    vtype = np.dtype([("p", "<f4", 3), ("c", "u1", 3)]) if has_color else np.dtype([("p", "<f4", 3)])
    n = counts["vertex"]
    v = np.frombuffer(data, dtype=vtype, count=n, offset=end)
    out = {"vertices": v["p"].astype(np.float64)}
    if has_color:
        out["colors"] = v["c"].copy()
    if "face" in counts:
        ftype = np.dtype([("k", "u1"), ("i", "<i4", 3), ("inst", "<i4")])
        f = np.frombuffer(data, dtype=ftype, count=counts["face"], offset=end + n * vtype.itemsize)
        out["faces"] = f["i"].astype(np.int64)
        out["instance"] = f["inst"].astype(np.int32)
    return out
