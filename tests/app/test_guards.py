"""In process (TestClient over a real SQLite store): trusted hosts, the websocket's Origin, the start-up
warning of an open exposure, the data-folder lock, and how a worker reports core's errors; the warning in a
real server's log (slow)."""

import json
import subprocess
import sys

import numpy as np
import pytest
from fastapi.testclient import TestClient
from starlette.applications import Starlette
from starlette.routing import WebSocketRoute
from starlette.websockets import WebSocketDisconnect

from app.api.middleware import HostAndOriginCheck, host_name
from app.cli_serve import exposure_warnings
from app.jobs.lock import DataDirLock, DataDirLocked
from app.jobs.store import RunStore
from app.jobs.workers import failure_message, run_job
from app.main import create_app
from app.settings import Settings
from tests.app.conftest import REPO


@pytest.fixture
def settings(tmp_path):
    (tmp_path / "static").mkdir()
    return lambda **fields: Settings(data_dir=tmp_path / "data", static_runs_dir=tmp_path / "static", **fields)


# --- trusted hosts (DNS rebinding) ------------------------------------------------------------------------

@pytest.mark.parametrize("host", ["127.0.0.1:8000", "localhost", "LOCALHOST:1", "[::1]:8000"])
def test_loopback_hosts_are_served(client, host):
    assert client.get("/api/health", headers={"host": host}).status_code == 200


@pytest.mark.parametrize("host", ["evil.example", "evil.example:8000", "127.0.0.1.evil.example", ""])
def test_other_hosts_get_a_400_problem(client, host):
    response = client.get("/api/runs", headers={"host": host})
    assert response.status_code == 400 and response.headers["content-type"] == "application/problem+json"
    assert "GAIAREL_TRUSTED_HOSTS" in response.json()["detail"]


def test_configured_hosts(settings):
    app = create_app(settings(trusted_hosts="gaiarel.example.org,*.lab.example"))
    with TestClient(app, base_url="http://gaiarel.example.org") as client:
        assert client.get("/api/health").status_code == 200
        assert client.get("/api/health", headers={"host": "node1.lab.example"}).status_code == 200
        assert client.get("/api/health", headers={"host": "127.0.0.1"}).status_code == 400


def test_host_names():
    assert [host_name(h) for h in ("a.b:80", "[::1]:8000", "[::1]", "::1", "Example.ORG")] == [
        "a.b", "[::1]", "[::1]", "::1", "example.org"]


# --- the websocket's Origin --------------------------------------------------------------------------------

SOCKET_HOST = {"host": "127.0.0.1:8000"}  # TestClient's websockets send 'testserver' otherwise


def test_the_dashboard_socket_refuses_a_foreign_origin(client):
    with pytest.raises(WebSocketDisconnect) as info:
        with client.websocket_connect("/ws", headers=SOCKET_HOST | {"origin": "https://evil.example"}):
            pass
    assert info.value.code == 1008


def _echo_app(**check):
    async def echo(websocket):
        await websocket.accept()
        await websocket.send_text("hello")
        await websocket.close()

    return HostAndOriginCheck(Starlette(routes=[WebSocketRoute("/ws", echo)]), **check)


@pytest.mark.parametrize(("origin", "accepted"), [
    (None, True),  # not a browser
    ("http://127.0.0.1:8000", True),  # the page's own origin
    ("https://allowed.example", True),  # a CORS origin
    ("http://127.0.0.1:9999", False),  # another port is another origin
    ("https://evil.example", False),
])
def test_socket_origin_rule(origin, accepted):
    app = _echo_app(trusted_hosts=["127.0.0.1"], allowed_origins=["https://allowed.example"])
    client = TestClient(app, base_url="http://127.0.0.1:8000")
    headers = SOCKET_HOST | ({"origin": origin} if origin else {})
    if accepted:
        with client.websocket_connect("/ws", headers=headers) as ws:
            assert ws.receive_text() == "hello"
    else:
        with pytest.raises(WebSocketDisconnect) as info:
            with client.websocket_connect("/ws", headers=headers):
                pass
        assert info.value.code == 1008


