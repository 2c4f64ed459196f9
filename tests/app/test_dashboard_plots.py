"""Dashboard stages without a server: compute (documents -> arrays), skyraster (HEALPix -> image), plots (Bokeh
figures redrawn by data), the run form and the pages' texts."""

import asyncio
from concurrent.futures import ThreadPoolExecutor

import healpy as hp
import numpy as np
import pytest
from bokeh.models import HoverTool

from app.dashboard import compute, plots, skyraster
from app.dashboard.collect import ApiError, download_links, problem_message
from app.dashboard.pages import RunForm, encounter_summary, solver_text, zero_point_text
from core.physics.constants import OBLIQUITY_J2000_RAD
from core.physics.encounter import encounter, track
from core.products.skymap import hammer_aitoff
from core.products.stats import PARAMETERS, error_statistics, histograms


@pytest.fixture(scope="module")
def sun_track():
    """docs/physics.md, section Sun track (Sun and Jupiter, 5-day steps)."""
    return track(19.834, 34.678, 100.0, 68.0, -57.0, 2018.0, 2018.0, 2021.0, step_days=5.0, bodies=("sun", "jupiter"))


@pytest.fixture(scope="module")
def jupiter_encounter():
    """docs/physics.md, section Jupiter encounter."""
    return encounter("jupiter", 2014.4, 18.0, 18.0, 92.3, 34.0, -21.0, 2014.0, 2014.0, 2017.0, step_days=5.0)


def _stats(scale, seed=0, n=500):
    errors = np.random.default_rng(seed).normal(0.0, scale, (n, 5))
    return {"config": {"missing": ["jupiter"]}, "n_sources": n, **error_statistics(errors)}


def _units_per_pixel(fig, frame):
    """(x, y) data units per frame pixel of a figure with explicit ranges and frame size."""
    return (abs(fig.x_range.end - fig.x_range.start) / frame[0], abs(fig.y_range.end - fig.y_range.start) / frame[1])


def _assert_sky_plane(fig, frame):
    """Equal scale on both axes and East (increasing x) to the left: start (left edge) > end."""
    assert (fig.frame_width, fig.frame_height) == frame
    x_scale, y_scale = _units_per_pixel(fig, frame)
    assert x_scale == pytest.approx(y_scale, rel=1e-12)
    assert fig.x_range.start > fig.x_range.end


def test_track_offsets_are_relative_to_k_at_mid_period(sun_track):
    offsets = compute.track_offsets(sun_track)
    (reference,) = np.flatnonzero((offsets["k"][0] == 0.0) & (offsets["k"][1] == 0.0))
    assert abs(offsets["t_jyear"][reference] - 2019.5) <= 5.0 / 365.25  # the sample nearest mid-period
    separation = np.hypot(offsets["n"][0] - offsets["k"][0], offsets["n"][1] - offsets["k"][1])
    np.testing.assert_allclose(separation, sun_track["deflection_mas"], rtol=1e-3, atol=1e-6)
    assert abs(offsets["t_jyear"][0] - 2018.0) < 1e-9


def test_track_plot_is_equal_scale_east_left_and_covers_the_track(sun_track):
    offsets = compute.track_offsets(sun_track)
    plot = plots.TrackPlot()
    plot.update(offsets)
    _assert_sky_plane(plot.figure, plots.SKY_FRAME)
    np.testing.assert_array_equal(plot.n.data["x"], offsets["n"][0])
    x_right, x_left = plot.figure.x_range.end, plot.figure.x_range.start
    assert x_right < offsets["k"][0].min() and offsets["k"][0].max() < x_left
    assert plot.figure.y_range.start < offsets["n"][1].min() and offsets["n"][1].max() < plot.figure.y_range.end
    colours = [r.glyph.line_color for r in plot.figure.renderers]
    assert colours == ["black", "red"]
    assert all(legend in plot.figure.below for legend in plot.figure.legend)  # outside the data


def test_equal_scale_ranges_match_any_frame():
    x, y = np.array([0.0, 10.0]), np.array([-1.0, 1.0])
    for frame in ((360, 300), (500, 100), (100, 500)):
        (left, right), (bottom, top) = compute.equal_scale_ranges(x, y, *frame)
        assert (left - right) / frame[0] == pytest.approx((top - bottom) / frame[1])
        assert right < 0.0 and left > 10.0 and bottom < -1.0 and top > 1.0


