"""The job service hands runs and studies to the Dask cluster named by GAIAREL_DASK_SCHEDULER: they finish, the
cluster did the work, and the errors equal a run computed in process (< 1e-6 uas)."""

import numpy as np
import pytest
from astropy.table import Table

from tests.app.conftest import wait_for

RUN = {"sources": 600, "catalog": "uniform", "missing": ["jupiter"], "start": "2014-01-01T00:00",
       "end": "2015-01-01T00:00", "seed": 4, "global_parameters": []}  # a Dask cluster fits none (docs/cluster.md)
COLUMNS = ("d_ra_cosdec_uas", "d_dec_uas", "d_parallax_uas", "d_pmra_uas_yr", "d_pmdec_uas_yr")


@pytest.fixture(scope="module")
def scheduler():
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as cluster:
        yield cluster


def _finished(client, run_id):
    state = client.get(f"/api/runs/{run_id}").json()
    return state if state["status"] in ("done", "failed", "cancelled") else None


def _errors(client, run_id, tmp_path, name):
    path = tmp_path / f"{name}.fits"
    path.write_bytes(client.get(f"/api/runs/{run_id}/errors", params={"format": "fits"}).content)
    table = Table.read(path)
    table.sort("source_id")
    return table


@pytest.mark.slow
def test_a_run_on_the_configured_cluster_equals_the_in_process_run(make_client, scheduler, tmp_path):
    from distributed import Client

    on_cluster = make_client(dask_scheduler=scheduler.scheduler_address)
    here = make_client()
    ids = [c.post("/api/runs", json=RUN).json()["id"] for c in (on_cluster, here)]
    for c, run_id in zip((on_cluster, here), ids, strict=True):
        state = wait_for(lambda c=c, run_id=run_id: _finished(c, run_id), timeout_s=600, message=f"run {run_id}")
        assert state["status"] == "done", state["error"]
    with Client(scheduler.scheduler_address) as client:
        assert client.run_on_scheduler(lambda dask_scheduler: len(dask_scheduler.task_prefixes)) > 0
    a, b = _errors(on_cluster, ids[0], tmp_path, "cluster"), _errors(here, ids[1], tmp_path, "here")
    np.testing.assert_array_equal(a["source_id"], b["source_id"])
    for name in COLUMNS:
        assert np.nanmax(np.abs(np.asarray(a[name]) - np.asarray(b[name]))) < 1e-6


@pytest.mark.slow
def test_a_study_on_the_configured_cluster_finishes_with_its_rows(make_client, scheduler):
    client = make_client(dask_scheduler=scheduler.scheduler_address)
    study = {key: value for key, value in RUN.items() if key != "missing"} | {"only": ["jupiter", "saturn"]}
    study_id = client.post("/api/studies", json=study).json()["id"]
    state = wait_for(lambda: (s := client.get(f"/api/studies/{study_id}").json())["status"] in ("done", "failed")
                     and s, timeout_s=600, message=f"study {study_id}")
    assert state["status"] == "done", state["error"]
    assert [row["label"] for row in state["table"]["rows"]] == ["jupiter", "saturn"]
    assert all(run["status"] == "done" for run in state["runs"])
