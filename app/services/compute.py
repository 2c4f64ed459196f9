"""Bounded work inside requests: each kind of heavy request (computations, tracks, downloads and error pages)
has `slots` admissions of its own and runs in a pool of worker processes shared by the server process, never on
its request thread pool nor under its interpreter lock; a kind whose slots are all taken refuses at once (429
with Retry-After) instead of queueing. The event loop, /api/health and small reads stay free.

What a slot runs is a module-level function of picklable arguments; its answer comes back as the encoded JSON
(or file) bytes, so the server process neither computes nor validates nor encodes a large document.
"""

import asyncio
import multiprocessing
import os
import threading
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager

from fastapi.responses import Response
from pydantic import BaseModel

from app.services import request_worker
from app.services.errors import Busy

# The Retry-After of a 429 from full slots: requests inside a budget of seconds free them soon.
BUSY_RETRY_AFTER_S = 5
KINDS = ("compute", "track", "download")
# Request workers run this much nicer than the server process, so that its event loop, health and small reads
# keep the CPU they need when the machine is busy.
WORKER_NICENESS = 10

_pools: dict[int, ProcessPoolExecutor] = {}
_pools_guard = threading.Lock()


def shared_pool(workers: int) -> ProcessPoolExecutor:
    """The process pool of `workers` request workers ('spawn', started on demand), shared by every app of this
    server process with the same number of slots."""
    with _pools_guard:
        if workers not in _pools:
            _pools[workers] = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"),
                                                  initializer=request_worker.initialize,
                                                  initargs=(WORKER_NICENESS,))
        return _pools[workers]


def encoded(model: type[BaseModel], function, *args) -> bytes:
    """In a request worker: function(*args) validated by `model` and encoded as JSON."""
    return model.model_validate(function(*args)).model_dump_json().encode()


class ComputeSlots:
    """At most `slots` calls of one kind at once in the shared pool; a call beyond is refused with Busy."""

    def __init__(self, name: str, slots: int, pool: ProcessPoolExecutor, retry_after_s: int):
        self.name, self.slots, self.pool, self.retry_after_s = name, slots, pool, retry_after_s
        self._free = threading.BoundedSemaphore(slots)
        self._taken = 0  # changed by the event loop only (admitted() is entered and left there)

    def busy_detail(self) -> str:
        return f"all {self.slots} {self.name} slots are busy; retry in {self.retry_after_s} s (or submit a job)"

    def full(self) -> bool:
        """Whether every slot is taken now."""
        return self._taken >= self.slots

    @contextmanager
    def admitted(self) -> Iterator[None]:
        """Hold one slot for the block; Busy (429, Retry-After) at once when every slot is taken."""
        if not self._free.acquire(blocking=False):
            raise Busy(self.busy_detail(), self.retry_after_s)
        self._taken += 1
        try:
            yield
        finally:
            self._taken -= 1
            self._free.release()

    async def submit(self, function, *args):
        """function(*args) in a request worker process, within a block that holds a slot (`admitted`)."""
        return await asyncio.wrap_future(self.pool.submit(function, *args))

    async def run(self, function, *args):
        """function(*args) in a request worker process; Busy (429, Retry-After) when every slot is taken."""
        with self.admitted():
            return await self.submit(function, *args)

    async def json(self, model: type[BaseModel], function, *args) -> Response:
        """function(*args) validated by `model` and encoded as JSON in a request worker, as the response."""
        return Response(await self.run(encoded, model, function, *args), media_type="application/json")


class RequestSlots:
    """The app's slots per kind of heavy request: `compute` (selection, cross section, star lensing), `track`
    (track, encounter) and `download` (error pages and downloads), `slots` each (GAIAREL_REQUEST_SLOTS), over
    one shared pool of 3 x slots worker processes."""

    def __init__(self, slots: int, retry_after_s: int = BUSY_RETRY_AFTER_S):
        self.pool, self.workers = shared_pool(len(KINDS) * slots), len(KINDS) * slots
        self.compute, self.track, self.download = (ComputeSlots(kind, slots, self.pool, retry_after_s)
                                                   for kind in KINDS)

    def warm(self) -> threading.Thread:
        """Start the pool's worker processes now, on a thread of their own (a process started on demand would be
        started by the event loop that submits to it, holding it for a fraction of a second each)."""
        def start() -> None:
            for future in [self.pool.submit(os.getpid) for _ in range(self.workers)]:
                future.result()

        thread = threading.Thread(target=start, name="gaiarel-request-workers", daemon=True)
        thread.start()
        return thread