def test_the_deflection_is_n_minus_k_and_points_away_from_the_body(jupiter_encounter):
    window = compute.encounter_window(jupiter_encounter, 4.0)
    dx, dy = window["deflection"]
    np.testing.assert_allclose(np.hypot(dx, dy), window["deflection_mas"], rtol=1e-3)
    at_tc = int(np.argmin(np.abs(window["dt_days"])))
    assert np.hypot(dx[at_tc], dy[at_tc]) == pytest.approx(jupiter_encounter["deflection_tc_mas"], rel=1e-3)
    cosine = (dx[at_tc] * 18.0 + dy[at_tc] * 18.0) / (np.hypot(dx[at_tc], dy[at_tc]) * np.hypot(18.0, 18.0))
    assert cosine < -0.99  # the body is at (+18", +18"): the source appears pushed away from it


def test_time_ticks_lie_on_the_curve_and_name_t_c(jupiter_encounter):
    window = compute.encounter_window(jupiter_encounter, 4.0)
    ticks = compute.time_ticks(window, 4.0)
    assert "t_c" in ticks["text"] and 3 <= len(ticks["dt"]) <= 20
    for t, x, y in zip(ticks["dt"], ticks["x"], ticks["y"], strict=False):
        nearest = int(np.argmin(np.abs(window["dt_days"] - t)))
        assert abs(window["dt_days"][nearest] - t) < 2e-3  # the fine 1e-3 d sampling around t_c
        assert np.hypot(x - window["deflection"][0][nearest], y - window["deflection"][1][nearest]) < 0.05
    labelled = [text for text in ticks["text"] if text]
    assert all(text == "t_c" or text.endswith(" d") for text in labelled)


def test_ellipse_and_geometry_plots_are_sky_planes(jupiter_encounter):
    window = compute.encounter_window(jupiter_encounter, 4.0)
    ellipse = plots.DeflectionEllipsePlot()
    ellipse.update(window, compute.time_ticks(window, 4.0), (18.0, 18.0), "jupiter")
    _assert_sky_plane(ellipse.figure, plots.SKY_FRAME)
    arrow = ellipse.arrow_source.data
    assert arrow["x1"][0] > 0 and arrow["y1"][0] > 0 and arrow["x1"][0] == pytest.approx(arrow["y1"][0])
    assert ellipse.tc.data["x"][0] == pytest.approx(window["deflection"][0][np.argmin(np.abs(window["dt_days"]))])
    geometry = plots.GeometryPlot()
    geometry.update(jupiter_encounter, 18.0, 18.0)
    _assert_sky_plane(geometry.figure, plots.SKY_FRAME)
    radius = np.hypot(np.asarray(geometry.disc.data["x"]) - 18.0, np.asarray(geometry.disc.data["y"]) - 18.0)
    np.testing.assert_allclose(radius, jupiter_encounter["body_radius_tc_arcsec"], rtol=1e-12)


def test_log_curves_have_one_line_per_body(sun_track):
    plot = plots.LogCurvesPlot("t", "t [yr]")
    t = compute.julian_years(sun_track["t_jd"])
    plot.update(plots.body_curves(sun_track, lambda body, series: t))
    assert plot.source.data["body"] == ["sun", "jupiter"]
    np.testing.assert_array_equal(plot.source.data["ys"][1], sun_track["per_body"]["jupiter"]["deflection_mas"])
    assert plot.figure.y_range.start > 0


def test_encounter_summary_states_clipped_durations_as_lower_bounds(jupiter_encounter):
    plain = encounter_summary(jupiter_encounter)
    assert "above 0.1 mas for ≥" not in plain
    clipped = encounter_summary({**jupiter_encounter, "window_clipped": {"days_above_0p1mas": True,
                                                                         "days_above_1mas": False}})
    assert f"above 0.1 mas for ≥ {jupiter_encounter['days_above_0p1mas']:.2f} d" in clipped
    assert f"above 1 mas for {jupiter_encounter['days_above_1mas']:.2f} d" in clipped


def test_inverse_hammer_aitoff_inverts_the_projection():
    rng = np.random.default_rng(3)
    lon = rng.uniform(-np.pi + 1e-6, np.pi - 1e-6, 1000)
    lat = np.arcsin(rng.uniform(-1, 1, 1000))
    back_lon, back_lat = skyraster.inverse_hammer_aitoff(*hammer_aitoff(lon, lat))
    np.testing.assert_allclose(back_lon, lon, atol=1e-9)
    np.testing.assert_allclose(back_lat, lat, atol=1e-9)
    assert np.isnan(skyraster.inverse_hammer_aitoff(2.8, 1.0)[0])  # outside the ellipse


