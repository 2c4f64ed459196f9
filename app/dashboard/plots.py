"""Plot: Bokeh figures built once per session and redrawn by replacing their data (no server needed to build
or test them).

Each plot class owns a figure and its ColumnDataSources; `update(...)` sets new data and ranges, so a redraw
sends the browser only the changed columns. Sky-plane plots have a fixed frame (pixels) and ranges from
`compute.equal_scale_ranges`: one data unit per pixel on both axes, East to the left. Colours: k black and n
red; bodies from a fixed categorical palette; sky maps on a diverging palette symmetric about zero. Legends
sit outside the data (below the frame).
"""

import math

import colorcet
import numpy as np
from bokeh.events import SelectionGeometry, Tap
from bokeh.models import (
    Arrow,
    BoxSelectTool,
    ColorBar,
    ColumnDataSource,
    CustomJS,
    CustomJSHover,
    DataTable,
    FactorRange,
    FixedTicker,
    HoverTool,
    HTMLTemplateFormatter,
    Label,
    Legend,
    LegendItem,
    LinearColorMapper,
    NumberFormatter,
    Range1d,
    ScientificFormatter,
    TableColumn,
    TapTool,
    VeeHead,
)
from bokeh.plotting import figure

from app.dashboard import compute, skyraster
from core.vocabulary import PARAMETERS

K_COLOUR, N_COLOUR = "black", "red"
BODY_PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22",
                "#17becf", "#d62728")
MAP_PALETTE = colorcet.coolwarm
GALACTIC_COLOUR = "#7b3294"
# Map cells: no source (empty pixel), |value| below the run's numerical floor, and the sky's outside.
EMPTY_COLOUR, BELOW_FLOOR_COLOUR = "#5a5a5a", "#c7e9c0"
# Frames (px) of the sky-plane plots and the curves; the sky map's frame is 2:1 like the projection.
SKY_FRAME = (360, 300)
CURVE_FRAME = (380, 240)
MAP_FRAME = (720, 360)
TOOLS = "pan,wheel_zoom,box_zoom,reset,save"
# Hover: numbers with 4 significant digits.
PRINTF = "printf"


def _figure(title, x_label, y_label, frame, **kwargs):
    fig = figure(title=title, frame_width=frame[0], frame_height=frame[1], tools=TOOLS, toolbar_location="above",
                 x_axis_label=x_label, y_axis_label=y_label, **kwargs)
    fig.toolbar.logo = None
    return fig


def _legend_below(fig, items):
    legend = Legend(items=[LegendItem(label=label, renderers=renderers) for label, renderers in items],
                    orientation="horizontal", click_policy="hide", spacing=12)
    fig.add_layout(legend, "below")
    return legend


def _set_ranges(fig, ranges):
    (x_left, x_right), (y_bottom, y_top) = ranges
    fig.x_range.update(start=x_left, end=x_right)
    fig.y_range.update(start=y_bottom, end=y_top)


def _sky_plane_figure(title, x_label, y_label):
    return _figure(title, x_label, y_label, SKY_FRAME, x_range=Range1d(1, -1), y_range=Range1d(-1, 1))


class TrackPlot:
    """k (black) and n (red) as Delta alpha*, Delta delta (mas) from k at mid-period, equal scale, East left."""

    def __init__(self):
        self.figure = _sky_plane_figure("Track of k and n (equal scale, East to the left)",
                                        "Δα* [mas] (East ←)", "Δδ [mas] (North ↑)")
        self.k, self.n = ColumnDataSource({"x": [], "y": [], "t": []}), ColumnDataSource({"x": [], "y": [], "t": []})
        k = self.figure.line("x", "y", source=self.k, color=K_COLOUR, line_width=1.5)
        n = self.figure.line("x", "y", source=self.n, color=N_COLOUR, line_width=1.5)
        _legend_below(self.figure, [("k (coordinate direction)", [k]), ("n (observed, deflected)", [n])])
        self.figure.add_tools(HoverTool(renderers=[k, n], tooltips=[
            ("t", "@t{0.000} yr"), ("Δα*, Δδ", "@x{0.000}, @y{0.000} mas")]))

    def update(self, offsets: dict):
        for source, name in ((self.k, "k"), (self.n, "n")):
            source.data = {"x": offsets[name][0], "y": offsets[name][1], "t": offsets["t_jyear"]}
        x = np.r_[offsets["k"][0], offsets["n"][0]]
        y = np.r_[offsets["k"][1], offsets["n"][1]]
        _set_ranges(self.figure, compute.equal_scale_ranges(x, y, *SKY_FRAME))


