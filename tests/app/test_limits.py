"""Every run and request has a bounded cost (issue 12), in process (TestClient over a real SQLite store, real
worker processes), and the dashboard socket's refusal over a real uvicorn socket (slow).

Each costly, impossible or ill-typed submission is a 4xx problem naming the field (and the limit), and
nothing starts: no run is recorded, no worker process is spawned, no run folder is written. A full queue
answers 429 with Retry-After; a run past the wall-time limit ends failed and its worker is gone.
"""

import socket

import pytest

from tests.app.conftest import (
    LONG_RUN,
    assert_problem,
    error_fields,
    run_state,
    submit,
    wait_for,
    wait_status,
    worker_processes,
)

TRACK = {"ra": 19.834, "dec": 34.678, "parallax": 100, "pmra": 68, "pmdec": -57, "epoch": 2018.0}
ALL_BODIES = "sun,mercury,venus,earth,moon,mars,jupiter,saturn,uranus,neptune"
ENCOUNTER = {"body": "jupiter", "tc": 2014.4, "eps_ra": 18, "eps_dec": 18, "parallax": 92.3, "pmra": 34,
             "pmdec": -21, "epoch": 2014.0}


def deflector(**fields):
    return {"extra_deflectors": [{"mass_mjup": 1.0, "x_au": 0.0, "y_au": 0.0, "z_au": 50.0} | fields]}


ONE_YEAR = {"start": "2014-01-01T00:00", "end": "2015-01-01T00:00"}


@pytest.mark.parametrize(("body", "field", "words"), [
    # attitude knots: the 10..86400 s range applies to a given value too
    ({"knot_seconds": 1}, "knot_seconds", "greater than or equal to 10"),
    ({"knot_seconds": 1e-9}, "knot_seconds", "greater than or equal to 10"),
    ({"knot_seconds": 5e-324}, "knot_seconds", "greater than or equal to 10"),
    # iterations and tolerance
    ({"solver": "si", "tolerance_uas": 1e-300}, "tolerance_uas", "greater than or equal to"),
    ({"solver": "si", "max_iterations": 10**12}, "max_iterations", "less than or equal to 10000"),
    ({"max_iterations": 5000}, "max_iterations", "(limit max_iterations)"),
    # span, sources, observations, memory
    ({"sources": 5000, "start": "1900-01-01T00:00", "end": "2053-06-01T00:00"}, "end", "(limit max_span_days)"),
    ({"sources": 10**6}, "sources", "less than or equal to 200000 (limit max_sources)"),
    ({"sources": 180_000, "end": "2021-01-01T00:00"}, "sources", "(limit max_observations)"),
    # physically impossible or absurd
    (deflector(x_au=1e300), "x_au", "distance from the barycentre"),
    (deflector(vx_kms=1e6), "vx_kms", "0.01 c"),
    (deflector(mass_mjup=1e30), "mass_mjup", "less than or equal to 10000"),
    ({"sigma_ac_over_al": 1e-300}, "sigma_ac_over_al", "greater than or equal to 0.1"),
    ({"start": "1899-07-29T00:00"}, "start", "the DE421 span less 30 days"),  # the boundary once advertised
    ({"start": "2014-01-01T00:00", "end": "2014-01-01T00:00:00.000001"}, "end", "at least 180 days"),
    # runs that could not be solved
    ({"sources": 100, "catalog": "gaia-bright"} | ONE_YEAR, "sources", "observations per attitude knot interval"),
    ({"sources": 1} | ONE_YEAR, "sources", "at least 10 sources"),
    ({"sources": 2000, "start": "2014-01-01T00:00", "end": "2014-01-01T00:01"}, "end", "at least 180 days"),
    # strict types
    ({"sources": True}, "sources", "valid integer"),
    ({"sources": 2000.0}, "sources", "valid integer"),
    ({"seed": 1.5}, "seed", "valid integer"),
    ({"fix_attitude": 1}, "fix_attitude", "valid boolean"),
])
def test_refused_runs_name_the_field_and_start_nothing(client, body, field, words):
    problem = assert_problem(client.post("/api/runs", json=body), 422)
    assert field in error_fields(problem), problem
    assert words in problem["detail"] and field in problem["detail"], problem
    assert client.get("/api/runs").json()["count"] == 0
    assert sum(client.get("/api/health").json()["runs"].values()) == 0
    assert not worker_processes()
    runs = client.app.state.settings.runs_dir
    assert not runs.exists() or not any(runs.iterdir())


