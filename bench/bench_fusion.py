"""Fusion benchmark: our whole fusion step (files → mesh) against the bare VoxelBlockGrid loop on frames in memory.

    python bench/bench_fusion.py [SCAN] [--voxel-size 0.02] [--threads N]

Without SCAN a 300-frame `usdanim synth` scan (seed 3) is made in a temporary folder first. Prints ms per frame
of both, their ratio (goal ≤ 1.3), the floor that the machine's cores set (the bare loop's CPU time plus decoding's,
spread over all cores) and the peak resident memory of our step. ``--threads N`` caps Open3D's
worker threads in both runs: with fewer integration threads than cores, the decoding process has a core of its own,
as it has on any machine with more cores than Open3D keeps busy.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
from _machine import describe, rss_mib

from usdanim.open3d_lib import open3d
from usdanim.reconstruction.fusion import FusionOptions, TsdfFusion
from usdanim.scan.decode import decode_frame
from usdanim.scan.images import read_image
from usdanim.scan.reader import ReadOptions, ScanFolder


class PeakRss:
    """Samples this process's RSS every 20 ms while active."""

    def __enter__(self):
        self.peak = rss_mib()
        self.base = self.peak
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()
        return self

    def _run(self):
        while not self._stop.wait(0.02):
            self.peak = max(self.peak, rss_mib())

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()


def ours(scan_dir: Path, options: FusionOptions, detections: bool = False) -> tuple[float, int, int]:
    """Our fusion step from files to mesh; ``detections`` also decodes prediction/ as ``usdanim build`` does."""
    scan = ScanFolder(scan_dir, ReadOptions(detections=detections, color_pixel=options.voxel_size))  # as build reads
    start = time.perf_counter()
    fusion = TsdfFusion(scan.K_depth, options)
    for frame in scan.iter_frames():
        fusion.integrate(frame)
    mesh = fusion.extract()
    return time.perf_counter() - start, len(mesh.faces), len(scan)


def baseline(scan_dir: Path, options: FusionOptions, stored_colour: bool) -> tuple[float, int, float]:
    """The plain Open3D loop of its own examples, on frames already decoded in memory.

    ``stored_colour``: the colour images as the files hold them (1296×968 for ScanNet) with their K, which is what
    a bare loop over the scan integrates; otherwise the colour our reader makes (decoded at the voxel's detail).
    """
    o3d = open3d()
    scan = ScanFolder(scan_dir, ReadOptions(detections=False, color_pixel=options.voxel_size))
    frames = list(scan.iter_frames())
    device = o3d.core.Device("CPU:0")
    K = o3d.core.Tensor(scan.K_depth)
    depth = [o3d.t.geometry.Image(np.ascontiguousarray(f.depth_raw[..., None])) for f in frames]
    if stored_colour:
        paths = {index: color_path for index, _, color_path, _ in scan.frames}
        color = [o3d.t.geometry.Image(np.ascontiguousarray(read_image(paths[f.index])[..., :3])) for f in frames]
        k_color = [o3d.core.Tensor(f.K_color_file) for f in frames]
    else:
        color = [o3d.t.geometry.Image(np.ascontiguousarray(f.color)) for f in frames]
        k_color = [o3d.core.Tensor(f.K_color) for f in frames]
    extrinsics = [o3d.core.Tensor(np.linalg.inv(f.pose)) for f in frames]
    start, cpu = time.perf_counter(), time.process_time()
    grid = bare_grid(options, device)
    for d, c, kc, e in zip(depth, color, k_color, extrinsics, strict=True):
        blocks = grid.compute_unique_block_coordinates(d, K, e, 1000.0, options.depth_max, options.trunc_voxels)
        grid.integrate(blocks, d, c, K, kc, e, 1000.0, options.depth_max, options.trunc_voxels)
    mesh = grid.extract_triangle_mesh(weight_threshold=3.0)
    return time.perf_counter() - start, len(mesh.triangle.indices), time.process_time() - cpu


