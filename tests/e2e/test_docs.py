"""/docs (Swagger UI) and /redoc (ReDoc) render in real Chromium with every off-origin request blocked: their
assets are the app's own (the `page` fixture aborts and fails on any request leaving the server)."""

import pytest

pytestmark = pytest.mark.slow

LOAD_MS = 60_000


def test_swagger_ui_renders_every_operation_offline(page, server):
    page.goto(f"{server.url}/docs")
    page.wait_for_selector(".opblock", timeout=LOAD_MS)
    paths = {op.inner_text() for op in page.query_selector_all(".opblock-summary-path")}
    assert {"/api/runs", "/api/runs/{run_id}/errors", "/api/analytic",
            "/api/runs/{run_id}/sources/{source_id}"} <= paths
    assert "gaiarel" in page.inner_text(".info .title")


def test_redoc_renders_the_api_offline(page, server):
    page.goto(f"{server.url}/redoc")
    page.wait_for_selector("h1", timeout=LOAD_MS)
    assert page.inner_text("h1").startswith("gaiarel")
    page.get_by_text("Create Analytic Run").first.wait_for(state="attached", timeout=LOAD_MS)
    page.get_by_text("/api/runs/{run_id}/sources/{source_id}").first.wait_for(state="attached", timeout=LOAD_MS)