class LogCurvesPlot:
    """Curves (one per body) on logarithmic axes: deflection [mas] against x."""

    def __init__(self, title, x_label, logx=False, x_unit=""):
        self.figure = _figure(title, x_label, "deflection [mas]", CURVE_FRAME, y_axis_type="log",
                              x_axis_type="log" if logx else "linear", x_range=Range1d(1, 10), y_range=Range1d(1, 10))
        self.logx = logx
        self.source = ColumnDataSource({"xs": [], "ys": [], "body": [], "colour": []})
        lines = self.figure.multi_line("xs", "ys", source=self.source, color="colour", line_width=1.5,
                                       legend_field="body")
        self.figure.add_layout(self.figure.legend[0], "below")
        self.figure.legend.orientation = "horizontal"
        self.figure.add_tools(HoverTool(renderers=[lines], tooltips=[
            ("body", "@body"), ("x", f"$x{{0.000}} {x_unit}"), ("deflection", "$y{0.0000} mas")]))

    def update(self, curves: dict[str, tuple]):
        """curves: {body: (x, deflection_mas)}; non-positive values are left out (log axes)."""
        xs, ys = [], []
        for x, y in curves.values():
            x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
            keep = (y > 0) & np.isfinite(x)
            xs.append(x[keep])
            ys.append(y[keep])
        bodies = list(curves)
        self.source.data = {"xs": xs, "ys": ys, "body": bodies,
                            "colour": [BODY_PALETTE[i % len(BODY_PALETTE)] for i in range(len(bodies))]}
        x, y = np.concatenate(xs or [[]]), np.concatenate(ys or [[]])
        x = x[x > 0] if self.logx else x
        if x.size and y.size:  # explicit ranges: empty log axes with automatic ranges fail to lay out
            self.figure.x_range.update(start=float(x.min()), end=float(x.max()))
            self.figure.y_range.update(start=float(y.min()) / 1.5, end=float(y.max()) * 1.5)


def body_curves(doc: dict, x_of) -> dict:
    """{body: (x_of(body, series), deflection_mas)} of a track or encounter document."""
    return {body: (x_of(body, series), series["deflection_mas"]) for body, series in doc["per_body"].items()}


class DeflectionEllipsePlot:
    """The pure deflection n - k around t_c in (Delta alpha*, Delta delta) mas: the curve, ticks labelled
    t - t_c, a star at t_c and an arrow from the origin toward the body (the deflection points away from it)."""

    def __init__(self):
        self.figure = _sky_plane_figure("Deflection n − k around t_c (equal scale, East to the left)",
                                        "Δα* of n − k [mas] (East ←)", "Δδ of n − k [mas] (North ↑)")
        self.curve = ColumnDataSource({"x": [], "y": [], "dt": []})
        self.ticks = ColumnDataSource({"x": [], "y": [], "dt": [], "text": []})
        self.tc = ColumnDataSource({"x": [], "y": []})
        self.arrow_source = ColumnDataSource({"x0": [], "y0": [], "x1": [], "y1": []})
        line = self.figure.line("x", "y", source=self.curve, color=N_COLOUR, line_width=1.5)
        ticks = self.figure.scatter("x", "y", source=self.ticks, size=6, color="black")
        self.figure.text("x", "y", "text", source=self.ticks, text_font_size="9px", x_offset=5, y_offset=-2)
        star = self.figure.scatter("x", "y", source=self.tc, marker="star", size=14, color="#d9a441",
                                   line_color="black")
        self.arrow = Arrow(end=VeeHead(size=10, fill_color="#8a5a00", line_color="#8a5a00"), x_start="x0",
                           y_start="y0", x_end="x1", y_end="y1", source=self.arrow_source, line_color="#8a5a00",
                           line_width=2)
        self.figure.add_layout(self.arrow)
        self.arrow_label = Label(x=0, y=0, text="", text_font_size="10px", text_color="#8a5a00", x_offset=4)
        self.figure.add_layout(self.arrow_label)
        self.origin = self.figure.scatter([0.0], [0.0], marker="cross", size=10, color="gray")
        _legend_below(self.figure, [("n − k", [line]), ("t − t_c ticks", [ticks]), ("at t_c", [star]),
                                    ("k (origin)", [self.origin])])
        self.figure.add_tools(HoverTool(renderers=[line], tooltips=[
            ("t − t_c", "@dt{0.000} d"), ("n − k", "@x{0.0000}, @y{0.0000} mas")]))

    def update(self, window: dict, ticks: dict, toward_body: tuple[float, float], body: str):
        """window and ticks from compute.encounter_window / time_ticks; toward_body: (east, north) direction
        from the source to the body's centre at t_c (any length)."""
        x, y = window["deflection"]
        self.curve.data = {"x": x, "y": y, "dt": window["dt_days"]}
        self.ticks.data = ticks
        at_tc = int(np.argmin(np.abs(window["dt_days"]))) if x.size else None
        self.tc.data = {"x": [x[at_tc]], "y": [y[at_tc]]} if at_tc is not None else {"x": [], "y": []}
        extent = float(np.nanmax(np.hypot(x, y))) if x.size else 1.0
        direction = np.asarray(toward_body, dtype=np.float64)
        direction = direction / (np.linalg.norm(direction) or 1.0) * 0.6 * extent
        self.arrow_source.data = {"x0": [0.0], "y0": [0.0], "x1": [direction[0]], "y1": [direction[1]]}
        self.arrow_label.update(x=float(direction[0]), y=float(direction[1]), text=f"toward {body}")
        _set_ranges(self.figure, compute.equal_scale_ranges(np.r_[x, 0.0, direction[0]], np.r_[y, 0.0, direction[1]],
                                                            *SKY_FRAME))


