"""The dashboard in headless Chromium: every page renders Bokeh plots, inputs redraw, runs launch and map.

Every wait polls the page (Playwright's wait_for / wait_for_function) with a bounded timeout; screenshots of
each page go to test-output/.
"""

import re

from tests.app.conftest import wait_status
from tests.e2e.conftest import (
    ANALYTIC_RUN, FICTITIOUS_RUN, JUPITER_RUN, LOAD_TIMEOUT_MS, REDRAW_TIMEOUT_MS, SCREENSHOTS,
)

# The data of every ColumnDataSource in the document, as one string (changes whenever a plot is redrawn).
PLOT_DATA_JS = """() => {
  const parts = [];
  for (const doc of Bokeh.documents) for (const model of doc.all_models) {
    if (!model.data || model.type !== "ColumnDataSource") continue;
    for (const [key, column] of Object.entries(model.data))
      if (column && column.length) parts.push(`${key}:${column.length}:${column[0]}:${column[column.length - 1]}`);
  }
  return parts.sort().join("|");
}"""
# Number of HEALPix pixel patches in the sky map whose title names the run (0 until it is drawn).
MAP_PATCHES_JS = """(run) => {
  for (const doc of Bokeh.documents) for (const model of doc.all_models) {
    if (model.type !== "Figure") continue;
    let title = "";
    try { title = (model.title && model.title.text) || ""; } catch (error) { continue; }  // title not set yet
    if (!title.startsWith(run + ":")) continue;
    const pixels = model.renderers.find((r) => r.name === "pixels");
    if (pixels) return pixels.data_source.data.xs.length;
  }
  return 0;
}"""
SMALL_RUN_END = "2014-07-01T00:00"


def open_dashboard(page, server):
    page.goto(server.url + "/")
    page.locator(".gaiarel-track-plot canvas").first.wait_for(state="visible", timeout=LOAD_TIMEOUT_MS)


def open_tab(page, name):
    page.locator(".bk-tab", has_text=re.compile(f"^{name}$")).click()


def visible_canvas(page, selector):
    page.locator(f"{selector} canvas").first.wait_for(state="visible", timeout=REDRAW_TIMEOUT_MS)


def map_patches(page, run):
    page.wait_for_function(f"({MAP_PATCHES_JS})({run!r}) > 0", timeout=REDRAW_TIMEOUT_MS)
    return page.evaluate(MAP_PATCHES_JS, run)


def select_run(page, run):
    page.locator(".gaiarel-results-run select").select_option(run)
    page.locator(".gaiarel-results-summary", has_text=run).wait_for(timeout=REDRAW_TIMEOUT_MS)
    return map_patches(page, run)


def test_every_page_loads_with_a_bokeh_plot(page, server):
    open_dashboard(page, server)
    page.locator(".gaiarel-track-summary", has_text="max |n - k|").wait_for(timeout=REDRAW_TIMEOUT_MS)
    page.screenshot(path=SCREENSHOTS / "dashboard-track.png", full_page=True)
    open_tab(page, "Encounter")
    visible_canvas(page, ".gaiarel-encounter-plot")
    page.locator(".gaiarel-encounter-summary", has_text="25.46").wait_for(timeout=REDRAW_TIMEOUT_MS)
    page.screenshot(path=SCREENSHOTS / "dashboard-encounter.png", full_page=True)
    open_tab(page, "Runs")
    page.locator(".gaiarel-runs-table", has_text=FICTITIOUS_RUN).wait_for(timeout=REDRAW_TIMEOUT_MS)
    page.locator(".gaiarel-runs-table .slick-row").first.wait_for(state="visible", timeout=REDRAW_TIMEOUT_MS)
    assert page.locator(".gaiarel-runs-table .slick-row").count() >= 7  # a Bokeh DataTable of the runs
    page.screenshot(path=SCREENSHOTS / "dashboard-runs.png", full_page=True)
    open_tab(page, "Results")
    visible_canvas(page, ".gaiarel-sky-map")
    with server.client() as client:
        newest_done = next(run["id"] for run in client.get("/api/runs").json()["data"] if run["status"] == "done")
    assert map_patches(page, newest_done) > 5000  # the Results page opens on the newest done run
    page.screenshot(path=SCREENSHOTS / "dashboard-results.png", full_page=True)