def test_ecliptic_frame_conversions():
    ra, dec = skyraster.to_equatorial(0.0, np.pi / 2, "ecliptic")  # the north ecliptic pole
    assert np.degrees(ra) == pytest.approx(270.0) and dec == pytest.approx(np.pi / 2 - OBLIQUITY_J2000_RAD)
    rng = np.random.default_rng(4)
    lon, lat = rng.uniform(0, 2 * np.pi, 100), np.arcsin(rng.uniform(-1, 1, 100))
    back = skyraster.from_equatorial(*skyraster.to_equatorial(lon, lat, "ecliptic"), "ecliptic")
    np.testing.assert_allclose(back, (lon, lat), atol=1e-12)


@pytest.mark.parametrize("frame", skyraster.FRAMES)
def test_each_pixel_centre_falls_in_a_cell_of_that_pixel(frame):
    nside = 8
    image = skyraster.pixel_image(nside, frame)
    theta, phi = hp.pix2ang(nside, np.arange(hp.nside2npix(nside)))
    lon, lat = skyraster.from_equatorial(phi, 0.5 * np.pi - theta, frame)
    x, y = hammer_aitoff(lon, lat)
    column = np.clip(((x / skyraster.HALF_WIDTH + 1) / 2 * skyraster.RASTER_WIDTH).astype(int), 0,
                     skyraster.RASTER_WIDTH - 1)
    row = np.clip(((y / skyraster.HALF_HEIGHT + 1) / 2 * skyraster.RASTER_HEIGHT).astype(int), 0,
                  skyraster.RASTER_HEIGHT - 1)
    assert np.mean(image[row, column] == np.arange(hp.nside2npix(nside))) > 0.99
    assert (image[0, 0], image[-1, -1]) == (-1, -1)  # the corners are outside the sky


def test_rasterise_marks_empty_pixels_and_keeps_counts():
    nside = 4
    values = np.arange(hp.nside2npix(nside), dtype=np.float64)
    values[::5] = np.nan
    counts = np.where(np.isfinite(values), 3, 0)
    images = skyraster.rasterise(values, counts, nside, "equatorial")
    inside = images["pixel"] >= 0
    np.testing.assert_array_equal(images["value"][inside], values[images["pixel"][inside]].astype(np.float32))
    assert np.all(np.isnan(images["value"][~inside]))
    np.testing.assert_array_equal(images["count"][inside], counts[images["pixel"][inside]])


def test_pixel_selection_under_a_point_and_a_box():
    nside = 16
    pixel = 1234
    theta, phi = hp.pix2ang(nside, pixel)
    x, y = hammer_aitoff(phi, 0.5 * np.pi - theta)
    assert skyraster.pixel_at(x, y, nside, "equatorial") == pixel
    assert skyraster.pixel_at(2.8, 1.3, nside, "equatorial") is None
    box = skyraster.pixels_in_box(x - 0.1, x + 0.1, y - 0.05, y + 0.05, nside, "equatorial")
    assert pixel in box and box.size > 1


def test_graticule_and_labels_for_both_frames():
    lines = skyraster.graticule_lines()
    assert len(lines["xs"]) == 5 + 11 + 1  # parallels, meridians, outline
    assert all(np.all(np.asarray(x)[np.isfinite(x)] ** 2 / 8 + np.asarray(y)[np.isfinite(y)] ** 2 / 2 <= 1 + 1e-9)
               for x, y in zip(lines["xs"], lines["ys"], strict=False))
    labels = skyraster.graticule_labels("equatorial")
    assert "α 0°" in labels["text"] and "δ +60°" in labels["text"] and "180°" not in labels["text"]
    assert "β -30°" in skyraster.graticule_labels("ecliptic")["text"]
    name, x, y = skyraster.reference_line("ecliptic")
    assert name == "celestial equator" and np.nanmax(np.abs(y)) > 0.3


@pytest.mark.parametrize("frame", ["equatorial", "ecliptic"])
def test_the_galactic_plane_line_is_b_zero_in_healpy_galactic_frame(frame):
    x, y = skyraster.galactic_plane(frame)
    keep = np.isfinite(x)
    lon, lat = skyraster.inverse_hammer_aitoff(x[keep], y[keep])
    ra, dec = skyraster.to_equatorial(lon, lat, frame)
    l_deg, b_deg = hp.Rotator(coord=["C", "G"])(np.degrees(ra), np.degrees(dec), lonlat=True)  # independent
    assert np.max(np.abs(b_deg)) < 1e-3  # deg: the pole's constants to 1e-5 deg, the projection's round trip
    assert np.ptp(np.mod(l_deg, 360.0)) > 350.0  # the whole circle


