"""ASGI middleware refusing request bodies above a size limit with a 413 problem."""

import json

from starlette.exceptions import HTTPException

from app.api.problems import PROBLEM_MEDIA_TYPE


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
        body = json.dumps({
            "type": "about:blank", "title": "Request Entity Too Large", "status": 413,
            "detail": self._detail(), "instance": scope["path"],
        }).encode()
        headers = [(b"content-type", PROBLEM_MEDIA_TYPE.encode()), (b"content-length", str(len(body)).encode())]
        await send({"type": "http.response.start", "status": 413, "headers": headers})
        await send({"type": "http.response.body", "body": body})
