"""Runs in process (TestClient over a real SQLite store, real worker processes): lifecycle with the real
pipeline, cancellation, validation, paging over several runs, problem details."""

import pytest

from tests.app.conftest import (
    FINAL_STATUSES,
    LONG_RUN,
    SMALL_RUN,
    assert_problem,
    error_fields,
    run_state,
    submit,
    wait_for,
    wait_status,
    worker_processes,
)

MAP_PARAMETERS = ("ra_cosdec_uas", "dec_uas", "parallax_uas", "pmra_uas_yr", "pmdec_uas_yr")
ERROR_COLUMNS = {
    "source_id", "ra_deg", "dec_deg", "parallax_mas", "pmra_mas_yr", "pmdec_mas_yr", "n_obs",
    "d_ra_cosdec_uas", "d_dec_uas", "d_parallax_uas", "d_pmra_uas_yr", "d_pmdec_uas_yr",
}


@pytest.fixture
def idle_client(make_client):
    """No worker ever starts: submitted runs stay queued (validation and paging never compute)."""
    return make_client(start_jobs=False, max_sources=100_000)


def test_lifecycle_of_a_small_run(client):
    response = client.post("/api/runs", json=SMALL_RUN)
    assert response.status_code == 202, response.text
    run_id = response.json()["id"]
    assert response.headers["location"] == f"/api/runs/{run_id}"
    assert_problem(client.get(f"/api/runs/{run_id}/stats"), 409)

    seen = []

    def finished():
        state = run_state(client, run_id)
        seen.append(state)
        return state["status"] in FINAL_STATUSES

    wait_for(finished, 600, message="the small run to finish")
    final = seen[-1]
    assert final["status"] == "done", final
    assert final["progress"] == 1.0 and final["error"] is None
    assert final["started_at"] and final["finished_at"] >= final["started_at"] >= final["created_at"]
    progress = [s["progress"] for s in seen if s["status"] == "running"]
    assert progress == sorted(progress), "progress never decreases"
    assert any(0 < p < 1 for p in progress), f"an intermediate progress was reported: {progress}"

    stats = client.get(f"/api/runs/{run_id}/stats").json()
    assert 1800 <= stats["n_sources"] <= 2000  # sources with enough observations to be solved
    assert stats["config"]["catalog"] == "uniform" and stats["config"]["missing"] == ["jupiter"]
    assert len(stats["E_percent"]) == len(stats["kappa"]) == 6
    assert set(MAP_PARAMETERS) <= set(stats["parameters"])

    errors = client.get(f"/api/runs/{run_id}/errors", params={"limit": 100}).json()
    assert errors["count"] == 2000 and set(errors["columns"]) == ERROR_COLUMNS
    assert all(len(column) == 100 for column in errors["columns"].values())
    tail = client.get(f"/api/runs/{run_id}/errors", params={"offset": 1990, "limit": 100}).json()
    assert len(tail["columns"]["source_id"]) == 10
    assert tail["columns"]["source_id"] == list(range(1990, 2000))  # uniform catalogue: ids 0..n-1 in order

    fits_map = client.get(f"/api/runs/{run_id}/maps/parallax_uas", params={"format": "fits"})
    assert fits_map.status_code == 200
    assert fits_map.headers["content-type"] == "application/fits"
    assert fits_map.content.startswith(b"SIMPLE")
    json_map = client.get(f"/api/runs/{run_id}/maps/parallax_uas", params={"format": "json", "nside": 64}).json()
    assert (json_map["nside"], json_map["ordering"]) == (64, "RING")
    assert len(json_map["values"]) == 12 * 64**2
    assert any(v is not None for v in json_map["values"])
    assert all(v is None or isinstance(v, float) for v in json_map["values"])
    assert_problem(client.get(f"/api/runs/{run_id}/maps/magnitude"), 422)

    listed = client.get("/api/runs").json()
    assert listed["count"] == 1 and listed["data"][0]["id"] == run_id

    removed = client.delete(f"/api/runs/{run_id}")
    assert removed.json() == {"id": run_id, "action": "removed"}
    assert_problem(client.get(f"/api/runs/{run_id}"), 404)
    assert not (client.app.state.settings.runs_dir / run_id).exists()


