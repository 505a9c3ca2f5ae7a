"""The figure of docs/proxies.md: a vertical slice through one object — its scanned surface, the solid voxels made
of it, the proxy fitted to the scan, and the true object.

    python docs/make_proxy_slice.py SCAN [--object chair_00] [--out docs/proxy_slice.png]

SCAN is a ``usdanim synth`` scan (its ground truth gives the true shape). The slice is a vertical plane through the
object's middle, square to its own grid (the voxel grid turned to its sides): across its depth or its width,
whichever cuts more of its voxels.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import manifold3d as m3
import numpy as np
from PIL import Image, ImageDraw

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
from bench_proxies import _reconstruct, _true_objects  # noqa: E402

import usdanim.commands.build as build_module  # noqa: E402
import usdanim.proxies.object_proxy as object_proxy  # noqa: E402
from usdanim.proxies.object_proxy import make_proxy, sample_faces  # noqa: E402

SCALE = 900  # pixels per metre
MARGIN = 40


def _captured(points, normals, options, blockers, free):
    """(proxy, grid-frame points, solid voxels, voxels' origin, stage → grid (4, 4)) of one make_proxy run."""
    seen = {}
    real_voxels, real_make = object_proxy.solid_voxels, object_proxy._make_proxy

    def voxels(*args, **kwargs):
        seen["voxels"] = real_voxels(*args, **kwargs)
        return seen["voxels"]

    def make(points, *args, **kwargs):
        proxy = real_make(points, *args, **kwargs)
        seen.setdefault("grid", (points, proxy.mesh.vertices.copy()))
        return proxy

    object_proxy.solid_voxels, object_proxy._make_proxy = voxels, make
    try:
        proxy = make_proxy(points, options, blockers, free, normals)
    finally:
        object_proxy.solid_voxels, object_proxy._make_proxy = real_voxels, real_make
    grid_points, grid_vertices = seen["grid"]
    # the proxy's vertices in both frames give the rigid map from the stage to the grid
    a, b = proxy.mesh.vertices, grid_vertices
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    u, _, vt = np.linalg.svd((a - ca).T @ (b - cb))
    r = (u @ vt).T
    if np.linalg.det(r) < 0:
        u[:, -1] *= -1
        r = (u @ vt).T
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = r, cb - r @ ca
    solid, origin = seen["voxels"]
    return proxy, grid_points, solid, origin, m


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("scan", type=Path)
    parser.add_argument("--object", default="chair_00")
    parser.add_argument("--out", type=Path, default=Path(__file__).with_name("proxy_slice.png"))
    args = parser.parse_args()
    model, options, free = _reconstruct(args.scan)
    truth = _true_objects(args.scan, model)
    obj = next(o for o in model.objects if o.name == args.object)
    blockers = build_module.proxy_blockers(model.segmentation.planes)
    points, normals = sample_faces(model.mesh.vertices, model.mesh.faces[obj.faces], options.voxel_size)
    proxy, grid_points, solid, origin, m = _captured(points, normals, build_module.proxy_options(options, obj.label),
                                                     blockers, free)  # fmt: skip
    voxel = options.proxy_voxel_size
    to_grid = lambda p: p @ m[:3, :3].T + m[:3, 3]  # noqa: E731
    turns = {0: np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]), 2: np.eye(3)}  # axis a onto +-Z

    def plane(a: int) -> float:
        """The middle of the object along axis ``a``, moved off any face that lies in the plane."""
        at = float(grid_points[:, a].min() + grid_points[:, a].max()) / 2
        while np.mean(np.abs(grid_points[:, a] - at) < 0.005) > 0.02:
            at += 0.013
        return at

    def cells_of(a: int, at: float) -> np.ndarray:
        """(k, 2) the solid voxels cut by the plane: (y index, index along the other horizontal axis)."""
        column = int(np.floor((at - origin[a]) / voxel))
        if not 0 <= column < solid.shape[a]:
            return np.zeros((0, 2), int)
        return np.argwhere(solid[column]) if a == 0 else np.argwhere(solid[:, :, column])[:, [1, 0]]

    # across the object's depth or its width: whichever cuts more of it (a chair's side profile)
    axis = max((0, 2), key=lambda a: len(cells_of(a, plane(a))))
    other = 2 if axis == 0 else 0
    x = plane(axis)
    cells = cells_of(axis, x)

    def outlines(vertices, faces):
        """The outlines ((k, 2): along the other axis, y) of a closed mesh cut by the plane."""
        v = to_grid(vertices) @ turns[axis].T
        mesh = m3.Manifold(m3.Mesh(v.astype(np.float32), faces.astype(np.uint32)))
        return [np.asarray(p) for p in mesh.slice(-x if axis == 0 else x).to_polygons()]

    ours = outlines(proxy.mesh.vertices, proxy.mesh.faces)
    true = outlines(truth[obj.name].vertices, truth[obj.name].faces) if obj.name in truth else []
    near = grid_points[np.abs(grid_points[:, axis] - x) < 0.006][:, [other, 1]]
    ys = np.concatenate([near[:, 1], *(p[:, 1] for p in ours + true), origin[1] + cells[:, 0] * voxel])
    zs = np.concatenate([near[:, 0], *(p[:, 0] for p in ours + true), origin[other] + cells[:, 1] * voxel])
    lo, hi = np.array([zs.min(), ys.min()]) - 0.2 * voxel, np.array([zs.max(), ys.max()]) + 1.2 * voxel
    size = ((hi - lo) * SCALE).astype(int) + 2 * MARGIN
    image = Image.new("RGB", (int(size[0]), int(size[1]) + 30), "white")
    draw = ImageDraw.Draw(image)

    def px(z, y):
        return (MARGIN + (z - lo[0]) * SCALE, MARGIN + (hi[1] - y) * SCALE)

    for iy, iz in cells:
        y0, z0 = origin[1] + iy * voxel, origin[other] + iz * voxel
        draw.rectangle([px(z0, y0 + voxel), px(z0 + voxel, y0)], fill=(215, 215, 215), outline=(170, 170, 170))
    for outline, colour, width in [(p, (40, 160, 60), 2) for p in true] + [(p, (200, 40, 40), 3) for p in ours]:
        ring = [px(z, y) for z, y in outline]
        draw.line(ring + ring[:1], fill=colour, width=width)
    for z, y in near:
        cx, cy = px(z, y)
        draw.ellipse([cx - 2, cy - 2, cx + 2, cy + 2], fill=(30, 60, 200))
    draw.text((MARGIN, size[1] + 5), f"{obj.name}: scan points (blue), solid voxels {voxel * 100:.0f} cm (grey), "
              "proxy (red), true object (green)", fill="black")  # fmt: skip
    image.save(args.out)
    print(
        f"{args.out}: slice {'XYZ'[axis]} = {x:.3f} m of {obj.name} in its grid frame, {len(near)} points, "
        f"{len(cells)} voxels"
    )


if __name__ == "__main__":
    main()
