"""The experiment on a Dask LocalCluster of worker processes: the same numbers as in process, a killed worker
never gives a wrong result, and what reaches the client is attitude-size reductions plus the catalogue."""

import os
import signal
from dataclasses import replace

import dask
import numpy as np
import pytest

from core.errors import FieldError
from core.experiment.cluster import ClusterRunError, DaskCluster, _sum_results, as_cluster, cluster_client
from core.experiment.config import RunConfig, StudyConfig
from core.experiment.pipeline import prepare, refit_linear, run_pipeline
from core.experiment.study import study_models
from core.physics.ephemeris import default_ephemeris
from core.survey.synthesis import ModelSet

# 1500 sources, 1000 of them primaries (the rest solved as secondaries), one year, Jupiter missing.
# a Dask cluster fits no global parameters (stats.json says so): compared with an in-process run without them
SMALL = dict(sources=1500, primary_sources=1000, missing=["jupiter"], catalog="uniform", end="2015-01-01T00:00",
             seed=5, global_parameters=[])
TOLERANCE_UAS = 1e-6
LOG_ENTRIES = 100_000  # the workers' transfer logs keep every transfer of these runs


@pytest.fixture(scope="module")
def client():
    with dask.config.set({"distributed.admin.low-level-log-length": LOG_ENTRIES}):
        with cluster_client(workers=2) as cluster:
            yield cluster.client


@pytest.fixture(scope="module")
def small():
    """The setup of SMALL and its in-process refit."""
    setup = prepare(RunConfig(**SMALL))
    return setup, refit_linear(setup, [1.0])


def _assert_same(got, expected):
    assert np.abs(got.errors_uas - expected.errors_uas).max() < TOLERANCE_UAS
    assert (got.solvable == expected.solvable).all() and (got.n_obs == expected.n_obs).all()
    assert (got.n_observations, got.n_occulted, got.knot_seconds) == (expected.n_observations,
                                                                      expected.n_occulted, expected.knot_seconds)
    for a, b in zip(got.solutions, expected.solutions, strict=True):
        assert a.iterations == b.iterations and a.converged == b.converged
        assert np.abs(a.attitude_uas - b.attitude_uas).max() < TOLERANCE_UAS


@pytest.mark.slow  # starts worker processes (~10 s)
@pytest.mark.parametrize("chunks_per_worker", [1, 2, 3])
def test_errors_equal_the_in_process_run(client, small, chunks_per_worker):
    setup, expected = small
    got = refit_linear(setup, [1.0], cluster=DaskCluster(client, chunks_per_worker))
    assert len(got.solutions) == 1 and got.solutions[0].iterations > 5  # a real solve, not a trivial one
    _assert_same(got, expected)


@pytest.mark.slow  # starts worker processes (~10 s)
def test_study_truncations_equal_the_in_process_refit(client):
    config = StudyConfig(only=["jupiter", "sun"], extra_deflectors=[{"mass_mjup": 1000.0, "x_au": 0.0,
                                                                     "y_au": 0.0, "z_au": 100.0}],
                         **{**SMALL, "missing": []})
    eph = default_ephemeris()
    setup = prepare(config.run_config())
    models, signs = study_models(config, eph)
    setup = replace(setup, models=ModelSet.of(models, setup.start_jd, setup.end_jd, eph))
    assert signs == [1.0, 1.0, -1.0]
    _assert_same(refit_linear(setup, signs, cluster=client), refit_linear(setup, signs))


@pytest.mark.slow  # starts worker processes (~10 s)
def test_run_folder_equals_the_in_process_one(client, tmp_path):
    config = RunConfig(**SMALL)
    stages = []
    on_cluster = run_pipeline(config, tmp_path / "cluster", lambda stage, f: stages.append(stage), cluster=client)
    in_process = run_pipeline(config, tmp_path / "local")
    for key in ("E_percent", "max_abs_error", "parallax_zero_point_uas"):
        assert np.abs(np.subtract(on_cluster[key], in_process[key])).max() < TOLERANCE_UAS
    assert on_cluster["iterations"] == in_process["iterations"]
    assert set(stages) >= {"transits", "solve", "secondaries", "done"}  # progress reaches the caller


