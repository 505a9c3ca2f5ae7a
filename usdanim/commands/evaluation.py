"""``usdanim eval``: measure a built stage against a synthetic scan's ground truth (``SCAN/ground_truth``).

Mesh accuracy / completeness follow the usual reconstruction benchmark: accuracy is the mean distance from the
reconstruction to the true surface, completeness the mean distance from the observed true surface
(``observed_points.ply``) to the reconstruction, and the F-score at τ combines the shares within τ.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..geometry import TriMesh
from ..open3d_lib import open3d
from ..reconstruction.raycast import distances_to_mesh, raycasting_scene
from ..synth.ply import read_ply


def load_ground_truth(scan: str | Path) -> tuple[dict, TriMesh, np.ndarray, np.ndarray]:
    """scene.json, the true mesh (pose frame), the observed true points (pose frame) and the true instance of
    each face of the mesh (0 structure, k object k)."""
    gt_dir = Path(scan) / "ground_truth"
    scene = gt_dir / "scene.json"
    if not scene.exists():
        raise InputError(gt_dir, "no ground truth here (only scans made by `usdanim synth` have it)")
    summary = json.loads(scene.read_text())
    mesh = read_ply(gt_dir / "mesh.ply")
    observed = read_ply(gt_dir / "observed_points.ply")["vertices"]
    return summary, TriMesh(mesh["vertices"], mesh["faces"]), observed, mesh["instance"]


def mesh_metrics(recon: TriMesh, truth: TriMesh, observed: np.ndarray, tau: float = 0.05) -> dict[str, float]:
    """Accuracy, completeness (mean m), precision, recall and F-score at ``tau`` m; both meshes in one frame."""
    acc = distances_to_mesh(recon.vertices, truth)
    comp = distances_to_mesh(observed, recon)
    precision = float(np.mean(acc < tau))
    recall = float(np.mean(comp < tau))
    f = 2 * precision * recall / (precision + recall) if precision + recall > 0 else 0.0
    return {
        "accuracy_mean_m": float(acc.mean()),
        "completeness_mean_m": float(comp.mean()),
        "precision": precision,
        "recall": recall,
        "fscore": float(f),
        "tau_m": tau,
    }


def floor_metrics(scan_to_stage: np.ndarray, summary: dict) -> dict[str, float]:
    """Angle (degrees) between the stage's up axis and the true floor normal, and the true floor's height error."""
    n_true = np.array(summary["floor"]["normal"])
    p_true = np.array(summary["floor"]["point"])
    r, t = scan_to_stage[:3, :3], scan_to_stage[:3, 3]
    up_scan = r.T @ np.array([0.0, 1.0, 0.0])
    angle = float(np.degrees(np.arccos(np.clip(up_scan @ n_true, -1.0, 1.0))))
    height = float((r @ p_true + t)[1])
    return {"floor_normal_error_deg": angle, "floor_height_error_m": abs(height)}


def transfer_instances(recon_scan: TriMesh, truth: TriMesh, truth_instance: np.ndarray,
                       max_distance: float = 0.03) -> np.ndarray:  # fmt: skip
    """(m,) ground-truth instance per reconstructed face (0 structure or too far, k object k): the instance of
    the nearest true face to the face's centroid, both in the pose frame."""
    scene = raycasting_scene([truth])
    query = open3d().core.Tensor(recon_scan.face_centroids().astype(np.float32))
    closest = scene.compute_closest_points(query)
    ids = closest["primitive_ids"].numpy().astype(np.int64)
    dist = np.linalg.norm(closest["points"].numpy() - recon_scan.face_centroids(), axis=1)
    out = truth_instance[ids].astype(np.int64)
    out[dist > max_distance] = 0
    return out


