"""A plain wheel of the project carries the shipped runs: built from a copy of the sources, installed with
--no-deps into a fresh venv (dependencies from the dev venv's site-packages through a .pth path line, so
nothing is downloaded and the dev venv's editable finder is not active), and `gaiarel serve` started from
an unrelated folder with no GAIAREL_* variable lists them over real HTTP."""

import json
import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import httpx
import pytest

from app.services.runs import precomputed_entries
from app.settings import PACKAGED_STATIC_RUNS_DIR
from tests.app.conftest import REPO, free_port, wait_for

pytestmark = pytest.mark.slow

SOURCES = ("pyproject.toml", "README.md", "core", "app")


def _run(args, **kwargs):
    result = subprocess.run(args, capture_output=True, text=True, timeout=900, **kwargs)
    assert result.returncode == 0, f"{args}: {result.stdout[-3000:]}\n{result.stderr[-3000:]}"
    return result.stdout


@pytest.fixture(scope="module")
def fresh_venv(tmp_path_factory):
    """A venv holding only the installed wheel; its other imports come from the dev venv's site-packages."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    src.mkdir()
    for name in SOURCES:  # a copy: the build writes nothing into the shared working tree
        copy = shutil.copytree if (REPO / name).is_dir() else shutil.copy2
        copy(REPO / name, src / name, **({"ignore": shutil.ignore_patterns("__pycache__")} if copy is shutil.copytree
                                          else {}))
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--wheel-dir", str(tmp / "dist"),
          str(src)], cwd=tmp)
    (wheel,) = (tmp / "dist").glob("gaiarel-*.whl")
    venv = tmp / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)])
    python = venv / "bin" / "python"
    _run([sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps", "--no-index", str(wheel)])
    site = Path(_run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"]).strip())
    (site / "dev-dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    return venv


def _clean_env(home: Path) -> dict[str, str]:
    """No GAIAREL_* (nor PYTHONPATH, nor the dev venv): only PATH, HOME and the locale."""
    home.mkdir(exist_ok=True)
    return {"PATH": "/usr/bin:/bin", "HOME": str(home), "LANG": os.environ.get("LANG", "C.UTF-8")}


def test_the_installed_packages_come_from_the_fresh_venv(fresh_venv, tmp_path):
    out = _run([str(fresh_venv / "bin" / "python"), "-c",
                "import json, core, app; from app.settings import Settings; "
                "print(json.dumps([core.__file__, app.__file__, str(Settings().static_runs_dir)]))"],
               cwd=tmp_path, env=_clean_env(tmp_path / "home"))
    core_file, app_file, static = json.loads(out)
    for path in (core_file, app_file, static):
        assert Path(path).resolve().is_relative_to(fresh_venv.resolve()), path
    assert (Path(static) / next(iter(precomputed_entries(PACKAGED_STATIC_RUNS_DIR)))).is_dir()


def test_serve_from_an_unrelated_folder_lists_the_shipped_runs(fresh_venv, tmp_path):
    expected = precomputed_entries(PACKAGED_STATIC_RUNS_DIR)
    assert any(entry.kind == "run" for entry in expected.values()), "the source tree ships no runs"
    port = free_port()
    workdir = tmp_path / "elsewhere"
    workdir.mkdir()
    log_path = tmp_path / "serve.log"
    with open(log_path, "wb") as log:
        server = subprocess.Popen([str(fresh_venv / "bin" / "gaiarel"), "serve", "--port", str(port)], cwd=workdir,
                                  env=_clean_env(tmp_path / "home"), stdout=log, stderr=subprocess.STDOUT)
    url = f"http://127.0.0.1:{port}"

    def ready():
        if server.poll() is not None:
            raise AssertionError(f"gaiarel serve exited with {server.returncode}:\n{log_path.read_text()}")
        try:
            return httpx.get(f"{url}/api/health", timeout=2).status_code == 200
        except httpx.TransportError:
            return False

    try:
        wait_for(ready, 180, interval_s=0.2, message="the installed server")
        with httpx.Client(base_url=url, timeout=30) as client:
            runs = client.get("/api/runs", params={"limit": 1000}).json()
            listed = {run["id"] for run in runs["data"] if run["read_only"]}
            assert listed == {run_id for run_id, entry in expected.items() if entry.kind == "run"}
            studies = {study["id"] for study in client.get("/api/studies").json()["data"]}
            assert studies == {run_id for run_id, entry in expected.items() if entry.kind == "study"}
            some_run = sorted(listed)[0]
            assert client.get(f"/api/runs/{some_run}/stats").json()["n_sources"] > 0
            fits_map = client.get(f"/api/runs/{some_run}/maps/parallax_uas", params={"format": "fits"})
            assert fits_map.status_code == 200 and fits_map.content.startswith(b"SIMPLE")
    finally:
        server.terminate()
        server.wait(30)
    assert (tmp_path / "home" / ".local" / "share" / "gaiarel" / "jobs.sqlite3").is_file()  # the per-user default