class GeometryPlot:
    """The sky at t_c to scale (arcsec from the source, East to the left): the body's disc, the circle of
    radius psi(t_c) around its centre and the source at the origin."""

    def __init__(self):
        self.figure = _sky_plane_figure("Geometry at t_c (equal scale, East to the left)",
                                        "Δα* [arcsec] from the source (East ←)", "Δδ [arcsec] (North ↑)")
        self.disc = ColumnDataSource({"x": [], "y": []})
        self.psi = ColumnDataSource({"x": [], "y": []})
        disc = self.figure.patch("x", "y", source=self.disc, fill_color="#d9a441", line_color="#8a5a00",
                                 fill_alpha=0.8)
        psi = self.figure.line("x", "y", source=self.psi, color="gray", line_dash="dashed")
        source = self.figure.scatter([0.0], [0.0], marker="star", size=12, color=K_COLOUR)
        self.legend = _legend_below(self.figure, [("body disc", [disc]), ("ψ(t_c)", [psi]), ("source", [source])])

    def update(self, doc: dict, eps_ra_arcsec: float, eps_dec_arcsec: float):
        radius, psi = doc["body_radius_tc_arcsec"], doc["psi_tc_arcsec"]
        disc_x, disc_y = compute.circle(eps_ra_arcsec, eps_dec_arcsec, radius)
        psi_x, psi_y = compute.circle(eps_ra_arcsec, eps_dec_arcsec, psi)
        self.disc.data = {"x": disc_x, "y": disc_y}
        self.psi.data = {"x": psi_x, "y": psi_y}
        self.legend.items[0].label = {"value": f"{doc['body']} (R = {radius:.2f}\")"}
        self.legend.items[1].label = {"value": f"ψ(t_c) = {psi:.2f}\""}
        _set_ranges(self.figure, compute.equal_scale_ranges(np.r_[psi_x, 0.0], np.r_[psi_y, 0.0], *SKY_FRAME))


class HistogramPlot:
    """|error| on logarithmic bins (the stats.json grid folded at zero), counts of positive errors stacked on
    those of negative ones; the central bin |error| < floor is stated in the title, not drawn."""

    def __init__(self, parameter: str):
        self.parameter = parameter
        self.figure = _figure(compute.PARAMETER_NAMES[parameter], f"|{compute.parameter_label(parameter)}|",
                              "sources per bin (5 / decade)", (210, 140), x_axis_type="log",
                              x_range=Range1d(1e-3, 1e3), y_range=Range1d(0, 1))
        self.source = ColumnDataSource({"left": [], "right": [], "negative": [], "total": []})
        negative = self.figure.quad(left="left", right="right", bottom=0, top="negative", source=self.source,
                                    fill_color="#dd8452", line_color="white")
        positive = self.figure.quad(left="left", right="right", bottom="negative", top="total", source=self.source,
                                    fill_color="#4c72b0", line_color="white")
        _legend_below(self.figure, [("error < 0", [negative]), ("error > 0", [positive])])
        self.figure.add_tools(HoverTool(renderers=[negative, positive], tooltips=[
            ("|error|", "@left{%.3g} .. @right{%.3g}"), ("negative", "@negative"), ("all", "@total")],
            formatters={"@left": PRINTF, "@right": PRINTF}))

    def update(self, histogram: dict | None):
        """Draw a stats.json histogram; None (a run without one) empties the plot."""
        if histogram is None:
            self.source.data = {name: [] for name in self.source.data}
            self.figure.xaxis.axis_label = f"|{compute.parameter_label(self.parameter)}|; no histogram in this run"
            return
        folded = compute.folded_histogram(histogram)
        occupied = np.flatnonzero(folded["positive"] + folded["negative"] > 0)
        keep = slice(occupied[0], occupied[-1] + 1) if occupied.size else slice(0, 0)
        total = folded["negative"] + folded["positive"]
        self.source.data = {"left": folded["left"][keep], "right": folded["right"][keep],
                            "negative": folded["negative"][keep], "total": total[keep]}
        if occupied.size:  # explicit ranges: an empty log axis with automatic ranges never lays out
            self.figure.x_range.update(start=folded["left"][keep][0], end=folded["right"][keep][-1])
            self.figure.y_range.update(start=0.0, end=1.05 * float(total.max()))
        self.figure.xaxis.axis_label = (f"|{compute.parameter_label(self.parameter)}|; {folded['below_floor']} "
                                        f"below {folded['floor']:g} not drawn")


