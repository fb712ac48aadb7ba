"""Edit a shot in the browser: pose keys, draw and snap snakes, track, undo, on a local page.

  fauna-usd edit shots/sh010 --check      # start the server, serve one request, exit

Serves a web page over SHOT on 127.0.0.1 only (--port P, default a free one) and
prints its URL, which carries a random token every request must present; the
page opens in the default browser unless --no-browser. Stop it with Ctrl-C.
Typed as `edit SHOT --port 8765 --no-browser` on a remote machine, reach it
through `ssh -L 8765:127.0.0.1:8765 HOST`.

The page draws the plate (reduced proxies cached in SHOT/.fauna_editor/), the
model's outlines (solved where solve.usda has the frame, else the keys
interpolated), the snakes (user points filled, tracked ones hollow, hidden ones
crossed) and the anchors; a timeline marks key, user-point, anchor and solved
frames. Edits are sparse opinions in setup.usda until the shot has a solved
frame and in corrections.usda afterwards (or the layer picked on the page),
written through the same functions as `key` and `snake`, under the shot lock
(a CLI command writing the same shot makes the page say so); undo and redo
cover every edit. The page never writes solve.usda; its Track button runs
`fauna-usd track` in the background. The JSON API is in README.md ("The editor").

--check starts the server, fetches the shot's overview through it (token
included) and exits 0: a test that the editor can run here.
"""

from __future__ import annotations

import json
import urllib.request

from ._common import add_shot, nonneg_int, parser


def main(argv=None) -> int:
    from ..editor.server import EditorServer

    p = parser(__name__, __doc__)
    add_shot(p)
    p.add_argument(
        "--port", type=nonneg_int(max=65535), default=0, help="port on 127.0.0.1 (default: a free one)"
    )
    p.add_argument("--no-browser", action="store_true", help="do not open the page in a browser")
    p.add_argument(
        "--check", action="store_true", help="start, serve one request (the shot's overview) and exit"
    )
    a = p.parse_args(argv)
    server = EditorServer(a.shot, port=a.port)
    if a.check:
        server.start()
        try:
            req = urllib.request.Request(
                f"http://127.0.0.1:{server.port}/api/info", headers={"X-Fauna-Token": server.token}
            )
            with urllib.request.urlopen(req, timeout=30) as resp:
                info = json.loads(resp.read())
        finally:
            server.stop()
        f0, f1 = info["frames"]
        print(
            f"editor ok on 127.0.0.1:{server.port}: {info['name']}, frames {f0}..{f1}, "
            f"{len(info['segments'])} segments, {len(info['snakes'])} snakes"
        )
        return 0
    print(f"fauna-usd edit: serving {server.session.dir} at\n  {server.url}\n(Ctrl-C to stop)", flush=True)
    if not a.no_browser:
        import webbrowser

        webbrowser.open(server.url)
    server.run()
    return 0