def test_cancel_running_and_queued_runs(make_client):
    client = make_client(max_concurrent_jobs=1)
    running = submit(client, LONG_RUN)
    queued = submit(client, LONG_RUN)
    wait_status(client, running, ("running",), 60)
    assert run_state(client, queued)["status"] == "queued"
    wait_for(worker_processes, 60, message="a worker process")
    assert len(worker_processes()) == 1

    assert client.delete(f"/api/runs/{queued}").json() == {"id": queued, "action": "cancelled"}
    assert client.delete(f"/api/runs/{running}").json() == {"id": running, "action": "cancelled"}
    for run_id in (running, queued):
        state = run_state(client, run_id)
        assert state["status"] == "cancelled" and state["finished_at"]
    wait_for(lambda: not worker_processes(), 30, message="the cancelled worker to exit")
    assert run_state(client, running)["status"] == "cancelled", "a terminated worker cannot overwrite it"

    assert client.delete(f"/api/runs/{running}").json()["action"] == "removed"
    assert_problem(client.get(f"/api/runs/{running}"), 404)


@pytest.mark.parametrize(("body", "field"), [
    ({"sources": -5}, "sources"),
    ({"sources": 0}, "sources"),
    ({"sources": 10**9}, "sources"),  # above MAX_SOURCES
    ({"sources": "many"}, "sources"),
    ({"missing": ["pluto"]}, "missing"),
    ({"missing": ["sun", "sun"]}, "missing"),
    ({"catalog": "/etc/passwd"}, "catalog"),
    ({"start": "yesterday"}, "start"),
    ({"start": "2018-01-01", "end": "2017-01-01"}, "end"),
    ({"end": "2100-01-01"}, "end"),
    ({"mode": "quantum"}, "mode"),
    ({"knot_seconds": -1}, "knot_seconds"),
    ({"extra_deflectors": [{"mass_mjup": -1, "x_au": 0, "y_au": 0, "z_au": 1}]}, "mass_mjup"),
    ({"bodies": [{"name": "rock", "gm_km3_s2": 1.0}]}, "a_au"),
    # a kernel would be a path on the server: over HTTP a user body is given by its elements only
    ({"bodies": [{"name": "vesta", "gm_km3_s2": 17.3, "spk_path": "/tmp/vesta.bsp", "spk_target": 2000004}]},
     "spk_path"),
    ({"colour": "blue"}, "colour"),
])
def test_invalid_runs_are_422_naming_the_field(idle_client, body, field):
    problem = assert_problem(idle_client.post("/api/runs", json=body), 422)
    assert field in error_fields(problem), problem
    assert field in problem["detail"]
    assert idle_client.get("/api/runs").json()["count"] == 0


def test_a_run_may_add_shipped_and_user_bodies(idle_client):
    rock = {"name": "rock", "gm_km3_s2": 6.26e4, "a_au": 5.2}
    response = idle_client.post("/api/runs", json={**SMALL_RUN, "missing": ["ceres", "alpha-cen"], "bodies": [rock]})
    assert response.status_code == 202, response.text
    config = run_state(idle_client, response.json()["id"])["config"]
    assert config["missing"] == ["ceres", "alpha-cen"] and config["bodies"][0]["name"] == "rock"


def test_sources_limit_names_the_maximum(idle_client):
    problem = assert_problem(idle_client.post("/api/runs", json={"sources": 100_001}), 422)
    assert problem["errors"][0]["loc"] == ["body", "sources"] and "100000" in problem["detail"]


def test_malformed_and_oversized_bodies(idle_client):
    json_type = {"content-type": "application/json"}
    assert_problem(idle_client.post("/api/runs", content=b"{not json", headers=json_type), 422)
    big = {"missing": ["jupiter"], "catalog": "x" * 100_000}
    assert_problem(idle_client.post("/api/runs", json=big), 413)

    def chunks():  # no Content-Length: the limit applies to the bytes as they arrive
        yield b'{"catalog": "'
        yield b"y" * 100_000
        yield b'"}'

    assert_problem(idle_client.post("/api/runs", content=chunks(), headers=json_type), 413)
    assert idle_client.get("/api/runs").json()["count"] == 0


