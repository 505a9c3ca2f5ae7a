"""Fusion benchmark: our whole fusion step (files → mesh) against the bare VoxelBlockGrid loop on frames in memory.

    python bench/bench_fusion.py [SCAN] [--voxel-size 0.02] [--threads N] [--repeat 3] [--device CUDA:0]

Without SCAN a 300-frame `usdanim synth` scan (seed 3) is made in a temporary folder first. Prints ms per frame
of both, their ratio (goal ≤ 1.3), the floor that the machine's cores set (the bare loop's CPU time plus decoding's,
spread over all cores; goal: ours within 1.15× it) and the peak resident memory of our step. Ours and the bare loop
run ``--repeat`` times in turn and their medians are compared: on a shared machine the speed drifts by 1.5× within
minutes. ``--threads N`` caps Open3D's
worker threads in both runs: with fewer integration threads than cores, the decoding process has a core of its own,
as it has on any machine with more cores than Open3D keeps busy. ``--device CUDA:0`` also runs our step with the TSDF
on that device, in turn with the CPU runs, and prints its ms per frame against the CPU path's (issue 27's GPU
figure); without the device it stops at once with ``usdanim build``'s one line saying why.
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

from usdanim.errors import UsdanimError
from usdanim.open3d_lib import open3d
from usdanim.reconstruction.fusion import FusionOptions, TsdfFusion, open3d_device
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


def baseline_frames(scan_dir: Path, options: FusionOptions, stored_colour: bool) -> list[tuple]:
    """The frames the bare loop integrates, decoded into Open3D images in memory: (depth, colour, colour K,
    extrinsic) each.

    ``stored_colour``: the colour images as the files hold them (1296×968 for ScanNet) with their K, which is what
    a bare loop over the scan integrates; otherwise the colour our reader makes (decoded at the voxel's detail).
    """
    o3d = open3d()
    scan = ScanFolder(scan_dir, ReadOptions(detections=False, color_pixel=options.voxel_size))
    paths = {index: color_path for index, _, color_path, _ in scan.frames}
    out = []
    for f in scan.iter_frames():
        depth = o3d.t.geometry.Image(np.ascontiguousarray(f.depth_raw[..., None]))
        if stored_colour:
            color = o3d.t.geometry.Image(np.ascontiguousarray(read_image(paths[f.index])[..., :3]))
            k_color = o3d.core.Tensor(f.K_color_file)
        else:
            color, k_color = o3d.t.geometry.Image(np.ascontiguousarray(f.color)), o3d.core.Tensor(f.K_color)
        out.append((depth, color, k_color, o3d.core.Tensor(np.linalg.inv(f.pose))))
    return out


def baseline(frames: list[tuple], K: np.ndarray, options: FusionOptions) -> tuple[float, int, float]:
    """The plain Open3D loop of its own examples over ``baseline_frames``: (seconds, faces, CPU seconds)."""
    o3d = open3d()
    K = o3d.core.Tensor(K)
    start, cpu = time.perf_counter(), time.process_time()
    grid = bare_grid(options, o3d.core.Device("CPU:0"))
    for d, c, kc, e in frames:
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
    parser.add_argument("--repeat", type=int, default=3, help="runs of ours and the bare loop, taken in turn")
    parser.add_argument("--device", help="also our step with the TSDF on this device (CUDA:0), against the CPU path")
    args = parser.parse_args()
    o3d = open3d()  # imported (0.7-0.8 s) before either is timed: our first run would otherwise pay it for both
    if args.threads:
        o3d.utility.set_max_threads(args.threads)
    options = FusionOptions(voxel_size=args.voxel_size)
    on_device = None if args.device is None else FusionOptions(voxel_size=args.voxel_size, device=args.device)
    if on_device is not None:
        try:
            open3d_device(args.device)
        except UsdanimError as exc:
            raise SystemExit(f"bench_fusion: {exc}") from None
    with tempfile.TemporaryDirectory() as tmp:
        scan = args.scan
        if scan is None:
            from usdanim.synth.generate import SynthOptions, synthesize

            scan = Path(tmp) / "scan"
            print("making a 300-frame synthetic scan (seed 3) ...", flush=True)
            synthesize(scan, SynthOptions(seed=3, frames=300))
        K = ScanFolder(scan).K_depth
        with PeakRss() as rss:  # before the bare loop's frames are held in memory
            t_ours, faces_ours, n = ours(scan, options)
        runs_ours, runs_base, cpu_base, cpu_decode, runs_device = [t_ours], [], [], [], []
        stored = baseline_frames(scan, options, stored_colour=True)
        for k in range(max(1, args.repeat)):  # in turn: a shared machine's speed drifts within minutes
            if k:
                runs_ours.append(ours(scan, options)[0])
            if on_device is not None:
                t_device, faces_device, _ = ours(scan, on_device)
                runs_device.append(t_device)
            t_base, faces_base, cpu = baseline(stored, K, options)
            runs_base.append(t_base)
            cpu_base.append(cpu)
            cpu_decode.append(decode_cpu(scan, options))
        del stored
        t_ours, t_base = float(np.median(runs_ours)), float(np.median(runs_base))
        t_same, _, _ = baseline(baseline_frames(scan, options, stored_colour=False), K, options)
        has_detections = (scan / "prediction").is_dir()
        t_dets = ours(scan, options, detections=True)[0] if has_detections else None
    print(f"machine: {describe()}")
    threads = open3d().utility.get_max_threads()
    print(
        f"scan: {scan if args.scan else 'synth seed 3'}, {n} frames, voxel {args.voxel_size * 100:g} cm, "
        f"{threads} Open3D threads; medians of {len(runs_ours)} runs taken in turn"
    )
    print(f"ours (files -> mesh, decode in worker processes): {1000 * t_ours / n:.1f} ms/frame, {faces_ours} faces "
          f"(runs: {', '.join(f'{1000 * t / n:.1f}' for t in runs_ours)})")  # fmt: skip
    print(
        f"baseline (bare VoxelBlockGrid loop, stored frames in memory): {1000 * t_base / n:.1f} ms/frame, "
        f"{faces_base} faces (runs: {', '.join(f'{1000 * t / n:.1f}' for t in runs_base)})"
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
    cpu_b, cpu_d = float(np.median(cpu_base)) / n, float(np.median(cpu_decode))
    floor = max(t_base / n, (cpu_b + cpu_d) / cores)
    print(
        f"CPU a frame: the bare loop {1000 * cpu_b:.1f} ms (all its threads), decoding {1000 * cpu_d:.1f} ms; on "
        f"{cores} cores no files -> mesh step can beat {1000 * floor:.1f} ms/frame: ratio >= {floor * n / t_base:.2f}; "
        f"ours {t_ours / n / floor:.2f}x that floor (goal <= 1.15)"
    )
    print(f"peak resident memory during our fusion: {rss.peak:.0f} MiB ({rss.peak - rss.base:.0f} MiB above start)")
    if runs_device:
        t_device = float(np.median(runs_device))
        print(
            f"ours with the TSDF on {args.device}: {1000 * t_device / n:.1f} ms/frame, {faces_device} faces (runs: "
            f"{', '.join(f'{1000 * t / n:.1f}' for t in runs_device)}); the CPU path {1000 * t_ours / n:.1f} ms/frame: "
            f"{t_ours / t_device:.2f}x"
        )


if __name__ == "__main__":
    main()
