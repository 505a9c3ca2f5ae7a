"""``usdanim preview``: an offscreen pyvista render of a stage: the scan in its colours (or the collision
proxies), the strokes' 3D paths and the avatar skinned at each frame; PNG, GIF or MP4."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..atomic import temporary_path
from ..errors import InputError
from ..progress import track


def _faces_pv(faces: np.ndarray) -> np.ndarray:
    return np.hstack([np.full((len(faces), 1), 3), faces]).astype(np.int64).ravel()


def preview(stage_path: str | Path, out: str | Path, proxies: bool = False, size: tuple[int, int] = (960, 540),
            every: int = 2, max_faces: int = 60000) -> Path:  # fmt: skip
    """Render ``stage_path`` to ``out`` (.png: the middle frame; .gif / .mp4: every ``every``-th frame)."""
    os.environ.setdefault("PYVISTA_OFF_SCREEN", "true")
    import pyvista as pv
    from pxr import UsdGeom

    from ..usd.layout import ROOM, SKETCH
    from ..usd.read import collision_meshes, open_stage, scan_mesh
    from ..usd.skinning import SkinnedBody

    out = Path(out)
    kind = out.suffix.lower()
    if kind not in (".png", ".gif", ".mp4"):
        raise InputError(out, "preview output must end in .png, .gif or .mp4")
    stage = open_stage(stage_path)
    plotter = pv.Plotter(off_screen=True, window_size=list(size))
    plotter.set_background("white")
    if proxies:
        for root, m in collision_meshes(stage):
            room = root == ROOM
            plotter.add_mesh(pv.PolyData(m.vertices, _faces_pv(m.faces)), color="lightgray" if room else "tan",
                             opacity=0.6 if room else 1.0)  # fmt: skip
    else:
        # back faces culled: a wall between the camera and the room is seen from behind and drops out (a doll's
        # house view), as the scan's faces face the side they were seen from
        scan = scan_mesh(stage)
        mesh = pv.PolyData(scan.vertices, _faces_pv(scan.faces))
        if scan.colors is not None:  # displayColor is linear; the screen wants sRGB
            c = np.clip(scan.colors, 0, 1)
            mesh.point_data["rgb"] = np.where(c <= 0.0031308, 12.92 * c, 1.055 * c ** (1 / 2.4) - 0.055)
        if mesh.n_cells > max_faces:  # software OpenGL draws a few 10k faces per frame quickly, not 300k
            mesh = mesh.decimate(1 - max_faces / mesh.n_cells, scalars=True, enable_all_attribute_error=True)
        if "rgb" in mesh.point_data:
            mesh.point_data["rgb"] = (np.clip(mesh.point_data["rgb"], 0, 1) * 255).astype(np.uint8)
            plotter.add_mesh(mesh, scalars="rgb", rgb=True, culling="back")
        else:
            plotter.add_mesh(mesh, color="lightgray", culling="back")
    sketch = stage.GetPrimAtPath(SKETCH)
    path_points = []
    if sketch:
        for p in sketch.GetChildren():
            if p.IsA(UsdGeom.BasisCurves):
                pts = np.asarray(UsdGeom.BasisCurves(p).GetPointsAttr().Get(), dtype=np.float64)
                if len(pts) >= 2:
                    plotter.add_mesh(pv.lines_from_points(pts).tube(radius=0.015), color="crimson")
                    path_points.append(pts)
    body = None
    try:
        body = SkinnedBody(stage)
    except ValueError:
        pass
    start, end = int(stage.GetStartTimeCode()), int(stage.GetEndTimeCode())
    frames = list(range(start, end + 1, max(1, every))) if body is not None else [0]
    if kind == ".png":
        frames = [frames[len(frames) // 2]]
    actor = None
    if body is not None:
        posed = pv.PolyData(body.points_at(frames[0]), _faces_pv(body.faces))
        actor = plotter.add_mesh(posed, color="darkorange", smooth_shading=True)
        roots = np.array([body.joint_world(f)[0, 3, :3] for f in range(start, end + 1, 5)])
        path_points.append(roots)
    focus = np.vstack(path_points) if path_points else np.asarray(plotter.bounds).reshape(3, 2).T
    centre = focus.mean(axis=0)
    extent = max(np.ptp(focus, axis=0).max(), 2.0)
    plotter.camera.focal_point = centre.tolist()
    plotter.camera.position = (centre + np.array([0.9, 0.8, 1.1]) * extent * 1.1).tolist()
    plotter.camera.up = (0.0, 1.0, 0.0)
    with temporary_path(out) as tmp:
        if kind == ".gif":
            plotter.open_gif(str(tmp), fps=15)
        elif kind == ".mp4":
            plotter.open_movie(str(tmp), framerate=15)
        for f in track(frames, "preview: rendering"):
            if body is not None and actor is not None:
                actor.mapper.dataset.points = body.points_at(f)
            if kind == ".png":
                plotter.screenshot(str(tmp))
            else:
                plotter.write_frame()
        plotter.close()
    return out