def test_folded_histogram_is_the_histogram_of_the_absolute_error():
    errors = np.random.default_rng(1).normal(0, 5, (3000, 5))
    histogram = histograms(errors)["dec_uas"]
    folded = compute.folded_histogram(histogram)
    assert folded["positive"].sum() + folded["negative"].sum() + folded["below_floor"] == 3000
    np.testing.assert_allclose(np.log10(folded["right"] / folded["left"]), 0.2)  # 5 bins per decade
    column = errors[:, PARAMETERS.index("dec_uas")]
    edges = np.r_[folded["left"], folded["right"][-1]]
    np.testing.assert_array_equal(folded["positive"], np.histogram(column[column > 0], edges)[0])
    np.testing.assert_array_equal(folded["negative"], np.histogram(-column[column < 0], edges)[0])


def test_histogram_plot_stacks_positive_on_negative():
    stats = _stats(3.0)
    plot = plots.HistogramPlot("parallax_uas")
    plot.update(stats["histograms"]["parallax_uas"])
    data = plot.source.data
    folded = compute.folded_histogram(stats["histograms"]["parallax_uas"])
    assert np.sum(data["total"]) == folded["positive"].sum() + folded["negative"].sum()
    assert np.all(np.asarray(data["negative"]) <= np.asarray(data["total"]))
    assert plot.figure.x_scale.__class__.__name__ == "LogScale" and "µas" in plot.figure.xaxis[0].axis_label


def _map_doc(nside=8, seed=2):
    values = np.random.default_rng(seed).normal(0.0, 2.0, hp.nside2npix(nside))
    values[::3] = np.nan
    values[5] = -40.0  # an outlier: the colour scale is clipped symmetrically at the 99th percentile
    values[7] = 1e-6  # below the floor
    counts = np.where(np.isfinite(values), 12, 0)
    return {"parameter": "dec_uas", "unit": "uas", "nside": nside, "ordering": "RING", "frame": "equatorial",
            "values": [None if np.isnan(v) else float(v) for v in values], "counts": counts.tolist(),
            "numerical_floor": 1e-4}, values


def test_sky_map_arrays_and_colour_values():
    doc, values = _map_doc()
    arrays = compute.sky_map_arrays(doc)
    np.testing.assert_array_equal(np.isnan(arrays["values"]), np.isnan(values))
    assert arrays["floor"] == 1e-4 and arrays["counts"][0] == 0 and arrays["counts"][1] == 12
    limit = compute.symmetric_limit(arrays["values"], arrays["floor"])
    colour = compute.colour_values(arrays["values"], limit, arrays["floor"])
    assert colour[5] == -limit and colour[7] < -limit and np.isnan(colour[0])
    legacy = compute.sky_map_arrays({"nside": 8, "values": doc["values"]})  # a map without counts
    assert legacy["floor"] == 0.0 and legacy["counts"][1] == -1 and legacy["counts"][0] == 0


def test_difference_map_needs_both_pixels():
    a = {"values": np.array([1.0, np.nan, 3.0]), "counts": np.array([2, 0, 5]), "nside": 1, "floor": 1e-4}
    b = {"values": np.array([0.5, 1.0, np.nan]), "counts": np.array([1, 1, 0]), "nside": 1, "floor": 2e-4}
    diff = compute.difference_map(a, b)
    np.testing.assert_array_equal(diff["values"], [0.5, np.nan, np.nan])
    assert diff["floor"] == 2e-4 and diff["counts"].tolist() == [2, 0, 0]
    with pytest.raises(ValueError, match="nside"):
        compute.difference_map(a, {**b, "nside": 2})


def test_default_nside_keeps_ten_sources_per_pixel():
    for n in (1000, 20000, 10**6):
        nside = compute.default_nside(n)
        assert n / hp.nside2npix(nside) >= compute.SOURCES_PER_PIXEL
        assert nside == 64 or n / hp.nside2npix(2 * nside) < compute.SOURCES_PER_PIXEL
    assert compute.default_nside(5) == 1


