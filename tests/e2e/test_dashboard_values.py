"""What the dashboard shows is what the API computed, after every interaction (issue 21).

Each test drives Debian's Chromium at 1280x720 against a real `gaiarel serve` with the shipped runs, makes one
kind of interaction (run switch, parameter, nside, frame, difference map, compare edit, each Track and
Encounter input, a source opened from Results, a run finishing) and then reads what the browser renders: the
cells of the tables, the texts of the summaries, the figures' titles and the data the figures draw. Each is
compared with the API's own answer for the same run or inputs, fetched over HTTP by the test. A number shown
with d decimals must be the API's value rounded to d decimals (`assert_shows`); drawn arrays must equal the
API's within 1e-7 mas (the solver floor, 1e-4 µas). Every check is polled until it holds or a bounded wait ends
(`until`), then fails with the last difference.
"""

import ast
import math
import re
import time
import urllib.parse

import numpy as np
import pytest

from app.dashboard import compute
from tests.app.conftest import wait_status
from tests.e2e.helpers import (
    ANALYTIC_RUN,
    FIGURE_DATA_JS,
    JUPITER_RUN,
    LOAD_TIMEOUT_MS,
    REDRAW_TIMEOUT_MS,
    TABLE_JS,
    TEXT_JS,
    TITLES_JS,
    open_dashboard,
    open_tab,
    select_option,
)

pytestmark = pytest.mark.slow

SATURN_RUN, VENUS_RUN = "truncations-saturn", "truncations-venus"
# Runs switched between on Results: two solver truncations, the analytic run, and back to a solver run.
RESULTS_RUNS = (JUPITER_RUN, SATURN_RUN, ANALYTIC_RUN, VENUS_RUN)
DRAWN_TOLERANCE_MAS = 1e-7  # the solver floor, 1e-4 µas
# a number as written for a person: not part of a word (a run id's hex digits such as '2d5e7054408c' are none)
NUMBER = re.compile(r"(?<![\w.])[-−]?\d+(?:,\d{3})*(?:\.\d+)?(?:[eE][-+]?\d+)?(?!\w|\.\d)")
# The sky map's cells sampled (every STEP-th of the 640 x 320): their pixel, value and colour value.
MAP_CELLS_JS = """(prefix) => {
  const visit = (view) => {
    if (!view) return null;
    const m = view.model;
    if (m.type === "Figure" && ((m.title && m.title.text) || "").startsWith(prefix))
      for (const r of m.renderers) if (r.data_source && r.data_source.data.pixel) {
        const d = r.data_source.data, pixel = d.pixel[0], value = d.value[0], out = {pixel: [], value: []};
        for (let i = 0; i < pixel.length; i += 97) { out.pixel.push(pixel[i]); out.value.push(value[i]); }
        return out;
      }
    for (const child of (view.child_views || [])) { const found = visit(child); if (found) return found; }
    return null;
  };
  for (const root of Object.values(Bokeh.index)) { const found = visit(root); if (found) return found; }
  return null;
}"""


@pytest.fixture
def screen(page):
    """The `page` fixture (console errors, off-origin requests and server tracebacks fail the test) at 1280x720."""
    page.set_viewport_size({"width": 1280, "height": 720})
    return page


