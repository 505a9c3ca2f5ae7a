"""``usdanim build``: scan folder → fused, gravity-aligned, plane-segmented stage (and, with detections, objects).

Each step is a plain-data function; this module only chains them and writes the layers atomically.
"""

from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from functools import partial
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from ..atomic import checkpoint, output_lock, staged_directory
from ..errors import InputError
from ..geometry import TriMesh
from ..objects.instance import Instance
from ..objects.instances import FrameStats, InstanceMap, InstanceOptions
from ..objects.labels import AGAINST_WALL, BOARDS, SOLID, normalize
from ..objects.scene_objects import SceneObject, assign_faces, make_objects
from ..progress import Task, info, status, track, track_tasks
from ..proxies.convex import ConvexPieces, convex_pieces
from ..proxies.free_space import depth_silhouettes
from ..proxies.object_proxy import FreeSpace, Proxy, ProxyError, ProxyOptions, make_proxy, sample_faces
from ..proxies.repeats import Surface, completed_by_twin, proxy_surface
from ..proxies.room_proxies import RoomPart, room_parts
from ..proxies.stacking import foot, standing_on_it
from ..reconstruction.adjacency import face_adjacency
from ..reconstruction.fusion import FusionOptions, TsdfFusion
from ..reconstruction.gravity import Alignment, align
from ..reconstruction.plane_classes import classify_planes, structure_faces, structure_planes, transform_plane
from ..reconstruction.planes import PlaneOptions, PlaneSegmentation, segment_planes
from ..scan.reader import ReadOptions, ScanFolder


@dataclass(frozen=True)
class BuildOptions:
    """Everything ``usdanim build`` can be told; stored in ``scene.usda``'s customLayerData."""

    voxel_size: float = 0.02
    frame_step: int = 1
    depth_scale: float = 1000.0
    depth_max: float = 5.0
    device: str = "CPU:0"
    skip_corrupt: bool = False
    proxy_voxel_size: float = 0.05
    proxy_faces: int = 500
    dynamic_objects: bool = False  # also a convex decomposition of every object, as a rigid body

    def read_options(self) -> ReadOptions:
        return ReadOptions(self.frame_step, self.depth_scale, self.depth_max, skip_corrupt=self.skip_corrupt,
                           color_pixel=self.voxel_size)  # fmt: skip

    def fusion_options(self) -> FusionOptions:
        return FusionOptions(voxel_size=self.voxel_size, depth_max=self.depth_max, device=self.device)


@dataclass
class SceneModel:
    """The build's result in plain data. mesh: stage frame. alignment: scan → stage. planes: stage frame."""

    mesh: TriMesh
    alignment: Alignment
    segmentation: PlaneSegmentation
    camera_poses_stage: np.ndarray
    objects: list[SceneObject] | None = None  # None: the scan has no detections
    proxies: dict[str, Proxy] = field(default_factory=dict)  # object name → proxy
    room: list[RoomPart] = field(default_factory=list)
    convex: dict[str, ConvexPieces] = field(default_factory=dict)  # object name → convex pieces (--dynamic-objects)
    timings: dict[str, float] = field(default_factory=dict)
    skipped: str = ""


def reconstruct(scan_dir: str | Path, options: BuildOptions = BuildOptions()) -> SceneModel:
    """Read, fuse, segment planes, align to gravity and classify planes; objects and their proxies."""
    # The build shares the cores out itself (decoding processes, Open3D's threads, a thread per object); OpenBLAS's
    # own threads, woken by each matrix product, spin on after it beside them (the proxies on two cores: 8.4-10.0
    # CPU-s with them, 7.3-8.0 without; the same proxies)
    with threadpool_limits(1, user_api="blas"):
        return _reconstruct(scan_dir, options)


