"""The dashboard in headless Chromium against a real `gaiarel serve` with the shipped runs.

Checked from the rendered page: every page renders with no horizontal scroll at 1280x720; sky-plane plots at
equal scale (data units per pixel from each figure's rendered frame) with East to the left; the core's
occultation warning; a map pixel click listing sources that lie in that pixel; a source opened on its Track;
a shared URL restoring the state; a run launched from the form. Every wait polls the page with a bounded
timeout; the `page` fixture fails a test on console errors, off-origin requests or server tracebacks.
Redraw timings are printed by bench/dashboard.py, not asserted here.
"""

import healpy as hp
import numpy as np
import pytest

from tests.app.conftest import wait_status
from tests.e2e.conftest import SCREENSHOTS
from tests.e2e.helpers import (
    ANALYTIC_RUN,
    FICTITIOUS_RUN,
    JUPITER_RUN,
    LOAD_TIMEOUT_MS,
    REDRAW_TIMEOUT_MS,
    figure_title_js,
    open_dashboard,
    open_tab,
    plot_data_js,
    select_option,
)

pytestmark = pytest.mark.slow

# Every rendered Figure: title, x and y range ends and its frame in pixels (the plot area, from the view).
FIGURES_JS = """() => {
  const out = [];
  const visit = (view) => {
    if (!view) return;
    if (view.model.type === "Figure" && view.el.offsetParent !== null) {
      const m = view.model;
      out.push({title: (m.title && m.title.text) || "", x0: m.x_range.start, x1: m.x_range.end,
                y0: m.y_range.start, y1: m.y_range.end, width: view.frame.bbox.width, height: view.frame.bbox.height});
    }
    for (const child of (view.child_views || [])) visit(child);
  };
  for (const root of Object.values(Bokeh.index)) visit(root);
  return out;
}"""
# The screen position (page px) of plane point (x, y) in the sky map whose title contains `needle`.
MAP_POINT_JS = """([needle, x, y]) => {
  let found = null;
  const visit = (view) => {
    if (!view || found) return;
    if (view.model.type === "Figure" && ((view.model.title && view.model.title.text) || "").includes(needle)) {
      const canvas = view.canvas_view.el.getBoundingClientRect();
      found = [canvas.left + view.frame.x_scale.compute(x), canvas.top + view.frame.y_scale.compute(y)];
    }
    for (const child of (view.child_views || [])) visit(child);
  };
  for (const root of Object.values(Bokeh.index)) visit(root);
  return found;
}"""
# The columns of the ColumnDataSource holding a 'source_id' column (the source list).
SOURCE_LIST_JS = """() => {
  for (const doc of Bokeh.documents) for (const model of doc.all_models)
    if (model.type === "ColumnDataSource" && model.data.source_id && model.data.ra_deg && !model.data.status)
      return {source_id: [...model.data.source_id], ra_deg: [...model.data.ra_deg], dec_deg: [...model.data.dec_deg]};
  return null;
}"""
# In the ColumnDataSource holding columns `key` and `column`: the `column` value of the row whose `key` is
# `value` (null when there is none), e.g. a graticule label's plane x or a run's status in the runs table.
LOOKUP_JS = """([key, value, column]) => {
  for (const doc of Bokeh.documents) for (const model of doc.all_models)
    if (model.type === "ColumnDataSource" && model.data[key] && model.data[column]) {
      const i = [...model.data[key]].indexOf(value);
      if (i >= 0) return model.data[column][i];
    }
  return null;
}"""
SMALL_RUN_END = "2014-07-01T00:00"
# A small selection (seconds): E = 1 uas, F = 1 %, Jupiter and Ceres on 1000 uniform sources; Jupiter is needed.
SMALL_SELECTION = '?tab=bodies&select_candidates=["jupiter","ceres"]&select_catalog=uniform&select_accuracy_uas=1.0'


def sky_planes(page):
    return [figure for figure in page.evaluate(FIGURES_JS) if "equal scale" in figure["title"]]


def assert_equal_scale_east_left(figures, expected):
    assert len(figures) == expected, figures
    for figure in figures:
        x_per_px = abs(figure["x1"] - figure["x0"]) / figure["width"]
        y_per_px = abs(figure["y1"] - figure["y0"]) / figure["height"]
        assert x_per_px == pytest.approx(y_per_px, rel=0.01), figure  # a circle on the sky stays a circle
        assert figure["x0"] > figure["x1"], figure  # the left edge has the larger offset: East to the left


def wait_title(page, prefix):
    page.wait_for_function(f"({figure_title_js()})({prefix!r})", timeout=REDRAW_TIMEOUT_MS)


def no_horizontal_scroll(page):
    return page.evaluate("document.documentElement.scrollWidth <= window.innerWidth")


