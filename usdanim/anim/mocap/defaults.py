"""The default clip library, converted by our own importer from the sample mocap in ``shared/data/bvh``:
``python -m usdanim.anim.mocap.defaults SHARED_DATA`` (``make clips``) rewrites ``clips/``. Sources, licences
and credits: ``clips/CREDITS.md``."""

from __future__ import annotations

import sys
from pathlib import Path

from .library import builtin_dir, make_clip, save_clip

# motion → (file under shared/data/bvh, frames to use or None for all)
DEFAULTS: dict[str, tuple[str, tuple[int, int] | None]] = {
    "walk": ("mass/data/motion/walk.bvh", None),
    "run": ("mass/data/motion/run.bvh", None),
    "backflip": ("mass/data/motion/backflip.bvh", None),
    "jump": ("cmu_iclone/002_04.bvh", None),
    "climb": ("cmu_iclone/001_08.bvh", (150, 390)),  # the climb up onto the playground's platform
}


def main(argv: list[str]) -> int:
    data = Path(argv[0] if argv else "../shared/data") / "bvh"
    out = builtin_dir()
    for old in out.glob("*.npz"):
        old.unlink()
    for motion, (name, frames) in DEFAULTS.items():
        clip = make_clip(data / name, motion, frames, name=Path(name).stem)
        path = save_clip(clip, out)
        print(f"{motion}: {name} -> {path.name} ({len(clip.root)} frames at {clip.fps:.0f} fps)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
