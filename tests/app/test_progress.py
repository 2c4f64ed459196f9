"""Run state in process: progress per stage and per solver iteration, elapsed time and ETA, names, kinds,
whether the solve converged, and analytic runs submitted through POST /api/analytic."""

import time
from datetime import datetime

import pytest

from app.jobs.store import RunRecord, RunStore
from app.services.runs import default_name
from tests.app.conftest import SMALL_RUN, wait_for

FINAL = ("done", "failed", "cancelled")


def _follow(client, run_id, timeout_s=600):
    """Every state of a run seen while polling it until it is final."""
    seen = []

    def final():
        seen.append(client.get(f"/api/runs/{run_id}").json())
        return seen[-1]["status"] in FINAL

    wait_for(final, timeout_s, interval_s=0.02, message=f"run {run_id} to finish")
    return seen


def test_progress_moves_through_the_solve_iterations(client):
    run_id = client.post("/api/runs", json=SMALL_RUN | {"tolerance_uas": 1e-6}).json()["id"]
    seen = _follow(client, run_id)
    final = seen[-1]
    assert final["status"] == "done", final
    running = [s for s in seen if s["status"] == "running"]
    progress = [s["progress"] for s in running]
    assert progress == sorted(progress)
    solving = [s for s in running if s["stage"] == "solve"]
    iterations = [s["iteration"] for s in solving]
    # The store is written at most every PROGRESS_INTERVAL_S, so a fast solve may show one state only; the
    # counting itself is checked call by call in test_the_reporter_counts_each_solver_iteration.
    assert solving and iterations == sorted(iterations) and iterations[0] >= 1, iterations
    assert all(s["iteration"] is None for s in running if s["stage"] != "solve")
    within = [s["stage_progress"] for s in solving]
    assert within == sorted(within) and 0 < within[-1] <= 1
    stats = client.get(f"/api/runs/{run_id}/stats").json()
    assert max(iterations) <= stats["iterations"]
    assert final["converged"] is stats["converged"] is True and final["iteration"] is None
    elapsed = [s["elapsed_s"] for s in running]
    assert elapsed == sorted(elapsed) and elapsed[-1] > 0
    span = datetime.fromisoformat(final["finished_at"]) - datetime.fromisoformat(final["started_at"])
    assert final["elapsed_s"] == pytest.approx(span.total_seconds(), abs=1e-3)
    assert any(s["eta_s"] is not None and s["eta_s"] >= 0 for s in running)
    assert final["eta_s"] is None and final["kind"] == "run"
    assert final["name"] == "no jupiter, 2e3 src"


def test_the_reporter_counts_each_solver_iteration(monkeypatch):
    from app.jobs import workers

    class Recording:
        def __init__(self):
            self.calls = []

        def report_progress(self, run_id, lease, stage, overall, stage_fraction, iteration):
            self.calls.append((stage, stage_fraction, iteration))

    monkeypatch.setattr(workers, "PROGRESS_INTERVAL_S", 0.0)
    store = Recording()
    report = workers._ProgressReporter(store, "run", "lease")
    report("synthesis", 0.5)
    for fraction in (0.1, 0.4, 0.7, 1.0):
        report("solve", fraction)
    report("secondaries", 0.2)
    assert store.calls == [("synthesis", 0.5, None), ("solve", 0.1, 1), ("solve", 0.4, 2), ("solve", 0.7, 3),
                           ("solve", 1.0, 4), ("secondaries", 0.2, None)]
    analytic = Recording()
    workers._ProgressReporter(analytic, "run", "lease", count_iterations=False)("solve", 0.5)
    assert analytic.calls == [("solve", 0.5, None)]


def test_a_named_run_keeps_its_name(client):
    run_id = client.post("/api/runs", json=SMALL_RUN | {"name": "Jupiter off, small"}).json()["id"]
    assert client.get(f"/api/runs/{run_id}").json()["name"] == "Jupiter off, small"
    listed = {run["id"]: run for run in client.get("/api/runs").json()["data"]}
    assert listed[run_id]["name"] == "Jupiter off, small" and listed[run_id]["converged"] is None
    assert client.delete(f"/api/runs/{run_id}").status_code == 200


def test_an_analytic_run_is_queued_listed_and_served_like_a_run(client):
    body = {"sources": 2000, "catalog": "uniform", "missing": ["jupiter"], "start": "2014-01-01T00:00",
            "end": "2014-07-01T00:00"}
    response = client.post("/api/analytic", json=body)
    assert response.status_code == 202, response.text
    run_id = response.json()["id"]
    assert response.headers["location"] == f"/api/runs/{run_id}"
    final = _follow(client, run_id)[-1]
    assert final["status"] == "done", final
    assert final["kind"] == "analytic" and final["name"] == "analytic jupiter, 2e3 src" and final["converged"]
    assert final["config"]["model"] == "analytic"
    assert run_id in [run["id"] for run in client.get("/api/runs").json()["data"]]
    stats = client.get(f"/api/runs/{run_id}/stats").json()
    assert stats["config"] == final["config"] and 0 < stats["n_sources"] <= 2000
    assert client.get(f"/api/runs/{run_id}/errors", params={"limit": 5}).json()["count"] == 2000
    assert client.get(f"/api/runs/{run_id}/maps/parallax_uas").status_code == 200


