"""The whole build against the bare loop: each step's share (fusion with reading, instances, planes, alignment,
proxies, write) of one ``usdanim build`` beside the plain decode + integrate + extract loop over the same
frames, in one run; and the instance step against a per-pair loop in the report's manner.

    python bench/bench_build.py [SCAN] [--frames 240] [--pairs N] [--repeat 3]

Without SCAN a ``usdanim synth`` scan (seed 5: twelve objects) of ``--frames`` frames is made in a temporary
folder first. Goals: the whole build within 2× the bare loop; the instance step ≥ 20× the per-pair loop
(``per_pair_loop.py``), run on all the scan's frames with detections (22–35 s for 236) or, with ``--pairs``, on
the first N and scaled to all of them (it grows with the instances it meets, so that scaling flatters it), and, like for
like, against ours alone on the same decoded frames. The build and the bare loop run ``--repeat`` times in turn
and their medians are compared (each step's share: its median); on a shared machine the speed drifts by 1.5×
within minutes.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
from _machine import describe
from bench_fusion import PeakRss, bare_grid

from usdanim.commands.build import BuildOptions, reconstruct, write_scene
from usdanim.open3d_lib import open3d
from usdanim.reconstruction.fusion import FusionOptions
from usdanim.scan.images import read_image
from usdanim.scan.reader import ReadOptions, ScanFolder


def bare_loop(scan_dir: Path, options: FusionOptions) -> tuple[float, int]:
    """Open3D's own example loop: decode each frame's depth and colour file, integrate, and extract the mesh at
    the end; (seconds, frames)."""
    o3d = open3d()
    scan = ScanFolder(scan_dir, ReadOptions(detections=False))
    start = time.perf_counter()
    grid = bare_grid(options, o3d.core.Device("CPU:0"))
    K = o3d.core.Tensor(scan.K_depth)
    k_color = o3d.core.Tensor(scan.K_color_file if scan.K_color_file is not None else scan.K_depth)
    frames = 0
    for _, depth_path, color_path, pose in scan.frames:  # the scan's valid frames, poses already read
        depth = o3d.t.geometry.Image(np.ascontiguousarray(read_image(depth_path)[..., None]))
        color = o3d.t.geometry.Image(np.ascontiguousarray(read_image(color_path)[..., :3]))
        extrinsic = o3d.core.Tensor(np.linalg.inv(pose))
        blocks = grid.compute_unique_block_coordinates(depth, K, extrinsic, 1000.0, options.depth_max,
                                                       options.trunc_voxels)  # fmt: skip
        grid.integrate(blocks, depth, color, K, k_color, extrinsic, 1000.0, options.depth_max, options.trunc_voxels)
        frames += 1
    grid.extract_triangle_mesh(weight_threshold=3.0)
    return time.perf_counter() - start, frames


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scan", nargs="?", type=Path)
    parser.add_argument("--frames", type=int, default=240)
    parser.add_argument("--pairs", type=int, default=0, help="frames the per-pair loop runs on (0: all)")
    parser.add_argument("--repeat", type=int, default=3, help="runs of our build and the bare loop, taken in turn")
    args = parser.parse_args()
    from per_pair_loop import frames_with_detections, instances_per_pair

    options = BuildOptions()
    open3d()  # imported (0.7-0.8 s) before either is timed: the first build would otherwise pay it for both
    with tempfile.TemporaryDirectory() as tmp:
        scan = args.scan
        if scan is None:
            from usdanim.synth.generate import SynthOptions, synthesize

            scan = Path(tmp) / "scan"
            print(f"making a {args.frames}-frame synthetic scan (seed 5) ...", flush=True)
            synthesize(scan, SynthOptions(seed=5, frames=args.frames))
        builds, bares, runs = [], [], []
        for _ in range(max(1, args.repeat)):  # in turn: a shared machine's speed drifts within minutes
            with PeakRss() as rss:
                start = time.perf_counter()
                model = reconstruct(scan, options)
                t = time.perf_counter()
                write_scene(Path(tmp) / "out", model, options, scan.name)
                model.timings["write"] = time.perf_counter() - t
                builds.append(time.perf_counter() - start)
            runs.append(model.timings)
            bare, frames = bare_loop(scan, options.fusion_options())
            bares.append(bare)
        with_detections = model.objects is not None  # a scan without prediction/ has no instance step
        if with_detections:
            pairs_s, alone_s, pairs_frames = instances_per_pair(scan, options.voxel_size, args.pairs)
            detected = frames_with_detections(scan)  # the frames our step integrates: those with a detections file
    total, bare = float(np.median(builds)), float(np.median(bares))
    timings = {step: float(np.median([r[step] for r in runs])) for step in runs[0]}
    print(f"machine: {describe()}")
    objects = len(model.objects or [])
    print(f"scan: {scan if args.scan else 'synth seed 5'}, {frames} frames, {objects} objects, "
          f"{len(model.mesh.faces)} faces; medians of {len(builds)} runs of each, taken in turn")  # fmt: skip
    print(f"bare loop (decode + integrate + extract, Open3D's example): {bare:.1f} s "
          f"({1000 * bare / frames:.0f} ms/frame; runs {', '.join(f'{b:.1f}' for b in bares)})")  # fmt: skip
    print(f"our build: {total:.1f} s = {total / bare:.2f}x the bare loop (goal <= 2); runs "
          f"{', '.join(f'{b:.1f} ({b / a:.2f}x)' for b, a in zip(builds, bares, strict=True))}; "
          f"peak RSS {rss.peak:.0f} MiB")  # fmt: skip
    other = float(np.median([b - sum(r.values()) for b, r in zip(builds, runs, strict=True)]))
    for step, seconds in [*timings.items(), ("the rest", other)]:
        print(f"  {step:<10} {seconds:7.1f} s  {100 * seconds / total:5.1f} %  {seconds / bare:5.2f}x the bare loop")
    if not with_detections:
        print("instances: the scan has no detections (prediction/), so no instance step to compare")
        return
    scaled = pairs_s / pairs_frames * detected
    on = f"{pairs_frames} frames" + (f" -> {scaled:.1f} s scaled to {detected}" if pairs_frames < detected else "")
    each = ", ".join(f"{r['instances']:.2f}" for r in runs)
    print(f"instances: ours in the build {timings['instances']:.1f} s ({1000 * timings['instances'] / detected:.1f} "
          f"ms/frame with detections, {detected} of {frames}; runs {each}); per-pair loop {pairs_s:.1f} s on {on}: "
          f"{scaled / timings['instances']:.1f}x faster (goal >= 20)")  # fmt: skip
    print(f"  like for like, both alone on the same {pairs_frames} decoded frames: ours {alone_s:.2f} s, the per-pair "
          f"loop {pairs_s:.1f} s: {pairs_s / alone_s:.1f}x (in the build, ours shares the cores with the decoding "
          "processes and Open3D's threads)")  # fmt: skip


if __name__ == "__main__":
    main()
