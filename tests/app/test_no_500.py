"""No 500 from input or from damaged data, in process: integer overflow is a 422, colliding study labels are a 422
at submission naming the field, a damaged run folder answers a problem naming the file (and the run is listed
as damaged; no damaged file is served with 200), unknown dashboard paths are 404 and a 405 lists every method."""

import shutil

import pytest

from tests.app.conftest import assert_problem

PARAMETER = "parallax_uas"


@pytest.fixture
def damaged_static(tmp_path, pipeline_run):
    """A copy of the pipeline run's static folder, to be damaged by a test."""
    static = tmp_path / "static-copy"
    shutil.copytree(pipeline_run, static)
    return static


@pytest.mark.parametrize("path", ["/api/runs", "/api/studies", "/api/analytic"])
def test_a_huge_integer_is_a_422_at_its_field(make_client, path):
    client = make_client(start_jobs=False)
    body = {"sources": 10**400} if path != "/api/analytic" else {"sources": 10**400, "missing": ["jupiter"]}
    problem = assert_problem(client.post(path, json=body), 422)
    assert ["body", "sources"] in [error["loc"] for error in problem["errors"]]


@pytest.mark.parametrize("path", ["/api/selection", "/api/selections"])
def test_a_huge_boolean_decimal_or_text_source_count_of_a_selection_is_a_422(make_client, path):
    client = make_client(start_jobs=False)
    for sources in ("1" + "0" * 400, "true", "1e309", "2000.0", '"2000"'):
        body = '{"accuracy_uas": 1.0, "fraction": 0.01, "sources": ' + sources + "}"
        problem = assert_problem(client.post(path, content=body, headers={"Content-Type": "application/json"}), 422)
        assert problem["errors"][0]["loc"][:2] == ["body", "sources"], problem


@pytest.mark.parametrize("body, field", [
    ({"only": [], "combinations": [["sun", "jupiter"], ["sun", "jupiter"]]}, ["body", "combinations", 1]),
    ({"only": ["sun"], "combinations": [["sun", "jupiter"]],
      "bodies": [{"name": "sun-jupiter", "gm_km3_s2": 1.0, "a_au": 3.0}]}, ["body", "bodies", 0, "name"]),
    ({"only": ["jupiter"], "bodies": [{"name": "jupiter", "gm_km3_s2": 1.0, "a_au": 3.0}]},
     ["body", "bodies", 0, "name"]),
])
def test_colliding_study_labels_are_refused_at_submission(make_client, body, field):
    client = make_client(start_jobs=False)
    problem = assert_problem(client.post("/api/studies", json={"sources": 2000, **body}), 422)
    assert problem["errors"][0]["loc"] == field
    assert client.get("/api/studies").json()["count"] == 0  # nothing queued


@pytest.mark.parametrize("file, damage", [
    ("stats.json", b'{"config": '),  # truncated JSON
    ("stats.json", b"[1, 2]"),  # not an object
    ("errors.fits", b"SIMPLE  =   garbage"),
    (f"maps/{PARAMETER}.fits", b"\0" * 2880),
])
def test_a_damaged_file_is_named_and_never_served(make_client, damaged_static, file, damage):
    (damaged_static / "small-uniform" / file).write_bytes(damage)
    client = make_client(start_jobs=False, static_runs_dir=damaged_static)
    routes = ["/api/runs/small-uniform/stats", f"/api/runs/small-uniform/maps/{PARAMETER}",
              f"/api/runs/small-uniform/maps/{PARAMETER}?format=fits", "/api/runs/small-uniform/errors",
              "/api/runs/small-uniform/errors?format=csv"]
    statuses = {}
    for route in routes:
        response = client.get(route)
        assert response.status_code < 500, (route, response.text)
        statuses[route] = response.status_code
        if response.status_code != 200:
            assert file in assert_problem(response, 409)["detail"]
    reads_it = {"stats.json": routes[:1] + routes[1:2], "errors.fits": routes[1:2] + routes[3:],
                f"maps/{PARAMETER}.fits": routes[1:3]}[file]
    assert all(statuses[route] == 409 for route in reads_it), statuses
    listed = {run["id"]: run for run in client.get("/api/runs").json()["data"]}
    assert file in listed["small-uniform"]["damaged"]


def test_an_intact_run_is_not_marked_damaged(make_client, pipeline_run):
    client = make_client(start_jobs=False, static_runs_dir=pipeline_run)
    for route in ("stats", f"maps/{PARAMETER}", f"maps/{PARAMETER}?format=fits", "errors?format=csv"):
        assert client.get(f"/api/runs/small-uniform/{route}").status_code == 200
    assert client.get("/api/runs/small-uniform").json()["damaged"] is None


def test_unknown_dashboard_paths_are_404_and_405_lists_every_method(make_client):
    client = make_client(start_jobs=False)
    assert_problem(client.get("/components/x/y/z/w"), 404)
    for method, path, allowed in [("PUT", "/api/runs", "GET, POST"), ("PATCH", "/api/runs/abc", "GET, DELETE"),
                                  ("PUT", "/api/selections", "GET, POST"), ("POST", "/api/health", "GET")]:
        response = client.request(method, path)
        assert_problem(response, 405)
        assert response.headers["allow"] == allowed