def object_metrics(predicted: dict[str, tuple[str, np.ndarray]], truth_faces: np.ndarray, summary: dict,
                   min_iou: float = 0.5, min_true_faces: int = 30) -> dict:  # fmt: skip
    """Precision, recall, label accuracy and mean IoU of predicted objects (name → (label, faces)) against the
    true objects transferred onto the same mesh; a prediction matches a true object at face-set IoU ≥ 0.5
    (greedy, best IoU first). True objects with fewer than ``min_true_faces`` reconstructed faces are unseen."""
    from ..objects.labels import normalize

    true_sets = {o["id"]: np.nonzero(truth_faces == o["id"])[0] for o in summary["objects"]}
    true_labels = {o["id"]: normalize(o["label"]) for o in summary["objects"]}
    seen = {k: v for k, v in true_sets.items() if len(v) >= min_true_faces}
    pairs = []
    for name, (_, faces) in predicted.items():
        for k, true in seen.items():
            inter = np.intersect1d(faces, true, assume_unique=True).size
            if inter:
                pairs.append((inter / (len(faces) + len(true) - inter), name, k))
    pairs.sort(reverse=True)
    used_p, used_t, matches = set(), set(), []
    for iou, name, k in pairs:
        if iou < min_iou:
            break
        if name in used_p or k in used_t:
            continue
        used_p.add(name)
        used_t.add(k)
        matches.append((name, k, iou))
    correct = sum(normalize(predicted[name][0]) == true_labels[k] for name, k, _ in matches)
    return {
        "predicted": len(predicted),
        "true_seen": len(seen),
        "matched": len(matches),
        "precision": len(matches) / max(len(predicted), 1),
        "recall": len(matches) / max(len(seen), 1),
        "label_accuracy": correct / max(len(matches), 1),
        "mean_iou": float(np.mean([m[2] for m in matches])) if matches else 0.0,
        "unmatched_predictions": sorted(set(predicted) - used_p),
        "missed": sorted(f"{true_labels[k]} ({k})" for k in set(seen) - used_t),
    }


def _occupancy(mesh: TriMesh, points: np.ndarray) -> np.ndarray:
    """(n,) bool inside a closed mesh (Open3D ray parity)."""
    scene = raycasting_scene([mesh])
    return scene.compute_occupancy(open3d().core.Tensor(points.astype(np.float32))).numpy() > 0.5


def _parts(mesh: TriMesh) -> list[TriMesh]:
    """Vertex-connected components (the synthetic objects are unions of closed parts)."""
    from ..reconstruction.mesh_cleanup import face_components

    comp = face_components(mesh.faces, len(mesh.vertices))
    return [TriMesh(mesh.vertices, mesh.faces[comp == c]) for c in np.unique(comp)]


def _solid(mesh: TriMesh):
    """A closed mesh as a manifold3d solid of positive volume (either winding), None if it is not closed."""
    from ..proxies.facet_fit import mesh_to_manifold

    solid = mesh_to_manifold(mesh.vertices, mesh.faces)
    if solid is not None and solid.volume() < 0:
        solid = mesh_to_manifold(mesh.vertices, mesh.faces[:, ::-1])
    return solid


