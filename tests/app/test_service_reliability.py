"""The service keeps answering, over real HTTP against a real uvicorn (slow): 50 concurrent heavy clients
(downloads, tracks, selections) leave /api/health and a small read answering within 1 s, each heavy request is
answered 200 or 429 with Retry-After (never queued for minutes, never a 5xx); 20 concurrent cold reads of a
shipped run's map build its catalogue once (each within 3 s, server peak memory within 1 GB); and every defect
of the reliability probe answers its problem document instead of a 500 or a 200."""

import multiprocessing
import os
import shutil
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx
import pytest

from app.settings import PACKAGED_STATIC_RUNS_DIR
from tests.app.conftest import LiveServer, request_workers_with_env, wait_for

pytestmark = pytest.mark.slow

HEAVY_CLIENTS = 50
LOAD_SECONDS = 20.0
HEALTH_BOUND_S = 1.0  # issue 27: health and a small read within 1 s under 50 heavy clients
COLD_READERS = 20
COLD_READ_BOUND_S = 3.0
MEMORY_BOUND_BYTES = 2**30

TRACK = {"ra": 10.0, "dec": 5.0, "parallax": 1.0, "start": 2014.0, "end": 2019.0, "step_days": 0.05}  # 36,525
SELECTION = {"accuracy_uas": 1.0, "fraction": 0.01, "candidates": ["jupiter", "saturn"], "sources": 2000,
             "catalog": "uniform"}


def peak_rss_bytes(pid: int) -> int:
    """VmHWM of a process (Linux /proc): its peak resident memory."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) * 1024
    raise AssertionError("no VmHWM")


@pytest.fixture
def served(tmp_path, pipeline_run):
    """A server on a copy of the pipeline run's static folder (2,000 rows of errors), slots at the default 2."""
    static = tmp_path / "static"
    shutil.copytree(pipeline_run, static)
    server = LiveServer(tmp_path / "data", {"GAIAREL_STATIC_RUNS_DIR": str(static)}, tmp_path / "server.log")
    yield server.start(), static
    server.stop()


def _heavy(url: str, index: int, deadline: float, retry_s: float | None) -> list[tuple[int, str | None]]:
    """One heavy client: downloads, tracks or selections in a loop until the deadline, waiting Retry-After after a
    429 (or `retry_s`, sooner than asked); (status, Retry-After) of each answer."""
    kind = index % 3
    answers = []
    with httpx.Client(base_url=url, timeout=120.0) as client:
        while time.monotonic() < deadline:
            if kind == 0:
                response = client.get("/api/runs/small-uniform/errors", params={"format": "votable"})
            elif kind == 1:
                response = client.get("/api/track", params=TRACK)
            else:
                response = client.post("/api/selection", json=SELECTION)
            answers.append((response.status_code, response.headers.get("retry-after")))
            if response.status_code == 429:
                time.sleep(min(retry_s or float(response.headers["retry-after"]),
                               max(deadline - time.monotonic(), 0.0)))
    return answers


def heavy_load(url: str, clients: int, seconds: float, retry_s: float | None, answers) -> None:
    """`clients` heavy clients for `seconds` (run in a process of its own, so that the probe's latencies are the
    server's, not this load's); puts every (status, Retry-After) on the `answers` queue."""
    deadline = time.monotonic() + seconds
    with ThreadPoolExecutor(clients) as pool:
        futures = [pool.submit(_heavy, url, i, deadline, retry_s) for i in range(clients)]
        answers.put([answer for future in futures for answer in future.result()])


@pytest.mark.parametrize("retry_s", [None, 0.2])  # as the 429's Retry-After asks; an impatient client, 0.2 s
def test_fifty_heavy_clients_leave_health_and_small_reads_answering(served, retry_s):
    server, _ = served
    context = multiprocessing.get_context("spawn")
    queue = context.Queue()
    load = context.Process(target=heavy_load, args=(server.url, HEAVY_CLIENTS, LOAD_SECONDS + 3.0, retry_s, queue))
    load.start()
    latencies = {"/api/health": [], "/api/runs/small-uniform": []}
    try:
        time.sleep(3.0)  # the load process has started and every client has sent its first request
        with httpx.Client(base_url=server.url, timeout=30.0) as probe:
            deadline = time.monotonic() + LOAD_SECONDS
            while time.monotonic() < deadline:
                for path, times in latencies.items():
                    started = time.perf_counter()
                    assert probe.get(path).status_code == 200
                    times.append(time.perf_counter() - started)
                time.sleep(0.1)
        answers = queue.get(timeout=300)
    finally:
        load.join(300)
    statuses = {status: sum(1 for s, _ in answers if s == status) for status in {s for s, _ in answers}}
    print(f"heavy answers {statuses}; " + "; ".join(
        f"{path}: {len(t)} probes, max {max(t):.3f} s, median {sorted(t)[len(t) // 2]:.3f} s"
        for path, t in latencies.items()))
    assert set(statuses) <= {200, 429}, statuses
    assert statuses.get(200, 0) >= 3  # heavy work was done meanwhile, not only refused
    assert all(retry and int(retry) > 0 for status, retry in answers if status == 429)
    for path, times in latencies.items():
        assert max(times) <= HEALTH_BOUND_S, (path, max(times))