def until(check, timeout_s=REDRAW_TIMEOUT_MS / 1000):
    """Poll check() (which asserts) until it passes; after timeout_s re-raise its last AssertionError."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            return check()
        except AssertionError:
            if time.monotonic() > deadline:
                raise
        time.sleep(0.1)


def numbers(text: str) -> list[tuple[float, float]]:
    """Every number written in text with its rounding half-step: '98.80' -> (98.8, 0.005), '1e6' -> (1e6, 0.5e6)."""
    found = []
    for match in NUMBER.finditer(text):
        written = match.group().replace("−", "-").replace(",", "")
        mantissa, _, exponent = written.lower().partition("e")
        decimals = len(mantissa.partition(".")[2])
        found.append((float(written), 0.5 * 10.0 ** (int(exponent or 0) - decimals)))
    return found


def assert_shows(text: str, value: float, what: str = ""):
    """text writes value, rounded to the precision it is written with."""
    assert any(abs(number - value) <= half + 1e-12 * abs(value) for number, half in numbers(text)), \
        f"{what}: {value!r} not shown in {text!r}"


def cell_number(cell: str) -> float:
    (number, _), *_ = numbers(cell) or [(math.nan, 0)]
    return number


def table(page, header):
    rendered = page.evaluate(TABLE_JS, header)
    assert rendered is not None and rendered["rows"], f"no rendered table with a column {header!r}"
    return rendered


def text(page, name):
    return page.evaluate(TEXT_JS, f"gaiarel-{name}")


def titles(page):
    return page.evaluate(TITLES_JS)


def map_title(page, run_id):
    (title,) = [title for title in titles(page) if title.startswith(f"{run_id}:")] or [""]
    return title


def api(server, path, **params):
    with server.client() as client:
        response = client.get(f"/api{path}", params=params)
    assert response.status_code == 200, response.text
    return response.json()


# --- Results -----------------------------------------------------------------------------------------------

def assert_e_table_is(page, stats):
    """The E%(κ) table's rows are the run's κ, E% and raw E% (each as rendered, to its precision)."""
    rendered = table(page, "κ")
    assert len(rendered["rows"]) == len(stats["kappa"]), rendered
    for row, kappa, e, raw in zip(rendered["rows"], stats["kappa"], stats["E_percent"], stats["E_percent_raw"],
                                  strict=True):
        assert_shows(row[0], kappa, "κ")
        assert_shows(row[1], e, f"E%({kappa})")
        assert_shows(row[2], raw, f"E% raw({kappa})")


def assert_summary_is(page, run_id, stats):
    summary = text(page, "results-summary")
    assert run_id in summary, summary
    assert_shows(summary, stats["max_abs_error"], "max |error|")
    assert_shows(summary, stats["n_sources"], "sources")
    assert_shows(summary, stats["parallax_zero_point_uas"], "zero-point")


def assert_histograms_are(page, stats):
    for parameter, name in compute.PARAMETER_NAMES.items():
        folded = compute.folded_histogram(stats["histograms"][parameter])
        (drawn, *_), = [data for data in [page.evaluate(FIGURE_DATA_JS, name)] if data] or [[None]]
        assert drawn is not None, name
        keep = (folded["positive"] + folded["negative"]) > 0
        first, last = np.flatnonzero(keep)[[0, -1]]
        np.testing.assert_allclose(drawn["left"], folded["left"][first:last + 1], rtol=1e-12, err_msg=name)
        np.testing.assert_array_equal(drawn["total"], (folded["positive"] + folded["negative"])[first:last + 1],
                                      err_msg=name)


def assert_map_is(page, run_id, values, label, nside, frame="equatorial"):
    """The map's title names run, quantity, nside and frame; sampled cells hold the API's pixel values."""
    title = map_title(page, run_id)
    assert label in title and f"nside {nside}" in title and (frame in title or "minus" in title), title
    cells = page.evaluate(MAP_CELLS_JS, f"{run_id}:")
    pixel = np.asarray(cells["pixel"], dtype=np.int64)
    inside = pixel >= 0
    drawn = np.asarray([np.nan if v is None else v for v in cells["value"]], dtype=np.float64)[inside]
    expected = values[pixel[inside]]
    assert inside.sum() > 100
    np.testing.assert_allclose(drawn, expected, rtol=1e-6, atol=1e-9, equal_nan=True, err_msg=title)


def map_values(server, run_id, parameter, nside=None):
    doc = api(server, f"/runs/{run_id}/maps/{parameter}", format="json", **({"nside": nside} if nside else {}))
    return compute.sky_map_arrays(doc)


def assert_nothing_compared(page):
    rendered = page.evaluate(TABLE_JS, "analytic / solver")
    assert rendered is None or not rendered["rows"], rendered
    assert "nothing to compare" in text(page, "comparison-text"), text(page, "comparison-text")


def test_results_show_each_runs_numbers_after_each_run_switch(screen, server):
    """E% table, summary, histograms and solver-vs-analytic of four runs, switched in turn without reload."""
    open_dashboard(screen, server.url, "?tab=results", ready=".gaiarel-sky-map canvas")
    for run_id in RESULTS_RUNS:
        stats = api(server, f"/runs/{run_id}/stats")
        select_option(screen, ".gaiarel-results-run select", run_id)
        parallax = map_values(server, run_id, "parallax_uas")
        until(lambda run_id=run_id, stats=stats: assert_summary_is(screen, run_id, stats))
        until(lambda stats=stats: assert_e_table_is(screen, stats))
        until(lambda stats=stats: assert_histograms_are(screen, stats))
        until(lambda run_id=run_id, parallax=parallax: assert_map_is(screen, run_id, parallax["values"],
                                                                     "parallax error", parallax["nside"]))
        if run_id in (JUPITER_RUN, ANALYTIC_RUN):
            other = ANALYTIC_RUN if run_id == JUPITER_RUN else JUPITER_RUN
            solver, analytic = (stats, api(server, f"/runs/{other}/stats"))[::1 if run_id == JUPITER_RUN else -1]

            def comparison_rows(solver=solver, analytic=analytic):
                rows = table(screen, "analytic / solver")["rows"]
                expected = compute.comparison_rows(solver, analytic)
                assert len(rows) >= 6
                for row, name, s, a in zip(rows, expected["statistic"], expected["solver"], expected["analytic"],
                                           strict=False):  # the rows in view
                    assert row[0] == name, (row, name)
                    assert_shows(row[1], s, f"solver {name}")
                    assert_shows(row[2], a, f"analytic {name}")

            until(comparison_rows)
        else:  # no analytic run of the same setup: no (stale) numbers, and the reason in words
            until(lambda: assert_nothing_compared(screen))


def test_results_map_follows_parameter_nside_frame_and_difference(screen, server):
    open_dashboard(screen, server.url, f"?tab=results&run={JUPITER_RUN}", ready=".gaiarel-sky-map canvas")
    parallax = map_values(server, JUPITER_RUN, "parallax_uas")
    until(lambda: assert_map_is(screen, JUPITER_RUN, parallax["values"], "parallax error", parallax["nside"]))
    screen.locator(".gaiarel-results-parameter select").select_option("dec_uas")
    dec = map_values(server, JUPITER_RUN, "dec_uas")
    until(lambda: assert_map_is(screen, JUPITER_RUN, dec["values"], "δ error", dec["nside"]))
    screen.locator(".gaiarel-results-nside select").select_option("16")
    dec16 = map_values(server, JUPITER_RUN, "dec_uas", 16)
    until(lambda: assert_map_is(screen, JUPITER_RUN, dec16["values"], "δ error", 16))
    equatorial = screen.evaluate(MAP_CELLS_JS, f"{JUPITER_RUN}:")["pixel"]
    screen.locator(".gaiarel-results-frame select").select_option("ecliptic")
    until(lambda: assert_map_is(screen, JUPITER_RUN, dec16["values"], "δ error", 16, "ecliptic"))
    assert screen.evaluate(MAP_CELLS_JS, f"{JUPITER_RUN}:")["pixel"] != equatorial  # the cells were re-projected
    select_option(screen, ".gaiarel-results-minus select", SATURN_RUN)
    difference = dec16["values"] - map_values(server, SATURN_RUN, "dec_uas", 16)["values"]
    until(lambda: assert_map_is(screen, JUPITER_RUN, difference, "δ error", 16))
    assert "minus" in map_title(screen, JUPITER_RUN)
    assert "parameter=dec_uas" in screen.url and "nside=16" in screen.url and "frame=ecliptic" in screen.url


def boxes(page):
    drawn = [d for d in page.evaluate(FIGURE_DATA_JS, "Errors across runs") if "median_value" in d]
    assert drawn, "no box plot drawn"
    return drawn[0]  # the boxes, whiskers and medians share one source


def test_results_box_plots_follow_a_compare_edit(screen, server):
    open_dashboard(screen, server.url, f"?tab=results&run={JUPITER_RUN}", ready=".gaiarel-sky-map canvas")

    def assert_boxes_are_the_compared_runs():
        compared = screen.locator(".gaiarel-results-compare .choices__inner .choices__item").all_inner_texts()
        ids = [label.replace("Remove item", "").strip().split(" · ")[-1] for label in compared]
        data = boxes(screen)
        assert len(data["factor"]) == 5 * len(ids) > 0, (data["factor"], ids)
        for factor, median, q3 in zip(data["factor"], data["median_value"], data["q3_value"], strict=False):
            parameter = next(p for p in compute.PARAMETER_NAMES if compute.parameter_label(p) == factor[0])
            run_id = next(i for i in ids if factor[1] in (i, compute.run_name(api(server, f"/runs/{i}"))))
            summary = api(server, f"/runs/{run_id}/stats")["parameters"][parameter]
            assert median == pytest.approx(summary["median"], rel=1e-12, abs=1e-15)
            assert q3 == pytest.approx(summary["q3"], rel=1e-12, abs=1e-15)
        return ids

    before = until(assert_boxes_are_the_compared_runs)
    screen.locator(".gaiarel-results-compare .choices__button").first.click()
    after = until(lambda: (ids := assert_boxes_are_the_compared_runs()) != before and ids or pytest.fail("no edit"))
    assert len(after) == len(before) - 1


# --- Track and Encounter -------------------------------------------------------------------------------------

def inputs(page, prefix, names):
    return {name: float(page.locator(f".gaiarel-{prefix}-{name.replace('_', '-')} input").input_value())
            for name in names}


def set_input(page, selector, value):
    field = page.locator(f"{selector} input")
    field.fill(str(value))
    field.press("Enter")


def url_query(page) -> dict:
    return {key: values[0] for key, values in urllib.parse.parse_qs(urllib.parse.urlparse(page.url).query).items()}


TRACK_NUMBERS = ("ra", "dec", "parallax", "pmra", "pmdec", "epoch", "start", "end", "step_days")
# One change of each Track input (the Sun scenario's values changed).
TRACK_CHANGES = (("parallax", 40.0), ("pmra", 500.0), ("pmdec", -700.0), ("epoch", 2019.0), ("start", 2018.5),
                 ("end", 2020.0), ("ra", 25.0), ("dec", 30.0), ("step_days", 2.0))


def assert_track_is(page, server, query):
    doc = api(server, "/track", **query)
    offsets = compute.track_offsets(doc)
    drawn = [d for d in page.evaluate(FIGURE_DATA_JS, "Track of k and n") if d.get("x")]
    assert len(drawn) >= 2, drawn
    for data, name in zip(drawn[:2], ("k", "n"), strict=False):
        assert len(data["x"]) == len(offsets[name][0]), (name, len(data["x"]), len(offsets[name][0]))
        np.testing.assert_allclose(data["x"], offsets[name][0], atol=DRAWN_TOLERANCE_MAS, err_msg=name)
        np.testing.assert_allclose(data["y"], offsets[name][1], atol=DRAWN_TOLERANCE_MAS, err_msg=name)
    summary = text(page, "track-summary")
    assert_shows(summary, len(doc["t_jd"]), "samples")
    assert_shows(summary, max(doc["deflection_mas"]), "max |n - k|")


def change_each_input(page, prefix, changes, numbers, assert_page):
    """Change each input in turn (a number typed, or a choice); after each, the widget and the URL hold the new
    value and the page shows what the API computes for all the inputs shown (`assert_page(query)`)."""
    for name, value in changes:
        selector = f".gaiarel-{prefix}-{name.replace('_', '-')}"
        if isinstance(value, float):
            set_input(page, selector, value)
        elif isinstance(value, list):  # a MultiChoice: add the choice
            page.locator(f"{selector} .choices").click()
            page.locator(f"{selector} .choices__item--choice", has_text=value[-1]).first.click()
            page.keyboard.press("Escape")
        else:
            page.locator(f"{selector} select").select_option(value)

        def check(name=name, value=value):
            query = url_query(page)
            shown = inputs(page, prefix, numbers)
            if isinstance(value, float):
                assert shown[name] == value and float(query.get(f"{prefix}_{name}", "nan")) == value, (name, page.url)
            elif isinstance(value, list):
                assert ast.literal_eval(query.get(f"{prefix}_{name}", "[]")) == value, (name, page.url)
            else:
                assert query.get(f"{prefix}_{name}") == value, (name, page.url)
            return assert_page(shown, query)

        until(check)


def track_query(shown, query):
    return {**shown, "bodies": ",".join(ast.literal_eval(query.get("track_bodies", "['sun']")))}


def test_each_track_input_redraws_the_track_and_is_in_the_url(screen, server, browser):
    open_dashboard(screen, server.url)
    change_each_input(screen, "track", [*TRACK_CHANGES, ("bodies", ["sun", "jupiter"])], TRACK_NUMBERS,
                      lambda shown, query: assert_track_is(screen, server, track_query(shown, query)))
    shared = url_query(screen)
    other = browser.new_context(viewport={"width": 1280, "height": 720}).new_page()
    try:  # the shared URL reproduces the page
        other.goto(screen.url)
        other.locator(".gaiarel-track-summary", has_text="samples").wait_for(timeout=LOAD_TIMEOUT_MS)
        until(lambda: assert_track_is(other, server, track_query(inputs(other, "track", TRACK_NUMBERS), shared)))
        assert inputs(other, "track", TRACK_NUMBERS) == inputs(screen, "track", TRACK_NUMBERS)
    finally:
        other.context.close()


ENCOUNTER_NUMBERS = ("tc", "eps_ra", "eps_dec", "parallax", "pmra", "pmdec", "epoch", "start", "end")
ENCOUNTER_CHANGES = (("parallax", 10.0), ("pmra", 300.0), ("pmdec", 200.0), ("epoch", 2015.0), ("start", 2014.2),
                     ("end", 2015.0), ("tc", 2014.5), ("eps_ra", 30.0), ("eps_dec", -20.0), ("body", "saturn"))


def assert_encounter_is(page, server, query):
    doc = api(server, "/encounter", **query)
    summary = text(page, "encounter-summary")
    for key in ("psi_tc_arcsec", "deflection_tc_mas", "peak_deflection_mas", "days_above_1mas", "days_above_0p1mas"):
        assert_shows(summary, doc[key], key)
    assert_shows(summary, doc["source"]["ra_deg"], "source α")
    assert_shows(summary, doc["source"]["dec_deg"], "source δ")
    assert query["body"] in summary, summary


def test_each_encounter_input_redraws_the_encounter_and_is_in_the_url(screen, server):
    open_dashboard(screen, server.url, "?tab=encounter", ready=".gaiarel-encounter-plot canvas")
    change_each_input(screen, "encounter", ENCOUNTER_CHANGES, ENCOUNTER_NUMBERS, lambda shown, query:
                      assert_encounter_is(screen, server, {**shown, "body": query.get("encounter_body", "jupiter")}))


def test_a_source_opened_from_results_fills_the_track_form(screen, server):
    open_dashboard(screen, server.url, f"?tab=results&run={JUPITER_RUN}", ready=".gaiarel-sky-map canvas")
    first = api(server, f"/runs/{JUPITER_RUN}/errors", limit=1)["columns"]["source_id"][0]
    lookup = screen.locator(".gaiarel-results-lookup input")
    lookup.fill(str(first))
    lookup.press("Enter")
    screen.locator(".gaiarel-sources-table .slick-row").first.wait_for(timeout=REDRAW_TIMEOUT_MS)
    screen.locator(".gaiarel-sources-table .slick-row .slick-cell").first.click()
    source = api(server, f"/runs/{JUPITER_RUN}/sources/{first}")
    expected = {"ra": source["ra_deg"], "dec": source["dec_deg"], "parallax": source["parallax_mas"],
                "pmra": source["pmra_mas_yr"], "pmdec": source["pmdec_mas_yr"], "epoch": source["epoch_jyear"],
                "start": source["start_jyear"], "end": source["end_jyear"]}

    def check():
        shown = inputs(screen, "track", TRACK_NUMBERS)
        for name, value in expected.items():
            assert shown[name] == pytest.approx(value, rel=1e-9), (name, shown[name], value)
        bodies = url_query(screen).get("track_bodies", "")
        assert ast.literal_eval(bodies) == ["jupiter"], bodies  # the body the run left out
        assert_track_is(screen, server, {**shown, "bodies": "jupiter"})

    until(check, LOAD_TIMEOUT_MS / 1000)


# --- Runs and Which effects matter ---------------------------------------------------------------------------

def assert_runs_table_is(page, server, run_id=None):
    """The rendered rows of the runs table: each row's status, progress and open link are the API's."""
    runs = {run["id"]: run for run in api(server, "/runs", limit=1000)["data"]}
    rendered = table(page, "status")
    heads = rendered["heads"]
    ids = [row[heads.index("id")] for row in rendered["rows"]]
    if run_id is not None:
        assert run_id in ids, ids
    for row, links in zip(rendered["rows"], rendered["links"], strict=False):
        run = runs[row[heads.index("id")]]
        assert row[heads.index("status")] == run["status"], (row, run["status"])
        if run["status"] == "done":
            assert links == [compute.results_link(run["id"])], (row, links)
            assert row[heads.index("progress")] == "100 %", row
        else:
            assert links == [], (row, links)


def test_the_runs_table_follows_a_run_from_queued_to_done(screen, server):
    open_dashboard(screen, server.url, "?tab=runs", ready=".gaiarel-runs-table .slick-row")
    until(lambda: assert_runs_table_is(screen, server))
    with server.client() as client:
        created = client.post("/api/runs", json={"sources": 1000, "catalog": "uniform", "end": "2014-07-01T00:00"})
        assert created.status_code == 202, created.text
        run_id = created.json()["id"]
        until(lambda: assert_runs_table_is(screen, server, run_id))
        assert wait_status(client, run_id, ("done", "failed"), timeout_s=120)["status"] == "done"

    def done_in_table():
        assert_runs_table_is(screen, server, run_id)
        heads, rows = table(screen, "status")["heads"], table(screen, "status")["rows"]
        assert [row[heads.index("status")] for row in rows if row[heads.index("id")] == run_id] == ["done"]

    until(done_in_table)
    open_tab(screen, "Results")
    select_option(screen, ".gaiarel-results-run select", run_id)
    stats = api(server, f"/runs/{run_id}/stats")
    until(lambda: assert_summary_is(screen, run_id, stats))
    until(lambda: assert_e_table_is(screen, stats))


def test_the_effects_table_is_the_study_with_the_zero_point_removed_or_kept(screen, server):
    open_dashboard(screen, server.url, "?tab=effects", ready=".gaiarel-effects-table .slick-row")
    (study,) = [s for s in api(server, "/studies")["data"] if s["status"] == "done"]
    rows = {row["label"]: row for row in api(server, f"/studies/{study['id']}")["table"]["rows"]}

    def check(key):
        rendered = table(screen, "truncation")
        assert len(rendered["rows"]) >= 10
        for cells in rendered["rows"]:
            for cell, value in zip(cells[1:], rows[cells[0]][key], strict=False):
                assert_shows(cell, value, f"{cells[0]} {key}")

    until(lambda: check("E_percent"))
    screen.locator(".gaiarel-effects-zero-point select").select_option("kept")
    until(lambda: check("E_percent_raw"))
    assert url_query(screen).get("effects_zero_point") == "kept"
