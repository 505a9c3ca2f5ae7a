"""What a scan's output was built from: a hash of the scan folder's files (names, sizes, modification times) and of
the build options, kept as ``OUTS/<name>/build.json`` beside its ``scene.usda``. A re-run skips a scan whose
output is complete and whose hashes match."""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict
from pathlib import Path

from ..atomic import write_bytes

MANIFEST = "build.json"
SCAN_PARTS = ("color", "depth", "pose", "intrinsic")


def looks_like_scan(folder: Path) -> bool:
    """A folder with any of a ScanNet export's parts (a broken scan still counts: it is built and fails)."""
    return folder.is_dir() and any((folder / p).is_dir() for p in SCAN_PARTS)


def find_scans(root: Path) -> tuple[list[Path], list[Path]]:
    """(scan folders directly under ``root``, other folders there), by name."""
    children = sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith("."))
    return [p for p in children if looks_like_scan(p)], [p for p in children if not looks_like_scan(p)]


def inputs_hash(scan: Path) -> str:
    """sha256 over every file under ``scan``: relative path, size and modification time (ns)."""
    digest = hashlib.sha256()
    for path in sorted(p for p in scan.rglob("*") if p.is_file()):
        st = path.stat()
        digest.update(f"{path.relative_to(scan).as_posix()}\0{st.st_size}\0{st.st_mtime_ns}\n".encode())
    return digest.hexdigest()


def options_hash(options) -> str:
    return hashlib.sha256(json.dumps(asdict(options), sort_keys=True).encode()).hexdigest()


def read_manifest(out: Path) -> dict | None:
    try:
        return json.loads((out / MANIFEST).read_text())
    except (OSError, ValueError):
        return None


def up_to_date(out: Path, inputs: str, options: str) -> bool:
    """The output in ``out`` is complete and was built from these inputs with these options."""
    m = read_manifest(out)
    return bool(m and m.get("status") == "ok" and m.get("inputs") == inputs and m.get("options") == options
                and (out / "scene.usda").is_file())  # fmt: skip


def write_manifest(out: Path, record: dict) -> None:
    write_bytes(out / MANIFEST, (json.dumps(record, indent=1, sort_keys=True) + "\n").encode())