def test_every_page_renders_without_sideways_scrolling_at_1280x720(page, server):
    page.set_viewport_size({"width": 1280, "height": 720})
    open_dashboard(page, server.url)
    assert no_horizontal_scroll(page)
    page.screenshot(path=SCREENSHOTS / "dashboard-track.png", full_page=True)
    for tab, ready in (("Encounter", ".gaiarel-encounter-plot canvas"), ("Runs", ".gaiarel-runs-table .slick-row"),
                       ("Results", ".gaiarel-sky-map canvas"),
                       ("Which effects matter", ".gaiarel-effects-table .slick-row"),
                       ("Which bodies", ".gaiarel-select-submit button")):
        open_tab(page, tab)
        page.locator(ready).first.wait_for(state="visible", timeout=REDRAW_TIMEOUT_MS)
        assert no_horizontal_scroll(page), tab
        page.screenshot(path=SCREENSHOTS / f"dashboard-{tab.lower().replace(' ', '-')}.png", full_page=True)
    open_tab(page, "Which effects matter")
    effects = page.locator(".gaiarel-effects-table")
    effects.locator(".slick-row").first.wait_for(state="visible", timeout=REDRAW_TIMEOUT_MS)
    assert effects.locator(".slick-row").count() >= 13  # every truncation of the shipped study
    assert effects.get_by_text("open").count() >= 13  # each row links to its run


def test_sky_plane_plots_are_equal_scale_with_east_to_the_left(page, server):
    open_dashboard(page, server.url)
    assert_equal_scale_east_left(sky_planes(page), 1)  # the track
    open_tab(page, "Encounter")
    page.locator(".gaiarel-encounter-summary", has_text="25.46").wait_for(timeout=REDRAW_TIMEOUT_MS)
    page.wait_for_function(f"({FIGURES_JS})().filter((f) => f.title.includes('equal scale')).length === 2",
                           timeout=REDRAW_TIMEOUT_MS)
    assert_equal_scale_east_left(sky_planes(page), 2)  # geometry at t_c and the deflection n - k
    open_tab(page, "Results")
    page.wait_for_function(f"({FIGURES_JS})().some((f) => f.title.includes('(nside'))", timeout=REDRAW_TIMEOUT_MS)
    (sky_map,) = [f for f in page.evaluate(FIGURES_JS) if "(nside" in f["title"]]
    assert abs(sky_map["x1"] - sky_map["x0"]) / sky_map["width"] == pytest.approx(
        abs(sky_map["y1"] - sky_map["y0"]) / sky_map["height"], rel=0.01)
    # alpha increases to the left: the label of alpha = 60 deg is drawn left of the one of 300 deg
    left = page.evaluate(f"({MAP_POINT_JS})(['(nside', {page.evaluate(LOOKUP_JS, ['text', '60°', 'x'])}, 0.0])")
    right = page.evaluate(f"({MAP_POINT_JS})(['(nside', {page.evaluate(LOOKUP_JS, ['text', '300°', 'x'])}, 0.0])")
    assert left[0] < right[0]


def test_the_occultation_warning_is_shown(page, server):
    open_dashboard(page, server.url)
    open_tab(page, "Encounter")
    page.locator(".gaiarel-encounter-summary", has_text="25.46").wait_for(timeout=REDRAW_TIMEOUT_MS)
    for name in ("eps-ra", "eps-dec"):
        field = page.locator(f".gaiarel-encounter-{name} input")
        field.fill("5")
        field.press("Enter")
    warning = page.locator(".gaiarel-encounter-warnings", has_text="behind the disc of jupiter")
    warning.wait_for(timeout=REDRAW_TIMEOUT_MS)
    page.screenshot(path=SCREENSHOTS / "dashboard-encounter-occulted.png", full_page=True)


def test_an_invalid_input_shows_the_api_problem_once(page, server):
    open_dashboard(page, server.url)
    ra = page.locator(".gaiarel-track-ra input")
    ra.fill("400")
    ra.press("Enter")
    alert = page.locator(".gaiarel-track-error", has_text="Track not computed (422)")
    alert.wait_for(timeout=REDRAW_TIMEOUT_MS)
    text = " ".join(alert.locator("p").all_inner_texts())
    assert "ra: ra: " not in text and "ra: Input should be less than 360" in text
    ra.fill("19.834")
    ra.press("Enter")
    alert.wait_for(state="hidden", timeout=REDRAW_TIMEOUT_MS)