# JavaScript: the (lon, lat) in deg under the cursor of a sky map (inverse of the Hammer-Aitoff projection with
# longitude increasing to the left), '' outside the sky.
_CURSOR_ANGLES_JS = """
const x = special_vars.x, y = special_vars.y;
if (x * x / 8 + y * y / 2 > 1) return "outside the sky";
const z = Math.sqrt(1 - (x / 4) ** 2 - (y / 2) ** 2);
let lon = 2 * Math.atan2(-z * x, 2 * (2 * z * z - 1)) * 180 / Math.PI;
if (lon < 0) lon += 360;
const lat = Math.asin(z * y) * 180 / Math.PI;
return lon.toFixed(2) + "°, " + lat.toFixed(2) + "°";
"""


class SkyMapPlot:
    """A HEALPix map as one image of the Hammer-Aitoff projection (longitude to the left), the graticule, its
    labels and the other frame's great circle above the pixels, and a colour bar naming quantity and unit.

    Hover gives the pixel, the cursor's coordinates, the pixel's value and its number of sources. A tap or a
    box selection calls `on_select(pixels)` with the RING pixels under it."""

    def __init__(self, on_select=None):
        half_w, half_h = skyraster.HALF_WIDTH, skyraster.HALF_HEIGHT
        x_span = 2 * half_w + 0.7
        y_half = 0.5 * x_span * MAP_FRAME[1] / MAP_FRAME[0]
        self.figure = figure(frame_width=MAP_FRAME[0], frame_height=MAP_FRAME[1],
                             x_range=Range1d(-half_w - 0.6, half_w + 0.1), y_range=Range1d(-y_half, y_half),
                             tools="pan,wheel_zoom,reset,save", toolbar_location="above",
                             title="sky map")
        self.figure.toolbar.logo = None
        self.figure.axis.visible = False
        self.figure.grid.visible = False
        self.nside, self.frame, self._raster_key, self._counts = None, "equatorial", None, None
        self.mapper = LinearColorMapper(palette=MAP_PALETTE, low=-1, high=1, nan_color=EMPTY_COLOUR,
                                        low_color=BELOW_FLOOR_COLOUR)
        self.source = ColumnDataSource({"image": [], "value": [], "count": [], "pixel": []})
        self.image = self.figure.image("image", x=-half_w, y=-half_h, dw=2 * half_w, dh=2 * half_h, source=self.source,
                                       color_mapper=self.mapper, name="pixels")
        outside = np.linspace(0, 2 * np.pi, 361)
        self.figure.multi_polygons(  # white outside the ellipse, above the image's corners
            xs=[[[[-4, 4, 4, -4], list(half_w * np.cos(outside))]]],
            ys=[[[[-2, -2, 2, 2], list(half_h * np.sin(outside))]]],
            fill_color="white", line_color=None)
        self.graticule = ColumnDataSource(skyraster.graticule_lines())
        self.figure.multi_line("xs", "ys", source=self.graticule, color="#222222", line_alpha=0.45, line_width=0.8)
        self.reference = ColumnDataSource({"x": [], "y": []})
        reference = self.figure.line("x", "y", source=self.reference, color="black", line_dash="dashed", line_width=1.5)
        self.labels = ColumnDataSource({"x": [], "y": [], "text": [], "align": []})
        self.figure.text("x", "y", "text", source=self.labels, text_font_size="10px", text_align="align",
                         text_baseline="middle", background_fill_color="white", background_fill_alpha=0.7,
                         x_offset=2)
        self.galactic = ColumnDataSource({"x": [], "y": []})
        galactic = self.figure.line("x", "y", source=self.galactic, color=GALACTIC_COLOUR, line_dash="dotted",
                                    line_width=2)
        self.legend = _legend_below(self.figure, [("ecliptic", [reference]), ("Galactic plane", [galactic])])
        self.colour_bar = ColorBar(color_mapper=self.mapper, height=12, title="", title_text_font_size="11px",
                                   orientation="horizontal")
        self.figure.add_layout(self.colour_bar, "below")
        self.hover = HoverTool(renderers=[self.image], tooltips=[
            ("pixel", "@pixel"), ("α, δ", "$x{custom}"), ("value", "@value{%.4g}"), ("sources", "@count")],
            formatters={"$x": CustomJSHover(code=_CURSOR_ANGLES_JS), "@value": PRINTF})
        self.figure.add_tools(self.hover)
        self.figure.add_tools(TapTool(renderers=[self.image]), BoxSelectTool(renderers=[self.image]))
        self.on_select = on_select
        self.figure.on_event(Tap, self._tapped)
        self.figure.on_event(SelectionGeometry, self._box_selected)
        self.set_frame("equatorial")

    def set_frame(self, frame: str):
        self.frame = frame
        name, x, y = skyraster.reference_line(frame)
        self.reference.data = {"x": x, "y": y}
        self.legend.items[0].label = {"value": name}
        self.galactic.data = dict(zip(("x", "y"), skyraster.galactic_plane(frame), strict=True))
        self.labels.data = skyraster.graticule_labels(frame)
        tooltips = list(self.hover.tooltips)
        tooltips[1] = ("α, δ" if frame == "equatorial" else "λ, β", tooltips[1][1])  # the cursor's coordinates
        self.hover.tooltips = tooltips

    def update(self, arrays: dict, title: str, quantity: str, frame: str):
        """arrays from compute.sky_map_arrays (or difference_map); quantity names what the values are with its
        unit, e.g. 'mean parallax error [µas]'."""
        if frame != self.frame:
            self.set_frame(frame)
        images = skyraster.rasterise(arrays["values"], arrays["counts"], arrays["nside"], frame)
        limit = compute.symmetric_limit(arrays["values"], arrays["floor"])
        self.mapper.update(low=-limit, high=limit)
        columns = {"image": [compute.colour_values(images["value"], limit, arrays["floor"]).astype(np.float32)],
                   "value": [images["value"]]}
        if (arrays["nside"], frame) == self._raster_key and np.array_equal(self._counts, arrays["counts"]):
            self.source.data.update(columns)  # same cells and counts: only the changed columns are sent
        else:
            self.source.data = {**columns, "count": [images["count"]], "pixel": [images["pixel"]]}
        self.nside, self._raster_key, self._counts = arrays["nside"], (arrays["nside"], frame), arrays["counts"]
        floor = f"; green: |value| < floor {arrays['floor']:.1e}" if arrays["floor"] > 0 else ""
        self.colour_bar.title = f"{quantity} (clipped at ±{limit:.3g}){floor}; dark grey: no source"
        self.figure.title.text = title

    def _tapped(self, event):
        if self.nside is None or self.on_select is None:
            return
        pixel = skyraster.pixel_at(event.x, event.y, self.nside, self.frame)
        if pixel is not None:
            self.on_select([pixel])

    def _box_selected(self, event):
        geometry = event.geometry
        if self.nside is None or self.on_select is None or geometry.get("type") != "rect" or not event.final:
            return
        pixels = skyraster.pixels_in_box(geometry["x0"], geometry["x1"], geometry["y0"], geometry["y1"], self.nside,
                                         self.frame)
        if pixels.size:
            self.on_select(pixels.tolist())


