"""Service fixtures, in two tiers.

In process (the fast tier): `make_client(**settings)` / `client`, a TestClient of create_app(Settings(...)) on a
real SQLite store in a tmp_path DATA_DIR whose job manager starts real worker processes (or none, with
`start_jobs=False`). Live (the slow tier): `start_server`, uvicorn in a subprocess on a free loopback port.

Every wait is a bounded poll; nothing sleeps for a fixed time to let the server "settle".
"""

import json
import multiprocessing
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest
from fastapi.testclient import TestClient

REPO = Path(__file__).resolve().parents[2]
SERVE = "import sys; from app.cli_serve import serve; serve(port=int(sys.argv[1]))"

# A small run (finishes in seconds) and a long one (still running when a test cancels it or kills the server).
# A year rather than 6 months: the solve converges in 33 iterations instead of 98 (0.9 s against 3.9 s).
SMALL_RUN = {
    "sources": 2000, "catalog": "uniform", "missing": ["jupiter"],
    "start": "2014-01-01T00:00", "end": "2015-01-01T00:00",
}
LONG_RUN = {
    "sources": 100_000, "catalog": "uniform", "missing": ["jupiter"],
    "start": "2014-01-01T00:00", "end": "2019-01-01T00:00",
}
FINAL_STATUSES = ("done", "failed", "cancelled")


def wait_for(predicate, timeout_s: float, interval_s: float = 0.05, message: str = "condition"):
    """Poll predicate() until it returns a truthy value (returned) or timeout_s passes (AssertionError)."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {message}")
        time.sleep(interval_s)


def free_port() -> int:
    """A currently unused loopback TCP port."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def request_workers_with_env(name: str, value: str) -> set[int]:
    """PIDs of the request workers (app.services.request_worker) whose environment has name=value."""
    from app.services.request_worker import REQUEST_WORKER_NAME

    needle = f"{name}={value}".encode()
    pids = set()
    for entry in Path("/proc").glob("[0-9]*"):
        try:
            if (entry / "comm").read_text().strip() == REQUEST_WORKER_NAME and \
                    needle in (entry / "environ").read_bytes().split(b"\0"):
                pids.add(int(entry.name))
        except OSError:
            continue
    return pids


def spawned_workers_with_env(name: str, value: str) -> set[int]:
    """PIDs of multiprocessing 'spawn' children whose environment has name=value (Linux /proc): the job workers,
    not the request workers (app.services.request_worker names those)."""
    from app.services.request_worker import REQUEST_WORKER_NAME

    needle = f"{name}={value}".encode()
    pids = set()
    for entry in Path("/proc").glob("[0-9]*"):
        try:
            if (entry / "comm").read_text().strip() == REQUEST_WORKER_NAME:
                continue
            spawned = b"spawn_main" in (entry / "cmdline").read_bytes()
            if spawned and needle in (entry / "environ").read_bytes().split(b"\0"):
                pids.add(int(entry.name))
        except OSError:
            continue
    return pids


IN_PROCESS_BASE_URL = "http://127.0.0.1:8000"  # a loopback Host: trusted by the default GAIAREL_TRUSTED_HOSTS


def worker_processes() -> list[multiprocessing.Process]:
    """The job worker processes this test process has started and that are still alive (in-process apps)."""
    return [p for p in multiprocessing.active_children() if p.name.startswith("gaiarel-run-")]