def test_sky_map_plot_is_one_image_with_hover_and_a_named_colour_bar():
    doc, values = _map_doc()
    selected = []
    plot = plots.SkyMapPlot(on_select=selected.append)
    plot.update(compute.sky_map_arrays(doc), "title", "mean δ error [µas] per pixel", "ecliptic")
    pixels = plot.source.data["pixel"][0]
    arrays = compute.sky_map_arrays(doc)
    plot.update({**arrays, "values": -arrays["values"]}, "title", "q", "ecliptic")  # same cells: new values only
    assert plot.source.data["pixel"][0] is pixels
    np.testing.assert_array_equal(plot.source.data["value"][0][pixels >= 0],
                                  -arrays["values"][pixels[pixels >= 0]].astype(np.float32))
    plot.update(arrays, "title", "mean δ error [µas] per pixel", "ecliptic")
    image = plot.source.data["image"][0]
    assert image.shape == (skyraster.RASTER_HEIGHT, skyraster.RASTER_WIDTH) and image.dtype == np.float32
    assert plot.mapper.low == -plot.mapper.high and plot.mapper.high < 40.0
    assert "mean δ error [µas] per pixel" in plot.colour_bar.title and "floor" in plot.colour_bar.title
    hover = [tool for tool in plot.figure.select(HoverTool) if plot.image in tool.renderers][0]
    assert [name for name, _ in hover.tooltips] == ["pixel", "λ, β", "value", "sources"]
    assert plot.legend.items[0].label.value == "celestial equator"
    renderers = plot.figure.renderers
    assert renderers.index(plot.image) < min(i for i, r in enumerate(renderers) if r is not plot.image)  # grid above

    class Tap:
        x, y = 0.0, 0.0

    plot._tapped(Tap())
    lon, lat = 0.0, 0.0
    ra, dec = skyraster.to_equatorial(lon, lat, "ecliptic")
    assert selected == [[int(hp.ang2pix(8, 0.5 * np.pi - dec, ra))]]

    class Box:
        final = True
        geometry = {"type": "rect", "x0": -0.2, "x1": 0.2, "y0": -0.1, "y1": 0.1}

    plot._box_selected(Box())
    assert selected[-1] == skyraster.pixels_in_box(-0.2, 0.2, -0.1, 0.1, 8, "ecliptic").tolist()
    assert selected[0][0] in selected[-1] and len(selected[-1]) > 1


def test_boxplots_across_runs_use_names_and_parameter_labels():
    by_run = {"truncations-jupiter": _stats(3.0), "truncations-saturn": _stats(0.5, seed=1)}
    names = {"truncations-jupiter": "no jupiter", "truncations-saturn": "no saturn"}
    rows = compute.boxplot_rows(by_run, names)
    assert rows["factor"][:2] == [("α* error [µas]", "no jupiter"), ("α* error [µas]", "no saturn")]
    assert rows["q3"][1] == by_run["truncations-saturn"]["parameters"]["ra_cosdec_uas"]["q3"]
    plot = plots.BoxPlot()
    plot.update(by_run, names)
    assert len(plot.figure.y_range.factors) == 10
    np.testing.assert_allclose(plot.source.data["median"], compute.symlog(rows["median"]))


def test_symlog_maps_the_histogram_grid_to_equal_bins():
    edges = np.array(histograms(np.random.default_rng(1).normal(0, 5, (300, 5)))["dec_uas"]["edges"])
    widths = np.diff(compute.symlog(edges))
    centre = len(widths) // 2
    assert widths[centre] == pytest.approx(2.0)
    np.testing.assert_allclose(np.delete(widths, centre), 0.2, rtol=1e-9)


