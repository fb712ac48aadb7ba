"""What every request to the editor must show: the token, a local Host, a local Origin.

The server listens on 127.0.0.1 only (:mod:`.server`). On top of that, as an ASGI
middleware in front of every route (static files included):

- the token printed in the URL (``secrets.token_urlsafe``) as query parameter
  ``token`` or header ``X-Fauna-Token``: missing -> 401, wrong -> 403;
- ``Host`` must be ``127.0.0.1:PORT`` or ``localhost:PORT`` (DNS rebinding) -> else 403;
- ``Origin``, when sent, must be ``http://127.0.0.1:PORT`` or ``http://localhost:PORT``
  (another site's page posting to the editor) -> else 403.
"""

from __future__ import annotations

import json
import secrets
from urllib.parse import parse_qs

TOKEN_HEADER = "x-fauna-token"


def new_token() -> str:
    """A fresh random token for one editor session."""
    return secrets.token_urlsafe(24)


class Guard:
    """ASGI middleware refusing requests without the token or from a foreign Host or Origin.

    Parameters
    ----------
    app : ASGI app
    token : str
    port : int
        The port the server listens on (Host and Origin must name it).
    """

    def __init__(self, app, *, token: str, port: int):
        self.app = app
        self.token = token
        self.hosts = {f"127.0.0.1:{port}", f"localhost:{port}"}
        self.origins = {f"http://{h}" for h in self.hosts}

    async def __call__(self, scope, receive, send):
        if scope["type"] not in ("http", "websocket"):
            return await self.app(scope, receive, send)
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope["headers"]}
        status, why = self.check(headers, scope.get("query_string", b"").decode("latin-1"))
        if status and scope["type"] == "websocket":
            await send({"type": "websocket.close", "code": 1008})
            return None
        if status:
            body = json.dumps({"error": why}).encode()
            await send(
                {
                    "type": "http.response.start",
                    "status": status,
                    "headers": [
                        (b"content-type", b"application/json"),
                        (b"content-length", str(len(body)).encode()),
                    ],
                }
            )
            await send({"type": "http.response.body", "body": body})
            return None
        return await self.app(scope, receive, send)

    def check(self, headers: dict, query: str) -> tuple[int, str]:
        """``(0, "")`` for an accepted request, else ``(status, reason)``."""
        host = headers.get("host", "")
        if host not in self.hosts:
            return 403, (
                f"Host {host!r} refused: the editor answers only to {' or '.join(sorted(self.hosts))}"
            )
        origin = headers.get("origin")
        if origin is not None and origin not in self.origins:
            return 403, f"Origin {origin!r} refused: only {' or '.join(sorted(self.origins))}"
        given = headers.get(TOKEN_HEADER) or (parse_qs(query).get("token") or [None])[0]
        if not given:
            return 401, (
                "the editor's token is missing: open the URL `fauna-usd edit` printed (it ends in ?token=...)"
            )
        if not secrets.compare_digest(given.encode(), self.token.encode()):
            return 403, "wrong token: open the URL `fauna-usd edit` printed"
        return 0, ""
