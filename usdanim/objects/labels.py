"""Label vocabulary: normalise detector phrases (case, plural, synonyms) and tell room structure apart."""

from __future__ import annotations

import re
from functools import lru_cache

SYNONYMS = {
    "couch": "sofa",
    "settee": "sofa",
    "bookshelf": "shelf",
    "bookcase": "shelf",
    "shelving": "shelf",
    "dresser": "cabinet",
    "cupboard": "cabinet",
    "wardrobe": "cabinet",
    "bin": "trash can",
    "trash bin": "trash can",
    "garbage can": "trash can",
    "wastebasket": "trash can",
    "tv": "monitor",
    "television": "monitor",
    "computer monitor": "monitor",
    "screen": "monitor",
    "books": "book",
    "bag": "backpack",
    "rucksack": "backpack",
    "lamp shade": "lamp",
    "floor lamp": "lamp",
    "table lamp": "lamp",
    "flower pot": "vase",
    "plant pot": "vase",
}
# Room structure: never an object (it lives under /World/Room).
STRUCTURE = {"floor", "wall", "ceiling", "wood floor", "carpet", "ground", "flooring", "tile floor", "walls"}
# Objects solid all through (boxy furniture, closed containers): their proxies fill every unseen voxel of their hull.
# Other labels (chairs, tables, lamps, shelves, unknown words) fill only unseen space they shut in.
SOLID = {"sofa", "bed", "cabinet", "box", "nightstand", "ottoman", "refrigerator", "fridge", "washing machine",
         "dishwasher", "oven", "stove", "microwave", "printer", "trash can", "backpack", "suitcase", "bathtub",
         "toilet", "piano", "mattress", "crate", "chest", "pillow", "cushion", "counter", "kitchen counter",
         "kitchen cabinet", "file cabinet", "chest of drawers", "drawer", "cardboard box", "storage box",
         "tv stand", "book"}  # fmt: skip
# Boxy furniture that stands against a wall: its unseen back is taken to reach a wall within 0.6 m. A box, a bin or
# a backpack stands free: the unseen gap behind it stays empty.
AGAINST_WALL = {"sofa", "bed", "cabinet", "nightstand", "refrigerator", "fridge", "washing machine", "dishwasher",
                "oven", "stove", "piano", "counter", "kitchen counter", "kitchen cabinet", "file cabinet",
                "chest of drawers", "tv stand", "bathtub", "toilet"}  # fmt: skip
# Objects built of flat boards: their proxies are one box per board where the boards account for the scan.
BOARDS = {"shelf", "shelving unit", "book shelf", "book case"}
_IRREGULAR = {"shelves": "shelf", "people": "person", "mice": "mouse", "leaves": "leaf", "glasses": "glass"}
_KEEP_S = {"glass", "bus", "grass", "dress", "class", "lens", "canvas", "mattress", "ottoman"}


def singular(word: str) -> str:
    for plural, one in _IRREGULAR.items():
        if word.endswith(plural):
            return word[: -len(plural)] + one
    if word in _KEEP_S or len(word) <= 3 or not word.endswith("s") or word.endswith("ss"):
        return word
    if word.endswith("ies"):
        return word[:-3] + "y"
    if word.endswith(("ches", "shes", "xes", "sses")):
        return word[:-2]
    return word[:-1]


@lru_cache(maxsize=4096)  # a scan says the same few phrases thousands of times (75 µs each, 0.2 s a scan)
def normalize(phrase: str) -> str:
    """``"Chairs "`` → ``"chair"``, ``"Couch"`` → ``"sofa"``: lower case, single spaces, last word singular,
    synonyms to their canonical label."""
    words = re.sub(r"[^a-z0-9 ]+", " ", phrase.lower()).split()
    if not words:
        return ""
    joined = " ".join(words)
    if joined in SYNONYMS:
        return SYNONYMS[joined]
    words[-1] = singular(words[-1])
    joined = " ".join(words)
    return SYNONYMS.get(joined, joined)


def is_structure(label: str) -> bool:
    return label in STRUCTURE or label.endswith(" floor") or label.endswith(" wall")


def prim_name(label: str) -> str:
    """A USD identifier from a label: ``"trash can"`` → ``"trash_can"``."""
    name = re.sub(r"[^A-Za-z0-9_]", "_", label.strip()) or "object"
    return name if not name[0].isdigit() else f"_{name}"
