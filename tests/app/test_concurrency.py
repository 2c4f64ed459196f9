"""Ten clients submit at once to a real server: every one is answered, and exactly MAX_CONCURRENT_JOBS runs
compute while enough are waiting, never more (the store's count and the worker processes)."""

from concurrent.futures import ThreadPoolExecutor

import pytest

from tests.app.conftest import LONG_RUN, wait_for

pytestmark = pytest.mark.slow

MAX_JOBS = 2
CLIENTS = 10


def test_ten_simultaneous_submissions(start_server):
    server = start_server(max_concurrent_jobs=MAX_JOBS)

    def post(seed: int):
        with server.client() as client:
            return client.post("/api/runs", json=LONG_RUN | {"seed": seed})

    with ThreadPoolExecutor(CLIENTS) as pool:
        responses = list(pool.map(post, range(CLIENTS)))
    assert [r.status_code for r in responses] == [202] * CLIENTS
    ids = {r.json()["id"] for r in responses}
    assert len(ids) == CLIENTS

    with server.client() as client:
        def statuses() -> dict[str, str]:
            runs = client.get("/api/runs", params={"limit": 100}).json()["data"]
            status = {run["id"]: run["status"] for run in runs}
            running = [run_id for run_id, s in status.items() if s == "running"]
            assert len(running) <= MAX_JOBS, status  # never more, at any poll
            assert len(server.worker_pids()) <= MAX_JOBS
            return status

        # The runs take minutes: each round waits until the queue has filled every slot it can, then cancels
        # one running run, so that the next queued one starts; ten rounds drain the queue.
        for remaining in range(CLIENTS, 0, -1):
            expected = min(MAX_JOBS, remaining)

            def filled(expected=expected):
                status = statuses()
                running = [run_id for run_id, s in status.items() if s == "running"]
                # the store's slots and the worker processes behind them
                return len(running) == expected and len(server.worker_pids()) == expected and running

            running = wait_for(filled, 120, message=f"{expected} running runs")
            assert sum(s == "queued" for s in statuses().values()) == remaining - expected
            assert client.delete(f"/api/runs/{running[0]}").json()["action"] == "cancelled"
        assert set(statuses().values()) == {"cancelled"}
        assert client.get("/api/health").json()["runs"]["running"] == 0
    wait_for(lambda: not server.worker_pids(), 30, message="the cancelled workers to exit")
