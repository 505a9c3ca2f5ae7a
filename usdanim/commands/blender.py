"""``usdanim blender``: open a stage in Blender as it should be opened (guides, 30 fps, the shot's frame range,
objects and proxies by name, a camera on the action), save a ``.blend``, render a frame.

Blender runs as a separate program: a Python with ``bpy`` (Blender's own Python module needs numpy < 2, so it lives
in a virtual environment of its own) or a ``blender`` executable. The script it runs is ``blender_scene.py``.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import tempfile
from importlib import resources
from pathlib import Path

import numpy as np

from ..errors import InputError, UsdanimError

HOW_TO_GET_IT = ("Blender was not found: make test builds .venv-blender (bpy 5.0.1), or run "
                 "'python3.11 -m venv ~/bpy && ~/bpy/bin/pip install bpy==5.0.1 \"numpy<2\"' and set "
                 "USDANIM_BLENDER=~/bpy/bin/python, or put a blender executable on PATH")  # fmt: skip


def find_blender() -> list[str] | None:
    """The command that runs a script inside Blender: ``$USDANIM_BLENDER`` (a Python with bpy, or a blender
    executable), the project's ``.venv-blender``, or ``blender`` on PATH; None when there is none."""
    candidates = []
    if os.environ.get("USDANIM_BLENDER"):
        candidates.append(os.path.expanduser(os.environ["USDANIM_BLENDER"]))
    project = Path(__file__).resolve().parents[2]
    candidates.append(str(project / ".venv-blender" / "bin" / "python"))
    for c in candidates:
        if Path(c).is_file() and os.access(c, os.X_OK):
            return [c] if "python" in Path(c).name else [c, "--background", "--python-exit-code", "1", "--python"]
    exe = shutil.which("blender")
    return [exe, "--background", "--python-exit-code", "1", "--python"] if exe else None


def _view(stage_path: Path) -> dict:
    """A camera looking at the action: the avatar's path and the strokes (or the room), as the preview frames it."""
    from ..usd.read import open_stage
    from ..usd.skinning import SkinnedBody

    stage = open_stage(stage_path)
    points = []
    try:
        body = SkinnedBody(stage)
        start, end = int(stage.GetStartTimeCode()), int(stage.GetEndTimeCode())
        points = [body.joint_world(f)[0, 3, :3] for f in range(start, end + 1, 5)]
    except ValueError:
        from ..usd.read import scan_mesh

        v = scan_mesh(stage).vertices
        points = [v.min(axis=0), v.max(axis=0)]
    focus = np.array(points, dtype=np.float64)
    centre = focus.mean(axis=0)
    extent = max(float(np.ptp(focus, axis=0).max()), 2.0)
    eye = centre + np.array([0.9, 0.8, 1.1]) * extent * 1.1
    return {"eye": eye.tolist(), "target": centre.tolist(), "lens_mm": 24.0}


def open_in_blender(stage: str | Path, blend: Path | None = None, render: Path | None = None,
                    frame: int | None = None, size: tuple[int, int] = (960, 540)) -> dict:  # fmt: skip
    """Import ``stage`` into Blender, save ``blend`` and render ``frame`` to ``render`` where asked; Blender's
    report (object names, labels, fps, frame range, the hips in the camera's view)."""
    from ..usd.read import open_stage

    stage = Path(stage)
    open_stage(stage)  # one line naming the file when it is not a stage
    if blend is not None and blend.suffix != ".blend":
        raise InputError(blend, "the Blender file must end in .blend")
    if render is not None and render.suffix.lower() != ".png":
        raise InputError(render, "the render must be a .png")
    command = find_blender()
    if command is None:
        raise UsdanimError(HOW_TO_GET_IT)
    script = Path(str(resources.files("usdanim").joinpath("commands/blender_scene.py")))
    with tempfile.TemporaryDirectory(prefix="usdanim-blender-") as tmp:
        outputs = {}
        for key, path in (("blend", blend), ("render", render)):
            outputs[key] = None if path is None else str(Path(tmp) / f"out{path.suffix}")
        job = {"stage": str(stage.resolve()), "frame": frame, "camera": _view(stage), "size": list(size), **outputs}
        job_file = Path(tmp) / "job.json"
        job_file.write_text(json.dumps(job))
        run = subprocess.run([*command, str(script), *(["--"] if len(command) > 1 else []), str(job_file)],
                             capture_output=True, text=True)  # fmt: skip
        line = next((x for x in run.stdout.splitlines() if x.startswith("USDANIM_BLENDER ")), None)
        if run.returncode != 0 or line is None:
            tail = " ".join((run.stderr or run.stdout).strip().splitlines()[-3:])
            raise UsdanimError(f"{stage}: Blender could not import it ({tail or 'no report'})")
        report = json.loads(line.split(" ", 1)[1])
        for key, path in (("blend", blend), ("render", render)):  # into place only once Blender succeeded
            if path is not None:
                path.parent.mkdir(parents=True, exist_ok=True)
                shutil.move(outputs[key], path)
                report[key] = str(path)
    return report
