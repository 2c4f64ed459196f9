"""ASGI middleware: request bodies above a size limit (413 problem), untrusted Host headers (400 problem),
websockets opened from a foreign Origin (closed), and heavy requests while their slots are full (429 problem,
before anything is parsed)."""

import json
import re
from http import HTTPStatus

from starlette.exceptions import HTTPException

from app.api.problems import PROBLEM_MEDIA_TYPE


async def send_problem(scope, send, status: int, detail: str, extra_headers: tuple = ()) -> None:
    """Answer with an RFC 9457 problem before the app sees the request."""
    body = json.dumps({
        "type": "about:blank", "title": HTTPStatus(status).phrase, "status": status, "detail": detail,
        "instance": scope["path"],
    }).encode()
    headers = [(b"content-type", PROBLEM_MEDIA_TYPE.encode()), (b"content-length", str(len(body)).encode()),
               *extra_headers]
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


# A Host header (or an Origin's authority): a DNS name or IPv4 address, a bracketed IPv6 address, or a bare IPv6
# address (no port), then an optional port of digits. Anything else ('127.0.0.1:1@evil.com', spaces) is malformed.
_AUTHORITY_RE = re.compile(r"(?P<name>[a-z0-9_](?:[a-z0-9_.-]*[a-z0-9_])?\.?|\[[0-9a-f:.]+\])"
                           r"(?::(?P<port>[0-9]{1,5}))?")
_BARE_IPV6_RE = re.compile(r"[0-9a-f]*:[0-9a-f:.]*")
DEFAULT_PORTS = {"http": 80, "ws": 80, "https": 443, "wss": 443}


def parse_authority(text: str) -> tuple[str, int | None] | None:
    """(host name, port or None) of a Host header or an Origin's authority, lower-cased; None if malformed (also
    a port outside 1..65535)."""
    text = text.strip().lower()
    if text.count(":") > 1 and not text.startswith("["):
        return (text, None) if _BARE_IPV6_RE.fullmatch(text) else None
    match = _AUTHORITY_RE.fullmatch(text)
    if match is None:
        return None
    port = match["port"]
    if port is not None and not 1 <= int(port) <= 65535:
        return None
    return match["name"].rstrip("."), None if port is None else int(port)


def host_name(host_header: str) -> str:
    """The host name of a Host header or an Origin's netloc, without the port ('[::1]:8000' -> '[::1]'); '' when
    the header is malformed."""
    parsed = parse_authority(host_header)
    return parsed[0] if parsed else ""


class HostPattern:
    """One trusted host: 'name', '*.domain', '*' (any), each optionally with ':port' (then only that port)."""

    def __init__(self, text: str):
        text = text.strip().lower()
        parsed = parse_authority("x" + text[1:] if text.startswith("*") else text)
        if parsed is None:
            raise ValueError(f"GAIAREL_TRUSTED_HOSTS: {text!r} is not a host name, '*.domain' or '*', with an "
                             "optional :port")
        name, self.port = parsed
        self.name = "*" + name[1:] if text.startswith("*") else name

    def matches(self, name: str, port: int | None, scheme: str) -> bool:
        if self.port is not None and (port or DEFAULT_PORTS.get(scheme)) != self.port:
            return False
        return self.name == "*" or self.name == name or (self.name.startswith("*.") and name.endswith(self.name[1:]))


class HostAndOriginCheck:
    """Serves only requests whose Host is well formed and trusted (DNS rebinding: 400 problem), and websockets
    whose Origin, if sent, is the page's own origin (scheme, host and port) or an allowed CORS origin (a foreign
    page's socket is closed, 1008). `in_process_host` is trusted only for requests that did not come over a
    socket (an in-process ASGI transport, whose server address is that name: a socket's is an address)."""

    def __init__(self, app, trusted_hosts, allowed_origins=(), in_process_host: str | None = None):
        self.app = app
        self.trusted = tuple(HostPattern(h) for h in trusted_hosts if h.strip())
        self.origins = tuple(o.rstrip("/").lower() for o in allowed_origins)
        self.in_process_host = in_process_host

    def _trusted(self, scope, parsed) -> bool:
        if parsed is None:
            return False
        name, port = parsed
        server = scope.get("server") or (None, None)
        if self.in_process_host and name == self.in_process_host and server[0] == self.in_process_host:
            return True
        return any(pattern.matches(name, port, scope.get("scheme", "http")) for pattern in self.trusted)

    async def __call__(self, scope, receive, send):
        if scope["type"] not in ("http", "websocket"):
            return await self.app(scope, receive, send)
        headers = dict(scope["headers"])
        host = headers.get(b"host", b"").decode("latin-1")
        parsed = parse_authority(host)
        if not self._trusted(scope, parsed):
            if scope["type"] == "websocket":
                return await send({"type": "websocket.close", "code": 1008})
            shown = parsed[0] if parsed else host[:100]
            return await send_problem(scope, send, 400, f"host {shown!r} is not served (GAIAREL_TRUSTED_HOSTS)")
        if scope["type"] == "websocket":
            origin = headers.get(b"origin", b"").decode("latin-1").rstrip("/").lower()
            if origin and not self._same_origin(origin, scope, parsed) and origin not in self.origins:
                return await send({"type": "websocket.close", "code": 1008})
        return await self.app(scope, receive, send)

    @staticmethod
    def _same_origin(origin: str, scope, host: tuple[str, int | None]) -> bool:
        """Whether a socket's Origin is the page this server served: http for ws, https for wss, same host and port."""
        scheme, sep, authority = origin.partition("://")
        page_scheme = "https" if scope.get("scheme") == "wss" else "http"
        parsed = parse_authority(authority) if sep else None
        if parsed is None or scheme != page_scheme:
            return False
        default = DEFAULT_PORTS[page_scheme]
        return parsed[0] == host[0] and (parsed[1] or default) == (host[1] or default)


# The heavy requests, by (method, path pattern), and the kind of slot each takes (app.services.compute).
HEAVY_ROUTES = (
    ("POST", re.compile(r"/api/(selection|cross-section|star-lensing)"), "compute"),
    ("GET", re.compile(r"/api/(track|encounter)"), "track"),
    ("GET", re.compile(r"/api/runs/[^/]+/errors"), "download"),
)


class BusyGate:
    """Answers a heavy request whose kind has every slot taken with 429 and Retry-After at once, before the app
    parses its body or query: under a storm of retries the refusals cost the server next to nothing. (The
    route takes its slot itself; this only spares the work of refusing it later.)"""

    def __init__(self, app, slots):
        self.app, self.slots = app, slots

    async def __call__(self, scope, receive, send):
        if scope["type"] == "http":
            for method, pattern, kind in HEAVY_ROUTES:
                if scope["method"] == method and pattern.fullmatch(scope["path"]):
                    slots = getattr(self.slots, kind)
                    if slots.full():
                        retry = str(slots.retry_after_s).encode()
                        return await send_problem(scope, send, 429, slots.busy_detail(),
                                                  ((b"retry-after", retry),))
                    break
        return await self.app(scope, receive, send)
