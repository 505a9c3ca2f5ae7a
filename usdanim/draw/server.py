"""The HTTP side of ``usdanim draw``: a Starlette app on uvicorn, bound to 127.0.0.1 by default.

Every URL starts with the run's random token (``http://127.0.0.1:PORT/TOKEN/``): the page's own relative URLs
carry it, any other request gets 403. Request bodies over ``MAX_BODY`` get 413, malformed JSON 400, unknown
strokes or photos 404; each answer to a bad request is JSON ``{"error": "..."}`` and the server keeps serving.
Files are read from the package's static folder (by name, from a fixed list), the scan's photos (by index) and
the stage; written only under OUT/shots (and the user's template folder, for templates).
"""

from __future__ import annotations

import errno
import hmac
import json
import secrets
import socket
import threading
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from starlette.applications import Starlette
from starlette.concurrency import run_in_threadpool
from starlette.requests import Request
from starlette.responses import JSONResponse, Response
from starlette.routing import Route

from ..errors import InputError, UsdanimError
from .photos import ScanPhotos
from .scene_view import DisplayMesh, camera_json
from .session import DrawError, DrawSession

MAX_BODY = 2 * 1024 * 1024
STATIC = {"index.html": "text/html; charset=utf-8", "draw.js": "text/javascript; charset=utf-8",
          "gl.js": "text/javascript; charset=utf-8", "draw.css": "text/css; charset=utf-8"}  # fmt: skip
MOTION_COLOURS = {"walk": "#2e7d32", "run": "#1565c0", "climb": "#6a1b9a", "jump": "#ef6c00",
                  "frontflip": "#c62828", "backflip": "#ad1457"}  # fmt: skip


@dataclass
class DrawApp:
    """What the app serves: the session, the page's meshes and views, and the run's token."""

    session: DrawSession
    scan_mesh: DisplayMesh
    scan_moving: DisplayMesh
    proxies: DisplayMesh
    labels: list[dict]
    opening: dict
    photos: ScanPhotos | None
    token: str
    notes: list[str]
    template_dir: Path | None = None


def _static(name: str) -> bytes:
    return resources.files("usdanim").joinpath(f"draw/static/{name}").read_bytes()


async def _json_body(request: Request) -> dict:
    length = request.headers.get("content-length")
    if length is not None and (not length.isdigit() or int(length) > MAX_BODY):
        raise DrawError(f"request body over {MAX_BODY} bytes", 413)
    chunks, size = [], 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > MAX_BODY:
            raise DrawError(f"request body over {MAX_BODY} bytes", 413)
        chunks.append(chunk)
    try:
        data = json.loads(b"".join(chunks) or b"{}")
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DrawError(f"request body is not JSON ({exc})") from None
    if not isinstance(data, dict):
        raise DrawError("request body must be a JSON object")
    return data


