"""The proxy harness: volume IoU of every object's collision proxy against its true shape over many synth rooms,
with each proxy rule of docs/proxies.md switched off in turn (the ablation that says which rules earn their keep).

    python bench/proxy_harness.py [--cache DIR] [--scans DIR] [--frames 120] [--ablate] [--rules 1,6]

Rooms: fourteen living rooms the rules were tuned on (``TUNING``), and rooms kept out of tuning (``HELD_OUT``): two
more living rooms and four bedrooms (``usdanim synth --room bedroom``: a wardrobe and two nightstands all labelled
cabinet, pictures on the walls). Each is rendered (``synth``) and reconstructed (``build.reconstruct``) once into
the cache; then the proxy step of the build (proxies, then completion by twins) runs once per configuration:
``baseline`` (every rule on) and, with ``--ablate``, one rule off at a time. Prints per configuration the mean IoU
of the tuning and held-out objects, how many reach 0.7, and the change against the baseline; writes everything to
``CACHE/results.json``. A rule whose removal moves neither mean by more than 0.005 does not earn its keep.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import pickle
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from _machine import describe
from bench_proxies import _reconstruct, _true_objects

import usdanim.commands.build as build_module
import usdanim.proxies.object_proxy as object_proxy
import usdanim.proxies.voxel_fill as voxel_fill
from usdanim.commands import evaluation

TUNING = [("living", s) for s in (3, 7, 11, 13, 17, 19, 23, 29, 31, 37, 41, 43, 47, 59)]
HELD_OUT = [("living", 5), ("living", 61)] + [("bedroom", s) for s in (10, 11, 12, 13)]


def _off(module, name: str, replacement):
    """A switch that puts ``replacement`` in place of ``module.name`` while it is on."""

    @contextlib.contextmanager
    def switch() -> Iterator[None]:
        real = getattr(module, name)
        setattr(module, name, replacement)
        try:
            yield
        finally:
            setattr(module, name, real)

    return switch


def _options_off(**changes):
    """A switch that builds every object's proxy options with ``changes`` (a ProxyOptions field off)."""
    import dataclasses

    real = build_module.proxy_options
    return _off(build_module, "proxy_options", lambda o, label: dataclasses.replace(real(o, label), **changes))


def _no_points(points, *args, **kwargs):
    return np.zeros(len(points), dtype=bool)


# rule (docs/proxies.md's numbering) -> the switch that turns it off
RULES = {
    "1 walls' faces left out": _off(object_proxy, "_on_walls", _no_points),
    "1 what stands on it left out": _off(build_module, "_without_what_stands_on_them", lambda samples: samples),
    "2 grid turned flattest": _off(object_proxy, "flattest_yaw", lambda points, normals, yaw: yaw),
    "2 grid shifted": _off(object_proxy, "grid_offset", lambda points, normals, voxel: np.zeros(3)),
    "3 round completion": _options_off(complete_round=False),
    "4 symmetry": _options_off(complete_mirror=False),
    "5 seen-through points left out": _off(object_proxy, "seen_through", _no_points),
    "6 slab rectangles": _off(voxel_fill, "slab_rectangles", lambda tops, *args: np.zeros_like(tops)),
    "9 facet fit": _options_off(fit_surface=False),
    "9 trim to hull": _off(object_proxy, "trim_to_hull", lambda manifold, *args: manifold),
    "11 boards": _options_off(boards=False),
    "12 twins": _off(build_module, "_twin_of", lambda *args: None),
}


def _scan(scans: Path, cache: Path, room: str, seed: int, frames: int, rebuild: bool) -> tuple:
    """(model, build options, FreeSpace, true meshes by object name) of one synth room, from the cache if there."""
    from usdanim.synth.generate import SynthOptions, synthesize

    name = f"{room}-{seed}-{frames}"
    scan, model_file = scans / name, cache / "models" / f"{name}.pkl"
    if not (scan / "ground_truth" / "scene.json").is_file():
        synthesize(scan, SynthOptions(seed=seed, frames=frames, room=room))
    if rebuild or not model_file.is_file():
        model, options, free = _reconstruct(scan)
        model_file.parent.mkdir(parents=True, exist_ok=True)
        model_file.write_bytes(pickle.dumps((model, options, free, _true_objects(scan, model)), protocol=5))
    return pickle.loads(model_file.read_bytes())


def _ious(model, options, free, truth) -> dict[str, float]:
    """Volume IoU of each object's proxy (the build's whole proxy step) against its true shape."""
    proxies = build_module.object_proxies(model, options, free)
    return {name: evaluation.volume_iou(p.mesh, truth[name]) for name, p in sorted(proxies.items()) if name in truth}


def _summary(results: dict[str, dict[str, float]], scans: list[tuple[str, int]]) -> tuple[float, int, int]:
    values = [v for room, seed in scans for v in results.get(f"{room}-{seed}", {}).values()]
    return (float(np.mean(values)) if values else float("nan")), sum(v >= 0.7 for v in values), len(values)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cache", type=Path, default=Path("/tmp/usdanim-proxy-harness"))
    parser.add_argument("--scans", type=Path, default=None, help="where the synth scans are kept (default CACHE/scans)")
    parser.add_argument("--frames", type=int, default=120)
    parser.add_argument("--ablate", action="store_true", help="also run with each rule off in turn")
    parser.add_argument("--rules", default="", help="comma-separated rule numbers to ablate (default: all)")
    parser.add_argument("--rebuild", action="store_true", help="reconstruct the cached scans again")
    args = parser.parse_args()
    print(f"machine: {describe()}")
    scans = TUNING + HELD_OUT
    data = {}
    for room, seed in scans:
        t = time.perf_counter()
        data[f"{room}-{seed}"] = _scan(args.scans or args.cache / "scans", args.cache, room, seed, args.frames,
                                       args.rebuild)  # fmt: skip
        print(f"scan {room} seed {seed}: {len(data[f'{room}-{seed}'][0].objects)} objects "
              f"({time.perf_counter() - t:.0f} s)", flush=True)  # fmt: skip
    wanted = [r.strip() for r in args.rules.split(",") if r.strip()]
    configs = ["baseline"] + ([r for r in RULES if not wanted or r.split()[0] in wanted] if args.ablate else [])
    out: dict[str, dict] = {}
    print(f"{'configuration':34s} {'tuning':>7s} {'≥0.7':>7s} {'held out':>8s} {'≥0.7':>7s} {'Δ tuning':>9s} "
          f"{'Δ held':>7s} {'s':>5s}")  # fmt: skip
    for config in configs:
        t = time.perf_counter()
        switch = RULES[config]() if config in RULES else contextlib.nullcontext()
        with switch:
            results = {key: _ious(*value) for key, value in data.items()}
        out[config] = results
        tune, tune_ok, tune_n = _summary(results, TUNING)
        held, held_ok, held_n = _summary(results, HELD_OUT)
        base_t, _, _ = _summary(out["baseline"], TUNING)
        base_h, _, _ = _summary(out["baseline"], HELD_OUT)
        print(f"{config:34s} {tune:7.3f} {tune_ok:3d}/{tune_n:<3d} {held:8.3f} {held_ok:3d}/{held_n:<3d} "
              f"{tune - base_t:+9.3f} {held - base_h:+7.3f} {time.perf_counter() - t:5.0f}", flush=True)  # fmt: skip
        (args.cache / "results.json").write_text(json.dumps(out, indent=1, sort_keys=True))
    print("per object (baseline):")
    for key, values in out["baseline"].items():
        print(f"  {key}: " + ", ".join(f"{name} {v:.2f}" for name, v in values.items()))


if __name__ == "__main__":
    main()
