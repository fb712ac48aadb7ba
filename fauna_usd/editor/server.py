"""The editor's web app (Starlette) and its server (uvicorn on 127.0.0.1 only).

Routes (every one behind :class:`.security.Guard`; JSON in and out unless said;
pixels are plate pixels, x right, y down; an error is ``{"error": message}`` with
400 for bad input, 404 for an unknown route, 409 when the shot is busy):

=======  ==========================  ==================================================
GET      /                           the page (static/index.html)
GET      /static/{name}              the page's script and style (a fixed list of names)
GET      /api/info                   the shot: frames, plate, segments, snakes, timeline
GET      /api/frame/{f}              what the page draws at frame f
GET      /api/plate/{f}              the plate proxy at frame f (image/jpeg)
POST     /api/snake/add              {name, frame, points, segment?, rigid?, layer?}
POST     /api/snake/point            {name, frame, index, to, layer?}
POST     /api/snake/move             {name, frame, by, rotate?, layer?}
POST     /api/snake/append           {name, frame, point, layer?}
POST     /api/snake/delete-point     {name, frame, index, layer?}
POST     /api/snake/remove           {name}
POST     /api/snake/snap             {frame, names?, layer?}   (names absent: all)
POST     /api/snake/segment          {name, segment, layer?}
POST     /api/snake/anchor           {frame, names?, layer?}   (names absent: all)
POST     /api/pose/turn              {frame, segment, to}  -> the frame (draft pose)
POST     /api/pose/tilt              {frame, segment, to, side?}  -> the frame (draft pose)
POST     /api/pose/flip              {frame, segment}      -> the frame (draft pose)
POST     /api/pose/move              {frame, to}           -> the frame (draft pose)
POST     /api/pose/reset             {frame}               -> the frame
POST     /api/pose/key               {frame, whole?, layer?}
POST     /api/model/scale            {segment, length?, width?, layer?}
POST     /api/undo, /api/redo        {}
POST     /api/track                  {first?, last?, occlusion?}
GET      /api/track                  the track job's state and progress
POST     /api/track/cancel           {}
=======  ==========================  ==================================================
"""

from __future__ import annotations

import asyncio
import socket
import threading
from pathlib import Path

from starlette.applications import Starlette
from starlette.concurrency import run_in_threadpool
from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse, Response
from starlette.routing import Route

from ..errors import FaunaError, InputError
from .security import Guard, new_token
from .session import BusyError, EditorSession

STATIC = Path(__file__).resolve().parent / "static"
#: The only files /static/ serves.
STATIC_FILES = {"editor.js": "text/javascript", "draw.js": "text/javascript", "editor.css": "text/css"}
_HEADERS = {
    "Cache-Control": "no-store",
    "Referrer-Policy": "no-referrer",
    "X-Content-Type-Options": "nosniff",
    "Content-Security-Policy": "default-src 'self'; img-src 'self' blob: data:; frame-ancestors 'none'",
}


def _error(exc: Exception) -> JSONResponse:
    status = 409 if isinstance(exc, BusyError) else 400
    return JSONResponse({"error": str(exc)}, status_code=status, headers=_HEADERS)


