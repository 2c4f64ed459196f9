"""Two servers on one data folder, or on two data folders and one job database (real uvicorn): the second exits at
once, naming the folder or the database and the holder, and touches nothing; the first server's running run
finishes done and stays its own."""

import subprocess
import sys

import pytest

from tests.app.conftest import REPO, SERVE, free_port, run_state, submit, wait_status

pytestmark = pytest.mark.slow

# Long enough to be still running while the second server starts, short enough to finish in seconds.
MEDIUM_RUN = {"sources": 20_000, "catalog": "uniform", "missing": ["jupiter"],
              "start": "2014-01-01T00:00", "end": "2015-01-01T00:00"}


def test_a_second_server_on_the_same_folder_exits_and_the_first_run_finishes(start_server):
    first = start_server(max_concurrent_jobs=1)
    with first.client() as client:
        run_id = submit(client, MEDIUM_RUN)
        wait_status(client, run_id, ("running",), 60)
        second = subprocess.run([sys.executable, "-c", SERVE, str(free_port())], env=first.env, cwd=REPO,
                                capture_output=True, text=True, timeout=120)
        assert second.returncode == 1, second.stderr
        lines = second.stderr.strip().splitlines()
        assert len(lines) == 1 and "Traceback" not in second.stderr, second.stderr
        assert lines[0] == (f"gaiarel serve: the data folder {first.data_dir} is in use by another gaiarel server "
                            f"(process {first.process.pid}); stop it or set GAIAREL_DATA_DIR to another folder")
        state = run_state(client, run_id)
        assert state["status"] in ("running", "done") and state["error"] is None, state  # not "interrupted"
        final = wait_status(client, run_id, ("done", "failed", "cancelled"), 600)
        assert final["status"] == "done" and final["error"] is None, final


def test_a_second_server_on_the_same_database_exits_and_the_first_run_finishes(start_server, tmp_path):
    database = tmp_path / "shared" / "jobs.sqlite3"
    first = start_server(tmp_path / "data-a", max_concurrent_jobs=1, database_path=database)
    with first.client() as client:
        run_id = submit(client, MEDIUM_RUN)
        wait_status(client, run_id, ("running",), 60)
        env = first.env | {"GAIAREL_DATA_DIR": str(tmp_path / "data-b")}  # another folder, the same database
        second = subprocess.run([sys.executable, "-c", SERVE, str(free_port())], env=env, cwd=REPO,
                                capture_output=True, text=True, timeout=120)
        assert second.returncode == 1, second.stderr
        lines = second.stderr.strip().splitlines()
        assert len(lines) == 1 and "Traceback" not in second.stderr, second.stderr
        assert lines[0] == (f"gaiarel serve: the job database {database} is in use by another gaiarel server "
                            f"(process {first.process.pid}); stop it or set GAIAREL_DATABASE_PATH to another file")
        assert not (tmp_path / "data-b" / "runs").exists()  # it touched nothing of its own either
        state = run_state(client, run_id)
        assert state["status"] in ("running", "done") and state["error"] is None, state  # not "interrupted"
        final = wait_status(client, run_id, ("done", "failed", "cancelled"), 600)
        assert final["status"] == "done" and final["error"] is None, final
        assert client.get(f"/api/runs/{run_id}/stats").status_code == 200