def test_unknown_and_malformed_run_ids(idle_client):
    unknown = "0123456789abcdef0123456789abcdef"
    for path in ("", "/stats", "/errors", "/maps/dec_uas"):
        assert_problem(idle_client.get(f"/api/runs/{unknown}{path}"), 404)
    assert_problem(idle_client.delete(f"/api/runs/{unknown}"), 404)
    assert_problem(idle_client.get("/api/runs/Not_A_Valid_Id"), 422)
    assert_problem(idle_client.get("/api/nowhere"), 404)


def test_paging_over_several_runs(idle_client):
    submitted = [submit(idle_client, SMALL_RUN | {"seed": seed}) for seed in range(7)]
    newest_first = submitted[::-1]
    pages = [idle_client.get("/api/runs", params={"offset": offset, "limit": 3}).json() for offset in (0, 3, 6)]
    assert [page["count"] for page in pages] == [7, 7, 7]
    assert [len(page["data"]) for page in pages] == [3, 3, 1]
    assert [run["id"] for page in pages for run in page["data"]] == newest_first
    assert [run["config"]["seed"] for run in pages[0]["data"]] == [6, 5, 4]
    assert idle_client.get("/api/runs", params={"offset": 7, "limit": 3}).json() == {"data": [], "count": 7}
    whole = idle_client.get("/api/runs").json()
    assert [run["id"] for run in whole["data"]] == newest_first and whole["count"] == 7
    assert_problem(idle_client.get("/api/runs", params={"limit": 0}), 422)
    assert_problem(idle_client.get("/api/runs", params={"offset": -1}), 422)


def test_paging_includes_the_precomputed_runs(make_client, pipeline_run):
    """A server holding a precomputed run and three submitted ones: the pages, concatenated, are the whole list,
    newest first by created_at, each run once."""
    client = make_client(start_jobs=False, static_runs_dir=pipeline_run)
    submitted = [submit(client, SMALL_RUN | {"seed": seed}) for seed in range(3)]
    pages = [client.get("/api/runs", params={"offset": offset, "limit": 2}).json() for offset in (0, 2)]
    assert [page["count"] for page in pages] == [4, 4] and [len(page["data"]) for page in pages] == [2, 2]
    runs = [run for page in pages for run in page["data"]]
    assert {run["id"] for run in runs} == set(submitted) | {"small-uniform"}
    created = [run["created_at"] for run in runs]
    assert created == sorted(created, reverse=True)
    assert [run["id"] for run in runs if not run["read_only"]] == submitted[::-1]


def test_the_configured_concurrency_is_filled_and_not_exceeded(make_client):
    """MAX_CONCURRENT_JOBS = 2 and three long runs: two run (two worker processes), the third waits until one
    of them is cancelled, then takes its place (the slow tier drains ten over real HTTP)."""
    client = make_client(max_concurrent_jobs=2)
    first, second, third = (submit(client, LONG_RUN | {"seed": seed}) for seed in range(3))

    def running(expected):
        states = {run_id: run_state(client, run_id)["status"] for run_id in (first, second, third)}
        active = sorted(run_id for run_id, status in states.items() if status == "running")
        assert len(active) <= 2 and len(worker_processes()) <= 2, states
        return active == sorted(expected) and len(worker_processes()) == 2

    wait_for(lambda: running([first, second]), 60, message="the first two runs")
    assert run_state(client, third)["status"] == "queued"
    assert client.delete(f"/api/runs/{first}").json()["action"] == "cancelled"
    wait_for(lambda: running([second, third]), 60, message="the third run to take the free slot")
    for run_id in (second, third):
        assert client.delete(f"/api/runs/{run_id}").json()["action"] == "cancelled"
    wait_for(lambda: not worker_processes(), 30, message="the cancelled workers to exit")
