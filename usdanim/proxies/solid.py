"""A proxy's solid: the union of voxel boxes (manifold3d), its cuts at the walls and the floor, and its decimation
to a face budget that keeps it closed."""

from __future__ import annotations

import manifold3d as m3
import numpy as np

from ..geometry import TriMesh, distinct_rows
from ..open3d_lib import open3d
from ..reconstruction.raycast import distances_to_mesh
from .facet_fit import manifold_to_mesh, mesh_to_manifold
from .voxel_fill import (
    is_wall,
)

EPS = 1e-5


def _boxes(solid: np.ndarray, origin: np.ndarray, voxel: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """(lo, hi) corners of the solid voxels merged into runs along x. Voxel (i, j, k) spans exactly
    [origin + (i, j, k) · voxel, origin + (i + 1, j + 1, k + 1) · voxel]: the cubes sit on the voxels that hold the
    scan points, with no half-voxel shift."""
    boxes = []
    edges = np.diff(np.pad(solid.astype(np.int8), ((1, 1), (0, 0), (0, 0))), axis=0)
    for j, k in zip(*np.nonzero(solid.any(axis=0)), strict=True):
        starts = np.nonzero(edges[:, j, k] == 1)[0]
        stops = np.nonzero(edges[:, j, k] == -1)[0]
        for start, stop in zip(starts, stops, strict=True):
            lo = origin + np.array([start, j, k]) * voxel
            hi = origin + np.array([stop, j + 1, k + 1]) * voxel
            boxes.append((lo, hi))
    return boxes


def union_of_boxes(boxes: list[tuple[np.ndarray, np.ndarray]], quantum: float) -> m3.Manifold:
    """One manifold from the boxes (each grown by 10 µm), snapped back to the ``quantum`` grid and rebuilt.
    Box corners must lie on that grid."""
    cubes = [m3.Manifold.cube((hi - lo + 2 * EPS).tolist()).translate((lo - EPS).tolist()) for lo, hi in boxes]
    union = m3.Manifold.batch_boolean(cubes, m3.OpType.Add)
    mesh = manifold_to_mesh(union)
    rebuilt = mesh_to_manifold(np.round(mesh.vertices / quantum) * quantum, mesh.faces)  # snapped vertices merge
    return union if rebuilt is None else rebuilt  # snapping made it non-manifold (rare): keep the exact union


def _closed_within(result: m3.Manifold, budget: int) -> tuple[TriMesh, int] | None:
    """A boolean's ``result`` simplified losslessly, and decimated where that is over the face ``budget``: (its mesh,
    its genus), or None where it is not a closed manifold within budget."""
    if result.status() != m3.Error.NoError or result.is_empty():
        return None
    simple = result.simplify(1e-6)
    if simple.num_tri() > budget:
        simple, _ = _decimate(simple, budget)
        if simple is None:
            return None
    out = manifold_to_mesh(simple)
    return (out, simple.genus()) if closed_surface(out) else None


def _cut_at_walls(manifold: m3.Manifold, blockers: list[tuple[np.ndarray, float]]) -> m3.Manifold:
    """The proxy cut at the planes of the walls among the ``blockers`` (normal, offset; grid frame): its voxels
    reach into the wall by up to 60 % of one (``voxel_fill.WALL_CLEARANCE``) so that what stands against it keeps
    its back."""
    return _cut_at(manifold, [(normal, offset) for normal, offset in blockers if is_wall(normal)])


def _cut_at(manifold: m3.Manifold, blockers: list[tuple[np.ndarray, float]]) -> m3.Manifold:
    """The proxy cut to the room side of each of the ``blockers`` (normal, offset) in turn, but for a cut that would
    leave nothing."""
    for normal, offset in blockers:
        cut = _room_side(manifold, normal, offset)
        if not cut.is_empty():
            manifold = cut
    return manifold


def _room_side(manifold: m3.Manifold, normal: np.ndarray, offset: float) -> m3.Manifold:
    """What of the manifold lies on the room side of a blocker plane (unit ``normal`` (3,) into the room; normal ·
    p >= ``offset``)."""
    return manifold.trim_by_plane(np.asarray(normal, dtype=np.float64).tolist(), float(offset))


def _backing_walls(points: np.ndarray, blockers: list[tuple[np.ndarray, float]], reach: float = 0.6,
                   corner: float = 0.1) -> list[tuple[np.ndarray, float]]:  # fmt: skip
    """The walls (blockers with a horizontal normal) an object stands against: the nearest one by the 5th
    percentile of its points' distances (n, 3; a few points of a wall its mask took in do not count), if within
    ``reach``, and any other as near within ``corner`` m (a corner unit). A sofa 40 cm from a side wall is not
    filled out to it where the depth frames saw nothing past its arm."""
    walls = [(n, d) for n, d in blockers if is_wall(n)]
    if not walls or len(points) == 0:
        return []
    near = np.array([np.percentile(points @ n - d, 5) for n, d in walls])
    return [w for w, q in zip(walls, near, strict=True) if q < reach and q <= near.min() + corner]


def onto_floor(manifold: m3.Manifold, floors: list[tuple[np.ndarray, float]], voxel: float) -> m3.Manifold:
    """The proxy's lowest vertices moved onto the floor when they lie within (-0.5, 0.8) voxel of it: a grid that
    does not start at the floor (``grid_offset``) leaves what stands on the floor up to 4 cm short of it, or 1 cm
    into it. Floors: (normal (3,) ≈ +Y, offset). The proxy itself when the moved surface is not a manifold."""
    if not floors:
        return manifold
    normal, offset = floors[0]
    mesh = manifold_to_mesh(manifold)
    height = mesh.vertices @ normal - offset
    low = height.min()
    if not -0.5 * voxel < low < 0.8 * voxel:
        return manifold
    lowest = height < low + 1e-4
    vertices = mesh.vertices.copy()
    vertices[lowest] -= height[lowest, None] * normal
    moved = mesh_to_manifold(vertices, mesh.faces)
    return manifold if moved is None else moved


def _decimate(manifold: m3.Manifold, budget: int) -> tuple[m3.Manifold | None, float]:
    """Quadric edge collapse to just under ``budget`` triangles, rebuilt as a manifold: of the results of three
    implementations that are closed manifolds within budget (Open3D's, VTK's with its volume-preserving constraint,
    fast-simplification's), the one that keeps most of the solid (volume IoU with it); (None, 0) when none is.
    Error-ordered collapse keeps thin parts (a table top, a chair leg) that a uniform tolerance large enough for the
    budget would flatten, and the implementations differ most on them (a bookcase's 2.5 cm boards from 1404
    triangles: IoU 0.96, -, 0.74). The tolerance returned is the largest distance of the result's vertices from the
    surface before decimation (m)."""
    mesh = manifold_to_mesh(manifold)
    target = int(0.95 * budget)
    best, best_mesh, best_iou = None, None, -1.0
    for simplify in (_open3d_quadric, _vtk_quadric, _fast_quadric):
        vertices, faces = simplify(mesh, target)
        result = mesh_to_manifold(vertices, faces) if len(faces) else None
        if result is None or result.num_tri() > budget:
            continue
        out = manifold_to_mesh(result)
        if not closed_surface(out):
            continue
        common = (result ^ manifold).volume()  # ^: intersection
        iou = common / max(result.volume() + manifold.volume() - common, 1e-12)
        if iou > best_iou:
            best, best_mesh, best_iou = result, out, iou
    if best is None:
        return None, 0.0
    return best, float(distances_to_mesh(best_mesh.vertices, mesh).max())


def _open3d_quadric(mesh: TriMesh, target: int) -> tuple[np.ndarray, np.ndarray]:
    """Open3D's quadric decimation of ``mesh`` to ``target`` triangles: (vertices (n, 3), triangles (m, 3))."""
    o3d = open3d()
    legacy = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(mesh.vertices),
                                       o3d.utility.Vector3iVector(mesh.faces.astype(np.int32)))  # fmt: skip
    out = legacy.simplify_quadric_decimation(target)
    return np.asarray(out.vertices), np.asarray(out.triangles)