def test_twenty_cold_reads_of_a_shipped_map_build_it_once(tmp_path):
    server = LiveServer(tmp_path / "data", {"GAIAREL_STATIC_RUNS_DIR": str(PACKAGED_STATIC_RUNS_DIR)},
                        tmp_path / "server.log").start()
    try:
        url = f"{server.url}/api/runs/truncations-jupiter/maps/parallax_uas"
        barrier = threading.Barrier(COLD_READERS)

        def read() -> tuple[int, float]:
            with httpx.Client(timeout=60.0) as client:
                barrier.wait()
                started = time.perf_counter()
                status = client.get(url).status_code
                return status, time.perf_counter() - started

        with ThreadPoolExecutor(COLD_READERS) as pool:
            reads = list(pool.map(lambda _: read(), range(COLD_READERS)))
        peak = peak_rss_bytes(server.process.pid)
        print(f"{COLD_READERS} cold reads: max {max(t for _, t in reads):.2f} s, server peak {peak / 1e9:.2f} GB")
        assert all(status == 200 for status, _ in reads)
        assert max(t for _, t in reads) <= COLD_READ_BOUND_S
        assert peak <= MEMORY_BOUND_BYTES
    finally:
        server.stop()


def test_the_probes_defects_answer_their_problems(served, tmp_path):
    server, static = served
    (static / "small-uniform" / "errors.fits").write_bytes(b"SIMPLE  = garbage")  # damaged after start-up
    (static / "small-uniform" / "maps" / "dec_uas.fits").write_bytes(b"\0" * 2880)
    with server.client() as client:
        cases = [
            (client.post("/api/runs", content='{"sources": 1' + "0" * 400 + "}",
                         headers={"Content-Type": "application/json"}), 422, "sources"),
            (client.post("/api/studies", json={"sources": 2000, "only": [],
                                               "combinations": [["sun", "jupiter"], ["sun", "jupiter"]]}),
             422, "combinations"),
            (client.post("/api/selection", json=SELECTION | {"sources": True}), 422, "sources"),
            (client.post("/api/cross-section", json={"level_uas": 1.0, "sources": True}), 422, "sources"),
            (client.post("/api/selection", json={"accuracy_uas": 1.0, "fraction": 0.01, "sources": 20_000}), 422,
             "request_budget_s"),
            (client.get("/api/runs/small-uniform/errors", params={"format": "votable"}), 409, "errors.fits"),
            (client.get("/api/runs/small-uniform/maps/dec_uas", params={"format": "fits"}), 409,
             "maps/dec_uas.fits"),
            (client.get("/components/x/y/z/w"), 404, None),
            (client.get("/api/health", headers={"host": "127.0.0.1:1@evil.com"}), 400, None),
            (client.get("/api/health", headers={"host": "gaiarel.internal"}), 400, None),
        ]
        for response, status, named in cases:
            assert response.status_code == status, (response.request.url, response.text)
            assert response.headers["content-type"].startswith("application/problem+json")
            if named:
                assert named in response.text, response.text
        refused = client.put("/api/runs")
        assert refused.status_code == 405 and refused.headers["allow"] == "GET, POST"
        listed = client.get("/api/runs/small-uniform").json()
        assert "maps/dec_uas.fits" in listed["damaged"] or "errors.fits" in listed["damaged"]


def test_a_killed_server_leaves_no_request_worker(served):
    """The request workers (started with the server, niced, named) exit by themselves when the server is killed."""
    server, _ = served
    workers = request_workers_with_env("GAIAREL_DATA_DIR", str(server.data_dir))
    assert len(workers) == 6  # 3 kinds x GAIAREL_REQUEST_SLOTS (2)
    assert all(os.getpriority(os.PRIO_PROCESS, pid) >= os.getpriority(os.PRIO_PROCESS, server.process.pid) + 10
               for pid in workers)
    server.kill()
    wait_for(lambda: not request_workers_with_env("GAIAREL_DATA_DIR", str(server.data_dir)), 30,
             message="the request workers to exit")
