"""The strokes a person is drawing for one shot: each recognised on release, editable (undo, delete, clear,
forced motion, reorder), animated and saved through the code of ``usdanim sketch``.

A stroke is kept as its strokes-file JSON (points rounded as the file keeps them, its camera with its image
size), so that what the page showed is what ``usdanim sketch`` computes from the saved file, bit for bit.
"""

from __future__ import annotations

import copy
import json
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..anim.skeleton import body, skeleton
from ..atomic import write_text
from ..commands.shot import compose_shot, motion_clips, scene_meshes, sketch, stroke_motion, walkable_ground
from ..errors import InputError, UsdanimError
from ..sketch.recognize import MotionRecognizer
from ..sketch.strokes import camera_from_json, load_strokes, parse_strokes
from ..sketch.templates import add_template, user_dir
from ..sketch.trajectory import SceneRays
from ..types import MOTIONS, RECOGNIZED_MOTIONS
from .playback import animation_payload, body_payload

MAX_POINTS = 5000  # per stroke: a person draws 30–300
MAX_STROKES = 200
UNDO_DEPTH = 100


class DrawError(UsdanimError):
    """A request the session cannot carry out; ``status`` is the HTTP status the page gets."""

    def __init__(self, message: str, status: int = 400) -> None:
        super().__init__(message)
        self.status = status


def valid_shot_name(name: str) -> str:
    if not isinstance(name, str) or not name or len(name) > 64 or not name.replace("_", "").replace("-", "").isalnum():
        raise DrawError(f"shot name {name!r}: use 1-64 letters, digits, - and _")
    if not name.isascii():
        raise DrawError(f"shot name {name!r}: use ASCII letters, digits, - and _")
    return name


@dataclass
class DrawnStroke:
    """One stroke: ``points`` [[u, v, t_ms], ...] as the file keeps them, ``camera`` its JSON camera (with
    ``image_size``), ``view`` the page's view it was drawn on, ``forced`` a motion the user picked; then what
    recognition made of it: ``motion``, ``score``, ``path`` (n, 3) stage points, or ``error``."""

    id: int
    points: list[list[float]]
    camera: dict
    view: str
    forced: str | None = None
    motion: str | None = None
    score: float = 0.0
    path: np.ndarray | None = field(default=None, repr=False)
    error: str | None = None
    ms: float = 0.0

    def page_json(self) -> dict:
        return {
            "id": self.id,
            "view": self.view,
            "points": self.points,
            "camera": self.camera,
            "forced": self.forced,
            "motion": self.motion,
            "score": round(self.score, 4),
            "path": None if self.path is None else np.round(self.path, 4).tolist(),
            "error": self.error,
            "ms": round(self.ms, 1),
        }


def _points(raw: object) -> list[list[float]]:
    """[[u, v] or [u, v, t_ms], ...] from the page, checked and rounded as the strokes file keeps them."""
    if not isinstance(raw, list) or not 2 <= len(raw) <= MAX_POINTS:
        raise DrawError(f"points: a list of 2 to {MAX_POINTS} [u, v, t_ms] points")
    widths = {len(p) if isinstance(p, list) else -1 for p in raw}
    if len(widths) != 1 or widths.pop() not in (2, 3):
        raise DrawError("points: every point is [u, v] or every point is [u, v, t_ms]")
    try:
        arr = np.array(raw, dtype=np.float64)
    except (TypeError, ValueError):
        raise DrawError("points: numbers only") from None
    if not np.all(np.isfinite(arr)) or np.abs(arr).max() > 1e7:
        raise DrawError("points: finite numbers only")
    arr[:, :2] = np.round(arr[:, :2], 2)
    if arr.shape[1] == 3:
        arr[:, 2] = np.round(arr[:, 2] - arr[0, 2], 1)
    return arr.tolist()


