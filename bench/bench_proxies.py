"""Proxy benchmark: time per object of our collision proxies against the report's plain pipeline, and the volume
IoU each gets against the true objects.

    python bench/bench_proxies.py [SCAN]

Without SCAN a 120-frame `usdanim synth` scan (seed 3) is made in a temporary folder first. The scan is built once
(`build.reconstruct`); then every object's proxy is made again, timed, twice: ours (round completion, grid turned
and shifted, space carving against the depth frames, facet fit, hull cut, decimation) and the baseline (the
report's voxelize → union → decimate, automated: the same code with the fit, the carving and the completion off).
Prints per object the seconds and IoU of both, and the ratio of total time.
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
from pathlib import Path

import numpy as np
from _machine import describe

import usdanim.commands.build as build_module
from usdanim.commands import evaluation
from usdanim.geometry import TriMesh
from usdanim.proxies.object_proxy import make_proxy, sample_faces


def _reconstruct(scan: Path):
    """(model, build options, FreeSpace) of the scan: the build's own proxy step is intercepted for its inputs."""
    captured = {}
    real = build_module.object_proxies

    def capture(model, options, free):
        captured.update(options=options, free=free)
        return real(model, options, free)

    build_module.object_proxies = capture
    try:
        model = build_module.reconstruct(scan, build_module.BuildOptions())
    finally:
        build_module.object_proxies = real
    return model, captured["options"], captured["free"]


def _true_objects(scan: Path, model) -> dict[str, TriMesh]:
    """Each object's true mesh (stage frame): the synth object most of its faces were transferred from."""
    summary, truth, _, truth_instance = evaluation.load_ground_truth(scan)
    m = model.alignment.scan_to_stage
    transferred = evaluation.transfer_instances(model.mesh.transformed(np.linalg.inv(m)), truth, truth_instance)
    out = {}
    for obj in model.objects:
        matched = evaluation.true_object(obj.faces, transferred, summary, truth, m)
        if matched is not None:
            out[obj.name] = matched[1]
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("scan", nargs="?")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        scan = Path(args.scan) if args.scan else Path(tmp) / "scan"
        if not args.scan:
            from usdanim.synth.generate import SynthOptions, synthesize

            synthesize(scan, SynthOptions(seed=3, frames=120))
        model, options, free = _reconstruct(scan)
        if not model.objects:
            raise SystemExit(f"{scan}: no objects to make proxies of (the scan has no detections in prediction/)")
        truth = _true_objects(scan, model) if (scan / "ground_truth").is_dir() else {}
    blockers = build_module.proxy_blockers(model.segmentation.planes)
    ours = build_module.proxy_options(options, "")  # the build's voxel size and budget; the fill per label below
    plain = dataclasses.replace(ours, fit_surface=False, complete_round=False)
    print(f"machine: {describe()}")
    print(f"scan: {scan if args.scan else 'synth seed 3, 120 frames'}, {len(model.objects)} objects, "
          f"{ours.voxel_size * 100:.0f} cm voxels, {ours.face_budget} faces")  # fmt: skip
    print(f"{'object':16s} {'ours s':>7s} {'IoU':>5s} {'faces':>5s}  {'plain s':>7s} {'IoU':>5s} {'faces':>5s}")
    total = [0.0, 0.0]
    for obj in model.objects:
        points, normals = sample_faces(model.mesh.vertices, model.mesh.faces[obj.faces], options.voxel_size)
        fill = build_module.proxy_options(options, obj.label)
        row = []
        for k, (opts, fs, nrm) in enumerate(((fill, free, normals), (plain, None, None))):
            t = time.perf_counter()
            proxy = make_proxy(points, opts, blockers, fs, nrm)
            seconds = time.perf_counter() - t
            total[k] += seconds
            iou = (
                evaluation.proxy_metrics(proxy.mesh, truth[obj.name], 0.05)["volume_iou"]
                if obj.name in truth
                else np.nan
            )
            row.append(f"{seconds:7.2f} {iou:5.2f} {len(proxy.mesh.faces):5d}")
        print(f"{obj.name:16s} {row[0]}  {row[1]}")
    print(
        f"total: ours {total[0]:.1f} s, plain {total[1]:.1f} s, ratio ours/plain {total[0] / max(total[1], 1e-9):.2f}"
    )


if __name__ == "__main__":
    main()