@pytest.fixture
def make_client(tmp_path, monkeypatch):
    """make_client(start_jobs=True, **settings) -> an entered TestClient of create_app(Settings(...)).

    Each app gets its own DATA_DIR under tmp_path (data, data-1, ...) unless `data_dir` is given, and an empty
    static-runs folder unless `static_runs_dir` is given; no GAIAREL_* variable of the environment applies, and
    the thread variables a manager with `workers` exports are restored afterwards.
    The job manager runs real worker processes; with start_jobs=False it starts none, so submitted runs stay
    queued (for checks of headers, auth and validation that must not compute). Every client is closed at
    teardown: the lifespan stops the manager, which terminates any worker still running.
    """
    from app.jobs.workers import THREAD_ENV_VARS

    for name in [key for key in os.environ if key.startswith("GAIAREL_")]:
        monkeypatch.delenv(name)
    threads_env = {name: os.environ.get(name) for name in THREAD_ENV_VARS}  # a manager with `workers` sets them
    static = tmp_path / "static-runs"
    static.mkdir(exist_ok=True)
    clients = []

    def make(start_jobs: bool = True, **settings) -> TestClient:
        from app.main import create_app
        from app.settings import Settings

        fields = {"data_dir": tmp_path / ("data" if not clients else f"data-{len(clients)}"),
                  "static_runs_dir": static} | settings
        app = create_app(Settings(**fields))
        if not start_jobs:
            app.state.run_service.manager.max_concurrent = 0
        client = TestClient(app, base_url=IN_PROCESS_BASE_URL)
        client.__enter__()
        clients.append(client)
        return client

    yield make
    for client in reversed(clients):
        client.__exit__(None, None, None)
    for name, value in threads_env.items():
        if value is None:
            os.environ.pop(name, None)
        else:
            os.environ[name] = value


@pytest.fixture
def client(make_client) -> TestClient:
    """An in-process client on the default settings (real workers, empty static runs, its own DATA_DIR)."""
    return make_client()


class LiveServer:
    """`gaiarel serve` (app.cli_serve.serve) in a subprocess, configured by GAIAREL_* variables."""

    def __init__(self, data_dir: Path, env: dict[str, str], log_path: Path):
        self.data_dir, self.log_path = data_dir, log_path
        base = {key: val for key, val in os.environ.items() if not key.startswith("GAIAREL_")}
        self.env = base | {
            "PYTHONPATH": os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")])),
            "GAIAREL_DATA_DIR": str(data_dir),
        } | env
        self.process: subprocess.Popen | None = None
        self.url = ""

    def start(self, ready_timeout_s: float = 60.0) -> "LiveServer":
        port = free_port()
        self.url = f"http://127.0.0.1:{port}"
        with open(self.log_path, "ab") as log:
            self.process = subprocess.Popen(
                [sys.executable, "-c", SERVE, str(port)], env=self.env, cwd=REPO, stdout=log, stderr=subprocess.STDOUT
            )
        wait_for(self._ready, ready_timeout_s, interval_s=0.1, message=f"server at {self.url}")
        return self

    def _ready(self) -> bool:
        if self.process.poll() is not None:
            raise AssertionError(f"server exited with {self.process.returncode}:\n{self.log()}")
        try:
            return httpx.get(f"{self.url}/api/health", timeout=2.0).status_code == 200
        except httpx.TransportError:
            return False

    def client(self, **kwargs) -> httpx.Client:
        """A client for this server (timeout 30 s unless given)."""
        return httpx.Client(base_url=self.url, **({"timeout": 30.0} | kwargs))

    def log(self) -> str:
        return self.log_path.read_text(errors="replace")

    def kill(self) -> None:
        """SIGKILL: no shutdown code runs."""
        self.process.send_signal(signal.SIGKILL)
        self.process.wait(30)

    def stop(self) -> None:
        """Graceful stop (SIGTERM), SIGKILL if it does not exit in 30 s."""
        if self.process is None or self.process.poll() is not None:
            return
        self.process.terminate()
        try:
            self.process.wait(30)
        except subprocess.TimeoutExpired:
            self.kill()

    def worker_pids(self) -> set[int]:
        """Job worker processes started with this server's DATA_DIR (alive or orphaned)."""
        return spawned_workers_with_env("GAIAREL_DATA_DIR", str(self.data_dir))


@pytest.fixture
def start_server(tmp_path):
    """start_server(data_dir=None, **GAIAREL_settings) -> a started LiveServer; all are stopped afterwards.

    The static runs dir defaults to an empty folder so that tests never see the repository's static/runs.
    """
    servers = []
    empty_static = tmp_path / "static-runs"
    empty_static.mkdir()

    def start(data_dir: Path | None = None, **settings) -> LiveServer:
        env = {"GAIAREL_STATIC_RUNS_DIR": str(empty_static)}
        env |= {f"GAIAREL_{key.upper()}": str(value) for key, value in settings.items()}
        server = LiveServer(data_dir or tmp_path / "data", env, tmp_path / f"server-{len(servers)}.log")
        servers.append(server)
        return server.start()

    yield start
    for server in servers:
        server.stop()