class DrawSession:
    """The shot being drawn over the stage at ``stage_path``. Thread-safe: one request at a time changes it."""

    def __init__(self, stage_path: str | Path, shot: str = "shot", method: str = "dollar",
                 cameras: dict[str, dict] | None = None) -> None:  # fmt: skip
        from ..usd.read import open_stage

        self.stage_path = Path(stage_path)
        self.stage_dir = self.stage_path.parent
        self.shot = valid_shot_name(shot)
        self.method = method
        self.clips = motion_clips("captured")  # what usdanim sketch plays, so Animate shows what Save writes
        self.cameras = cameras or {}  # view id → camera JSON of the fixed views (the photos)
        stage = open_stage(self.stage_path)
        self.rays = SceneRays(scene_meshes(stage))
        self.walkable = walkable_ground(stage)
        self.recognizer = MotionRecognizer(method)
        self.skel = skeleton()
        self.body = body_payload(self.skel, body(self.skel))
        self.strokes: list[DrawnStroke] = []
        self._history: list[list[DrawnStroke]] = []
        self._next_id = 0
        self._lock = threading.RLock()

    # -- strokes ---------------------------------------------------------------------------------------------
    def _camera_for(self, view: object, camera: object) -> dict:
        if not isinstance(view, str) or len(view) > 64:
            raise DrawError("view: a view id string")
        if view in self.cameras:
            return copy.deepcopy(self.cameras[view])  # a photo's camera is the server's, not the page's
        if not view.startswith("3d"):
            raise DrawError(f"view {view!r}: no such view", 404)
        if not isinstance(camera, dict) or set(camera) != {"intrinsics", "camera_to_world", "image_size"}:
            raise DrawError("camera: {intrinsics, camera_to_world, image_size} for a 3D view")
        try:
            k = np.array(camera["intrinsics"], dtype=np.float64)
            c = np.array(camera["camera_to_world"], dtype=np.float64)
            size = [int(v) for v in camera["image_size"]]
        except (TypeError, ValueError):
            raise DrawError("camera: numbers only") from None
        if k.shape != (3, 3) or c.shape != (4, 4) or len(size) != 2 or min(size) < 1 or max(size) > 16384:
            raise DrawError("camera: intrinsics 3×3, camera_to_world 4×4, image_size [w, h]")
        if not (np.all(np.isfinite(k)) and np.all(np.isfinite(c))):
            raise DrawError("camera: finite numbers only")
        cam = {"intrinsics": k.tolist(), "camera_to_world": c.tolist(), "image_size": size}
        try:
            camera_from_json(cam, (size[0], size[1]), "camera", None)
        except InputError as exc:
            raise DrawError(str(exc)) from None
        return cam

    def _evaluate(self, s: DrawnStroke, position: int) -> None:
        """Recognise ``s`` and find its 3D path with ``usdanim sketch``'s code (``position`` names it)."""
        t = time.perf_counter()
        doc = self._document([s])
        stroke = parse_strokes(doc, "drawn strokes").strokes[0]
        s.motion, s.score, s.path, s.error = None, 0.0, None, None
        try:
            traj, s.score = stroke_motion(self.recognizer, self.rays, stroke, f"stroke {position}")
            s.motion, s.path = traj.motion, traj.path
        except UsdanimError as exc:
            s.error = str(exc)
        s.ms = (time.perf_counter() - t) * 1000

    def _snapshot(self) -> None:
        self._history.append([copy.copy(s) for s in self.strokes])
        del self._history[:-UNDO_DEPTH]

    def _find(self, stroke_id: object) -> DrawnStroke:
        for s in self.strokes:
            if s.id == stroke_id:
                return s
        raise DrawError(f"no stroke {stroke_id!r}", 404)

    def add(self, points: object, view: object, camera: object = None, motion: object = None) -> DrawnStroke:
        """A released stroke: recognised at once."""
        with self._lock:
            if len(self.strokes) >= MAX_STROKES:
                raise DrawError(f"a shot holds at most {MAX_STROKES} strokes")
            forced = self._motion(motion)
            s = DrawnStroke(self._next_id, _points(points), self._camera_for(view, camera), str(view), forced)
            self._evaluate(s, len(self.strokes))
            self._snapshot()
            self._next_id += 1
            self.strokes.append(s)
            return s

    @staticmethod
    def _motion(motion: object) -> str | None:
        if motion in (None, "", "auto"):
            return None
        if motion not in MOTIONS:
            raise DrawError(f"motion {motion!r}: one of {', '.join(MOTIONS)} (or auto)")
        return str(motion)

    def force(self, stroke_id: object, motion: object) -> DrawnStroke:
        """Force a stroke's motion (None or "auto": back to recognition)."""
        with self._lock:
            forced = self._motion(motion)
            s = self._find(stroke_id)
            self._snapshot()
            k = self.strokes.index(s)
            s = copy.copy(s)
            s.forced = forced
            self._evaluate(s, k)
            self.strokes[k] = s
            return s

    def delete(self, stroke_id: object) -> None:
        with self._lock:
            s = self._find(stroke_id)
            self._snapshot()
            self.strokes.remove(s)

    def reorder(self, ids: object) -> None:
        with self._lock:
            if not isinstance(ids, list) or sorted(map(str, ids)) != sorted(str(s.id) for s in self.strokes):
                raise DrawError("order: a list of every stroke id, each once")
            by_id = {s.id: s for s in self.strokes}
            if any(i not in by_id for i in ids):
                raise DrawError("order: unknown stroke id", 404)
            self._snapshot()
            self.strokes = [by_id[i] for i in ids]

    def clear(self) -> None:
        with self._lock:
            if self.strokes:
                self._snapshot()
                self.strokes = []

    def undo(self) -> bool:
        """Take back the last change (add, force, delete, reorder, clear); False when there is none."""
        with self._lock:
            if not self._history:
                return False
            self.strokes = self._history.pop()
            return True

    # -- the strokes file ------------------------------------------------------------------------------------
    def _document(self, strokes: list[DrawnStroke]) -> dict:
        """The strokes file of ``strokes`` (schema ``usdanim.strokes`` v1): the first stroke's camera on top,
        another camera only on the strokes drawn with it."""
        first = strokes[0].camera
        items = []
        for s in strokes:
            item: dict = {"points": s.points}
            if s.camera != first:
                item["camera"] = s.camera
            if s.forced:
                item["motion"] = s.forced
            items.append(item)
        top = {"intrinsics": first["intrinsics"], "camera_to_world": first["camera_to_world"]}
        return {"format": "usdanim.strokes", "version": 1, "image_size": first["image_size"], "camera": top,
                "strokes": items}  # fmt: skip

    def usable(self) -> list[DrawnStroke]:
        """The strokes that landed and matched a motion, in order (the others are marked and left out)."""
        return [s for s in self.strokes if s.error is None]

    def document(self) -> dict:
        strokes = self.usable()
        if not strokes:
            raise DrawError("no stroke that lands on the scene and matches a motion yet")
        return self._document(strokes)

    def load(self, path: Path) -> None:
        """Reopen a saved strokes file for editing: its strokes, each recognised again."""
        strokes = load_strokes(path)  # validates, names the file on error
        data = json.loads(path.read_text(encoding="utf-8"))
        views = {json.dumps(c, sort_keys=True): v for v, c in self.cameras.items()}
        with self._lock:
            for i, item in enumerate(data["strokes"]):
                cam = item.get("camera") or {**data["camera"], "image_size": data["image_size"]}
                cam = {"intrinsics": cam["intrinsics"], "camera_to_world": cam["camera_to_world"],
                       "image_size": cam.get("image_size", data["image_size"])}  # fmt: skip
                view = views.get(json.dumps(cam, sort_keys=True), f"3d:{i}")
                s = DrawnStroke(self._next_id, [list(map(float, p)) for p in item["points"]], cam, view,
                                strokes.strokes[i].motion)  # fmt: skip
                self._evaluate(s, len(self.strokes))
                self._next_id += 1
                self.strokes.append(s)

    # -- animate, save, templates ----------------------------------------------------------------------------
    def animate(self) -> dict:
        """The usable strokes through ``usdanim sketch``'s steps (parse, recognise, trajectory, compose): the
        animation for the page to play."""
        with self._lock:
            doc = self.document()
        t = time.perf_counter()
        strokes = parse_strokes(doc, "drawn strokes")
        trajectories = [stroke_motion(self.recognizer, self.rays, s, f"stroke {s.index}")[0] for s in strokes.strokes]
        anim = compose_shot(trajectories, self.clips, walkable=self.walkable)
        payload = animation_payload(self.skel, anim, [tr.motion for tr in trajectories])
        payload["seconds"] = round(time.perf_counter() - t, 3)
        return payload

    def save(self, name: str | None = None) -> dict[str, str]:
        """Write ``shots/NAME.strokes.json`` and the shot's layers exactly as ``usdanim sketch`` on that file
        does. The shot is made from a copy first: a stroke that fails leaves both the file and the shot as
        they were."""
        name = valid_shot_name(name or self.shot)
        with self._lock:
            text = json.dumps(self.document(), indent=1) + "\n"
        with tempfile.TemporaryDirectory(prefix=".draw-", dir=self.stage_dir) as tmp:
            staged = Path(tmp) / f"{name}.strokes.json"
            staged.write_text(text, encoding="utf-8")
            shot = sketch(self.stage_path, staged, name, self.method)
        strokes_file = write_text(self.stage_dir / "shots" / f"{name}.strokes.json", text)
        self.shot = name
        return {"shot": str(shot), "strokes_file": str(strokes_file), "name": name}

    def record_template(self, motion: object, points: object, folder: Path | None = None) -> Path:
        """Save a drawn gesture as a recognizer template of ``motion`` (as ``usdanim templates add``) and use it
        from the next stroke on."""
        if motion not in RECOGNIZED_MOTIONS:
            raise DrawError(f"template motion {motion!r}: one of {', '.join(RECOGNIZED_MOTIONS)}")
        arr = np.array(_points(points))
        path = add_template(folder or user_dir(), str(motion), arr[:, :2], arr[:, 2] if arr.shape[1] == 3 else None)
        with self._lock:
            self.recognizer = MotionRecognizer(self.method)
        return path
