"""Fake RAM-Grounded-SAM output with realistic detector noise, from the renderer's per-pixel ownership.

Noise: missed objects (more often when small or cut by the image border), boundary errors (dilated, eroded,
shifted masks), label confusions and alternative phrases with scores, duplicate part masks, false positives on
the room's walls and floor, occasional detections of the room structure itself, case/plural phrase variants.
The output follows ``../shared/data/DETECTIONS_FORMAT.md``: a label dict and a uint8 mask painted in order.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

# True label -> phrases a detector confuses it with (the first ones most often).
CONFUSIONS: dict[str, list[str]] = {
    "table": ["desk", "coffee table", "counter"],
    "chair": ["stool", "seat", "armchair"],
    "sofa": ["couch", "armchair", "bed"],
    "bed": ["mattress", "sofa", "pillow"],
    "shelf": ["bookshelf", "cabinet", "book"],
    "cabinet": ["dresser", "shelf", "drawer"],
    "box": ["ottoman", "crate", "table"],
    "vase": ["pot", "bottle", "cup"],
    "book": ["books", "box", "paper"],
    "monitor": ["tv", "screen", "computer"],
    "trash can": ["bin", "basket", "bucket"],
    "lamp": ["lamp shade", "light", "floor lamp"],
    "backpack": ["bag", "handbag", "pillow"],
    "picture": ["painting", "poster", "frame"],
}
FALSE_POSITIVE_PHRASES = ["picture", "window", "poster", "rug", "curtain", "door"]
STRUCTURE_PHRASES = {"floor": ["floor", "wood floor", "carpet"], "wall": ["wall"], "ceiling": ["ceiling"]}


@dataclass(frozen=True)
class DetectorNoise:
    """Probabilities of the detector's errors (per visible object per frame unless said otherwise)."""

    min_pixels: int = 700
    miss: float = 0.08
    confuse: float = 0.12
    second_phrase: float = 0.5
    duplicate: float = 0.08
    false_positive: float = 0.15  # per frame
    structure: float = 0.15  # per frame
    boundary_px: int = 3
    variant: float = 0.2


def _variant(rng: np.random.Generator, phrase: str, p: float) -> str:
    if rng.random() >= p:
        return phrase
    choice = rng.integers(3)
    if choice == 0:
        return phrase.capitalize()
    if choice == 1:
        return phrase + ("es" if phrase.endswith(("s", "sh", "ch")) else "s")
    return phrase.upper() if len(phrase) <= 3 else phrase.title()


def _perturb(rng: np.random.Generator, mask: np.ndarray, px: int) -> np.ndarray:
    """Boundary error on a boolean mask: dilate, erode or shift by up to ``px`` pixels (cropped for speed)."""
    ys, xs = np.nonzero(mask)
    pad = px + 2
    y0, y1 = max(ys.min() - pad, 0), min(ys.max() + pad + 1, mask.shape[0])
    x0, x1 = max(xs.min() - pad, 0), min(xs.max() + pad + 1, mask.shape[1])
    crop = mask[y0:y1, x0:x1]
    k = int(rng.integers(1, px + 1))
    op = rng.integers(3)
    if op == 0:
        crop = ndimage.binary_dilation(crop, iterations=k)
    elif op == 1:
        eroded = ndimage.binary_erosion(crop, iterations=k)
        crop = eroded if eroded.sum() > 0.5 * crop.sum() else crop
    else:
        crop = np.roll(crop, (int(rng.integers(-k, k + 1)), int(rng.integers(-k, k + 1))), axis=(0, 1))
    out = np.zeros_like(mask)
    out[y0:y1, x0:x1] = crop
    return out


def _box(mask: np.ndarray, rng: np.random.Generator) -> list[float]:
    ys, xs = np.nonzero(mask)
    j = rng.normal(0.0, 2.0, 4)
    h, w = mask.shape
    return [
        float(np.clip(xs.min() + j[0], 0, w)), float(np.clip(ys.min() + j[1], 0, h)),
        float(np.clip(xs.max() + 1 + j[2], 0, w)), float(np.clip(ys.max() + 1 + j[3], 0, h)),
    ]  # fmt: skip


