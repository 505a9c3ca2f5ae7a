"""``usdanim draw`` from the command line: open the stage, find the scan's photos, serve the page."""

from __future__ import annotations

import webbrowser
from pathlib import Path

from ..errors import InputError
from ..progress import info, status
from .server import DrawApp, DrawServer, bind, new_token, opening_json


def prepare(stage_path: str | Path, shot: str = "shot", scan: Path | None = None, method: str = "dollar",
            template_dir: Path | None = None) -> DrawApp:  # fmt: skip
    """Everything the page serves for the stage at ``stage_path`` (a build's scene.usda). With ``shot``, a saved
    ``shots/SHOT.strokes.json`` is reopened for editing."""
    from ..usd.read import collision_meshes, open_stage, proxy_mesh, scan_mesh, scan_to_stage, triangle_mesh
    from ..usd.read import objects as read_objects
    from .photos import ScanPhotos, find_scan
    from .scene_view import MOVING_FACES, camera_json, display_proxies, display_scan, object_labels, opening_view
    from .session import DrawSession, valid_shot_name

    stage_path = Path(stage_path)
    valid_shot_name(shot)
    notes: list[str] = []
    with status("draw: loading the stage"):
        stage = open_stage(stage_path)
        scan_m = scan_mesh(stage)
        floor_prim = stage.GetPrimAtPath("/World/Room/Floor")
        floor = triangle_mesh(floor_prim) if floor_prim else None
        objects = read_objects(stage) or {}
        proxies = {name: m for name in objects if (m := proxy_mesh(stage, name)) is not None}
        labels = object_labels(proxies, {name: label for name, (label, _) in objects.items()})
        proxies_mesh = display_proxies(collision_meshes(stage))
        recorded = dict(stage.GetRootLayer().customLayerData.get("usdanim:options", {}))
        to_stage = scan_to_stage(stage)
        display = display_scan(scan_m)
        moving = display_scan(scan_m, MOVING_FACES)
    photos = None
    scan_dir = find_scan(stage_path.parent, recorded, scan)
    if scan_dir is None:
        notes.append("no scan photos: the scan folder was not found (usdanim draw STAGE --scan SCAN shows them)")
    else:
        with status("draw: indexing the scan's photos"):
            try:
                photos = ScanPhotos(scan_dir, to_stage)
            except InputError as exc:
                if scan is not None:
                    raise
                notes.append(f"no scan photos: {exc}")
    cameras = {} if photos is None else {f"photo:{k}": camera_json(p.camera) for k, p in enumerate(photos.photos)}
    with status("draw: preparing ray casting and the recognizer"):
        session = DrawSession(stage_path, shot, method, cameras)
    saved = stage_path.parent / "shots" / f"{shot}.strokes.json"
    if saved.exists():
        session.load(saved)
        info(f"draw: reopened {saved} ({len(session.strokes)} strokes)")
    opening = opening_json(opening_view(floor, scan_m))
    return DrawApp(session, display, moving, proxies_mesh, labels, opening, photos, new_token(), notes, template_dir)


def serve(stage_path: str | Path, shot: str = "shot", host: str = "127.0.0.1", port: int = 8780,
          open_browser: bool = True, scan: Path | None = None) -> None:  # fmt: skip
    """Serve the drawing page until Ctrl-C; prints its URL (with the run's token) and opens it."""
    sock = bind(host, port)  # first: a port in use fails before the stage is loaded
    try:
        state = prepare(stage_path, shot, scan)
    except BaseException:
        sock.close()
        raise
    server = DrawServer(state, sock)
    for note in state.notes:
        info(f"draw: {note}")
    info(f"draw: {len(state.photos or [])} photos, {len(state.scan_mesh.faces)} faces shown; Ctrl-C stops")
    print(f"usdanim draw: open {server.url}", flush=True)
    if open_browser:
        webbrowser.open(server.url)
    server.run()
