"""Bounded work inside requests: each kind of heavy request (computations, tracks, downloads and error pages)
runs on its own small thread pool, never on the server's request thread pool, and a full pool refuses at once
(429 with Retry-After) instead of queueing threads; the event loop, /api/health and small reads stay free.
"""

import asyncio
import threading
from concurrent.futures import ThreadPoolExecutor

from fastapi.responses import Response
from pydantic import BaseModel

from app.services.errors import Busy

# The Retry-After of a 429 from full slots: requests inside a budget of seconds free them soon.
BUSY_RETRY_AFTER_S = 5


class ComputeSlots:
    """At most `slots` calls at once on `slots` threads of their own; a call beyond is refused with Busy."""

    def __init__(self, name: str, slots: int, retry_after_s: int):
        self.name, self.slots, self.retry_after_s = name, slots, retry_after_s
        self._free = threading.BoundedSemaphore(slots)
        self._executor = ThreadPoolExecutor(slots, thread_name_prefix=f"gaiarel-{name}")

    async def run(self, function, *args):
        """function(*args) on one of the slots' threads; Busy (429, Retry-After) when every slot is taken."""
        if not self._free.acquire(blocking=False):
            raise Busy(f"all {self.slots} {self.name} slots are busy; retry in {self.retry_after_s} s (or submit a "
                       "job)", self.retry_after_s)
        try:
            return await asyncio.wrap_future(self._executor.submit(function, *args))
        finally:
            self._free.release()

    async def json(self, model: type[BaseModel], function, *args) -> Response:
        """function(*args) validated by `model` and encoded as JSON, all on a slot's thread (a large document's
        validation and encoding would otherwise hold the event loop)."""
        def encoded() -> bytes:
            return model.model_validate(function(*args)).model_dump_json().encode()

        return Response(await self.run(encoded), media_type="application/json")

    def shutdown(self) -> None:
        """Stop the threads once their calls are done."""
        self._executor.shutdown(wait=False, cancel_futures=True)


class RequestSlots:
    """The app's slots per kind of heavy request: `compute` (selection, cross section, star lensing), `track`
    (track, encounter) and `download` (error pages and downloads), `slots` each (GAIAREL_REQUEST_SLOTS)."""

    def __init__(self, slots: int, retry_after_s: int = BUSY_RETRY_AFTER_S):
        self.compute = ComputeSlots("compute", slots, retry_after_s)
        self.track = ComputeSlots("track", slots, retry_after_s)
        self.download = ComputeSlots("download", slots, retry_after_s)

    def shutdown(self) -> None:
        for slots in (self.compute, self.track, self.download):
            slots.shutdown()