def volume_iou(proxy: TriMesh, truth: TriMesh, step: float = 0.01) -> float:
    """Volume of intersection over volume of union of a closed proxy and a true object (a union of closed parts that
    may overlap). Exact, by mesh booleans; sampled on a ``step`` grid only where a mesh is not closed. (A 1 cm grid
    is no measure for 4 cm chair legs: the same proxy scored 0.64 to 0.69 as the grid moved by fractions of a step.)"""
    import manifold3d as m3

    p = _solid(proxy)
    truth_parts = _parts(truth)
    parts = [_solid(part) for part in truth_parts]
    if p is not None and parts and all(q is not None for q in parts):
        t = m3.Manifold.batch_boolean(parts, m3.OpType.Add)
        union = (p + t).volume()
        return float((p ^ t).volume() / union) if union > 0 else 0.0
    lo = np.minimum(proxy.vertices.min(axis=0), truth.vertices.min(axis=0))
    hi = np.maximum(proxy.vertices.max(axis=0), truth.vertices.max(axis=0))
    axes = [np.arange(lo[a] + step / 2, hi[a], step) for a in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    inside_p = _occupancy(proxy, grid)
    inside_t = np.zeros(len(grid), dtype=bool)
    for part in truth_parts:
        inside_t |= _occupancy(part, grid)
    return float(np.sum(inside_p & inside_t) / max(np.sum(inside_p | inside_t), 1))


def proxy_metrics(proxy: TriMesh, truth: TriMesh, voxel: float) -> dict[str, float]:
    """Volume IoU (``volume_iou``) and the 95th-percentile distance from the proxy's surface to the true surface,
    in metres and in voxels; both meshes in the stage frame."""
    import trimesh

    samples, _ = trimesh.sample.sample_surface_even(trimesh.Trimesh(proxy.vertices, proxy.faces, process=False),
                                                    4000, seed=0)  # fmt: skip
    d = distances_to_mesh(np.asarray(samples), truth)
    p95 = float(np.percentile(d, 95))
    return {"volume_iou": volume_iou(proxy, truth), "p95_distance_m": p95, "p95_distance_voxels": p95 / voxel}


def evaluate(out: str | Path, scan: str | Path) -> dict:
    """All metrics of the stage in ``out`` against ``scan``'s ground truth."""
    from ..progress import status

    with status("eval: measuring against the ground truth"):
        return _evaluate(out, scan)


def _evaluate(out: str | Path, scan: str | Path) -> dict:
    from ..usd.read import open_stage, scan_mesh, scan_to_stage

    stage_path = Path(out) / "scene.usda" if Path(out).is_dir() else Path(out)
    stage = open_stage(stage_path)
    m = scan_to_stage(stage)
    summary, truth, observed, truth_instance = load_ground_truth(scan)
    recon_scan = scan_mesh(stage).transformed(np.linalg.inv(m))
    result = {"mesh": mesh_metrics(recon_scan, truth, observed), "floor": floor_metrics(m, summary)}
    from ..usd.read import objects as read_objects

    predicted = read_objects(stage)
    if predicted is not None:
        truth_faces = transfer_instances(recon_scan, truth, truth_instance)
        result["objects"] = object_metrics(predicted, truth_faces, summary)
        result["proxies"] = _all_proxy_metrics(stage, predicted, truth_faces, summary, m, truth)
    return result


def true_object(faces: np.ndarray, truth_faces: np.ndarray, summary: dict, truth_mesh: TriMesh,
                m: np.ndarray) -> tuple[dict, TriMesh] | None:  # fmt: skip
    """The true object most of an object's reconstructed ``faces`` were transferred from (``transfer_instances``):
    its ground-truth entry and its own mesh, moved by ``m`` (4, 4; pose frame to stage); None when none were."""
    ids, counts = np.unique(truth_faces[faces], return_counts=True)
    counts[ids == 0] = 0
    if len(counts) == 0 or counts.max() == 0:
        return None
    true_id = int(ids[np.argmax(counts)])
    obj = next(o for o in summary["objects"] if o["id"] == true_id)
    first, count = obj["faces"]
    tri = truth_mesh.faces[first : first + count]
    used = np.unique(tri)
    remap = np.full(len(truth_mesh.vertices), -1)
    remap[used] = np.arange(len(used))
    return obj, TriMesh(truth_mesh.vertices[used], remap[tri]).transformed(m)


def _all_proxy_metrics(stage, predicted, truth_faces, summary, m, truth_mesh: TriMesh) -> dict:
    """Per matched object: watertight, faces, volume IoU, p95 distance (its true object is the best-IoU one)."""
    import trimesh

    from ..usd.read import proxy_mesh

    voxel = float(stage.GetRootLayer().customLayerData["usdanim:options"].get("proxy_voxel_size", 0.05))
    out = {}
    for name, (_, faces) in sorted(predicted.items()):
        proxy = proxy_mesh(stage, name)
        if proxy is None or len(faces) == 0:
            continue
        matched = true_object(faces, truth_faces, summary, truth_mesh, m)
        if matched is None:
            continue
        obj, truth = matched
        metrics = proxy_metrics(proxy, truth, voxel)
        metrics["watertight"] = bool(trimesh.Trimesh(proxy.vertices, proxy.faces, process=False).is_watertight)
        metrics["faces"] = len(proxy.faces)
        metrics["true_object"] = f"{obj['label']} ({obj['id']})"
        out[name] = metrics
    return out