def test_run_names_and_progress():
    assert compute.run_name({"name": "mine", "config": {}}) == "mine"
    five_years = {"start": "2014-01-01T00:00", "end": "2019-01-01T00:00"}
    assert compute.run_name({"config": {"missing": ["jupiter"], "sources": 10**6, **five_years}}) == \
        "no Jupiter, 1e6 sources, 5 yr"
    assert compute.run_name({"config": {"missing": [], "sources": 20000, "extra_deflectors": [{}]}}) == \
        "+ extra deflector (in the truth), 2e4 sources"
    assert compute.run_name({"config": {"missing": ["jupiter"], "model": "analytic", "sources": 1234}}) == \
        "no Jupiter, 1234 sources, analytic"
    assert compute.run_name({"config": {"missing": ["alpha-cen"], "sources": 10**6, **five_years}}) == \
        "+ alpha Cen (added to the truth), 1e6 sources, 5 yr"
    assert compute.run_name({"config": {"missing": ["relativistic-aberration"]}}) == "no relativistic aberration"
    assert compute.run_name({"config": {"missing": [], "start": "2014-01-01T00:00", "end": "2014-07-01T00:00"}}) == \
        "full model, 0.5 yr"
    running = {"status": "running", "stage": "solve", "iteration": 12, "stage_progress": 0.4, "elapsed_s": 62,
               "eta_s": 30.2}
    assert compute.progress_text(running) == "solve, PCG iteration 12, 40 % of the stage; elapsed 1 min 02 s, ETA 30 s"
    assert compute.progress_text({"status": "queued", "stage": None}) == "queued"
    rows = compute.runs_rows([{"id": "r1", "status": "done", "progress": 1.0, "config": {"missing": ["moon"]},
                               "created_at": "2026-12-15T08:43:26.391+00:00", "kind": "run"}])
    assert rows["results"] == ["?tab=results&run=r1"] and rows["name"] == ["no Moon"]


def test_study_rows_link_each_truncation_to_its_run():
    table = {"kappa": [0.1, 1.0], "n_sources": 10**6, "rows": [
        {"label": "jupiter", "E_percent": [98.0, 21.0], "E_percent_raw": [99.0, 22.5], "max_abs_error": 219.0,
         "parallax_zero_point_uas": -1.3, "run_id": "truncations-jupiter"},
        {"label": "moon", "E_percent": [0.5, None], "max_abs_error": None, "parallax_zero_point_uas": None}]}
    rows = compute.study_rows(table)
    assert rows["truncation"] == ["jupiter", "moon"] and rows["E% κ=1"] == ["21.00 %", "n/a"]
    assert rows["above_0"] == [1, 0] and rows["above_1"] == [1, -1]  # against 1 %; -1: no value, no colour
    assert rows["results"] == ["?tab=results&run=truncations-jupiter", ""]
    kept = compute.study_rows(table, "kept", threshold_percent=30.0)
    assert kept["E% κ=1"][0] == "22.50 %" and kept["above_0"][0] == 1 and kept["above_1"][0] == 0
    csv = compute.study_csv(table).splitlines()
    assert csv[0].startswith("truncation,E_percent_kappa_0.1,E_percent_kappa_1,E_percent_raw_kappa_0.1")
    assert csv[1] == "jupiter,98.0,21.0,99.0,22.5,219.0,-1.3" and csv[2] == "moon,0.5,,,,,"


def test_sources_in_pixels_and_nearest():
    columns = {"source_id": [1, 2, 3], "ra_deg": [10.0, 10.001, 200.0], "dec_deg": [5.0, 5.0, -40.0],
               **{f"d_{name}": [0.1, 0.2, 0.3] for name in PARAMETERS}}
    pixel = int(hp.ang2pix(16, np.radians(85.0), np.radians(10.0)))
    rows = compute.source_rows(columns, compute.in_pixels(columns, 16, [pixel]))
    assert rows["source_id"].tolist() == [1, 2] and rows["parallax_uas"].tolist() == [0.1, 0.2]
    index, separation = compute.nearest_row(columns, 200.0, -40.0001)
    assert index == 2 and separation == pytest.approx(0.36, abs=1e-3)


def test_comparison_rows_keep_units_apart():
    solver, analytic = _stats(2.0), _stats(1.0, seed=3)
    rows = compute.comparison_rows(solver, analytic)
    assert rows["statistic"][0] == "E% at κ = 0.1" and len(rows["statistic"]) == 6 + 10
    i = rows["statistic"].index("δ error std [µas]")
    std = {name: stats["parameters"]["dec_uas"]["std"] for name, stats in (("a", analytic), ("s", solver))}
    assert rows["ratio"][i] == pytest.approx(std["a"] / std["s"])
    assert "µα* error max |·| [µas/yr]" in rows["statistic"]


def test_solver_vs_analytic_pairs_runs_by_missing_effects():
    runs = [
        {"id": "a1", "status": "done", "config": {"model": "analytic", "missing": "jupiter"}},
        {"id": "a2", "status": "running", "config": {"model": "analytic", "missing": ["jupiter"]}},
        {"id": "s1", "status": "done", "config": {"missing": ["jupiter"]}},
        {"id": "s2", "status": "done", "config": {"missing": ["saturn"]}},
    ]
    assert [r["id"] for r in compute.counterpart_runs(runs[2], runs)] == ["a1"]
    assert [r["id"] for r in compute.counterpart_runs(runs[0], runs)] == ["s1"]
    assert compute.counterpart_runs(runs[3], runs) == []