def test_unsupported_options_are_refused_before_running(tmp_path):
    unconnected = DaskCluster(client=None)  # refused before the cluster is used at all
    for options, field in (({"mode": "iterative"}, "mode"), ({"solver": "si"}, "solver")):
        with pytest.raises(FieldError) as caught:
            run_pipeline(RunConfig(**{**SMALL, **options}), tmp_path / field, cluster=unconnected)
        assert caught.value.field == field
    assert not (tmp_path / "mode").exists()


def _bytes_to_client(client):
    """Bytes the workers sent to anyone but another worker (the client, or the scheduler gathering for it), from
    the workers' own transfer logs; and the number of log entries."""
    logs = client.run(lambda dask_worker: list(dask_worker.transfer_outgoing_log))
    workers = set(logs)
    entries = [entry for log in logs.values() for entry in log if entry["who"] not in workers]
    return sum(entry["total"] for entry in entries), sum(len(log) for log in logs.values())


@pytest.mark.slow  # starts worker processes (~10 s)
def test_client_receives_attitude_size_reductions_and_the_catalogue(client, small):
    setup, expected = small
    before, _ = _bytes_to_client(client)
    got = refit_linear(setup, [1.0], cluster=client)
    received, entries = _bytes_to_client(client)
    received -= before
    assert entries < LOG_ENTRIES
    n_workers, n_sources = len(client.scheduler_info()["workers"]), len(setup.catalog)
    attitude_bytes = 3 * 8 * got.solutions[0].attitude_uas.shape[0]
    iterations = got.solutions[0].iterations
    # One result per reduction whatever the number of workers (a tree on the workers), with attitude-size
    # vectors: the band (12), the deflation (6 + 6), b (1) and q (1 per iteration); the reductions (build,
    # deflation 2, start, prime, 2 per iteration) carry a few scalars each.
    vectors, reductions = 25 + iterations, 5 + 2 * iterations
    catalogue = n_sources * (5 * 8 + 8 + 1)  # the errors, observation counts and solvable flags, once
    bound = vectors * attitude_bytes + reductions * 1024 + catalogue + 64 * 1024
    assert n_workers == 2 and 0.5 * vectors * attitude_bytes < received < bound


@pytest.mark.slow  # starts worker processes (~10 s)
def test_cluster_client_starts_and_closes_a_local_cluster():
    with cluster_client(workers=1) as cluster:
        assert isinstance(cluster, DaskCluster)
        assert len(cluster.client.scheduler_info()["workers"]) == 1
        address = cluster.client.scheduler.address
    assert cluster.client.status == "closed" and address
    with cluster_client() as none:
        assert none is None
    with pytest.raises(FieldError):
        with cluster_client(workers=0):
            pass


@pytest.mark.slow  # starts worker processes (~10 s)
def test_a_killed_worker_gives_the_same_numbers_or_a_clear_error(small):
    setup, expected = small
    with cluster_client(workers=2) as cluster:
        pids = cluster.client.run(os.getpid)
        killed = []

        def kill_one_worker_mid_solve(stage, fraction):
            if stage == "solve" and fraction > 0.05 and not killed:  # a few iterations in
                killed.append(max(pids.values()))
                os.kill(killed[0], signal.SIGKILL)

        try:
            got = refit_linear(setup, [1.0], kill_one_worker_mid_solve, cluster=cluster)
        except ClusterRunError as error:
            assert "the Dask cluster failed a step" in str(error)
        else:
            _assert_same(got, expected)
        assert killed


def test_results_are_added_in_order_with_maxima_and_flags():
    parts = [{"v": np.array([1.0, 2.0]), "max_change": 3.0, "any_p": False, "n": 1},
             {"v": np.array([10.0, 20.0]), "max_change": 1.0, "any_p": True, "n": 2}]
    total = _sum_results(parts)
    assert np.array_equal(total["v"], [11.0, 22.0]) and total["n"] == 3
    assert total["max_change"] == 3.0 and total["any_p"] is True
    assert np.array_equal(parts[0]["v"], [1.0, 2.0])  # the parts are not changed


def test_a_scheduler_address_needs_cluster_client():
    with pytest.raises(TypeError, match="cluster_client"):
        as_cluster("tcp://127.0.0.1:8786")