def _reconstruct(scan_dir: str | Path, options: BuildOptions) -> SceneModel:
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    scan = ScanFolder(scan_dir, options.read_options())
    scan.check_depth_units()
    if options.voxel_size <= 0.003 or options.voxel_size > 0.2:
        raise InputError(None, f"--voxel-size {options.voxel_size} m is outside 0.003..0.2")
    fused = _fuse(scan, options)
    # While this thread extracts the mesh and segments its planes (one core), the other core finds the kept
    # frames' silhouettes for the proxies, the mesh's face adjacency for the planes, then merges the instances and
    # finds each face's nearest one.
    with ThreadPoolExecutor(max_workers=1) as side:
        silhouettes = side.submit(depth_silhouettes, fused.free_depths, options.depth_scale)
        with status("build: extracting the mesh"):
            mesh_scan = fused.fusion.extract()
        adjacency = side.submit(face_adjacency, mesh_scan.faces)  # before the instances: the planes need it sooner
        instances = fused.instances
        matched = None if instances is None else side.submit(_matched, instances, mesh_scan, options.voxel_size)
        timings["fusion"] = time.perf_counter() - t0 - fused.instance_seconds
        t = time.perf_counter()
        with status("build: segmenting planes"):
            seg = segment_planes(mesh_scan, PlaneOptions(voxel_size=options.voxel_size), adjacency.result)
        timings["planes"] = time.perf_counter() - t
        t = time.perf_counter()
        poses_scan = np.stack(fused.poses)
        alignment = align(mesh_scan, seg, poses_scan)
        if not alignment.floor_found:
            info("build: no floor plane found below the cameras; the floor height is the lowest 1% of the mesh")
        m = alignment.scan_to_stage
        mesh = mesh_scan.transformed(m)
        poses_stage = np.einsum("ij,njk->nik", m, poses_scan)
        seg.planes = [transform_plane(p, m) for p in seg.planes]
        classify_planes(seg.planes, seg.face_plane, mesh.vertices, mesh.faces, poses_stage[:, 1, 3])
        timings["align"] = time.perf_counter() - t
        t = time.perf_counter()  # the instance step's time from here: its waits for the other core, and the objects
        objects = None
        if instances is not None and matched is not None:
            objects = _objects(*matched.result(), instances.stats, seg, mesh, m, options)
        timings["instances"] = fused.instance_seconds + time.perf_counter() - t
        model = SceneModel(mesh, alignment, seg, poses_stage, objects, timings=timings,
                           skipped=scan.skipped.summary())  # fmt: skip
        t = time.perf_counter()
        world_to_cam = np.stack([np.linalg.inv(m @ p) for p in fused.free_poses])
        free = FreeSpace(fused.free_depths, world_to_cam, scan.K_depth, options.depth_scale, silhouettes.result())
    checkpoint("proxies")
    model.proxies = object_proxies(model, options, free)
    model.room = room_parts(seg.planes, seg.face_plane, mesh)
    timings["proxies"] = time.perf_counter() - t
    if options.dynamic_objects:
        t = time.perf_counter()
        model.convex = convex_bodies(model.proxies)
        timings["convex"] = time.perf_counter() - t
    return model


@dataclass
class _Fused:
    """The frames' loop's result: the TSDF, the instances seen (None: no detections), the frames' poses (scan
    frame), and a bounded subset of their raw depth images ((n, h, w) uint16) with their poses (for ``FreeSpace``)."""

    fusion: TsdfFusion
    instances: InstanceMap | None
    poses: list[np.ndarray]
    free_depths: np.ndarray
    free_poses: list[np.ndarray]
    instance_seconds: float


