"""Ten clients submit at once: every one is answered and at most MAX_CONCURRENT_JOBS runs compute."""

import itertools
from concurrent.futures import ThreadPoolExecutor

from tests.app.conftest import FINAL_STATUSES, SMALL_RUN, wait_for

MAX_JOBS = 2


def test_ten_simultaneous_submissions(start_server):
    server = start_server(max_concurrent_jobs=MAX_JOBS)

    def post(seed: int):
        with server.client() as client:
            return client.post("/api/runs", json=SMALL_RUN | {"seed": seed})

    with ThreadPoolExecutor(10) as pool:
        responses = list(pool.map(post, range(10)))
    assert [r.status_code for r in responses] == [202] * 10
    ids = {r.json()["id"] for r in responses}
    assert len(ids) == 10

    with server.client() as client:
        peak, polls = 0, itertools.count(1)

        def settled():  # all ten finished, or enough polls seen
            nonlocal peak
            runs = client.get("/api/runs", params={"limit": 100}).json()["data"]
            running = sum(run["status"] == "running" for run in runs)
            assert running <= MAX_JOBS, runs
            peak = max(peak, running)
            return all(run["status"] in FINAL_STATUSES for run in runs) or next(polls) >= 300

        wait_for(settled, 120, message="the ten runs")
        for run_id in ids:  # leave nothing computing
            assert client.delete(f"/api/runs/{run_id}").status_code == 200
        assert client.get("/api/health").json()["runs"]["running"] == 0
    assert peak >= 1
