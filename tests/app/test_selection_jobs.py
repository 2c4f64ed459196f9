"""The deflector selection as a job (POST/GET/DELETE /api/selections) in process: queued, computed by a real
worker process with progress, its document equal to the synchronous route's, token-protected, paged."""

import pytest

from tests.app.conftest import assert_problem, wait_for

BODY = {"accuracy_uas": 1.0, "fraction": 0.01, "candidates": ["jupiter", "saturn"], "sources": 2000,
        "catalog": "uniform"}


def _state(client, selection_id):
    response = client.get(f"/api/selections/{selection_id}")
    assert response.status_code == 200, response.text
    return response.json()


def test_a_selection_job_runs_with_progress_and_serves_the_synchronous_document(client):
    response = client.post("/api/selections", json=BODY)
    assert response.status_code == 202, response.text
    created = response.json()
    assert created["status"] == "queued" and response.headers["location"] == f"/api/selections/{created['id']}"
    seen = []
    final = wait_for(lambda: (s := _state(client, created["id"])) and (seen.append(s["progress"]) or
                                                                      s["status"] in ("done", "failed")) and s,
                     120, interval_s=0.05, message="the selection to finish")
    assert final["status"] == "done", final["error"]
    assert final["progress"] == 1.0 and seen == sorted(seen)
    document = client.get(f"/api/selections/{created['id']}/result").json()
    synchronous = client.post("/api/selection", json=BODY).json()
    assert document["selected"] == synchronous["selected"] == ["jupiter"]
    assert [r["E_percent"] for r in document["ranking"]] == pytest.approx([r["E_percent"] for r in
                                                                           synchronous["ranking"]], rel=1e-12)
    listed = client.get("/api/selections", params={"limit": 1}).json()
    assert listed["count"] == 1 and listed["data"][0]["id"] == created["id"]
    assert created["id"] not in {run["id"] for run in client.get("/api/runs").json()["data"]}
    assert client.delete(f"/api/selections/{created['id']}").json() == {"id": created["id"], "action": "removed"}
    assert_problem(client.get(f"/api/selections/{created['id']}"), 404)


def test_a_queued_selection_has_no_result_yet_and_can_be_cancelled(make_client):
    client = make_client(start_jobs=False)
    selection_id = client.post("/api/selections", json=BODY).json()["id"]
    assert _state(client, selection_id)["status"] == "queued"
    assert_problem(client.get(f"/api/selections/{selection_id}/result"), 409)
    assert client.delete(f"/api/selections/{selection_id}").json()["action"] == "cancelled"
    assert_problem(client.get("/api/selections/nosuch/result"), 404)


def test_selection_jobs_are_token_protected_and_limited(make_client):
    client = make_client(start_jobs=False, api_token="secret", max_sources=5000)
    assert_problem(client.post("/api/selections", json=BODY), 401)
    auth = {"Authorization": "Bearer secret"}
    problem = assert_problem(client.post("/api/selections", json=BODY | {"sources": 6000}, headers=auth), 422)
    assert problem["errors"][0]["loc"] == ["body", "sources"]
    selection_id = client.post("/api/selections", json=BODY, headers=auth).json()["id"]
    assert_problem(client.delete(f"/api/selections/{selection_id}"), 401)
    assert client.get(f"/api/selections/{selection_id}").status_code == 200