def make_app(state: DrawApp) -> Starlette:
    """The Starlette app behind the page (routes under ``/TOKEN/``, guarded by ``TokenGuard``)."""
    session = state.session

    def strokes_json(extra: dict | None = None) -> JSONResponse:
        body = {"strokes": [s.page_json() for s in session.strokes]}
        return JSONResponse({**body, **(extra or {})})

    async def page(request: Request) -> Response:
        return Response(_static("index.html"), media_type=STATIC["index.html"])

    async def static(request: Request) -> Response:
        name = request.path_params["name"]
        if name not in STATIC:
            raise DrawError(f"no file {name!r}", 404)
        return Response(_static(name), media_type=STATIC[name], headers={"Cache-Control": "no-cache"})

    async def api_state(request: Request) -> Response:
        photos = [] if state.photos is None else [
            {"id": f"photo:{k}", "index": p.index, "name": p.path.name, **camera_json(p.camera)}
            for k, p in enumerate(state.photos.photos)
        ]  # fmt: skip
        return JSONResponse({
            "shot": session.shot, "stage": str(session.stage_path), "photos": photos, "opening": state.opening,
            "labels": state.labels, "colours": MOTION_COLOURS, "notes": state.notes,
            "strokes": [s.page_json() for s in session.strokes],
        })  # fmt: skip

    async def mesh(request: Request) -> Response:
        meshes = {"scan": state.scan_mesh, "scan_moving": state.scan_moving, "proxies": state.proxies}
        which = meshes[request.path_params["which"]]
        return Response(which.to_bytes(), media_type="application/octet-stream")

    async def body(request: Request) -> Response:
        return JSONResponse(session.body)

    async def photo(request: Request) -> Response:
        k = request.path_params["k"]
        if state.photos is None or not 0 <= k < len(state.photos):
            raise DrawError(f"no photo {k}", 404)
        data = await run_in_threadpool(state.photos.jpeg, k, request.path_params["size"] == "thumb")
        return Response(data, media_type="image/jpeg", headers={"Cache-Control": "max-age=3600"})

    async def add(request: Request) -> Response:
        data = await _json_body(request)
        s = await run_in_threadpool(session.add, data.get("points"), data.get("view"), data.get("camera"),
                                    data.get("motion"))  # fmt: skip
        return strokes_json({"stroke": s.page_json()})

    async def force(request: Request) -> Response:
        data = await _json_body(request)
        s = await run_in_threadpool(session.force, request.path_params["sid"], data.get("motion"))
        return strokes_json({"stroke": s.page_json()})

    async def delete(request: Request) -> Response:
        await run_in_threadpool(session.delete, request.path_params["sid"])
        return strokes_json()

    async def order(request: Request) -> Response:
        data = await _json_body(request)
        await run_in_threadpool(session.reorder, data.get("ids"))
        return strokes_json()

    async def undo(request: Request) -> Response:
        return strokes_json({"undone": await run_in_threadpool(session.undo)})

    async def clear(request: Request) -> Response:
        await run_in_threadpool(session.clear)
        return strokes_json()

    async def animate(request: Request) -> Response:
        return JSONResponse(await run_in_threadpool(session.animate))

    async def save(request: Request) -> Response:
        data = await _json_body(request)
        return JSONResponse(await run_in_threadpool(session.save, data.get("name")))

    async def template(request: Request) -> Response:
        data = await _json_body(request)
        path = await run_in_threadpool(session.record_template, data.get("motion"), data.get("points"),
                                       state.template_dir)  # fmt: skip
        return JSONResponse({"template": str(path), "name": path.stem})

    routes = [
        Route("/", page),
        Route("/static/{name}", static),
        Route("/api/state", api_state),
        Route("/api/{which:str}.bin", mesh),
        Route("/api/body", body),
        Route("/api/photos/{k:int}/{size:str}.jpg", photo),
        Route("/api/strokes", add, methods=["POST"]),
        Route("/api/strokes/{sid:int}/motion", force, methods=["POST"]),
        Route("/api/strokes/{sid:int}", delete, methods=["DELETE"]),
        Route("/api/order", order, methods=["POST"]),
        Route("/api/undo", undo, methods=["POST"]),
        Route("/api/clear", clear, methods=["POST"]),
        Route("/api/animate", animate, methods=["POST"]),
        Route("/api/save", save, methods=["POST"]),
        Route("/api/templates", template, methods=["POST"]),
    ]

    async def draw_error(request: Request, exc: Exception) -> Response:
        status = exc.status if isinstance(exc, DrawError) else 400
        return JSONResponse({"error": str(exc)}, status_code=status)

    async def key_error(request: Request, exc: Exception) -> Response:
        return JSONResponse({"error": f"not found: {exc}"}, status_code=404)

    app = Starlette(routes=routes, exception_handlers={UsdanimError: draw_error, KeyError: key_error})
    return TokenGuard(app, state.token)


class TokenGuard:
    """ASGI wrapper: requests whose path starts with ``/TOKEN`` go on (without it), others get 403."""

    def __init__(self, app, token: str) -> None:
        self.app, self.prefix = app, f"/{token}"

    async def __call__(self, scope, receive, send) -> None:
        if scope["type"] == "http":
            path = scope.get("path", "")
            head, _, rest = path[1:].partition("/")
            if not hmac.compare_digest(f"/{head}".encode(), self.prefix.encode()):
                response = JSONResponse({"error": "forbidden: this URL needs the token usdanim draw printed"}, 403)
                await response(scope, receive, send)
                return
            if path == self.prefix:  # the page's relative URLs need the trailing slash
                await Response(status_code=307, headers={"location": f"{self.prefix}/"})(scope, receive, send)
                return
            scope = {**scope, "path": "/" + rest, "root_path": scope.get("root_path", "") + self.prefix}
        await self.app(scope, receive, send)


def bind(host: str, port: int) -> socket.socket:
    """A listening socket on host:port; ``InputError`` (one line) when the port is in use or not ours to take."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
    except OSError as exc:
        sock.close()
        if exc.errno == errno.EADDRINUSE:
            message = f"port {port} on {host} is in use (another usdanim draw?); pick one with --port"
            raise InputError(None, message) from None
        raise InputError(None, f"cannot listen on {host}:{port} ({exc.strerror})") from None
    sock.listen(64)
    sock.set_inheritable(True)
    return sock


class DrawServer:
    """The uvicorn server of one ``usdanim draw`` run, on a socket bound beforehand."""

    def __init__(self, state: DrawApp, sock: socket.socket) -> None:
        import uvicorn

        self.state, self.sock = state, sock
        host, port = sock.getsockname()[:2]
        shown = f"[{host}]" if ":" in host else host
        self.url = f"http://{shown}:{port}/{state.token}/"
        config = uvicorn.Config(make_app(state), log_level="warning", access_log=False, lifespan="off")
        self.server = uvicorn.Server(config)
        self._thread: threading.Thread | None = None

    def run(self) -> None:
        """Serve until interrupted (Ctrl-C)."""
        self.server.run(sockets=[self.sock])

    def start(self) -> None:
        """Serve from a background thread (tests); ``stop`` ends it."""
        self._thread = threading.Thread(target=self.run, daemon=True)
        self._thread.start()
        while not self.server.started and self._thread.is_alive():
            self._thread.join(0.02)

    def stop(self) -> None:
        self.server.should_exit = True
        if self._thread is not None:
            self._thread.join(10)
        self.sock.close()


def new_token() -> str:
    return secrets.token_urlsafe(18)


def opening_json(camera) -> dict:
    return {"id": "3d", **camera_json(camera)}