def _vtk_quadric(mesh: TriMesh, target: int) -> tuple[np.ndarray, np.ndarray]:
    """VTK's quadric decimation with its volume-preserving constraint (``vtkQuadricDecimation``) to ``target``
    triangles. Called on VTK itself, as pyvista's ``decimate`` calls it: importing pyvista cost a build 0.35 s."""
    from vtkmodules.util.numpy_support import numpy_to_vtk, numpy_to_vtkIdTypeArray, vtk_to_numpy
    from vtkmodules.vtkCommonCore import vtkPoints
    from vtkmodules.vtkCommonDataModel import vtkCellArray, vtkPolyData
    from vtkmodules.vtkFiltersCore import vtkQuadricDecimation

    points = vtkPoints()
    points.SetData(numpy_to_vtk(np.ascontiguousarray(mesh.vertices, dtype=np.float64), deep=True))
    triangles = vtkCellArray()
    triangles.SetData(3, numpy_to_vtkIdTypeArray(np.ascontiguousarray(mesh.faces, dtype=np.int64).ravel(), deep=True))
    poly = vtkPolyData()
    poly.SetPoints(points)
    poly.SetPolys(triangles)
    decimate = vtkQuadricDecimation()
    decimate.SetVolumePreservation(True)
    decimate.SetTargetReduction(1.0 - target / len(mesh.faces))
    decimate.SetInputData(poly)
    decimate.Update()
    out = decimate.GetOutput()
    if out.GetNumberOfPoints() == 0:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    vertices = vtk_to_numpy(out.GetPoints().GetData()).astype(np.float64)
    return vertices, vtk_to_numpy(out.GetPolys().GetConnectivityArray()).astype(np.int64).reshape(-1, 3)


def _fast_quadric(mesh: TriMesh, target: int) -> tuple[np.ndarray, np.ndarray]:
    """fast-simplification's quadric decimation (aggressiveness 7) to ``target`` triangles."""
    import fast_simplification

    return fast_simplification.simplify(mesh.vertices.astype(np.float32), mesh.faces.astype(np.int32),
                                        target_reduction=1.0 - target / len(mesh.faces), agg=7)  # fmt: skip


def closed_surface(mesh: TriMesh) -> bool:
    """Every edge has exactly two faces, used once in each direction: a closed, consistently oriented surface.
    (Parts that touch at a vertex or an edge keep their own vertices, as manifold3d writes them.)"""
    if len(mesh.faces) == 0:
        return False
    f = mesh.faces
    directed = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    if np.any(directed[:, 0] == directed[:, 1]):
        return False
    uniq, counts = distinct_rows(directed, return_counts=True)
    if np.any(counts != 1):
        return False  # an edge used twice in one direction: non-manifold or inconsistent
    reverse = {tuple(e) for e in uniq[:, ::-1].tolist()}
    return all(tuple(e) in reverse for e in uniq.tolist())
