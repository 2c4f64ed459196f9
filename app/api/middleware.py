"""ASGI middleware: request bodies above a size limit (413 problem), untrusted Host headers (400 problem) and
websockets opened from a foreign Origin (closed)."""

import json
from http import HTTPStatus

from starlette.exceptions import HTTPException

from app.api.problems import PROBLEM_MEDIA_TYPE


async def send_problem(scope, send, status: int, detail: str) -> None:
    """Answer with an RFC 9457 problem before the app sees the request."""
    body = json.dumps({
        "type": "about:blank", "title": HTTPStatus(status).phrase, "status": status, "detail": detail,
        "instance": scope["path"],
    }).encode()
    headers = [(b"content-type", PROBLEM_MEDIA_TYPE.encode()), (b"content-length", str(len(body)).encode())]
    await send({"type": "http.response.start", "status": status, "headers": headers})
    await send({"type": "http.response.body", "body": body})


class BodySizeLimit:
    """Refuses a Content-Length above max_bytes up front, and a longer streamed body when the app reads it."""

    def __init__(self, app, max_bytes: int):
        self.app, self.max_bytes = app, max_bytes

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        length = dict(scope["headers"]).get(b"content-length")
        if length is not None and (not length.isdigit() or int(length) > self.max_bytes):
            return await self._refuse(scope, send)
        received = 0

        async def limited_receive():
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > self.max_bytes:  # the app's problem handlers render it
                    raise HTTPException(413, detail=self._detail())
            return message

        await self.app(scope, limited_receive, send)

    def _detail(self) -> str:
        return f"request body above {self.max_bytes} bytes"

    async def _refuse(self, scope, send):
        await send_problem(scope, send, 413, self._detail())


def host_name(host_header: str) -> str:
    """The host name of a Host header or an Origin's netloc, without the port ('[::1]:8000' -> '[::1]')."""
    host = host_header.strip().lower()
    if host.startswith("["):
        return host[: host.find("]") + 1] if "]" in host else host
    return host.rsplit(":", 1)[0] if host.count(":") == 1 else host


def _matches(name: str, patterns: tuple[str, ...]) -> bool:
    return any(p == "*" or p == name or (p.startswith("*.") and name.endswith(p[1:])) for p in patterns)


class HostAndOriginCheck:
    """Serves only requests whose Host is trusted (DNS rebinding: 400 problem), and websockets whose Origin,
    if sent, is the page's own origin or an allowed CORS origin (a foreign page's socket is closed, 403)."""

    def __init__(self, app, trusted_hosts, allowed_origins=(), always_trusted=()):
        self.app = app
        self.trusted = tuple(h.strip().lower() for h in (*trusted_hosts, *always_trusted))
        self.origins = tuple(o.rstrip("/").lower() for o in allowed_origins)

    async def __call__(self, scope, receive, send):
        if scope["type"] not in ("http", "websocket"):
            return await self.app(scope, receive, send)
        headers = dict(scope["headers"])
        host = headers.get(b"host", b"").decode("latin-1")
        if not _matches(host_name(host), self.trusted):
            if scope["type"] == "websocket":
                return await send({"type": "websocket.close", "code": 1008})
            return await send_problem(scope, send, 400,
                                      f"host {host_name(host)!r} is not served (GAIAREL_TRUSTED_HOSTS)")
        if scope["type"] == "websocket":
            origin = headers.get(b"origin", b"").decode("latin-1").rstrip("/").lower()
            netloc = origin.partition("://")[2]
            if origin and netloc != host.lower() and origin not in self.origins:
                return await send({"type": "websocket.close", "code": 1008})
        return await self.app(scope, receive, send)