@pytest.fixture(scope="module")
def module_server(tmp_path_factory):
    """One server shared by a module's read-mostly tests (MAX_SOURCES 100000, no token)."""
    tmp = tmp_path_factory.mktemp("module-server")
    (tmp / "static").mkdir()
    server = LiveServer(
        tmp / "data", {"GAIAREL_STATIC_RUNS_DIR": str(tmp / "static"), "GAIAREL_MAX_SOURCES": "100000"},
        tmp / "server.log",
    ).start()
    yield server
    server.stop()


@pytest.fixture(scope="session")
def pipeline_run(tmp_path_factory) -> Path:
    """A static-runs folder holding one run, 'small-uniform', computed by the real core.experiment.pipeline."""
    from core.experiment.config import RunConfig
    from core.experiment.pipeline import run_pipeline

    static = tmp_path_factory.mktemp("static-runs")
    run_dir = static / "small-uniform"
    run_dir.mkdir()
    run_pipeline(RunConfig(**SMALL_RUN), run_dir)
    assert (run_dir / "stats.json").is_file()
    return static


# `gaiarel precompute` on a small case: 600 sources (400 primaries) over a year (over 6 months the solves stop
# at the 200-iteration cap; over a year they converge in 40-65), two truncations plus the fictitious deflector,
# the 200 most affected sources shipped.
SMALL_PRECOMPUTE_SOURCES, SMALL_PRECOMPUTE_PRIMARIES, SMALL_PRECOMPUTE_TOP = 600, 400, 200
SMALL_PRECOMPUTE = ["--sources", str(SMALL_PRECOMPUTE_SOURCES), "--start", "2014-01-01T00:00",
                    "--end", "2015-01-01T00:00", "--only", "jupiter,sun", "--top-sources", str(SMALL_PRECOMPUTE_TOP),
                    "--primary-sources", str(SMALL_PRECOMPUTE_PRIMARIES)]


@pytest.fixture(scope="session")
def small_precompute(tmp_path_factory) -> tuple[Path, Path]:
    """(shipped folder, full folder) written by `gaiarel precompute` (app.cli.main) with SMALL_PRECOMPUTE; the
    shipped folder held a stale sub-folder before, which the command replaced."""
    from app.cli import main

    tmp = tmp_path_factory.mktemp("precompute")
    out, full = tmp / "runs", tmp / "full"
    (out / "stale").mkdir(parents=True)
    assert main(["precompute", *SMALL_PRECOMPUTE, "--out", str(out), "--keep-full", str(full)]) == 0
    return out, full


def submit(client: httpx.Client, body: dict, **kwargs) -> str:
    """POST a run, check the 202 answer, return its id."""
    response = client.post("/api/runs", json=body, **kwargs)
    assert response.status_code == 202, response.text
    assert response.json()["status"] == "queued"
    return response.json()["id"]


def run_state(client: httpx.Client, run_id: str) -> dict:
    response = client.get(f"/api/runs/{run_id}")
    assert response.status_code == 200, response.text
    return response.json()


def wait_status(client: httpx.Client, run_id: str, statuses, timeout_s: float) -> dict:
    """Poll a run until its status is one of statuses; return its state."""
    return wait_for(
        lambda: (state := run_state(client, run_id))["status"] in statuses and state,
        timeout_s, message=f"run {run_id} to be {'/'.join(statuses)}",
    )


def assert_problem(response: httpx.Response, status: int) -> dict:
    """The response is an RFC 9457 problem with this status; returns it."""
    assert response.status_code == status, response.text
    assert response.headers["content-type"].startswith("application/problem+json")
    problem = response.json()
    assert {"type", "title", "status", "detail"} <= problem.keys()
    assert problem["status"] == status
    return problem


def error_fields(problem: dict) -> list[str]:
    """Names of the invalid fields in a validation problem (last string part of each location)."""
    return [next(str(p) for p in reversed(e["loc"]) if isinstance(p, str)) for e in problem["errors"]]


def read_json(path: Path) -> dict:
    return json.loads(path.read_text())