def test_an_analytic_run_is_held_to_the_cost_limits(client):
    response = client.post("/api/analytic", json={"sources": 10_000_000, "catalog": "uniform"})
    assert response.status_code == 422
    assert ["body", "sources"] in [error["loc"] for error in response.json()["errors"]]
    response = client.post("/api/analytic", json={"missing": ["jupiter", "saturn"]})
    assert response.status_code == 422
    kernel_body = {"name": "vesta", "gm_km3_s2": 17.3, "spk_path": "/tmp/vesta.bsp", "spk_target": 2000004}
    response = client.post("/api/analytic", json={"missing": [], "bodies": [kernel_body]})
    assert response.status_code == 422 and "spk_path" in response.text


def test_an_analytic_run_of_a_star_lens_sums_its_components(client):
    body = {"sources": 500, "catalog": "uniform", "missing": ["alpha-cen"], "end": "2014-07-01T00:00"}
    response = client.post("/api/analytic", json=body)
    assert response.status_code == 202, response.text
    run_id = response.json()["id"]
    final = _follow(client, run_id)[-1]
    assert final["status"] == "done" and final["name"] == "analytic alpha-cen, 5e2 src", final
    stats = client.get(f"/api/runs/{run_id}/stats").json()
    assert stats["deflector"]["name"] == "alpha-cen"
    assert stats["deflector"]["gm_km3_s2"] == pytest.approx(1.9880 * 1.32712440041e11, rel=1e-3)  # A + B


def test_elapsed_time_grows_while_running(client):
    run_id = client.post("/api/runs", json=SMALL_RUN).json()["id"]
    first = wait_for(lambda: (s := client.get(f"/api/runs/{run_id}").json())["status"] == "running" and s, 120)
    time.sleep(0.3)
    later = client.get(f"/api/runs/{run_id}").json()
    assert later["elapsed_s"] > first["elapsed_s"]
    client.delete(f"/api/runs/{run_id}")


def test_stage_progress_never_decreases_within_a_stage_and_restarts_with_the_next(tmp_path):
    store = RunStore(tmp_path / "jobs.sqlite3")
    store.initialize()
    store.add("r", {"sources": 10})
    lease = store.claim_next(1).lease
    reports = [("solve", 0.50, 0.4, 3), ("solve", 0.49, 0.2, 4), ("secondaries", 0.6, 0.1, None)]
    for stage, overall, within, iteration in reports:
        store.report_progress("r", lease, stage, overall, within, iteration)
    record = store.get("r")
    assert (record.stage, record.progress, record.stage_progress, record.iteration) == ("secondaries", 0.6, 0.1, None)
    store.report_progress("r", lease, "secondaries", 0.61, 0.05)
    assert store.get("r").stage_progress == 0.1
    assert store.finish("r", lease, "done", converged=False)
    done = store.get("r")
    assert (done.stage_progress, done.iteration, done.converged) == (1.0, None, False)


@pytest.mark.parametrize("config, kind, name", [
    ({"missing": ["jupiter"], "sources": 100_000}, "run", "no jupiter, 1e5 src"),
    ({"missing": ["jupiter", "saturn"], "sources": 20_000}, "run", "no jupiter+saturn, 2e4 src"),
    ({"missing": [], "sources": 15_000}, "run", "full model, 1.5e4 src"),
    ({"missing": [], "sources": 1000, "extra_deflectors": [{"mass_mjup": 1000.0, "x_au": 0.0, "y_au": 0.0,
                                                            "z_au": 100.0}]}, "run", "+1000 MJup at 100 au, 1e3 src"),
    ({"missing": ["ceres"], "sources": 1000, "bodies": [{"name": "rock", "gm_km3_s2": 1.0, "a_au": 2.5}]}, "run",
     "no ceres, +rock, 1e3 src"),
    ({"model": "analytic", "missing": ["saturn"], "sources": 1_000_000}, "run", "analytic saturn, 1e6 src"),
    ({"only": ["sun", "moon"], "combinations": [["sun", "moon"]], "sources": 2000}, "study",
     "study of 3 truncations, 2e3 src"),
])
def test_default_names_say_what_the_model_lacks_and_how_many_sources(config, kind, name):
    record = RunRecord("x", config, "queued", None, 0.0, "2026-01-01T00:00:00+00:00", None, None, None, False, kind)
    assert default_name(record) == name