class BoxPlot:
    """Per parameter and run, one horizontal box: q1..q3, median bar, whiskers min..max, on a symmetric-log
    axis (linear within +-0.001, logarithmic beyond: errors span from solver noise to mas). Rows grouped by
    parameter, so the run names stay readable at any number of runs."""

    ROW_PX = 13

    def __init__(self):
        self.figure = figure(y_range=FactorRange(), frame_width=560, frame_height=200, toolbar_location="above",
                             tools="pan,wheel_zoom,reset,save", x_axis_label="error [µas or µas/yr] (symmetric log)",
                             title="Errors across runs (box q1–q3, red bar median, whiskers min–max)")
        self.figure.toolbar.logo = None
        self.source = ColumnDataSource({key: [] for key in ("factor", "q1", "median", "q3", "min", "max", "q1_value",
                                                            "median_value", "q3_value", "min_value", "max_value")})
        self.figure.segment("min", "factor", "max", "factor", source=self.source, color="black")
        boxes = self.figure.hbar("factor", 0.6, "q1", "q3", source=self.source, fill_color="#9ecae1",
                                 line_color="black")
        self.figure.scatter("median", "factor", source=self.source, marker="dash", angle=np.pi / 2, size=12,
                            color="#d62728", line_width=2)
        self.figure.yaxis.major_label_text_font_size = "9px"
        self.figure.yaxis.group_label_orientation = "vertical"
        self.figure.add_tools(HoverTool(renderers=[boxes], tooltips=[
            ("", "@factor"), ("min", "@min_value{%.4g}"), ("q1", "@q1_value{%.4g}"), ("median", "@median_value{%.4g}"),
            ("q3", "@q3_value{%.4g}"), ("max", "@max_value{%.4g}")],
            formatters={f"@{key}_value": PRINTF for key in ("min", "q1", "median", "q3", "max")}))

    def update(self, stats_by_run: dict[str, dict], names: dict[str, str]):
        rows = compute.boxplot_rows(stats_by_run, names)
        transformed = {key: compute.symlog(rows[key]) for key in ("q1", "median", "q3", "min", "max")}
        self.figure.y_range.factors = rows["factor"][::-1]  # the first parameter and run at the top
        self.source.data = {"factor": rows["factor"], **transformed,
                            **{f"{key}_value": rows[key] for key in transformed}}
        limit = float(np.max(np.abs([rows["min"], rows["max"]]))) if rows["factor"] else 1.0
        ticks = compute.symlog_ticks(limit)
        self.figure.xaxis.ticker = FixedTicker(ticks=[position for position, _ in ticks])
        self.figure.xaxis.major_label_overrides = {position: label for position, label in ticks}
        self.figure.frame_height = max(200, self.ROW_PX * len(rows["factor"]))