def _fuse(scan: ScanFolder, options: BuildOptions) -> _Fused:
    """Every valid frame into the TSDF and, where it has detections, into the instances; one summary line of what
    was skipped."""
    fusion = TsdfFusion(scan.K_depth, options.fusion_options())
    fused = _Fused(fusion, None, [], np.zeros(0), [], 0.0)
    free_depths = []
    free_every = max(1, len(scan) // 150)  # frames kept to tell empty space from unseen space for the proxies
    for k, frame in enumerate(track(scan.iter_frames(), "build: fusing frames", total=len(scan))):
        fusion.integrate(frame)
        if k == 1:
            checkpoint("fusion")
        fused.poses.append(frame.pose)
        if k % free_every == 0:
            free_depths.append(frame.depth_raw)
            fused.free_poses.append(frame.pose)
        if frame.detections is not None:
            t = time.perf_counter()
            if fused.instances is None:
                fused.instances = InstanceMap(scan.K_depth, frame.depth_raw.shape, InstanceOptions(options.voxel_size))
            fused.instances.integrate(frame.index, frame.depth_raw, frame.pose, frame.detections, frame.K_color_file,
                                      frame.depth_scale)  # fmt: skip
            fused.instance_seconds += time.perf_counter() - t
    if not fused.poses:
        raise InputError(scan.root, f"no valid frame ({scan.skipped.summary()})")
    fused.free_depths = np.stack(free_depths)
    info(f"build: {scan.skipped.summary()}")
    if scan.has_predictions:
        info(f"build: detections: {scan.detection_problems.summary('detection files')}")
    return fused


def _matched(instances: InstanceMap, mesh_scan: TriMesh, voxel: float) -> tuple[list[Instance], np.ndarray]:
    """The merged instances (``InstanceMap.finish``) and each face of the scan-frame mesh's nearest of them
    (``assign_faces``, (m,), -1 none)."""
    merged = instances.finish()
    return merged, assign_faces(mesh_scan.face_centroids(), merged, voxel)


def _objects(instances: list[Instance], nearest: np.ndarray, stats: FrameStats, seg: PlaneSegmentation,
             mesh: TriMesh, scan_to_stage: np.ndarray, options: BuildOptions) -> list[SceneObject]:  # fmt: skip
    """The named objects of the merged instances, given each face's nearest instance (``assign_faces``, (m,),
    changed here): faces of room structure are no object's, and an object's faces are no longer their plane's
    where that is structure (a picture on a wall). Stage-frame ``mesh``; logs one line."""
    proud = 0.5 * PlaneOptions(voxel_size=options.voxel_size).distances()[1]  # half the planes' merge distance
    nearest[structure_faces(seg.planes, seg.face_plane, mesh.face_centroids(), proud)] = -1
    objects = make_objects(instances, nearest, options.voxel_size, scan_to_stage)
    taken = np.concatenate([np.zeros(0, dtype=np.int64)] + [o.faces for o in objects])
    structure = structure_planes(seg.planes)
    seg.face_plane[taken[structure[seg.face_plane[taken]]]] = -1
    info(
        f"build: {len(objects)} objects from {stats.detections} detections ({stats.small} tiny masks, "
        f"{stats.large_box} image-sized boxes, {stats.structure} room structure, {stats.suppressed} suppressed by NMS)"
    )
    return objects


def convex_bodies(proxies: dict[str, Proxy]) -> dict[str, ConvexPieces]:
    """Every proxy cut into convex pieces (``--dynamic-objects``), with one summary line."""
    # one at a time: CoACD is not thread-safe (two at once aborted the process)
    out = {name: convex_pieces(proxies[name].mesh) for name in track(sorted(proxies), "build: convex pieces")}
    if out:
        ious = [c.iou for c in out.values()]
        crashed = [f"{name} at concavity {c.crashed:g}" for name, c in out.items() if c.crashed is not None]
        info(
            f"build: {sum(len(c.pieces) for c in out.values())} convex pieces for {len(out)} objects, volume IoU "
            f"against the proxies mean {np.mean(ious):.3f} (lowest {min(ious):.3f}), "
            f"{sum(c.seconds for c in out.values()):.1f} s"
            + (f"; CoACD crashed on {'; '.join(crashed)} (docs/proxies.md: what was done instead)" if crashed else "")
        )
    return out


def proxy_blockers(planes: list) -> list[tuple[np.ndarray, float]]:
    """The planes no proxy goes behind, stage frame: the floor (y = 0) and every plane labelled wall."""
    return [(np.array([0.0, 1.0, 0.0]), 0.0)] + [(p.normal, p.offset) for p in planes if p.label == "wall"]


def proxy_options(options: BuildOptions, label: str) -> ProxyOptions:
    """The proxy options of an object with detector label ``label``: the build's voxel size and face budget, filled
    through for boxy furniture (``labels.SOLID``), back to the wall for what stands against one."""
    label = normalize(label)
    return ProxyOptions(options.proxy_voxel_size, options.proxy_faces, options.proxy_voxel_size,
                        solid_inside=label in SOLID, against_wall=label in AGAINST_WALL,
                        boards=label in BOARDS)  # fmt: skip


def object_proxies(model: SceneModel, options: BuildOptions, free: FreeSpace) -> dict[str, Proxy]:
    """A proxy per object, of its faces less those of another object standing on it, each then completed by the
    proxy of another object of its label where that one does (``_twin_of``); objects too small or degenerate for
    one are logged and skipped. On ``cores()`` threads: the objects with others of their label first, largest
    first, and each one's completion as soon as its label's proxies are all made."""
    if not model.objects:
        return {}
    objects = model.objects
    blockers = proxy_blockers(model.segmentation.planes)
    samples = [sample_faces(model.mesh.vertices, model.mesh.faces[obj.faces], options.voxel_size)
               for obj in objects]  # fmt: skip
    samples = _without_what_stands_on_them(samples)
    labels = [normalize(obj.label) for obj in objects]
    groups = {label: [k for k in range(len(objects)) if labels[k] == label] for label in labels}

    def proxy(k: int) -> Proxy | str:
        try:
            return make_proxy(samples[k][0], proxy_options(options, objects[k].label), blockers, free, samples[k][1])
        except ProxyError as exc:
            return f"{objects[k].name} ({exc})"

    def twins(key: tuple[str, int], results: dict) -> list[Task]:
        """The completions of the label of a proxy just made, once all of its label's are."""
        group = groups[labels[key[1]]]
        if key[0] != "proxy" or len(group) < 2 or not all(("proxy", j) in results for j in group):
            return []
        made = {j: results["proxy", j] for j in group if isinstance(results["proxy", j], Proxy)}
        # each sampled once, not once per object it is a twin of (at the build's voxel size)
        surfaces = {j: proxy_surface(made[j], options.voxel_size) for j in made}
        now = (False, -np.inf)  # before any proxy still waiting
        # round things are completed all round (``Proxy.revolved``), not by a vase of another size
        return [(now, ("twin", k), partial(_twin_of, k, made, surfaces, samples[k], free, blockers, options))
                for k in made if len(made) > 1 and not made[k].revolved]  # fmt: skip

    first = [((len(groups[labels[k]]) < 2, -len(samples[k][0])), ("proxy", k), partial(proxy, k))
             for k in range(len(objects))]  # fmt: skip
    done = track_tasks(first, twins, "build: collision proxies")
    out: dict[str, Proxy] = {}
    skipped, completed = [], []
    for k, obj in enumerate(objects):
        made = done["proxy", k]
        if isinstance(made, str):
            skipped.append(made)
            continue
        out[obj.name] = made
        if done.get(("twin", k)) is not None:
            out[obj.name] = done["twin", k]
            completed.append(obj.name)
    if skipped:
        info(f"build: no proxy for {len(skipped)} objects: {', '.join(skipped)}")
    if completed:
        info(f"build: {len(completed)} proxies completed by another object of their label: {', '.join(completed)}")
    return out


def _without_what_stands_on_them(samples: list[tuple[np.ndarray, np.ndarray]]) -> list[tuple[np.ndarray, np.ndarray]]:
    """Each object's surface samples (points (n, 3), normals (n, 3)) without those of another object standing on it
    (``stacking.standing_on_it``: a table's faces round a vase's foot)."""
    feet = [foot(points, normals) for points, normals in samples]
    out = []
    for k, (points, normals) in enumerate(samples):
        drop = standing_on_it(points, [f for j, f in enumerate(feet) if j != k and f is not None])
        out.append((points[~drop], normals[~drop]))
    return out


def _twin_of(k: int, proxies: dict[int, Proxy], surfaces: dict[int, Surface],
             sample: tuple[np.ndarray, np.ndarray], free: FreeSpace, blockers: list[tuple[np.ndarray, float]],
             options: BuildOptions) -> Proxy | None:  # fmt: skip
    """Object ``k``'s proxy completed by the proxy of another object of its label (``proxies``: those of its label,
    by object index; ``surfaces``: theirs) where that one does (a chair behind the table, its seat and legs hidden
    by the table top, and a chair seen whole: ``repeats.completed_by_twin``; ``sample``: its surface points and
    normals); the twins are the proxies as they were before any completion, so the order does not matter."""
    others = [j for j in proxies if j != k]
    return completed_by_twin(proxies[k], *sample, [proxies[j] for j in others], free, blockers,
                             options.proxy_voxel_size, options.proxy_faces, [surfaces[j] for j in others])  # fmt: skip


def write_scene(out: str | Path, model: SceneModel, options: BuildOptions, scan_name: str) -> Path:
    """Write ``scene.usda`` and its layers into ``out`` atomically (a failure leaves ``out`` untouched)."""
    from ..usd.layout import OBJECTS_LAYER, PLANES_LAYER, PROXIES_LAYER, SCAN_LAYER, SCENE
    from ..usd.objects_layer import write_objects_layer
    from ..usd.proxies_layer import write_proxies_layer
    from ..usd.scene_layers import scan_parts, write_planes_layer, write_root, write_scan_layer

    out = Path(out)
    with staged_directory(out) as stage_dir, status("build: writing the stage"):
        parts = scan_parts(len(model.mesh.faces), [(o.name, o.faces) for o in model.objects or []])
        write_scan_layer(stage_dir / SCAN_LAYER, model.mesh, parts)
        checkpoint("write")
        write_planes_layer(stage_dir / PLANES_LAYER, model.segmentation.planes, model.segmentation.face_plane, parts)
        present = [SCAN_LAYER, PLANES_LAYER]
        if model.objects is not None:
            write_objects_layer(stage_dir / OBJECTS_LAYER, model.objects)
            present.append(OBJECTS_LAYER)
        write_proxies_layer(stage_dir / PROXIES_LAYER, model.proxies, model.room, model.convex)
        present.append(PROXIES_LAYER)
        recorded = {k: v for k, v in asdict(options).items()}
        recorded["scan"] = scan_name
        write_root(stage_dir / SCENE, model.alignment.scan_to_stage, present, recorded)
    return out / SCENE


def build(scan_dir: str | Path, out: str | Path, options: BuildOptions = BuildOptions()) -> Path:
    """The whole ``usdanim build``; returns the path of ``scene.usda``."""
    with output_lock(out):
        model = reconstruct(scan_dir, options)
        path = write_scene(out, model, options, Path(scan_dir).resolve().name)
    counts: dict[str, int] = {}
    for p in model.segmentation.planes:
        counts[p.label] = counts.get(p.label, 0) + 1
    info(
        f"build: {len(model.mesh.faces)} faces, {len(model.segmentation.planes)} planes "
        f"({', '.join(f'{v} {k}' for k, v in sorted(counts.items()))}) -> {path}"
    )
    return path
