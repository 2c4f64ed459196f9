"""Browser fixtures: headless Debian Chromium driven by Playwright against a real `gaiarel serve` subprocess.

The server lists the shipped runs (the package data app/data/runs, its default) and keeps its jobs in a
temporary DATA_DIR. Every page records console errors, uncaught exceptions and requests leaving the server's origin
(the dashboard must work offline: no CDN); a test fails on any of them, or on a traceback in the server log.
"""

import shutil

import pytest

from app.precompute import ANALYTIC_NAME, STUDY_NAME
from app.settings import PACKAGED_STATIC_RUNS_DIR
from tests.app.conftest import REPO, LiveServer

STATIC_RUNS = PACKAGED_STATIC_RUNS_DIR
# Shipped runs the tests open: truncations of the shipped study (run id '<study>-<label>').
JUPITER_RUN = f"{STUDY_NAME}-jupiter"
FICTITIOUS_RUN = f"{STUDY_NAME}-extra-1"
ANALYTIC_RUN = ANALYTIC_NAME
SCREENSHOTS = REPO / "test-output"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
                 "--disable-sync", "--no-first-run"]
# Bounded waits (ms) for the browser: first page load (Bokeh, Panel, the first track) and each later redraw.
LOAD_TIMEOUT_MS = 60_000
REDRAW_TIMEOUT_MS = 30_000


@pytest.fixture(scope="session")
def browser():
    """Debian's chromium (never a Playwright-downloaded browser)."""
    sync_api = pytest.importorskip("playwright.sync_api")
    executable = shutil.which("chromium")
    if executable is None:
        pytest.skip("chromium is not installed (apt-get install -y chromium)")
    with sync_api.sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=executable, args=CHROMIUM_ARGS, headless=True)
        yield browser
        browser.close()


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    """The service with the shipped precomputed runs (read-only) and a fresh job store."""
    if not (STATIC_RUNS / STUDY_NAME / "jupiter" / "stats.json").is_file():
        pytest.skip("app/data/runs holds no shipped study (run `gaiarel precompute`)")
    tmp = tmp_path_factory.mktemp("e2e")
    server = LiveServer(tmp / "data", {"GAIAREL_STATIC_RUNS_DIR": str(STATIC_RUNS)}, tmp / "server.log").start()
    yield server
    server.stop()


@pytest.fixture
def page(browser, server):
    """A fresh page that fails the test on console errors, page errors, off-origin requests or server tracebacks."""
    SCREENSHOTS.mkdir(exist_ok=True)
    context = browser.new_context(viewport={"width": 1600, "height": 1000})
    page = context.new_page()
    problems = []
    page.on("console", lambda message: message.type == "error" and problems.append(f"console: {message.text}"))
    page.on("pageerror", lambda error: problems.append(f"page error: {error}"))

    def check_origin(request):
        if not request.url.startswith((server.url, "data:", "blob:")):
            problems.append(f"request off the server: {request.url}")

    page.on("request", check_origin)
    log_start = len(server.log())
    yield page
    context.close()
    log = server.log()[log_start:]
    assert "Traceback" not in log and "Exception in callback" not in log, log
    assert not problems, problems