def test_socket_from_an_untrusted_host_is_closed():
    client = TestClient(_echo_app(trusted_hosts=["127.0.0.1"]))
    with pytest.raises(WebSocketDisconnect) as info:
        with client.websocket_connect("/ws", headers={"host": "evil.example", "origin": "http://evil.example"}):
            pass
    assert info.value.code == 1008


# --- start-up warning --------------------------------------------------------------------------------------

def test_a_public_bind_without_a_token_is_warned_about(settings):
    open_settings = settings()
    assert exposure_warnings("127.0.0.1", open_settings) == exposure_warnings("localhost", open_settings) == []
    token, hosts = exposure_warnings("0.0.0.0", open_settings)
    assert "without GAIAREL_API_TOKEN" in token and "reads stay open" in token
    assert "only loopback names" in hosts and "add the names clients use" in hosts
    assert exposure_warnings("0.0.0.0", settings(api_token="t", trusted_hosts="gaiarel.example.org")) == []
    assert "DNS rebinding" in exposure_warnings("0.0.0.0", settings(api_token="t", trusted_hosts="*"))[0]


# --- the data-folder lock ----------------------------------------------------------------------------------

HOLD = ("import sys; from app.jobs.lock import DataDirLock; DataDirLock(sys.argv[1]).acquire(); "
        "print('held', flush=True); sys.stdin.read()")
TRY = "import sys; from app.jobs.lock import DataDirLock; DataDirLock(sys.argv[1]).acquire()"