@pytest.mark.parametrize(("path", "query"), [
    ("/api/track", TRACK | {"start": 1900.0, "end": 2053.0, "step_days": 1.2, "bodies": ALL_BODIES}),
    ("/api/track", TRACK | {"start": 2014.0, "end": 2019.0, "step_days": 0.01, "bodies": "sun"}),
    ("/api/encounter", ENCOUNTER | {"start": 1900.0, "end": 2038.0}),
])
def test_track_and_encounter_sizes_are_bounded(client, path, query):
    problem = assert_problem(client.get(path, params=query), 422)
    assert error_fields(problem) == ["step_days"]
    assert "at most 40000 (limit max_track_samples)" in problem["detail"]


def test_limits_are_published(client):
    limits = client.get("/api/limits").json()
    assert limits == {"max_sources": 200_000, "max_observations": 2e7, "max_memory_gib": 8.0,
                      "max_iterations": 1000, "max_span_years": 20.0, "run_time_limit_s": 3600.0,
                      "max_queued_runs": 20, "max_track_samples": 40_000, "request_budget_s": 30.0,
                      "request_slots": 2}


def test_a_full_queue_answers_429_with_retry_after(make_client):
    client = make_client(max_concurrent_jobs=1, max_queued_runs=1, retry_after_s=17)
    running = submit(client, LONG_RUN)
    wait_status(client, running, ("running",), 60)
    queued = submit(client, LONG_RUN)  # the running run no longer waits: one place is left
    response = client.post("/api/runs", json=LONG_RUN)
    problem = assert_problem(response, 429)
    assert response.headers["retry-after"] == "17"
    assert "(limit max_queued_runs)" in problem["detail"]
    assert client.get("/api/runs").json()["count"] == 2  # the refused run was not recorded
    for run_id in (queued, running):
        assert client.delete(f"/api/runs/{run_id}").json()["action"] == "cancelled"
    wait_for(lambda: not worker_processes(), 30, message="the cancelled worker to exit")


def test_a_run_past_its_wall_time_limit_fails_and_its_worker_is_gone(make_client):
    client = make_client(run_time_limit_s=2)
    run_id = submit(client, LONG_RUN)
    wait_for(worker_processes, 60, message="a worker process")
    state = wait_status(client, run_id, ("done", "failed", "cancelled"), 120)
    assert state["status"] == "failed", state
    assert state["error"].startswith("stopped after the wall-time limit of 2 s (run_time_limit_s)")
    assert state["finished_at"]
    wait_for(lambda: not worker_processes(), 30, message="the stopped worker to exit")
    assert run_state(client, run_id)["status"] == "failed"  # the terminated worker recorded nothing after


@pytest.mark.slow
def test_rebinding_hosts_and_foreign_sockets_are_refused(start_server):
    server = start_server()
    with server.client() as client:
        problem = assert_problem(client.get("/api/runs", headers={"host": "rebind.evil.example"}), 400)
        assert "GAIAREL_TRUSTED_HOSTS" in problem["detail"]
    port = int(server.url.rsplit(":", 1)[1])
    with socket.create_connection(("127.0.0.1", port), timeout=10) as sock:  # a foreign page's dashboard socket
        sock.sendall(f"GET /ws HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                     "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n"
                     "Origin: https://evil.example\r\n\r\n".encode())
        assert sock.recv(1024).split(b"\r\n")[0] == b"HTTP/1.1 403 Forbidden"
    assert "Traceback" not in server.log()  # refused by the origin check, before the dashboard's handler