def bare_grid(options: FusionOptions, device):
    """The VoxelBlockGrid of Open3D's own examples, with our fusion's parameters."""
    o3d = open3d()
    return o3d.t.geometry.VoxelBlockGrid(
        attr_names=("tsdf", "weight", "color"),
        attr_dtypes=(o3d.core.float32, o3d.core.float32, o3d.core.float32),
        attr_channels=((1), (1), (3)),
        voxel_size=options.voxel_size,
        block_resolution=options.block_resolution,
        block_count=options.block_count,
        device=device,
    )


def decode_cpu(scan_dir: Path, options: FusionOptions, frames: int = 40) -> float:
    """CPU seconds per frame that decoding a frame (depth + colour, as our fusion step reads them) takes."""
    scan = ScanFolder(scan_dir, ReadOptions(detections=False, color_pixel=options.voxel_size))
    k = min(frames, len(scan))
    cpu = time.process_time()
    for i in range(k):
        decode_frame(*scan._job(i))
    return (time.process_time() - cpu) / k


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scan", nargs="?", type=Path)
    parser.add_argument("--voxel-size", type=float, default=0.02)
    parser.add_argument("--threads", type=int, default=0, help="Open3D worker threads (default: all cores)")
    args = parser.parse_args()
    if args.threads:
        open3d().utility.set_max_threads(args.threads)
    options = FusionOptions(voxel_size=args.voxel_size)
    with tempfile.TemporaryDirectory() as tmp:
        scan = args.scan
        if scan is None:
            from usdanim.synth.generate import SynthOptions, synthesize

            scan = Path(tmp) / "scan"
            print("making a 300-frame synthetic scan (seed 3) ...", flush=True)
            synthesize(scan, SynthOptions(seed=3, frames=300))
        with PeakRss() as rss:
            t_ours, faces_ours, n = ours(scan, options)
        t_base, faces_base, cpu_base = baseline(scan, options, stored_colour=True)
        cpu_decode = decode_cpu(scan, options)
        t_same, _, _ = baseline(scan, options, stored_colour=False)
        has_detections = (scan / "prediction").is_dir()
        t_dets = ours(scan, options, detections=True)[0] if has_detections else None
    print(f"machine: {describe()}")
    threads = open3d().utility.get_max_threads()
    print(
        f"scan: {scan if args.scan else 'synth seed 3'}, {n} frames, voxel {args.voxel_size * 100:g} cm, "
        f"{threads} Open3D threads"
    )
    print(f"ours (files -> mesh, decode in a worker process): {1000 * t_ours / n:.1f} ms/frame, {faces_ours} faces")
    print(
        f"baseline (bare VoxelBlockGrid loop, stored frames in memory): {1000 * t_base / n:.1f} ms/frame, "
        f"{faces_base} faces"
    )
    print(f"ratio ours/baseline: {t_ours / t_base:.2f} (goal <= 1.3)")
    print(
        f"stricter: the bare loop on our reader's frames (colour as our reader decodes it): "
        f"{1000 * t_same / n:.1f} ms/frame, ratio {t_ours / t_same:.2f}"
    )
    if t_dets is not None:
        print(
            f"ours also decoding the detections (as build does): {1000 * t_dets / n:.1f} ms/frame, "
            f"ratio {t_dets / t_base:.2f}"
        )
    cores = os.cpu_count() or 1
    floor = max(t_base / n, (cpu_base / n + cpu_decode) / cores)
    print(
        f"CPU a frame: the bare loop {1000 * cpu_base / n:.1f} ms (all its threads), decoding "
        f"{1000 * cpu_decode:.1f} ms; on {cores} cores no files -> mesh step can beat {1000 * floor:.1f} ms/frame: "
        f"ratio >= {floor * n / t_base:.2f}"
    )
    print(f"peak resident memory during our fusion: {rss.peak:.0f} MiB ({rss.peak - rss.base:.0f} MiB above start)")


if __name__ == "__main__":
    main()
