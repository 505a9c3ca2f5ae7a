"""Layers as text (``usdanim cat``) and layer-by-layer diffs of stages (``usdanim diff``)."""

from __future__ import annotations

import difflib
import hashlib
import os
import re
from pathlib import Path

from pxr import Sdf

from ..errors import InputError
from .read import open_usd

_LONG = re.compile(r"^(\s*.*?= )(\[.*\]|\{.*\})(.*)$")


def layer_text(path: str | Path) -> str:
    """Any layer (usda, usdc) rendered as usda text."""
    return open_usd(path, Sdf.Layer.FindOrOpen, "layer does not exist", "not a USD layer").ExportToString()


def summarise(text: str, limit: int = 240) -> str:
    """Long array / time-sample lines shortened to their start, value count and a digest, so that a diff
    says *that* a big array changed without printing it."""
    out = []
    for line in text.splitlines():
        if len(line) > limit:
            m = _LONG.match(line)
            head = m.group(1) if m else line[:80]
            digest = hashlib.sha1(line.encode()).hexdigest()[:10]
            values = line.count(",") + 1
            out.append(f"{head}<{values} values, sha1 {digest}>")
        else:
            out.append(line)
    return "\n".join(out) + "\n"


def stage_layers(root: Path) -> dict[str, Path]:
    """Relative path → file of every layer of a stage folder (or a single layer file)."""
    if root.is_file():
        return {root.name: root}
    if not root.is_dir():
        raise InputError(root, "neither a stage folder nor a layer")
    files = [p for p in root.rglob("*") if p.suffix in (".usda", ".usdc", ".usd") and p.is_file()]
    return {str(p.relative_to(root)): p for p in sorted(files)}


def layer_stack(root: Path) -> dict[str, Path | None]:
    """Path relative to ``root``'s folder → file, for ``root`` and every layer it composes (sublayers, references,
    payloads), recursively; None for one that is named but does not exist."""
    base = root.resolve().parent
    out: dict[str, Path | None] = {}
    todo = [root.resolve()]
    while todo:
        path = todo.pop(0)
        key = Path(os.path.relpath(path, base)).as_posix()
        if key in out:
            continue
        if not path.is_file():
            out[key] = None
            continue
        out[key] = path
        layer = open_usd(path, Sdf.Layer.FindOrOpen, "layer does not exist", "not a USD layer")
        for asset in layer.GetCompositionAssetDependencies():
            if asset and "://" not in asset and not asset.startswith("anon:"):
                todo.append(Path(os.path.normpath(path.parent / asset)))
    return out


def diff(a: str | Path, b: str | Path, full: bool = False) -> str:
    """Unified diff of two stages: two folders (layers paired by relative path), or two root layers (each with
    every layer it composes, paired by path relative to the root: two ``scene.usda`` or two shots' roots);
    '' if the same."""
    a, b = Path(a), Path(b)
    if a.is_file() and b.is_file():
        la, lb = layer_stack(a), layer_stack(b)
        ra, rb = next(iter(la)), next(iter(lb))
        if ra != rb:  # the roots pair with each other whatever their names
            la = {(f"{ra} | {rb}" if k == ra else k): v for k, v in la.items()}
            lb = {(f"{ra} | {rb}" if k == rb else k): v for k, v in lb.items()}
        pairs = {k: (la.get(k), lb.get(k)) for k in [*la, *sorted(set(lb) - set(la))]}
    else:
        la, lb = stage_layers(a.parent if a.is_file() else a), stage_layers(b.parent if b.is_file() else b)
        pairs = {k: (la.get(k), lb.get(k)) for k in sorted(set(la) | set(lb))}
    chunks = []
    for name, (pa, pb) in pairs.items():
        ta = layer_text(pa) if pa else ""
        tb = layer_text(pb) if pb else ""
        if not full:
            ta, tb = summarise(ta), summarise(tb)
        if ta == tb:
            continue
        chunks += difflib.unified_diff(ta.splitlines(keepends=True), tb.splitlines(keepends=True),
                                       fromfile=f"a/{name}" if pa else "/dev/null",
                                       tofile=f"b/{name}" if pb else "/dev/null")  # fmt: skip
    return "".join(chunks)
