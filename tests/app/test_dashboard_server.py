"""The dashboard's websocket: each Bokeh message goes out whole, even when two are sent at once."""

import asyncio
from concurrent.futures import ThreadPoolExecutor

from bokeh_fastapi.handler import WSHandler

from app.dashboard.server import serialise_websocket_messages


class _Socket:
    """Records frames; yields to the event loop on every send, as a real socket does."""

    class application_state:
        name = "CONNECTED"

    def __init__(self):
        self.frames = []

    async def send_text(self, text):
        await asyncio.sleep(0)
        self.frames.append(text)

    async def send_bytes(self, payload):
        await asyncio.sleep(0)
        self.frames.append(payload)


class _Message:
    def __init__(self, name):
        self.header_json, self.metadata_json, self.content_json = f"{name}-header", f"{name}-meta", f"{name}-content"
        self._buffers = []


def test_concurrent_messages_are_not_interleaved():
    serialise_websocket_messages()
    serialise_websocket_messages()  # idempotent
    handler = WSHandler.__new__(WSHandler)
    handler._socket = _Socket()

    async def both():
        await asyncio.gather(handler.send_message(_Message("a")), handler.send_message(_Message("b")))

    with ThreadPoolExecutor(1) as pool:  # a loop of its own, even where the process runs one (Playwright's)
        pool.submit(asyncio.run, both()).result()
    frames = handler._socket.frames
    assert frames in (["a-header", "a-meta", "a-content", "b-header", "b-meta", "b-content"],
                      ["b-header", "b-meta", "b-content", "a-header", "a-meta", "a-content"])