class ECurvesPlot:
    """E% against kappa (log) for several runs, e.g. solver and analytic."""

    def __init__(self):
        self.figure = _figure("E%(κ): share of sources with an error above κ", "κ [µas or µas/yr]", "E% [%]",
                              CURVE_FRAME, x_axis_type="log", x_range=Range1d(0.05, 100.0), y_range=Range1d(0.0, 100.0))
        self.source = ColumnDataSource({"xs": [], "ys": [], "label": [], "colour": []})
        self.figure.multi_line("xs", "ys", source=self.source, color="colour", line_width=2, legend_field="label")
        self.figure.add_layout(self.figure.legend[0], "below")
        self.figure.legend.orientation = "horizontal"

    def update(self, stats_by_label: dict[str, dict]):
        labels = list(stats_by_label)
        self.source.data = {"xs": [s["kappa"] for s in stats_by_label.values()],
                            "ys": [[np.nan if e is None else e for e in s["E_percent"]]
                                   for s in stats_by_label.values()],
                            "label": labels,
                            "colour": [BODY_PALETTE[i % len(BODY_PALETTE)] for i in range(len(labels))]}


LINK_TEMPLATE = '<% if (value) { %><a href="<%= value %>" target="_self">open</a><% } %>'
# A cell coloured by its row's flag field: above the threshold, within it, no value.
ABOVE_CELL_COLOUR, WITHIN_CELL_COLOUR = "#f6c9bd", "#d3ebcd"


def threshold_formatter(flag: str) -> HTMLTemplateFormatter:
    """The cell's text on a background from the row's `flag` field (1 above the threshold, 0 within, -1 none)."""
    return HTMLTemplateFormatter(template=(
        f'<span style="display:block;padding:0 4px;background:<%= {flag} > 0 ? "{ABOVE_CELL_COLOUR}" : '
        f'({flag} < 0 ? "transparent" : "{WITHIN_CELL_COLOUR}") %>"><%= value %></span>'))


def data_table(columns: dict, widths: dict | None = None, links=(), number_format="0.0000", height=260,
               width=760, titles: dict | None = None, formatters: dict | None = None, hidden=(),
               **kwargs) -> tuple[DataTable, ColumnDataSource]:
    """A Bokeh DataTable of `columns` ({name: values}); columns in `links` render their value as a link,
    `titles` and `formatters` replace a column's name and its formatter (by default from its first value);
    `hidden` columns are in the source (for the formatters' templates) but not shown."""
    widths, titles, formatters = widths or {}, titles or {}, formatters or {}
    source = ColumnDataSource(columns)
    table_columns = []
    for name, values in columns.items():
        if name in hidden:
            continue
        if name in formatters:
            formatter = formatters[name]
        elif name in links:
            formatter = HTMLTemplateFormatter(template=LINK_TEMPLATE)
        elif len(values) and isinstance(values[0], float | np.floating):
            formatter = NumberFormatter(format=number_format)
        else:
            formatter = None
        spec = {"field": name, "title": titles.get(name, name), "width": widths.get(name, 90)}
        table_columns.append(TableColumn(**spec, formatter=formatter) if formatter else TableColumn(**spec))
    return _table(source, table_columns, width=width, height=height, **kwargs), source