def create_app(session: EditorSession, *, token: str, port: int) -> Guard:
    """The ASGI app of the editor over ``session``, guarded for ``token`` and ``port``."""

    async def call(fn, *args, **kw):
        try:
            out = await run_in_threadpool(fn, *args, **kw)
        except (FaunaError, ValueError, KeyError, TypeError) as exc:
            return _error(exc)
        return JSONResponse(out, headers=_HEADERS)

    async def body(request: Request) -> dict:
        try:
            data = await request.json()
        except ValueError:
            raise InputError("the request body is not JSON") from None
        if not isinstance(data, dict):
            raise InputError("the request body must be a JSON object")
        return data

    def frame_of(request) -> int:
        try:
            return int(request.path_params["f"])
        except ValueError:
            raise InputError(f"frame {request.path_params['f']!r} is not an integer") from None

    page = (STATIC / "index.html").read_text().replace("__TOKEN__", token)

    async def index(request):  # the page's own links carry the token (it passed the guard)
        return Response(page, media_type="text/html", headers=_HEADERS)

    async def static(request):
        name = request.path_params["name"]
        if name not in STATIC_FILES:
            return JSONResponse({"error": f"no static file {name!r}"}, status_code=404)
        return FileResponse(STATIC / name, media_type=STATIC_FILES[name], headers=_HEADERS)

    async def info(request):
        return await call(session.info)

    async def frame(request):
        try:
            f = frame_of(request)
        except InputError as exc:
            return _error(exc)
        return await call(session.frame, f)

    async def plate(request):
        try:
            f = frame_of(request)
            data = await run_in_threadpool(session.plate, f)
        except FaunaError as exc:
            return _error(exc)
        return Response(
            data, media_type="image/jpeg", headers={**_HEADERS, "Cache-Control": "private, max-age=60"}
        )

    def post(path, fn, names, optional):
        async def handler(request):
            try:
                data = await body(request)
                missing = [n for n in names if n not in data]
                if missing:
                    raise InputError(f"{request.url.path}: missing {', '.join(missing)}")
                unknown = set(data) - set(names) - set(optional)
                if unknown:
                    raise InputError(
                        f"{request.url.path}: unknown field(s) {', '.join(sorted(unknown))}; "
                        f"expected {', '.join(names + optional) or 'none'}"
                    )
            except InputError as exc:
                return _error(exc)
            return await call(fn, **data)

        return Route(path, handler, methods=["POST"])

    s = session

    def routes_post():
        table = [
            ("/api/snake/add", s.add_snake, ("name", "frame", "points"), ("segment", "rigid", "layer")),
            ("/api/snake/point", s.move_point, ("name", "frame", "index", "to"), ("layer",)),
            ("/api/snake/move", s.move_snake, ("name", "frame", "by"), ("rotate", "layer")),
            ("/api/snake/append", s.append_point, ("name", "frame", "point"), ("layer",)),
            ("/api/snake/delete-point", s.delete_point, ("name", "frame", "index"), ("layer",)),
            ("/api/snake/remove", s.remove_snake, ("name",), ()),
            ("/api/snake/snap", s.snap, ("frame",), ("names", "layer")),
            ("/api/snake/segment", s.set_segment, ("name", "segment"), ("layer",)),
            ("/api/snake/anchor", s.anchor, ("frame",), ("names", "layer")),
            ("/api/pose/turn", s.turn, ("frame", "segment", "to"), ()),
            ("/api/pose/tilt", s.tilt, ("frame", "segment", "to"), ("side",)),
            ("/api/pose/flip", s.flip, ("frame", "segment"), ()),
            ("/api/pose/move", s.move_root, ("frame", "to"), ()),
            ("/api/pose/reset", s.reset_pose, ("frame",), ()),
            ("/api/pose/key", s.key, ("frame",), ("whole", "layer")),
            ("/api/model/scale", s.scale, ("segment",), ("length", "width", "layer")),
            ("/api/undo", s.undo, (), ()),
            ("/api/redo", s.redo, (), ()),
            ("/api/track", s.start_track, (), ("first", "last", "occlusion")),
            ("/api/track/cancel", s.cancel_track, (), ()),
        ]
        return [post(*row) for row in table]

    async def track_status(request):
        return await call(session.track_status)

    async def not_found(request, exc):
        return JSONResponse({"error": f"no route {request.url.path}"}, status_code=404)

    async def server_error(request, exc):
        return JSONResponse({"error": f"internal error: {type(exc).__name__}: {exc}"}, status_code=500)

    routes = [
        Route("/", index),
        Route("/static/{name}", static),
        Route("/api/info", info),
        Route("/api/frame/{f}", frame),
        Route("/api/plate/{f}", plate),
        Route("/api/track", track_status, methods=["GET"]),
        *routes_post(),
    ]
    app = Starlette(routes=routes, exception_handlers={404: not_found, 500: server_error})
    return Guard(app, token=token, port=port)


class EditorServer:
    """The editor on ``127.0.0.1:port`` (0: a free port), in a background thread or in front.

    Attributes
    ----------
    port : int
        The port actually bound.
    token : str
    url : str
        ``http://127.0.0.1:PORT/?token=TOKEN``, the page's address.
    """

    def __init__(self, shot_dir, *, port: int = 0, token: str | None = None):
        import uvicorn

        self.session = EditorSession(shot_dir)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self.sock.bind(("127.0.0.1", int(port)))
        except OSError as exc:
            self.sock.close()
            raise InputError(f"--port {port}: cannot listen on 127.0.0.1:{port} ({exc.strerror})") from None
        self.sock.listen(128)  # connections wait in the backlog until uvicorn serves them
        self.port = self.sock.getsockname()[1]
        self.token = token or new_token()
        self.url = f"http://127.0.0.1:{self.port}/?token={self.token}"
        app = create_app(self.session, token=self.token, port=self.port)
        config = uvicorn.Config(app, log_level="warning", lifespan="off", access_log=False)
        self.server = uvicorn.Server(config)
        self._thread = None
        self._stop = threading.Event()

    def _warm(self) -> None:
        threading.Thread(target=self.session.warm_proxies, args=(self._stop,), daemon=True).start()

    def run(self) -> None:
        """Serve until interrupted (Ctrl-C); plate proxies are made in the background meanwhile."""
        self._warm()
        try:
            self.server.run(sockets=[self.sock])
        finally:
            self._stop.set()
            self._stop_job()

    def start(self) -> EditorServer:
        """Serve in a daemon thread; returns once the server accepts requests."""
        self._thread = threading.Thread(
            target=lambda: asyncio.run(self.server.serve(sockets=[self.sock])), daemon=True
        )
        self._thread.start()
        self._warm()
        for _ in range(500):
            if self.server.started:
                break
            threading.Event().wait(0.01)
        return self

    def stop(self) -> None:
        """Stop the thread started by :meth:`start` (and a running track job)."""
        self._stop.set()
        self._stop_job()
        self.server.should_exit = True
        if self._thread is not None:
            self._thread.join(10)
        self.sock.close()

    def _stop_job(self) -> None:
        job = self.session.job
        if job is not None and job.running:
            job.cancel()
            job.wait(10)