def detect(
    owner: np.ndarray,
    owners: list[tuple[str, str]],
    rng: np.random.Generator,
    noise: DetectorNoise = DetectorNoise(),
) -> tuple[dict, np.ndarray] | None:
    """Detections of one colour frame.

    owner: (h, w) int32, index into ``owners`` of the element seen at each pixel, -1 for none.
    owners: (label, "object" | "structure") per element. Returns (label JSON dict, (h, w) uint8 mask), or None
    when nothing was detected (the frame then gets no files, as the real writer does).
    """
    h, w = owner.shape
    counts = np.bincount(owner[owner >= 0].ravel(), minlength=len(owners))
    items: list[tuple[np.ndarray, dict[str, float]]] = []
    for index, (label, kind) in enumerate(owners):
        if counts[index] < noise.min_pixels:
            continue
        mask = owner == index
        if kind == "structure":
            if rng.random() < noise.structure:
                phrase = str(rng.choice(STRUCTURE_PHRASES[label]))
                items.append((mask, {phrase: round(float(rng.uniform(0.3, 0.6)), 4)}))
            continue
        ys, xs = np.nonzero(mask)
        truncated = ys.min() == 0 or xs.min() == 0 or ys.max() == h - 1 or xs.max() == w - 1
        p_miss = noise.miss + (0.15 if counts[index] < 3 * noise.min_pixels else 0.0) + (0.05 if truncated else 0.0)
        if rng.random() < p_miss:
            continue
        mask = _perturb(rng, mask, noise.boundary_px)
        phrases: dict[str, float] = {}
        score = float(rng.uniform(0.42, 0.88))
        others = CONFUSIONS.get(label, [])
        if others and rng.random() < noise.confuse:
            top = others[min(int(rng.geometric(0.6)) - 1, len(others) - 1)]
            phrases[_variant(rng, top, noise.variant)] = round(score, 4)
            if rng.random() < 0.7:
                phrases[_variant(rng, label, noise.variant)] = round(score * float(rng.uniform(0.6, 0.95)), 4)
        else:
            phrases[_variant(rng, label, noise.variant)] = round(score, 4)
            if others and rng.random() < noise.second_phrase:
                phrases[_variant(rng, others[0], noise.variant)] = round(score * float(rng.uniform(0.35, 0.8)), 4)
        items.append((mask, phrases))
        if rng.random() < noise.duplicate:
            ys, xs = np.nonzero(mask)
            part = mask.copy()
            if rng.random() < 0.5:
                part[:, : int(np.median(xs))] = False
            else:
                part[: int(np.median(ys)), :] = False
            if part.sum() >= noise.min_pixels:
                items.append((part, {_variant(rng, label, noise.variant): round(score * 0.9, 4)}))
    if rng.random() < noise.false_positive:
        cy, cx = rng.uniform(0.15, 0.85) * h, rng.uniform(0.15, 0.85) * w
        ry, rx = rng.uniform(0.04, 0.12) * h, rng.uniform(0.04, 0.12) * w
        yy, xx = np.ogrid[0:h, 0:w]
        blob = ((yy - cy) / ry) ** 2 + ((xx - cx) / rx) ** 2 < 1.0
        phrase = str(rng.choice(FALSE_POSITIVE_PHRASES))
        items.append((blob, {phrase: round(float(rng.uniform(0.3, 0.55)), 4)}))
    if not items:
        return None
    order = rng.permutation(len(items))
    image = np.zeros((h, w), dtype=np.uint8)
    entries: list[dict] = [{"value": 0, "label": "background"}]
    tags: list[str] = []
    for value, i in enumerate(order[:255], start=1):
        mask, phrases = items[int(i)]
        image[mask] = value
        entries.append({"value": value, "labels": phrases, "box": [round(b, 2) for b in _box(mask, rng)]})
        for phrase in phrases:
            if phrase.lower() not in tags:
                tags.append(phrase.lower())
    label = {"raw_tags": ". ".join(tags), "tags": ". ".join(tags), "mask": entries}
    return label, image