# BokehJS redraws a DataTable's rows only when its CDSView changes, and the view changes only when the number of
# rows does (its indices are compared by value): new data of the same length (another run's six E% values, a run
# going from running to done) would leave the old cells on screen. This emits the view's change on every new data.
_REDRAW_ROWS_JS = "view.change.emit()"


def _table(source: ColumnDataSource, columns: list[TableColumn], **kwargs) -> DataTable:
    """A DataTable of `source` whose rendered rows follow every change of the source's data."""
    table = DataTable(source=source, columns=columns, index_position=None, reorderable=False, **kwargs)
    source.js_on_change("data", CustomJS(args={"view": table.view}, code=_REDRAW_ROWS_JS))
    return table


SOURCE_COLUMNS = ("source_id", "ra_deg", "dec_deg", *PARAMETERS)


def source_table() -> tuple[DataTable, ColumnDataSource]:
    """The sources of a selected pixel with their five errors; clicking a row selects it."""
    source = ColumnDataSource({name: [] for name in SOURCE_COLUMNS})
    titles = {"source_id": "source_id", "ra_deg": "α [deg]", "dec_deg": "δ [deg]",
              **{name: compute.parameter_label(name) for name in PARAMETERS}}
    columns = [TableColumn(field=name, title=titles[name], width=95 if name in PARAMETERS else 80,
                           formatter=NumberFormatter(format="0.0000")) for name in SOURCE_COLUMNS[1:]]
    columns.insert(0, TableColumn(field="source_id", title="source_id", width=90))
    return _table(source, columns, width=760, height=220), source


# Which bodies: the selected set in the ranking table, the greedy steps, the cross section over time.
SELECTED_TEMPLATE = (f'<% if (value === "{compute.SELECTED}") {{ %><b style="color:#1a7f37">✔ {compute.SELECTED}</b>'
                     f'<% }} else {{ %><span style="color:#777">{compute.LEFT_OUT}</span><% }} %>')
WITHIN_COLOUR, ABOVE_COLOUR, LIMIT_COLOUR = "#4c9a5a", "#dd8452", "#d62728"


def _scientific(precision=3):
    return ScientificFormatter(precision=precision, nan_format="")


def ranking_table() -> tuple[DataTable, ColumnDataSource]:
    """The candidates by E%(E) alone (compute.ranking_rows), the selected set marked in the first column."""
    columns = {"model": [], "body": [], "gm_km3_s2": [], "E_percent": [], "max_abs_error_uas": [], "borderline": []}
    return data_table(columns, height=56, width=680,
                      titles={"model": "model", "gm_km3_s2": "GM [km³/s²]", "E_percent": "E%(E) alone [%]",
                              "max_abs_error_uas": "max |error| [µas]"},
                      widths={"model": 120, "body": 90, "gm_km3_s2": 110, "E_percent": 140, "max_abs_error_uas": 120},
                      formatters={"model": HTMLTemplateFormatter(template=SELECTED_TEMPLATE),
                                  "gm_km3_s2": _scientific(), "E_percent": NumberFormatter(format="0.000"),
                                  "max_abs_error_uas": _scientific()})


def confirmation_table() -> tuple[DataTable, ColumnDataSource]:
    """The borderline candidates: analytic and global-solve E%(E) at the same n (compute.confirmation_rows)."""
    columns = {"body": [], "sources": [], "analytic_E_percent": [], "solve_E_percent": [], "agree": []}
    return data_table(columns, height=56, width=520,
                      titles={"analytic_E_percent": "analytic E%(E) [%]", "solve_E_percent": "global solve E%(E) [%]"},
                      widths={"analytic_E_percent": 130, "solve_E_percent": 150},
                      formatters={"analytic_E_percent": NumberFormatter(format="0.000"),
                                  "solve_E_percent": NumberFormatter(format="0.000")})


