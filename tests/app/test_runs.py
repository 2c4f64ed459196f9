"""Runs over a live server: lifecycle with the real pipeline, cancellation, validation, problem details."""

import pytest

from tests.app.conftest import (
    FINAL_STATUSES, LONG_RUN, SMALL_RUN, assert_problem, error_fields, run_state, submit, wait_for, wait_status,
)

MAP_PARAMETERS = ("ra_cosdec_uas", "dec_uas", "parallax_uas", "pmra_uas_yr", "pmdec_uas_yr")
ERROR_COLUMNS = {
    "source_id", "ra_deg", "dec_deg", "parallax_mas", "n_obs",
    "d_ra_cosdec_uas", "d_dec_uas", "d_parallax_uas", "d_pmra_uas_yr", "d_pmdec_uas_yr",
}


def test_lifecycle_of_a_small_run(start_server):
    server = start_server()
    with server.client() as client:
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

        fits_map = client.get(f"/api/runs/{run_id}/maps/parallax_uas", params={"format": "fits"})
        assert fits_map.status_code == 200
        assert fits_map.headers["content-type"] == "application/fits"
        assert fits_map.content.startswith(b"SIMPLE")
        json_map = client.get(f"/api/runs/{run_id}/maps/parallax_uas", params={"format": "json"}).json()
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
        assert not (server.data_dir / "runs" / run_id).exists()


def test_cancel_running_and_queued_runs(start_server):
    server = start_server(max_concurrent_jobs=1)
    with server.client() as client:
        running = submit(client, LONG_RUN)
        queued = submit(client, LONG_RUN)
        wait_status(client, running, ("running",), 60)
        assert run_state(client, queued)["status"] == "queued"
        wait_for(server.worker_pids, 60, message="a worker process")

        assert client.delete(f"/api/runs/{queued}").json() == {"id": queued, "action": "cancelled"}
        assert client.delete(f"/api/runs/{running}").json() == {"id": running, "action": "cancelled"}
        for run_id in (running, queued):
            state = run_state(client, run_id)
            assert state["status"] == "cancelled" and state["finished_at"]
        wait_for(lambda: not server.worker_pids(), 30, message="the cancelled worker to exit")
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
    ({"colour": "blue"}, "colour"),
])
def test_invalid_runs_are_422_naming_the_field(module_server, body, field):
    with module_server.client() as client:
        problem = assert_problem(client.post("/api/runs", json=body), 422)
    assert field in error_fields(problem), problem
    assert field in problem["detail"]


def test_sources_limit_names_the_maximum(module_server):
    with module_server.client() as client:
        problem = assert_problem(client.post("/api/runs", json={"sources": 100_001}), 422)
    assert problem["errors"][0]["loc"] == ["body", "sources"] and "100000" in problem["detail"]


def test_malformed_and_oversized_bodies(module_server):
    with module_server.client() as client:
        json_type = {"content-type": "application/json"}
        assert_problem(client.post("/api/runs", content=b"{not json", headers=json_type), 422)
        big = {"missing": ["jupiter"], "catalog": "x" * 100_000}
        assert_problem(client.post("/api/runs", json=big), 413)

        def chunks():
            yield b'{"catalog": "'
            yield b"y" * 100_000
            yield b'"}'

        response = client.post("/api/runs", content=chunks(), headers=json_type)
        assert_problem(response, 413)


def test_unknown_and_malformed_run_ids(module_server):
    unknown = "0123456789abcdef0123456789abcdef"
    with module_server.client() as client:
        for path in ("", "/stats", "/errors", "/maps/dec_uas"):
            assert_problem(client.get(f"/api/runs/{unknown}{path}"), 404)
        assert_problem(client.delete(f"/api/runs/{unknown}"), 404)
        assert_problem(client.get("/api/runs/Not_A_Valid_Id"), 422)
        assert_problem(client.get("/api/nowhere"), 404)


def test_paging(module_server):
    with module_server.client() as client:
        page = client.get("/api/runs", params={"offset": 0, "limit": 5}).json()
        assert set(page) == {"data", "count"} and len(page["data"]) <= 5
        assert_problem(client.get("/api/runs", params={"limit": 0}), 422)
        assert_problem(client.get("/api/runs", params={"offset": -1}), 422)