def test_a_pixel_click_lists_the_sources_in_that_pixel(page, server):
    with server.client() as client:
        table = client.get(f"/api/runs/{JUPITER_RUN}/errors", params={"limit": 1}).json()["columns"]
        nside = client.get(f"/api/runs/{JUPITER_RUN}/maps/parallax_uas", params={"format": "json"}).json()["nside"]
    ra, dec = np.radians(table["ra_deg"][0]), np.radians(table["dec_deg"][0])
    pixel = int(hp.ang2pix(nside, 0.5 * np.pi - dec, ra))
    theta, phi = hp.pix2ang(nside, pixel)
    from core.products.skymap import hammer_aitoff

    x, y = hammer_aitoff(phi, 0.5 * np.pi - theta)
    open_dashboard(page, server.url, f"?tab=results&run={JUPITER_RUN}", ready=".gaiarel-sky-map canvas")
    wait_title(page, f"{JUPITER_RUN}: parallax")
    page.locator(".gaiarel-sky-map").first.scroll_into_view_if_needed()
    point = page.evaluate(f"({MAP_POINT_JS})([{JUPITER_RUN + ':'!r}, {float(x)}, {float(y)}])")
    page.mouse.click(*point)
    page.locator(".gaiarel-selection", has_text=f"in pixel {pixel} (nside {nside})").wait_for(timeout=REDRAW_TIMEOUT_MS)
    page.locator(".gaiarel-sources-table .slick-row").first.wait_for(timeout=REDRAW_TIMEOUT_MS)  # the list follows
    listed = page.evaluate(SOURCE_LIST_JS)
    assert table["source_id"][0] in listed["source_id"]
    pixels = hp.ang2pix(nside, 0.5 * np.pi - np.radians(listed["dec_deg"]), np.radians(listed["ra_deg"]))
    assert set(pixels.tolist()) == {pixel}
    page.locator(".gaiarel-sources-table .slick-row .slick-cell").first.click()  # opens the source's Track
    ra_text = f"α = {str(listed['ra_deg'][0])[:7]}"
    page.locator(".gaiarel-track-summary", has_text=ra_text).wait_for(timeout=REDRAW_TIMEOUT_MS)
    # after the click: a full-page screenshot resizes the page, and SlickGrid drops its rows until it redraws
    page.screenshot(path=SCREENSHOTS / "dashboard-results-pixel.png", full_page=True)


def test_a_shared_url_restores_the_page_state(page, server, browser):
    open_dashboard(page, server.url)
    dec = page.locator(".gaiarel-track-dec input")
    dec.fill("-20")
    dec.press("Enter")
    page.locator(".gaiarel-track-summary", has_text="δ = -20").wait_for(timeout=REDRAW_TIMEOUT_MS)
    page.wait_for_function("() => window.location.search.includes('track_dec=-20')", timeout=REDRAW_TIMEOUT_MS)
    shared = page.url
    other = browser.new_context(viewport={"width": 1600, "height": 1000}).new_page()
    try:
        other.goto(shared)
        other.locator(".gaiarel-track-summary", has_text="δ = -20").wait_for(timeout=LOAD_TIMEOUT_MS)
        other.goto(f"{server.url}/?tab=results&run={JUPITER_RUN}&parameter=dec_uas&frame=ecliptic")
        other.wait_for_function(f"({figure_title_js()})({JUPITER_RUN + ': δ error'!r})", timeout=LOAD_TIMEOUT_MS)
        other.wait_for_function(f"({figure_title_js()})({JUPITER_RUN!r}) && [...Bokeh.documents[0].all_models].some("
                                "(m) => m.type === 'Figure' && m.title && (m.title.text || '').includes('ecliptic)'))",
                                timeout=REDRAW_TIMEOUT_MS)
    finally:
        other.context.close()


def test_results_compare_solver_and_analytic_and_offer_downloads(page, server):
    open_dashboard(page, server.url)
    open_tab(page, "Results")
    select_option(page, ".gaiarel-results-run select", JUPITER_RUN)
    wait_title(page, f"{JUPITER_RUN}: parallax")
    page.get_by_text("Solver vs analytic:").filter(has_text=ANALYTIC_RUN).wait_for(timeout=LOAD_TIMEOUT_MS)
    links = page.locator(".gaiarel-downloads a")
    hrefs = [links.nth(i).get_attribute("href") for i in range(links.count())]
    assert f"/api/runs/{JUPITER_RUN}/errors?format=csv" in hrefs
    assert f"/api/runs/{JUPITER_RUN}/errors?format=fits" in hrefs
    before = page.evaluate(plot_data_js())
    page.locator(".gaiarel-results-parameter select").select_option("dec_uas")
    wait_title(page, f"{JUPITER_RUN}: δ error")
    page.wait_for_function(f"({plot_data_js()})() !== {before!r}", timeout=REDRAW_TIMEOUT_MS)
    assert FICTITIOUS_RUN in page.locator(".gaiarel-results-run select").inner_text()


def test_a_run_launched_from_the_form_finishes_and_maps(page, server):
    open_dashboard(page, server.url)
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
    page.wait_for_function(f"({LOOKUP_JS})(['id', {run_id!r}, 'status']) === 'done'", timeout=REDRAW_TIMEOUT_MS)
    page.screenshot(path=SCREENSHOTS / "dashboard-runs-launched.png", full_page=True)
    open_tab(page, "Results")
    select_option(page, ".gaiarel-results-run select", run_id)
    wait_title(page, f"{run_id}: parallax")