def test_a_second_process_cannot_take_the_folder(tmp_path):
    holder = subprocess.Popen([sys.executable, "-c", HOLD, str(tmp_path)], cwd=REPO, stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(DataDirLocked) as info:
            DataDirLock(tmp_path).acquire()
        assert str(tmp_path) in str(info.value) and f"process {holder.pid}" in str(info.value)
    finally:
        holder.communicate("", timeout=30)
    assert subprocess.run([sys.executable, "-c", TRY, str(tmp_path)], cwd=REPO).returncode == 0  # released on exit


HOLD_DATABASE = ("import sys; from app.jobs.lock import DatabaseLock; DatabaseLock(sys.argv[1]).acquire(); "
                 "print('held', flush=True); sys.stdin.read()")


def test_an_app_on_another_folder_but_a_held_database_does_not_start(settings, tmp_path):
    """GAIAREL_DATABASE_PATH shared by two data folders: the database's own lock refuses the second server before
    it recovers anything (the first server's running run stays running)."""
    database = tmp_path / "shared" / "jobs.sqlite3"
    holder = subprocess.Popen([sys.executable, "-c", HOLD_DATABASE, str(database)], cwd=REPO,
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        store = RunStore(database)
        store.initialize()
        store.add("live", {})
        assert store.claim_next(1).record.status == "running"
        with pytest.raises(DataDirLocked, match="the job database .* GAIAREL_DATABASE_PATH"):
            with TestClient(create_app(settings(database_path=database))):
                pass
        assert store.get("live").status == "running" and store.get("live").error is None
        # the data folder's lock, taken first, was let go again: another process can take it
        assert subprocess.run([sys.executable, "-c", TRY, str(tmp_path / "data")], cwd=REPO).returncode == 0
    finally:
        holder.communicate("", timeout=30)


def test_the_lock_is_reentrant_within_a_process(tmp_path):
    with DataDirLock(tmp_path), DataDirLock(tmp_path):
        assert (tmp_path / "server.lock").read_text().strip().isdigit()
    with DataDirLock(tmp_path):  # fully released, taken again
        pass


def test_the_app_takes_the_lock_before_recovery(settings, tmp_path):
    holder = subprocess.Popen([sys.executable, "-c", HOLD, str(tmp_path / "data")], cwd=REPO,
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        store = RunStore(tmp_path / "data" / "jobs.sqlite3")
        store.initialize()
        store.add("live", {})
        assert store.claim_next(1).record.status == "running"  # the other server's live run
        with pytest.raises(DataDirLocked):
            with TestClient(create_app(settings())):
                pass
        assert store.get("live").status == "running" and store.get("live").error is None
    finally:
        holder.communicate("", timeout=30)


# --- a worker's report of core's errors ---------------------------------------------------------------------

class FieldError(ValueError):
    """Stands for core.solver.SingularSystemError (a ValueError saying what to change)."""


@pytest.mark.parametrize(("exc", "expected"), [
    (FieldError("sources: 3 sources have fewer than 5 observations; use a longer period"),
     "sources: 3 sources have fewer than 5 observations; use a longer period"),
    (np.linalg.LinAlgError("1103-th leading minor not\n positive definite"),
     "the system of equations could not be solved (1103-th leading minor not positive definite); use more "
     "sources, a longer period (start..end), a longer knot_seconds, or fix_attitude"),
    (MemoryError(), "the worker ran out of memory; use fewer sources, a shorter period or a longer knot_seconds"),
    (KeyError("x"), "KeyError: 'x'"),
    (RuntimeError(), "RuntimeError: no message"),
])
def test_failure_messages(exc, expected):
    assert failure_message(exc) == expected


def test_an_unsolvable_run_fails_with_a_message_not_a_linalg_error(tmp_path):
    # Accepted by the static ranges only (no limits context): one source, attitude fitted.
    store = RunStore(tmp_path / "jobs.sqlite3")
    store.initialize()
    config = {"sources": 1, "catalog": "uniform", "start": "2014-01-01T00:00", "end": "2015-01-01T00:00"}
    store.add("one", config)
    claim = store.claim_next(1)
    run_job(str(store.path), "one", claim.lease, str(tmp_path / "run"), json.loads(json.dumps(config)))
    record = store.get("one")
    assert record.status == "failed"
    assert "LinAlgError" not in record.error and "use more sources" in record.error, record.error


# --- configured cost limits, in process -------------------------------------------------------------------

def test_configured_memory_limit_refuses_before_queueing(make_client):
    client = make_client(max_memory_gib=1)
    response = client.post("/api/runs", json={"sources": 200_000})
    assert response.status_code == 422
    problem = response.json()
    assert problem["errors"][0]["loc"] == ["body", "sources"]
    assert "at most 1.0 GiB (limit max_memory)" in problem["detail"]
    assert client.get("/api/runs").json()["count"] == 0


@pytest.mark.slow
def test_the_warning_is_logged_at_start_up(tmp_path):
    import httpx

    from tests.app.conftest import LiveServer, free_port, wait_for

    port = free_port()
    (tmp_path / "static").mkdir()
    env = LiveServer(tmp_path / "data", {"GAIAREL_STATIC_RUNS_DIR": str(tmp_path / "static")}, tmp_path / "log").env
    code = "import sys; from app.cli_serve import serve; serve(host='0.0.0.0', port=int(sys.argv[1]))"
    with open(tmp_path / "server.log", "wb") as log:
        process = subprocess.Popen([sys.executable, "-c", code, str(port)], env=env, cwd=REPO, stdout=log,
                                   stderr=subprocess.STDOUT)
    try:
        def up():
            assert process.poll() is None, (tmp_path / "server.log").read_text()
            try:
                return httpx.get(f"http://127.0.0.1:{port}/api/health", timeout=2).status_code == 200
            except httpx.TransportError:
                return False

        wait_for(up, 60, interval_s=0.1, message="the server")
    finally:
        process.terminate()
        process.wait(30)
    text = (tmp_path / "server.log").read_text()
    assert "WARNING:     serving on 0.0.0.0 without GAIAREL_API_TOKEN" in text, text