def test_changing_the_declination_redraws_the_track(page, server):
    open_dashboard(page, server)
    page.locator(".gaiarel-track-summary", has_text="δ = 34.678°").wait_for(timeout=REDRAW_TIMEOUT_MS)
    before = page.evaluate(PLOT_DATA_JS)
    dec = page.locator(".gaiarel-track-dec input")
    dec.fill("-20")
    dec.press("Enter")
    page.locator(".gaiarel-track-summary", has_text="δ = -20").wait_for(timeout=REDRAW_TIMEOUT_MS)
    page.wait_for_function(f"({PLOT_DATA_JS})() !== {before!r}", timeout=REDRAW_TIMEOUT_MS)
    page.screenshot(path=SCREENSHOTS / "dashboard-track-dec-20.png", full_page=True)


def test_a_precomputed_run_maps(page, server):
    open_dashboard(page, server)
    open_tab(page, "Results")
    assert select_run(page, JUPITER_RUN) > 5000
    # the shipped analytic Jupiter run is its counterpart: solver vs analytic from the first start
    page.get_by_text("Solver vs analytic:").filter(has_text=ANALYTIC_RUN).wait_for(timeout=LOAD_TIMEOUT_MS)
    page.locator(".gaiarel-results-parameter select").select_option("parallax_uas")
    page.wait_for_function(
        """() => Bokeh.documents.some((doc) => [...doc.all_models].some((m) => {
             try { return m.type === "Figure" && m.title && m.title.text === "%s: median parallax_uas"; }
             catch (error) { return false; }  // a figure whose title is not set yet
           }))""" % JUPITER_RUN,
        timeout=REDRAW_TIMEOUT_MS)
    page.screenshot(path=SCREENSHOTS / "dashboard-results-jupiter.png", full_page=True)


def test_a_run_launched_from_the_form_finishes_and_maps(page, server):
    open_dashboard(page, server)
    open_tab(page, "Runs")
    sources = page.locator(".gaiarel-form-sources input")
    sources.fill("0")
    sources.press("Enter")
    page.locator(".gaiarel-launch button").click()
    refused = page.locator(".gaiarel-run-message", has_text="Run refused (422)")  # the API's validation problem
    refused.wait_for(timeout=REDRAW_TIMEOUT_MS)
    assert "sources: Input should be greater than 0" in refused.locator("p").all_inner_texts()
    sources.fill("1000")
    sources.press("Enter")
    page.locator(".gaiarel-form-catalog select").select_option("uniform")
    end = page.locator(".gaiarel-form-end input")
    end.fill(SMALL_RUN_END)
    end.press("Enter")
    page.locator(".gaiarel-launch button").click()
    message = page.locator(".gaiarel-run-message", has_text="queued")
    message.wait_for(timeout=REDRAW_TIMEOUT_MS)
    run_id = message.locator("code").inner_text()
    with server.client() as client:
        state = wait_status(client, run_id, ("done", "failed"), timeout_s=120)
    assert state["status"] == "done", state
    assert state["config"]["sources"] == 1000 and state["config"]["end"] == SMALL_RUN_END
    page.locator(".gaiarel-runs-table", has_text=run_id).wait_for(timeout=REDRAW_TIMEOUT_MS)
    page.screenshot(path=SCREENSHOTS / "dashboard-runs-launched.png", full_page=True)
    open_tab(page, "Results")
    assert select_run(page, run_id) > 100
    page.screenshot(path=SCREENSHOTS / "dashboard-results-launched.png", full_page=True)