def test_solver_vs_analytic_only_for_the_same_setup_else_says_why():
    setup = {"catalog": "uniform", "sources": 1000, "start": "2014-01-01T00:00", "end": "2019-01-01T00:00",
             "missing": ["jupiter"]}
    solver = {"id": "s", "status": "done", "config": setup}
    same = {"id": "a", "status": "done", "config": {**setup, "model": "analytic", "missing": "jupiter"}}
    other_n = {"id": "b", "status": "done", "config": {**setup, "model": "analytic", "sources": 2000}}
    assert compute.counterpart_runs(solver, [solver, same, other_n]) == [same]
    assert compute.counterpart_runs(solver, [solver, other_n]) == []
    assert compute.setup_differences(setup, other_n["config"]) == ["sources"]
    why = compute.nothing_to_compare_text(solver, [solver, other_n])
    assert "nothing to compare" in why and "`b`" in why and "differs in sources" in why
    assert compute.nothing_to_compare_text(solver, [solver]).endswith("no done analytic run.")


def test_e_percent_is_written_to_its_resolution_with_its_interval_where_the_run_has_one():
    assert compute.e_percent_text(98.7971, 10**6) == "98.80 %"
    assert compute.e_percent_text(0.0012, 10**6) == "0.0012 %"  # 12 sources of 1e6
    assert compute.e_percent_text(55.0481, 1000) == "55.0 %" and compute.e_percent_text(0.1, 1000) == "0.1 %"
    assert compute.e_percent_text(0.0, 10**6) == "0 %" and compute.e_percent_text(None, 10) == "n/a"
    assert compute.e_percent_text(98.8, 10**6, [98.6, 99.0]) == "98.80 % [98.6, 99.0]"
    stats = {"n_sources": 10**6, "kappa": [0.1, 1.0], "E_percent": [98.8, 0.0012], "E_percent_raw": [99.0, 0.0013]}
    rows = compute.e_percent_rows(stats)
    assert rows == {"kappa": ["0.1", "1"], "E_percent": ["98.80 %", "0.0012 %"],
                    "E_percent_raw": ["99.00 %", "0.0013 %"]}
    stats["E_percent_ci95"] = [[98.6, 99.0], [0.0008, 0.0017]]  # issue 22: shown where present, never invented
    assert compute.e_percent_rows(stats)["E_percent"] == ["98.80 % [98.6, 99.0]", "0.0012 % [0.0008, 0.0017]"]
    assert compute.e_percent_rows(stats)["E_percent_raw"] == ["99.00 %", "0.0013 %"]


def test_download_links_are_the_rest_endpoints():
    links = dict(download_links("jupiter", PARAMETERS))
    assert links["stats.json"] == "/api/runs/jupiter/stats"
    assert links["errors.csv"] == "/api/runs/jupiter/errors?format=csv"
    assert links["errors.votable"] == "/api/runs/jupiter/errors?format=votable"
    assert links["parallax_uas.fits"] == "/api/runs/jupiter/maps/parallax_uas?format=fits"


def test_problem_messages_name_the_field_once():
    problem = {"errors": [{"loc": ["query", "end"], "msg": "end: must be after start"},
                          {"loc": ["query", "ra"], "msg": "Input should be less than 360"}]}
    assert problem_message(problem) == "end: must be after start\nra: Input should be less than 360"
    assert problem_message({"detail": "no run 'x'"}) == "no run 'x'"


def _run(coroutine):
    """Run a coroutine to completion on its own loop (in a thread: Playwright may hold this thread's loop)."""
    with ThreadPoolExecutor(1) as pool:
        return pool.submit(asyncio.run, coroutine).result()


class _Client:
    """A stand-in for ApiClient.submit / submit_analytic: answers like the API."""

    def __init__(self, problem=None):
        self.problem, self.bodies = problem, []

    async def _answer(self, kind, body, token):
        self.bodies.append((kind, body, token))
        if self.problem:
            raise ApiError(422, self.problem)
        return {"id": "abc", "status": "queued"}

    async def submit(self, body, token=""):
        return await self._answer("solve", body, token)

    async def submit_analytic(self, body, token=""):
        return await self._answer("analytic", body, token)