class SelectionStepsPlot:
    """E%(E) of the bodies left out after each greedy step (bars on a logarithmic axis: green within the
    limit, orange above it), each bar labelled, and the limit 100 F as a dashed line. A zero is drawn as an
    empty bar at the axis floor, labelled '0 %'."""

    def __init__(self):
        self.figure = _figure("E% of the bodies left out after each greedy step",
                              "body put into the model (greedy order)", "E%(E) of the bodies left out [%]",
                              (420, 240), x_range=FactorRange(factors=[compute.NO_BODY_IN_THE_MODEL]),
                              y_axis_type="log",
                              y_range=Range1d(0.01, 200))
        self.source = ColumnDataSource({"step": [], "E_percent_left": [], "top": [], "colour": [], "label": []})
        self.bars = self.figure.vbar(x="step", top="top", bottom=0.01, width=0.7, source=self.source,
                                     fill_color="colour", line_color="black")
        self.figure.text(x="step", y="top", text="label", source=self.source, text_align="center",
                         text_baseline="bottom", text_font_size="10px", y_offset=-2)
        self.limit = ColumnDataSource({"y": []})
        limit = self.figure.hspan(y="y", source=self.limit, line_color=LIMIT_COLOUR, line_dash="dashed", line_width=2)
        self.legend = _legend_below(self.figure, [("limit 100·F", [limit])])
        self.figure.add_tools(HoverTool(renderers=[self.bars], tooltips=[
            ("after", "@step"), ("E% left", "@E_percent_left{%.4g} %")], formatters={"@E_percent_left": PRINTF}))

    def update(self, doc: dict):
        rows = compute.step_rows(doc)
        limit = doc["limit_percent"]
        values = np.asarray(rows["E_percent_left"], dtype=np.float64)
        positive = values[values > 0]
        floor = 10.0 ** math.floor(math.log10(min([limit, *positive]) / 3))
        self.figure.x_range.factors = rows["step"]
        self.bars.glyph.bottom = floor
        self.source.data = {"step": rows["step"], "E_percent_left": values, "top": np.maximum(values, floor),
                            "colour": [WITHIN_COLOUR if within else ABOVE_COLOUR for within in rows["within_limit"]],
                            "label": [compute.percent_text(value) for value in values]}
        self.figure.y_range.update(start=floor, end=10.0 ** math.ceil(math.log10(max(values.max(), limit) * 3)))
        self.limit.data = {"y": [limit]}
        self.legend.items[0].label = {"value": f"limit 100·F = {compute.percent_text(limit)}"}
        self.figure.title.text = f"{compute.accuracy_text(doc)} of the bodies left out after each greedy step"


class CrossSectionPlots:
    """A body's 2 m / |x_oB| (the deflection 90° from it) and the radius ψ_L of the cap where its deflection
    reaches the level, against the date; the two figures share the time axis."""

    # Until the first answer: the nominal mission, in ms since 1970 (explicit ranges: an empty figure with
    # automatic ranges never finishes its layout).
    EMPTY_DATES_MS = (1388534400000.0, 1546300800000.0)

    def __init__(self):
        self.deflection = _figure("2 m / d: the deflection 90° from the body", "date (TDB)", "2 m / d [µas]",
                                  CURVE_FRAME, x_axis_type="datetime", x_range=Range1d(*self.EMPTY_DATES_MS),
                                  y_range=Range1d(0, 1))
        self.cap = _figure("cap radius ψ_L (deflection ≥ L inside)", "date (TDB)", "ψ_L [deg]", CURVE_FRAME,
                           x_axis_type="datetime", x_range=self.deflection.x_range, y_range=Range1d(0, 1))
        self.source = ColumnDataSource({"t": [], "two_m_over_d_uas": [], "cap_radius_deg": []})
        for fig, column, label, unit in ((self.deflection, "two_m_over_d_uas", "2 m / d", "µas"),
                                         (self.cap, "cap_radius_deg", "ψ_L", "deg")):
            line = fig.line("t", column, source=self.source, color=BODY_PALETTE[0], line_width=1.5)
            fig.add_tools(HoverTool(renderers=[line], mode="vline", tooltips=[
                ("date", "@t{%F}"), (label, f"@{column}{{%.4g}} {unit}")],
                formatters={"@t": "datetime", f"@{column}": PRINTF}))
        self.figures = (self.deflection, self.cap)

    def update(self, doc: dict):
        series = doc["series"]
        t = compute.jd_to_unix_ms(series["t_jd"])
        self.source.data = {"t": t, "two_m_over_d_uas": series["two_m_over_d_uas"],
                            "cap_radius_deg": series["cap_radius_deg"]}
        self.deflection.x_range.update(start=float(t[0]), end=float(t[-1]))
        for fig, column in ((self.deflection, "two_m_over_d_uas"), (self.cap, "cap_radius_deg")):
            fig.y_range.update(**compute.padded_range(series[column]))
        self.deflection.title.text = f"{doc['body']}: 2 m / d, the deflection 90° from it"
        self.cap.title.text = f"{doc['body']}: cap radius ψ_L where the deflection ≥ {doc['level_uas']:g} µas"