def wait_selection(page):
    """The selected set, the ranking table (Jupiter in the model, Ceres left out) and the greedy steps of the
    small selection, once drawn."""
    summary = page.locator(".gaiarel-select-summary", has_text="The model must contain: jupiter")
    summary.wait_for(timeout=LOAD_TIMEOUT_MS)
    ranking = page.locator(".gaiarel-select-ranking .slick-row")
    ranking.nth(1).wait_for(timeout=REDRAW_TIMEOUT_MS)
    assert ranking.count() == 2
    first, second = ranking.nth(0).inner_text(), ranking.nth(1).inner_text()
    assert "✔ in the model" in first and "jupiter" in first, first
    assert "left out" in second and "ceres" in second, second
    page.wait_for_function(f"({LOOKUP_JS})(['step', '+ jupiter', 'label']) === '0 %'", timeout=REDRAW_TIMEOUT_MS)
    wait_title(page, "E%(1 µas) of the bodies left out after each greedy step")


def test_a_selection_shows_the_ranking_and_the_greedy_steps_and_its_url_restores_it(page, server, browser):
    open_dashboard(page, server.url, SMALL_SELECTION, ready=".gaiarel-select-submit button")
    sources = page.locator(".gaiarel-select-sources input")
    sources.fill("1000000")  # beyond what the API computes inside a request: its 422 names the field
    sources.press("Enter")
    page.locator(".gaiarel-select-submit button").click()
    refused = page.locator(".gaiarel-select-error", has_text="Not computed (422)")
    refused.wait_for(timeout=LOAD_TIMEOUT_MS)
    assert "sources: " in " ".join(refused.locator("p").all_inner_texts())  # the API's limit, at its field
    sources.fill("1000")
    sources.press("Enter")
    page.locator(".gaiarel-select-submit button").click()
    wait_selection(page)
    refused.wait_for(state="hidden", timeout=REDRAW_TIMEOUT_MS)
    confirmation = page.locator(".gaiarel-select-confirmation-text", has_text="No borderline candidate")
    confirmation.wait_for(timeout=REDRAW_TIMEOUT_MS)
    page.screenshot(path=SCREENSHOTS / "dashboard-bodies-selection.png", full_page=True)
    page.wait_for_function("() => window.location.search.includes('select_shown=true')", timeout=REDRAW_TIMEOUT_MS)
    other = browser.new_context(viewport={"width": 1280, "height": 720}).new_page()
    try:
        other.goto(page.url)  # computes the same selection when it opens
        wait_selection(other)
        assert other.locator(".gaiarel-select-sources input").input_value() == "1000"
    finally:
        other.context.close()


# The columns of the cross section's ColumnDataSource (dates in ms since 1970, cap radius in deg).
CROSS_SECTION_JS = """() => {
  for (const doc of Bokeh.documents) for (const model of doc.all_models)
    if (model.type === "ColumnDataSource" && model.data.cap_radius_deg)
      return {t: [...model.data.t], psi: [...model.data.cap_radius_deg]};
  return null;
}"""


def test_a_cross_section_plots_the_body_over_the_mission(page, server):
    open_dashboard(page, server.url, "?tab=bodies", ready=".gaiarel-cross-submit button")
    page.locator(".gaiarel-cross-body select").select_option("saturn")
    level = page.locator(".gaiarel-cross-level-uas input")
    level.fill("100")
    level.press("Enter")
    sources = page.locator(".gaiarel-cross-sources input")
    sources.fill("2000")  # within the API's budget for a computation inside the request
    sources.press("Enter")
    page.locator(".gaiarel-cross-submit button").click()
    summary = page.locator(".gaiarel-cross-summary",
                           has_text="saturn: deflection ≥ 100 µas at least once over 2014-01-01 .. 2019-01-01")
    summary.wait_for(timeout=LOAD_TIMEOUT_MS)
    assert "of 2000 gaia-bright sources" in " ".join(summary.locator("li").all_inner_texts())
    wait_title(page, "saturn: cap radius ψ_L where the deflection ≥ 100 µas")
    columns = page.evaluate(CROSS_SECTION_JS)
    assert len(columns["t"]) > 100 and 0.1 < min(columns["psi"]) < max(columns["psi"]) < 0.2  # docs/selection.md
    start_ms, end_ms = 1388534400000, 1546300800000  # 2014-01-01 and 2019-01-01 (UTC)
    assert start_ms <= columns["t"][0] < columns["t"][-1] <= end_ms
    page.screenshot(path=SCREENSHOTS / "dashboard-bodies-cross-section.png", full_page=True)