def test_run_form_has_every_solve_option_and_shows_422_problems():
    from core.experiment.config import AnalyticConfig, RunConfig

    problem = {"status": 422, "detail": "invalid", "errors": [
        {"loc": ["body", "sources"], "msg": "Input should be greater than 0", "type": "greater_than"}]}
    form = RunForm(_Client(problem))
    assert set(form.fields["solve"]) == set(RunConfig.model_fields)
    assert set(form.fields["analytic"]) == set(AnalyticConfig.model_fields) - {"model"}
    form.fields["solve"]["sources"].value = 0
    assert _run(form.submit()) is None
    assert form.message.visible and "sources: Input should be greater than 0" in form.message.object
    assert form.client.bodies[0][1]["sources"] == 0
    ok = RunForm(_Client())
    ok.fields["solve"]["catalog"].value = "uniform"
    ok.fields["solve"]["extra_deflectors"].value = "mass_mjup=1000,x_au=0,y_au=0,z_au=100"
    ok.fields["solve"]["knot_seconds"].value = "1800"
    ok.name.value = "my run"
    assert _run(ok.submit()) == "abc"
    kind, body, _ = ok.client.bodies[0]
    assert kind == "solve" and body["catalog"] == "uniform" and body["extra_deflectors"][0]["z_au"] == 100.0
    assert body["knot_seconds"] == 1800.0 and body["name"] == "my run" and body["fix_attitude"] is False
    RunConfig(**{k: v for k, v in body.items() if k != "name"})  # the body is a valid solve config
    ok.kind.value = "analytic"
    assert _run(ok.submit()) == "abc" and ok.client.bodies[1][0] == "analytic"
    AnalyticConfig(**{k: v for k, v in ok.client.bodies[1][1].items() if k != "name"})
    bad = RunForm(_Client())
    bad.fields["solve"]["extra_deflectors"].value = "mass=1"
    assert _run(bad.submit()) is None and "Input not readable" in bad.message.object


@pytest.mark.parametrize(("stats", "text"), [
    ({"parallax_zero_point_uas": 1.5, "parallax_zero_point_note": "not removed: 1 sources, fewer than the 1000"},
     "parallax zero-point 1.5000 µas (not removed: 1 sources, fewer than the 1000)"),
    ({"parallax_zero_point_uas": -0.25}, "parallax zero-point -0.2500 µas"),  # a run written before the note
    ({}, "parallax zero-point n/a"),
])
def test_results_say_whether_the_zero_point_was_removed(stats, text):
    assert zero_point_text(stats) == text


def test_solver_line_warns_when_the_solve_stopped_at_its_cap():
    done = {"converged": True, "criterion_value_uas": 8e-5, "tolerance_uas": 1e-4, "iterations": 39,
            "convergence_criterion": "max |frame-free change|"}
    capped = {**done, "converged": False, "criterion_value_uas": 3e-3, "iterations": 200}
    assert solver_text(done).startswith("solver converged in 39 iterations") and "µas" in solver_text(done)
    assert solver_text(capped).startswith("**WARNING: the solver did NOT converge")
    assert "200 iterations" in solver_text(capped)
    assert solver_text({"E_percent": []}) == ""  # analytic runs have no solver record


class _RunsClient:
    """A stand-in for ApiClient's run list and DELETE: one running run until it is deleted."""

    def __init__(self):
        self.deleted = []
        self.listed = [{"id": "r1", "status": "running", "stage": "solve", "progress": 0.5, "iteration": 7,
                        "stage_progress": 0.2, "elapsed_s": 3.0, "eta_s": 9.0, "config": {"missing": ["moon"],
                        "sources": 1000}, "created_at": "2026-12-15T08:43:26", "kind": "run", "name": None}]

    async def runs(self):
        return self.listed

    async def delete_run(self, run_id, token=""):
        self.deleted.append(run_id)
        self.listed = []
        return {"id": run_id, "action": "cancelled"}


def test_runs_page_follows_active_runs_and_cancels_them():
    from app.dashboard.pages import RunList, RunsPage

    client = _RunsClient()
    run_list = RunList(client)
    page = RunsPage(client, run_list, RunForm(client))
    _run(run_list.poll())
    (row,) = page.progress.objects
    assert "PCG iteration 7" in row[0].object and "ETA 9 s" in row[0].object and row[1].value == 50
    assert page.source.data["progress"] == [compute.progress_text(client.listed[0])]
    _run(page._remove("r1"))
    assert client.deleted == ["r1"] and "cancelled" in page.message.object
    assert page.progress.objects[0].object == "No active runs." and page.source.data["id"] == []
