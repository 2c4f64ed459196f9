"""App: the dashboard's pages as param.Parameterized components whose inputs are parameters.

Each page collects its documents through `collect.ApiClient` (the REST API, in process), turns them into
arrays with `compute` and draws them with the long-lived plots of `plots` (a redraw replaces data only).
Callbacks are coroutines, so a page waiting for the API never blocks the server's event loop; while one runs
its plots are greyed and a busy note shows, and an answer superseded by a newer input is dropped.
Every page's inputs are mirrored in the URL query (`pn.state.location.sync`), so a view can be shared.
"""

import ast
import asyncio
import datetime as dt
import io
import json
import time

import numpy as np
import panel as pn
import param
from bokeh.models import NumberFormatter
from panel.io.state import set_curdoc

from app.dashboard import compute, plots
from app.dashboard.collect import ApiClient, ApiError, download_links
from app.dashboard.forms import ConfigForm
from app.dashboard.forms import css as _css
from core.experiment.config import AnalyticConfig, RunConfig
from core.experiment.cross_section import CrossSectionConfig
from core.experiment.selection import SelectionConfig
from core.products.compare import convergence_line
from core.vocabulary import CATALOG_NAMES, DEFAULT_BODIES, PARAMETERS

pn.extension(notifications=False)

RUNS_POLL_MS = 1000
ACTIVE = ("queued", "running")
TABS = ("track", "encounter", "runs", "results", "effects", "bodies")
NO_ACTIVE_RUNS = "No active runs."
AUTO = "auto"
# Sources listed for a selected pixel or box (the errors table is paged).
SOURCE_LIST_LIMIT = 1000
DAYS_PER_YEAR = 365.25
# config["observer"] of a run, in words (stats.json records it from issue 22 on).
OBSERVERS = {"lissajous-l2": "Gaia on a Lissajous orbit about L2", "sun-earth-line": "on the Sun-Earth line"}

HELP = {
    "E%": "E%(κ): the percentage of sources whose error exceeds κ in at least one of the five parameters "
          "(κ in µas for positions and parallax, µas/yr for proper motions).",
    "kappa": "κ: the error threshold of E%, 0.1 to 50 µas (or µas/yr).",
    "zero-point": "Parallax zero-point: a global parallax offset, one number for all sources, that a "
                  "truncated model can produce; Gaia calibrates it separately, so it is removed before E% is "
                  "computed unless the run keeps it (keep_parallax_zero_point). 'raw' values keep it.",
    "floor": "Numerical floor: the solver's noise level (the run's tolerance); values below it are not signal.",
}


def _error_alert(name):
    return pn.pane.Alert("", alert_type="danger", visible=False, css_classes=_css(name))


def _show(alert, text):
    alert.object, alert.visible = text, bool(text)


def _widgets(component, prefix, **types):
    """pn.Param widget specs: CSS class gaiarel-<prefix>-<name>, FloatInput / IntInput for numbers (not
    sliders) and the widget types given in `types`."""
    widgets = {}
    for name, parameter in list(component.param.objects().items())[1:]:
        spec = {"css_classes": _css(f"{prefix}-{name.replace('_', '-')}"), "width": 230}
        if isinstance(parameter, param.Number):
            spec["type"] = pn.widgets.IntInput if isinstance(parameter, param.Integer) else pn.widgets.FloatInput
        if name in types:
            spec["type"] = types[name]
        widgets[name] = spec
    return widgets


def _controls(component, names, title, prefix, **types):
    """The input widgets of `names`, in that order, under `title` (see `_widgets`)."""
    order = list(names)
    return pn.Param(component, parameters=order, name=title, width=260, widgets=_widgets(component, prefix, **types),
                    sort=lambda item: order.index(item[0]) if item[0] in order else -1)


def _bokeh(model, name=None, **kwargs):
    """A Bokeh pane; in a column, wrap it in its own pn.Row: Bokeh aligns the frames of plots sharing a
    column (a wide axis of one would push the others' frames out of their boxes)."""
    if name:  # on the model too: a pane's classes do not reach a table's element
        model.css_classes = [*model.css_classes, *_css(name)]
    return pn.pane.Bokeh(model, css_classes=_css(name) if name else [], **kwargs)


def _warnings_alert(name):
    return pn.pane.Alert("", alert_type="warning", visible=False, css_classes=_css(name))


def _warnings_text(doc: dict) -> str:
    """The core's physical-sanity warnings of a track or encounter document as a list ('' when none)."""
    return "\n".join(f"- **Warning:** {text}" for text in doc.get("warnings") or ())


async def on_document(document, fn, *args):
    """Run fn(*args) where Bokeh models may change: scheduled on the session's document (under its lock) in
    a server session, directly without one (tests). Async callbacks run outside the lock, so every change of
    a plot's data after an await goes through here."""
    if document is None or document.session_context is None:
        return fn(*args)
    done = asyncio.get_running_loop().create_future()

    def run():
        try:
            with set_curdoc(document):  # Panel renders what fn shows (a tab opened) for this session's resources
                done.set_result(fn(*args))
        except Exception as exc:  # handed to the awaiting coroutine
            done.set_exception(exc)

    document.add_next_tick_callback(run)
    return await done


class Session:
    """A page of one browser session: changes its models under the session's lock (`_apply`), greys its busy
    plots and shows `busy_note` (`_begin`) and drops answers superseded by newer input (`_stale`)."""

    _generation = 0

    def _bind(self):
        self.document = pn.state.curdoc
        self.busy_note = pn.pane.Markdown("⏳ *redrawing…*", visible=False, css_classes=_css("busy"), margin=(0, 10))

    async def _apply(self, fn, *args):
        return await on_document(getattr(self, "document", None), fn, *args)

    async def _begin(self, panes) -> int:
        """Grey `panes` and show the busy note; returns the token of this request."""
        self._generation += 1
        await self._apply(self._set_busy, panes, True)
        return self._generation

    def _stale(self, token: int) -> bool:
        return token != self._generation

    async def _end(self, token: int, panes, draw=None, *args):
        """Unless superseded: draw(*args) and ungrey the panes, in one document change."""
        if self._stale(token):
            return

        def finish():
            if draw is not None:
                draw(*args)
            self._set_busy(panes, False)

        await self._apply(finish)

    def _set_busy(self, panes, busy: bool):
        """Inline styles only (Panel's `loading` spinner would fetch its stylesheet from a CDN)."""
        self.busy_note.visible = busy
        for pane in panes:
            pane.styles = BUSY_STYLE if busy else IDLE_STYLE


BUSY_STYLE, IDLE_STYLE = {"opacity": "0.35", "transition": "opacity 0.2s"}, {"opacity": "1"}


def _query_value(text: str, parameter: param.Parameter):
    """A URL query value as Panel's location sync writes it: JSON (numbers, lists) or, once Panel has rewritten
    the query, a Python literal (['a', 'b']), else the plain string; for a text parameter always the string."""
    if isinstance(parameter, param.String):
        return text
    for parse in (json.loads, ast.literal_eval):
        try:
            return parse(text)
        except (ValueError, SyntaxError):
            pass
    return text


def _accepts(parameter: param.Parameter, value) -> bool:
    """Whether the parameter takes this value (a value of a hand-edited URL that it refuses is left out: the page
    opens with its default there instead of failing)."""
    try:
        parameter._validate(value)
    except (ValueError, TypeError):
        return False
    return True


def sync_url(component: param.Parameterized, mapping: dict[str, str]) -> None:
    """Mirror parameters in the URL query ({parameter: query name}); a shared URL restores them.

    The values in the session's own request are applied first, so that the page starts in the shared state
    before any default is chosen; then `pn.state.location.sync` keeps the address bar up to date."""
    args = pn.state.session_args or {}
    initial = {name: _query_value(args[query][0].decode(), component.param[name]) for name, query in mapping.items()
               if query in args}
    initial = {name: value for name, value in initial.items() if _accepts(component.param[name], value)}
    if initial:
        component.param.update(**initial)
    if pn.state.location is not None:
        pn.state.location.sync(component, mapping)


class SourceInputs(param.Parameterized):
    """A source's parallax and proper motion, their epoch and the period sampled (Julian epochs); the pages
    set their own defaults. No bounds here: the API validates, and its 422 names the field on the page."""

    parallax = param.Number(0.0, label="parallax ϖ [mas]", doc="parallax, mas")
    pmra = param.Number(0.0, label="µα* [mas/yr]", doc="proper motion in α cos δ, mas/yr")
    pmdec = param.Number(0.0, label="µδ [mas/yr]", doc="proper motion in δ, mas/yr")
    epoch = param.Number(2016.0, label="epoch [Julian yr]", doc="Julian epoch of the parameters")
    start = param.Number(2016.0, label="start [Julian yr]", doc="first sample, Julian epoch")
    end = param.Number(2017.0, label="end [Julian yr]", doc="last sample, Julian epoch, after start")


class TrackPage(Session, SourceInputs):
    """One source's path for k and n, and the deflection of each body (default: the Sun scenario)."""

    ra = param.Number(19.834, label="α [deg]", doc="right ascension at the epoch, deg (0..360)")
    dec = param.Number(34.678, label="δ [deg]", doc="declination at the epoch, deg (-90..90)")
    # the Sun scenario; each is re-declared as a parameter (a plain value here would shadow the inherited
    # parameter: no watcher, no URL sync)
    parallax, pmra, pmdec = param.Number(100.0), param.Number(68.0), param.Number(-57.0)
    epoch, start, end = param.Number(2018.0), param.Number(2018.0), param.Number(2021.0)
    step_days = param.Number(1.0, label="step [days]", doc="sampling step, days")
    bodies = param.ListSelector(default=["sun"], objects=list(DEFAULT_BODIES), label="deflecting bodies",
                                doc="bodies whose deflection is included in n")

    INPUTS = ("ra", "dec", "parallax", "pmra", "pmdec", "epoch", "start", "end", "step_days", "bodies")

    def __init__(self, client: ApiClient, **params):
        super().__init__(**params)
        self._bind()
        self.client = client
        self.alert = _error_alert("track-error")
        self.warnings = _warnings_alert("track-warnings")
        self.summary = pn.pane.Markdown("", css_classes=_css("track-summary"))
        self.track_plot = plots.TrackPlot()
        self.time_plot = plots.LogCurvesPlot("Deflection vs time", "t [Julian year]", x_unit="yr")
        self.psi_plot = plots.LogCurvesPlot("Deflection vs angular distance ψ", "ψ [deg]", logx=True, x_unit="deg")
        self.panes = [_bokeh(self.track_plot.figure, "track-plot"), _bokeh(self.time_plot.figure),
                      _bokeh(self.psi_plot.figure)]

    def query(self) -> dict:
        return {**{name: getattr(self, name) for name in self.INPUTS[:-1]}, "bodies": ",".join(self.bodies)}

    @param.depends(*INPUTS, watch=True)
    async def refresh(self):
        """Fetch the track and redraw (the API's validation problems are shown above the plots)."""
        token = await self._begin(self.panes)
        try:
            doc = await self.client.track(**self.query())
        except ApiError as exc:
            return await self._end(token, self.panes, _show, self.alert,
                                   f"**Track not computed** ({exc.status}):\n\n{exc}")
        await self._end(token, self.panes, self._draw, doc)

    def _draw(self, doc: dict):
        _show(self.alert, "")
        _show(self.warnings, _warnings_text(doc))
        t = compute.julian_years(doc["t_jd"])
        self.track_plot.update(compute.track_offsets(doc))
        self.time_plot.update(plots.body_curves(doc, lambda body, series: t))
        self.psi_plot.update(plots.body_curves(doc, lambda body, series: series["psi_deg"]))
        self.summary.object = (f"Source at α = {self.ra}°, δ = {self.dec}°; {len(doc['t_jd'])} samples; "
                               f"max |n − k| = {max(doc['deflection_mas']):.3f} mas")

    def panel(self):
        controls = _controls(self, self.INPUTS, "Source", "track", bodies=pn.widgets.MultiChoice)
        return pn.Row(controls, pn.Column(self.alert, self.warnings, self.summary, self.busy_note,
                                          pn.FlexBox(*self.panes),
                                          sizing_mode="stretch_width"), sizing_mode="stretch_width")


class EncounterPage(Session, SourceInputs):
    """A constructed close encounter with a body (default: Jupiter, docs/physics.md, section Jupiter encounter)."""

    body = param.Selector(default="jupiter", objects=list(DEFAULT_BODIES), doc="the deflecting body")
    tc = param.Number(2014.4, label="t_c [Julian yr]", doc="encounter time t_c, Julian epoch")
    eps_ra = param.Number(18.0, label="ε_α* [arcsec]", doc="offset of the body's centre from the source at t_c, "
                          "east, arcsec")
    eps_dec = param.Number(18.0, label="ε_δ [arcsec]", doc="offset of the body's centre from the source at t_c, "
                           "north, arcsec")
    parallax, pmra, pmdec = param.Number(92.3), param.Number(34.0), param.Number(-21.0)
    epoch, start, end = param.Number(2014.0), param.Number(2014.0), param.Number(2017.0)
    zoom_days = param.Number(4.0, bounds=(0.01, 10.0), label="window ± [days]",
                             doc="half width of the window around t_c, days (0.01..10)")

    INPUTS = ("body", "tc", "eps_ra", "eps_dec", "parallax", "pmra", "pmdec", "epoch", "start", "end")

    def __init__(self, client: ApiClient, **params):
        super().__init__(**params)
        self._bind()
        self.client = client
        self.doc = None
        self.alert = _error_alert("encounter-error")
        self.warnings = _warnings_alert("encounter-warnings")
        self.summary = pn.pane.Markdown("", css_classes=_css("encounter-summary"))
        self.geometry = plots.GeometryPlot()
        self.ellipse = plots.DeflectionEllipsePlot()
        self.time_plot = plots.LogCurvesPlot("Deflection vs time", "t − t_c [days]", x_unit="d")
        self.psi_plot = plots.LogCurvesPlot("Deflection vs ψ", "ψ [arcsec]", logx=True, x_unit="arcsec")
        self.panes = [_bokeh(self.geometry.figure, "encounter-geometry"), _bokeh(self.ellipse.figure, "encounter-plot"),
                      _bokeh(self.time_plot.figure), _bokeh(self.psi_plot.figure)]

    @param.depends(*INPUTS, watch=True)
    async def refresh(self):
        """Construct the encounter through the API, then draw it."""
        token = await self._begin(self.panes)
        try:
            doc = await self.client.encounter(**{name: getattr(self, name) for name in self.INPUTS})
        except ApiError as exc:
            return await self._end(token, self.panes, _show, self.alert,
                                   f"**Encounter not computed** ({exc.status}):\n\n{exc}")
        await self._end(token, self.panes, self._draw, doc)

    def _draw(self, doc: dict):
        self.doc = doc
        _show(self.alert, "")
        _show(self.warnings, _warnings_text(doc))
        self.geometry.update(doc, self.eps_ra, self.eps_dec)
        self.summary.object = encounter_summary(doc)
        self._draw_window()

    @param.depends("zoom_days", watch=True)
    async def redraw(self):
        """Redraw the zoomed plots around t_c from the current document."""
        await self._apply(self._draw_window)

    def _draw_window(self):
        if self.doc is None:
            return
        window = compute.encounter_window(self.doc, self.zoom_days)
        self.ellipse.update(window, compute.time_ticks(window, self.zoom_days), (self.eps_ra, self.eps_dec),
                            self.doc["body"])
        self.time_plot.update({self.doc["body"]: (window["dt_days"], window["deflection_mas"])})
        self.psi_plot.update({self.doc["body"]: (window["psi_arcsec"], window["deflection_mas"])})

    def panel(self):
        controls = _controls(self, [*self.INPUTS, "zoom_days"], "Encounter", "encounter")
        return pn.Row(controls, pn.Column(self.alert, self.warnings, self.summary, self.busy_note,
                                          pn.FlexBox(*self.panes),
                                          sizing_mode="stretch_width"), sizing_mode="stretch_width")


def encounter_summary(doc: dict) -> str:
    """The encounter's numbers; a duration clipped by the finely sampled window is stated as a lower bound."""
    clipped = doc.get("window_clipped") or {}
    s = doc["source"]

    def duration(key):
        return f"{'≥ ' if clipped.get(key) else ''}{doc[key]:.2f} d"

    elongation = doc.get("solar_elongation_tc_deg")
    return (f"Source α = {s['ra_deg']:.6f}°, δ = {s['dec_deg']:.6f}°; ψ(t_c) = {doc['psi_tc_arcsec']:.2f}\", "
            f"{doc['body']}'s radius {doc['body_radius_tc_arcsec']:.2f}\"; deflection at t_c "
            f"{doc['deflection_tc_mas']:.2f} mas, peak (closest approach) {doc['peak_deflection_mas']:.2f} mas; "
            f"above 1 mas for {duration('days_above_1mas')}, above 0.1 mas for {duration('days_above_0p1mas')}"
            + (f"; solar elongation at t_c {elongation:.1f}°" if elongation is not None else ""))


class RunList(Session, param.Parameterized):
    """The runs of the service (GET /api/runs), polled by each session; shared by the pages."""

    runs = param.List(default=[], doc="runs, newest first, as GET /api/runs returns them")

    def __init__(self, client: ApiClient, **params):
        super().__init__(**params)
        self._bind()
        self.client = client
        self._poll_task = None

    async def poll(self):
        """Fetch the list; assign only when it changed, so that watchers redraw only then."""
        runs = await self.client.runs()
        if runs != self.runs:
            await self._apply(setattr, self, "runs", runs)

    def schedule_poll(self):
        """The periodic callback: starts a poll as a task, unless one is still running. (Bokeh holds the
        document lock through a coroutine periodic callback, and `_apply` waits for that lock.)"""
        if self._poll_task is None or self._poll_task.done():
            self._poll_task = asyncio.ensure_future(self.poll())

    def done(self) -> list[dict]:
        return [run for run in self.runs if run["status"] == "done"]

    def names(self) -> dict[str, str]:
        """Run id -> readable name."""
        return {run["id"]: compute.run_name(run) for run in self.runs}

    def entry(self, run_id: str) -> dict | None:
        return next((run for run in self.runs if run["id"] == run_id), None)


class RunForm:
    """A run to launch: every field of `gaiarel solve` (POST /api/runs) or of `gaiarel analytic`
    (POST /api/analytic), generated from RunConfig / AnalyticConfig (`forms.ConfigForm`: the missing effects
    are the choices of the model's schema); 422 problems are shown with the form."""

    KINDS = {"solve": RunConfig, "analytic": AnalyticConfig}
    PREFIXES = {"solve": "form", "analytic": "analytic"}

    def __init__(self, client: ApiClient, token_required: bool = False):
        self.client, self.token_required = client, token_required
        self.kind = pn.widgets.RadioButtonGroup(options=list(self.KINDS), value="solve", css_classes=_css("form-kind"))
        self.name = pn.widgets.TextInput(label="name", placeholder="default: the missing effects and n",
                                         css_classes=_css("form-name"), width=240,
                                         description="a readable name for the run list")
        self.token = pn.widgets.PasswordInput(label="API token", css_classes=_css("form-token"), width=240)
        self.forms = {kind: self._form(model, self.PREFIXES[kind]) for kind, model in self.KINDS.items()}
        self.fields = {kind: form.widgets for kind, form in self.forms.items()}
        self.message = pn.pane.Alert("", visible=False, css_classes=_css("run-message"))
        self.launch = pn.widgets.Button(label="Launch run", color="primary", css_classes=_css("launch"))
        self.launch.on_click(self.submit)
        self.body_column = pn.Column(*self.forms["solve"].layout())
        self.kind.param.watch(lambda event: setattr(self.body_column, "objects", self.forms[event.new].layout()),
                              "value")

    @staticmethod
    def _form(model, prefix) -> ConfigForm:
        return ConfigForm(model, prefix, defaults={"sources": 1000} if model is RunConfig else None,
                          choices={"catalog": CATALOG_NAMES}, skip=("model",))

    def body(self) -> dict:
        """The POST body of the chosen kind; raises ValueError for an unreadable extra deflector or user body."""
        body = self.forms[self.kind.value].body()
        if self.name.value.strip():
            body["name"] = self.name.value.strip()
        return body

    async def submit(self, event=None) -> str | None:
        """POST the run; returns its id, or None with the problem shown."""
        self.message.alert_type = "danger"
        try:
            body = self.body()
            if self.kind.value == "solve":
                created = await self.client.submit(body, token=self.token.value)
            else:
                created = await self.client.submit_analytic(body, token=self.token.value)
        except ValueError as exc:
            _show(self.message, f"**Input not readable**: {exc}")
            return None
        except ApiError as exc:
            _show(self.message, f"**Run refused** ({exc.status}):\n\n{exc}")
            return None
        self.message.alert_type = "success"
        _show(self.message, f"Run `{created['id']}` queued.")
        return created["id"]

    def panel(self):
        items = [pn.pane.Markdown("### Launch a run"), self.kind, self.name, self.body_column]
        if self.token_required:
            items.append(self.token)
        return pn.Column(*items, self.launch, self.message, width=270)


def zero_point_text(stats: dict) -> str:
    """The parallax zero-point line of a run: its value, and whether it was removed and why (when recorded)."""
    value = stats.get("parallax_zero_point_uas")
    text = f"parallax zero-point {value:.4f} µas" if isinstance(value, int | float) else "parallax zero-point n/a"
    note = stats.get("parallax_zero_point_note")
    return f"{text} ({note})" if note else text


def solver_text(stats: dict) -> str:
    """How the run's solve ended, in bold when it stopped at its iteration cap ('' when not recorded)."""
    line = convergence_line(stats).replace("uas", "µas")
    return f"**{line}**" if line and not stats["converged"] else line


def _deflectors_text(deflectors: list[dict]) -> str:
    return "".join(f"; extra deflector {d['mass_mjup']:g} M_J at ({d['x_au']:g}, {d['y_au']:g}, {d['z_au']:g}) au"
                   for d in deflectors)


class RunsPage:
    """Launch a run, follow each active run (stage, PCG iteration, elapsed time, ETA; cancel), list every run
    (link to its Results; delete the selected one)."""

    def __init__(self, client: ApiClient, run_list: RunList, form: RunForm):
        self.client, self.run_list, self.form = client, run_list, form
        self.progress = pn.Column(NO_ACTIVE_RUNS, css_classes=_css("progress"), sizing_mode="stretch_width")
        self.table, self.source = plots.data_table(
            compute.runs_rows([]), links=("results",), height=320, width=900,
            widths={"name": 200, "kind": 70, "status": 70, "progress": 200, "sources": 70, "missing": 120,
                    "created": 130, "results": 60, "id": 200})
        self.delete = pn.widgets.Button(label="Delete selected run", color="danger", css_classes=_css("delete"))
        self.delete.on_click(self._delete_selected)
        self.message = pn.pane.Alert("", visible=False, css_classes=_css("runs-message"))
        run_list.param.watch(self._update, "runs")

    def _update(self, event=None):
        runs = self.run_list.runs
        self.source.data = compute.runs_rows(runs)
        active = [run for run in runs if run["status"] in ACTIVE]
        self.progress.objects = [self._active_row(run) for run in active] or [NO_ACTIVE_RUNS]

    def _active_row(self, run):
        cancel = pn.widgets.Button(label="Cancel", color="warning", width=80, css_classes=_css("cancel"))
        cancel.on_click(lambda event, run_id=run["id"]: asyncio.ensure_future(self._remove(run_id)))
        return pn.Row(pn.pane.Markdown(f"**{compute.run_name(run)}** `{run['id'][:12]}`: {compute.progress_text(run)}",
                                       width=420),
                      pn.indicators.Progress(value=round(100 * run["progress"]), max=100, width=200, bar_color="info",
                                             css_classes=_css("run-progress")), cancel)

    async def _remove(self, run_id: str):
        try:
            answer = await self.client.delete_run(run_id, token=self.form.token.value)
        except ApiError as exc:
            self.message.alert_type = "danger"
            return _show(self.message, f"**Not deleted** ({exc.status}): {exc}")
        self.message.alert_type = "success"
        _show(self.message, f"Run `{run_id}` {answer['action']}.")
        await self.run_list.poll()

    async def _delete_selected(self, event=None):
        for index in list(self.source.selected.indices):
            await self._remove(self.source.data["id"][index])

    def panel(self):
        return pn.Row(self.form.panel(), pn.Column(
            "### Active runs", self.progress, "### All runs (select a row to delete it; 'open' shows its Results)",
            _bokeh(self.table, "runs-table"), pn.Row(self.delete), self.message, sizing_mode="stretch_width"),
            sizing_mode="stretch_width")


def run_label(run_id: str, name: str) -> str:
    """A run's label in the selectors: its name and id (names need not be unique)."""
    return name if name == run_id else f"{name} · {run_id}"


def _epoch_of_iso(iso: str) -> float:
    """Julian epoch of an ISO date (TDB), to the day."""
    date = dt.datetime.fromisoformat(iso)
    return 2000.0 + (date - dt.datetime(2000, 1, 1, 12)).total_seconds() / 86400.0 / DAYS_PER_YEAR


SELECT_PIXELS_TEXT = "Click a map pixel or drag a box (box-select tool) to list its sources."


class ResultsPage(Session, param.Parameterized):
    """A done run's statistics, histograms and sky maps (difference to another run), the sources of a map
    selection, box plots across runs, solver vs analytic."""

    run = param.Selector(default=None, objects=[], check_on_set=False, doc="the run to show")
    parameter = param.Selector(default=PARAMETERS[2], objects=list(PARAMETERS), doc="parameter of the sky map")
    nside = param.Selector(default=AUTO, objects=[AUTO, *compute.NSIDES], check_on_set=False,
                           doc="map resolution: auto = at least ~10 sources per pixel")
    frame = param.Selector(default="equatorial", objects=["equatorial", "ecliptic"], doc="map coordinates")
    minus = param.Selector(default="", objects=[""], check_on_set=False, label="minus run",
                           doc="show the difference map: this run's map minus the chosen one")
    compare = param.ListSelector(default=[], objects=[], doc="runs in the box plots")
    lookup = param.String("", label="find a source", doc="a source_id, or 'ra, dec' in deg (nearest in the run's "
                          "shipped table)")
    pixels = param.List(default=[], doc="RING pixels selected on the map")

    INPUTS = ("run", "parameter", "nside", "frame", "minus")

    def __init__(self, client: ApiClient, run_list: RunList, open_track=None, **params):
        super().__init__(**params)
        self._bind()
        self.client, self.run_list, self.open_track = client, run_list, open_track
        self._stats: dict[str, dict] = {}
        self._errors: dict[str, dict] = {}
        self.alert = _error_alert("results-error")
        self.summary = pn.pane.Markdown("Select a run.", css_classes=_css("results-summary"))
        self.links = pn.pane.Markdown("", css_classes=_css("downloads"))
        self.help = pn.pane.Markdown("\n".join(f"- {text}" for text in HELP.values()), sizing_mode="stretch_width")
        self.e_table, self.e_source = plots.data_table({"κ": [], "E%": [], "E% raw": []}, height=190, width=300)
        self.histograms = [plots.HistogramPlot(name) for name in PARAMETERS]
        self.sky_map = plots.SkyMapPlot(on_select=self._select_pixels)
        self.map_pane = _bokeh(self.sky_map.figure, "sky-map")
        self.selection_text = pn.pane.Markdown(SELECT_PIXELS_TEXT, css_classes=_css("selection"))
        self.sources_table, self.sources = plots.source_table()
        self.sources.selected.on_change("indices", self._source_clicked)
        self.boxplot = plots.BoxPlot()
        self.curves = plots.ECurvesPlot()
        self.comparison_text = pn.pane.Markdown("Select a run.", css_classes=_css("comparison-text"))
        self.comparison_table, self.comparison_source = plots.data_table(
            {"statistic": [], "solver": [], "analytic": [], "analytic / solver": []}, height=300, width=560,
            widths={"statistic": 220}, formatters={"solver": NumberFormatter(format="0.0000"),
                                                  "analytic": NumberFormatter(format="0.0000"),
                                                  "analytic / solver": NumberFormatter(format="0.000")})
        self.map_panes = [self.map_pane]
        run_list.param.watch(self._runs_changed, "runs")

    def _runs_changed(self, event=None):
        done = [run["id"] for run in self.run_list.done()]
        names = self.run_list.names()
        if done == list(self.param.compare.objects):
            return
        labels = {run_label(run_id, names[run_id]): run_id for run_id in done}
        chosen, minus = self.run, self.minus
        self.param.run.objects = labels
        self.param.compare.objects = labels
        self.param.minus.objects = {"(none)": "", **labels}
        # new options can make a selector widget fall back to its first option: keep the chosen run (from the
        # URL, or the user's) when it is done, else the newest done run
        self.param.update(run=chosen if chosen in done else (done[0] if done else None),
                          minus=minus if minus in done else "")
        if not self.compare:
            self.compare = [run_id for run_id in done if self.run_list.entry(run_id)["read_only"]][:8]

    async def stats(self, run_id: str) -> dict:
        """A run's stats.json, fetched once per session."""
        if run_id not in self._stats:
            self._stats[run_id] = await self.client.stats(run_id)
        return self._stats[run_id]

    @param.depends("run", watch=True)
    async def show_run(self):
        """Statistics, histograms, links and the solver-vs-analytic comparison of the selected run."""
        run = self.run
        if run is None:
            return
        try:
            stats = await self.stats(run)
        except ApiError as exc:
            return _show(self.alert, f"**Results not available** ({exc.status}): {exc}")
        if run != self.run:  # another run was chosen meanwhile: its own show_run draws it
            return
        await self._apply(self._draw_run, stats)
        await self.show_map()
        await self.show_comparison(stats)

    def _draw_run(self, stats: dict):
        _show(self.alert, "")
        config = stats.get("config") or {}
        entry = self.run_list.entry(self.run) or {"id": self.run, "config": config}
        self.summary.object = (
            f"### {compute.run_name(entry)} (`{self.run}`)\n{compute.run_model(config)} run: "
            f"{stats['n_sources']} sources, {stats.get('n_observations', '?')} observations; "
            f"missing: {', '.join(config.get('missing') or []) or 'none'}"
            f"{_deflectors_text(config.get('extra_deflectors') or [])}; period {config.get('start', '?')} .. "
            f"{config.get('end', '?')}\n\nlargest error over the five parameters = **{stats['max_abs_error']:.4f} "
            f"µas or µas/yr** (raw {stats.get('max_abs_error_raw', float('nan')):.4f})"
            + (f" at source {stats['max_abs_error_source_id']}" if stats.get("max_abs_error_source_id") else "")
            + f"; {zero_point_text(stats)}"
            + (f"; observer: {OBSERVERS.get(config['observer'], config['observer'])}" if config.get("observer") else "")
            + f"\n\n{solver_text(stats)}")
        self.links.object = "Download: " + " · ".join(
            f"[{label}]({url})" for label, url in download_links(self.run, PARAMETERS))
        self.sources.data = {name: [] for name in self.sources.data}
        self.selection_text.object = f"{SELECT_PIXELS_TEXT} {compute.shipped_text(stats)}"
        rows = compute.e_percent_rows(stats)
        self.e_source.data = {"κ": rows["kappa"], "E%": rows["E_percent"], "E% raw": rows["E_percent_raw"]}
        for plot in self.histograms:
            plot.update((stats.get("histograms") or {}).get(plot.parameter))

    async def _map_arrays(self, run_id: str, nside) -> dict:
        doc = await self.client.sky_map(run_id, self.parameter, nside=None if nside == AUTO else nside)
        return compute.sky_map_arrays(doc)

    @param.depends("parameter", "nside", "frame", "minus", watch=True)
    async def show_map(self):
        """The HEALPix map of the selected parameter (per-pixel means), or its difference to another run."""
        if self.run is None:
            return
        token = await self._begin(self.map_panes)
        try:
            arrays = await self._map_arrays(self.run, self.nside)
            if self.minus and self.minus != self.run:
                arrays = compute.difference_map(arrays, await self._map_arrays(self.minus, arrays["nside"]))
        except (ApiError, ValueError) as exc:
            return await self._end(token, self.map_panes, _show, self.alert, f"**Map not available**: {exc}")
        await self._end(token, self.map_panes, self._draw_map, arrays)

    def _draw_map(self, arrays: dict):
        names = self.run_list.names()
        label = compute.parameter_label(self.parameter)
        if self.minus and self.minus != self.run:
            title = f"{self.run}: {label}, minus {names.get(self.minus, self.minus)} (nside {arrays['nside']})"
            quantity = f"difference of the pixel means, {label}"
        else:
            title = f"{self.run}: {label} (nside {arrays['nside']}, {self.frame})"
            quantity = f"mean {label} per pixel"
        self.sky_map.update(arrays, title, quantity, self.frame)

    def _select_pixels(self, pixels):
        self.pixels = [int(p) for p in pixels]

    async def _errors_table(self, run_id: str) -> dict:
        """The run's shipped per-source table (first page, SOURCE_LIST_LIMIT x 100 rows), fetched once."""
        if run_id not in self._errors:
            self._errors[run_id] = (await self.client.errors(run_id, limit=100 * SOURCE_LIST_LIMIT))["columns"]
        return self._errors[run_id]

    @param.depends("pixels", watch=True)
    async def list_pixel_sources(self):
        """The sources of the shipped table that lie in the selected pixels (at the map's nside)."""
        if self.run is None or not self.pixels or self.sky_map.nside is None:
            return
        nside = self.sky_map.nside
        try:
            if len(self.pixels) == 1:
                columns = (await self.client.errors(self.run, nside=nside, pixel=self.pixels[0],
                                                    limit=SOURCE_LIST_LIMIT))["columns"]
            else:
                columns = await self._errors_table(self.run)
        except ApiError as exc:
            return _show(self.alert, f"**Sources not available** ({exc.status}): {exc}")
        rows = compute.source_rows(columns, compute.in_pixels(columns, nside, self.pixels))
        where = f"pixel {self.pixels[0]}" if len(self.pixels) == 1 else f"{len(self.pixels)} pixels"
        await self._apply(self._list_sources, rows, f"in {where} (nside {nside})")

    def _list_sources(self, rows: dict, where: str):
        self.sources.data = rows
        self.selection_text.object = (f"{len(rows['source_id'])} source(s) of the run's table {where}. "
                                      "Click a source to open its Track over the run's period. "
                                      + compute.shipped_text(self._stats.get(self.run) or {}))

    @param.depends("lookup", watch=True)
    async def find_source(self):
        """A source by source_id, or the nearest to 'ra, dec' (deg), listed in the source table."""
        text = self.lookup.strip()
        if not text or self.run is None:
            return
        try:
            columns = await self._errors_table(self.run)
        except ApiError as exc:
            return _show(self.alert, f"**Sources not available** ({exc.status}): {exc}")
        parts = [part for part in text.replace(",", " ").split() if part]
        if len(parts) == 1 and parts[0].isdigit():
            keep = np.asarray(columns.get("source_id", ())) == int(parts[0])
            found = f"with source_id {parts[0]}"
        else:
            try:
                nearest = compute.nearest_row(columns, float(parts[0]), float(parts[1]))
            except (ValueError, IndexError):
                return _show(self.alert, "**Find a source**: give a source_id or 'ra, dec' in degrees")
            keep = np.zeros(len(columns.get("source_id", ())), dtype=bool)
            if nearest is not None:
                keep[nearest[0]] = True
            found = f"nearest to ({parts[0]}, {parts[1]})" + (f", {nearest[1]:.1f}\" away" if nearest else "")
        _show(self.alert, "")
        await self._apply(self._list_sources, compute.source_rows(columns, keep), found)

    def _source_clicked(self, attr, old, new):
        if new and self.open_track is not None:
            source_id = int(self.sources.data["source_id"][new[0]])
            asyncio.ensure_future(self._open_source(source_id, new[0]))

    async def _open_source(self, source_id: int, row: int):
        """The source's Track over the run's observing period (GET /api/runs/{id}/sources/{source_id})."""
        try:
            source = await self.client.source(self.run, source_id)
        except ApiError:
            stats = await self.stats(self.run)
            config = stats.get("config") or {}
            errors = await self._errors_table(self.run)
            index = int(np.flatnonzero(np.asarray(errors["source_id"]) == source_id)[0])
            source = {"ra_deg": errors["ra_deg"][index], "dec_deg": errors["dec_deg"][index],
                      "parallax_mas": errors["parallax_mas"][index], "pmra_mas_yr": 0.0, "pmdec_mas_yr": 0.0,
                      "start_jyear": _epoch_of_iso(config["start"]), "end_jyear": _epoch_of_iso(config["end"])}
            source["epoch_jyear"] = source["start_jyear"]
        config = (await self.stats(self.run)).get("config") or {}
        await self._apply(self.open_track, source, compute.missing_effects(config))

    @param.depends("compare", watch=True)
    async def show_boxplots(self):
        """Box plots of every parameter across the compared runs."""
        if not self.compare:
            return
        stats = await asyncio.gather(*(self.stats(run_id) for run_id in self.compare))
        await self._apply(self.boxplot.update, dict(zip(self.compare, stats, strict=False)), self.run_list.names())

    async def show_comparison(self, stats: dict):
        """Solver vs analytic when a done run of the other model has the same setup; else the table and curves
        are emptied and the reason is given."""
        run_id = self.run
        run = self.run_list.entry(run_id) or {"id": run_id, "status": "done", "config": stats.get("config") or {}}
        others = compute.counterpart_runs(run, self.run_list.runs)
        if not others:
            return await self._apply(self._draw_comparison, run_id, None, None, None,
                                     compute.nothing_to_compare_text(run, self.run_list.runs))
        other = await self.stats(others[0]["id"])
        solver, analytic = (stats, other) if compute.run_model(run["config"]) == "solver" else (other, stats)
        await self._apply(self._draw_comparison, run_id, solver, analytic, others[0]["id"], "")

    def _draw_comparison(self, run_id: str, solver: dict | None, analytic: dict | None, other_id: str | None,
                         reason: str):
        if run_id != self.run:  # another run was chosen meanwhile
            return
        if solver is None:
            self.comparison_text.object = reason
            self.comparison_source.data = {name: [] for name in self.comparison_source.data}
            self.curves.update({})
            return
        rows = compute.comparison_rows(solver, analytic)
        self.comparison_text.object = (f"Solver vs analytic: `{self.run}` and `{other_id}` (same catalogue, sources, "
                                       "period and missing effects)")
        self.comparison_source.data = {"statistic": rows["statistic"], "solver": rows["solver"],
                                       "analytic": rows["analytic"], "analytic / solver": rows["ratio"]}
        self.curves.update({"solver": solver, "analytic": analytic})

    def panel(self):
        controls = _controls(self, [*self.INPUTS, "lookup", "compare"], "Results", "results",
                             compare=pn.widgets.MultiChoice, lookup=pn.widgets.TextInput)
        return pn.Row(controls, pn.Column(  # the map first, as astronomers read a run
            self.alert, self.summary, "#### Sky map", self.busy_note, pn.Row(self.map_pane),
            self.selection_text, pn.Row(_bokeh(self.sources_table, "sources-table")), self.links,
            pn.Row(_bokeh(self.e_table), self.help, sizing_mode="stretch_width"), "#### Histograms of |error|",
            pn.GridBox(*(_bokeh(plot.figure) for plot in self.histograms), ncols=3), "#### Across runs",
            pn.Row(_bokeh(self.boxplot.figure)), "#### Solver vs analytic", self.comparison_text,
            pn.Row(_bokeh(self.comparison_table)), pn.Row(_bokeh(self.curves.figure)), sizing_mode="stretch_width"),
            sizing_mode="stretch_width")


EFFECTS_TEXT = """### Which effects matter

Each row is one truncation of the relativity model: the observations are simulated with the full model (plus
the fictitious deflector of the 'extra' rows) and fitted without that effect. The catalogue errors it leaves
show whether a model needs the effect.

- **E%(κ)**: the percentage of sources with an error larger than κ in at least one of the five astrometric
  parameters (α*, δ, parallax in µas; µα*, µδ in µas/yr). E%(1) = 20 means one source in five is off by more
  than 1 µas somewhere.
- **κ**: the threshold, from 0.1 µas (Gaia's systematic floor for the brightest stars is ~10 µas) to 50 µas.
- **Parallax zero-point**: a global parallax offset common to all sources; Gaia calibrates it separately, so
  it is removed before E% is computed (its value is listed).

'open' shows the truncation's run on the Results page."""


class EffectsPage(Session, param.Parameterized):
    """The study's central table: E%(kappa) of every shipped truncation side by side (zero-point removed or
    kept, cells coloured against a threshold), each row linking to its run, a study.csv download, and the box
    plots of the truncations' errors."""

    zero_point = param.Selector(default="removed", objects=list(compute.ZERO_POINT_CHOICES),
                                label="parallax zero-point", doc="E% with the global parallax offset removed or kept")
    threshold_percent = param.Number(1.0, label="colour: E% above [%]",
                                     doc="cells above this E% are coloured red, those at or below it green")

    INPUTS = ("zero_point", "threshold_percent")

    def __init__(self, client: ApiClient, **params):
        super().__init__(**params)
        self._bind()
        self.client = client
        self.studies: list[dict] = []
        self.alert = _error_alert("effects-error")
        self.tables = pn.Column(css_classes=_css("effects"), sizing_mode="stretch_width")
        # built with the page (a widget first built in a later callback asks the CDN for its stylesheets)
        self.download = pn.widgets.FileDownload(callback=self._csv, filename="study.csv", button_type="light",
                                                label="Download study.csv", css_classes=_css("effects-download"),
                                                width=220)
        self.boxplot = plots.BoxPlot()

    async def load(self):
        """Every study's table (GET /api/studies and /api/studies/{id}) and the box plots of its runs."""
        try:
            studies = [await self.client.study(item["id"]) for item in await self.client.studies()
                       if item["status"] == "done"]
        except ApiError as exc:
            return _show(self.alert, f"**Studies not available** ({exc.status}): {exc}")
        run_ids = [row["run_id"] for study in studies for row in (study.get("table") or {}).get("rows", [])
                   if row.get("run_id")]
        stats = await asyncio.gather(*(self.client.stats(run_id) for run_id in run_ids))
        self.studies = studies
        await self._apply(self._draw, dict(zip(run_ids, stats, strict=True)))

    def _csv(self) -> io.StringIO:
        """study.csv of the (first) finished study's table."""
        tables = [study["table"] for study in self.studies if study.get("table")]
        return io.StringIO(compute.study_csv(tables[0]) if tables else "")

    @param.depends("zero_point", "threshold_percent", watch=True)
    async def redraw(self):
        await self._apply(self._draw_tables)

    def _draw(self, stats_by_run: dict[str, dict]):
        self._draw_tables()
        if stats_by_run:
            names = {row["run_id"]: row["label"] for study in self.studies
                     for row in (study.get("table") or {}).get("rows", [])}
            self.boxplot.update(stats_by_run, names)

    def _draw_tables(self):
        items = []
        for study in self.studies:
            table = study.get("table")
            if not table:
                continue
            columns = compute.study_rows(table, self.zero_point, self.threshold_percent)
            flags = [f"above_{i}" for i in range(len(table["kappa"]))]
            e_columns = [f"E% κ={kappa:g}" for kappa in table["kappa"]]
            data_table, _ = plots.data_table(
                columns, links=("results",), height=min(520, 30 + 26 * len(table["rows"])), width=1030,
                widths={"truncation": 150, "results": 45, compute.MAX_ERROR: 160, compute.ZERO_POINT: 160,
                        **{name: 85 for name in e_columns}},
                formatters={name: plots.threshold_formatter(flag) for name, flag in zip(e_columns, flags, strict=True)},
                hidden=flags)
            items += [pn.pane.Markdown(f"**Study `{study['id']}`**: {table['n_sources']} sources, "
                                       f"{table['n_observations']} observations; E% with the parallax zero-point "
                                       f"**{self.zero_point}**; red: E% above {self.threshold_percent:g} %"),
                      _bokeh(data_table, "effects-table")]
        self.tables.objects = items or [pn.pane.Markdown("No finished study.")]

    def panel(self):
        controls = _controls(self, self.INPUTS, "Table", "effects")
        return pn.Column(pn.pane.Markdown(EFFECTS_TEXT, width=900), self.alert, controls, self.tables, self.download,
                         "#### Errors across the truncations",
                         pn.Row(_bokeh(self.boxplot.figure)), sizing_mode="stretch_width")


BODIES_TEXT = """### Which bodies must a relativity model contain?

For a required accuracy **E** (µas; µas/yr for proper motions) and an allowed fraction **F** of the sources,
the selection finds the smallest set of candidate bodies the fitting model must contain so that at most a
fraction F of the sources have an error ≥ E in one of the five parameters, from the errors the bodies left out
cause together (analytic model, parallax zero-point removed). The **ranking** gives each body's E%(E) alone;
the **greedy steps** put into the model, one at a time, the body whose inclusion lowers E%(E) of the rest most,
until it is within 100·F. Borderline bodies can be refitted with the global solve (**confirm sources** > 0).
The selection runs as a job of the queue, with its progress shown; its URL (`select_job`) shows its result again."""

CROSS_SECTION_TEXT = """### Cross section of one body

Where on the sky the body's deflection reaches a level L at least once over the mission: inside a cap of
radius ψ_L = 2 arctan(2 m / (L d)) around the body, d its distance. The sky and catalogue fractions are the
union of the caps along the body's path."""


TABLE_HEADER_PX, TABLE_ROW_PX = 30, 26


class ComputeSection(Session, param.Parameterized):
    """A form generated from a config model (`forms.ConfigForm`) whose answer the API computes in the request
    (seconds to minutes): awaited off the event loop with the button disabled, the plots greyed and the elapsed
    time shown; the API's problems (422 naming the field) in the error alert; the answer drawn by `_draw`.
    `shown` is mirrored in the URL, so that a shared URL computes the same answer when it opens."""

    shown = param.Boolean(False, doc="whether the section shows an answer (a shared URL computes it on open)")

    MODEL, PREFIX, TITLE, BUTTON, DEFAULTS = None, "", "", "", {}

    def __init__(self, client: ApiClient, token_required: bool = False, **params):
        super().__init__(**params)
        self._bind()
        self.client = client
        self.form = ConfigForm(self.MODEL, self.PREFIX, defaults=self.DEFAULTS, choices={"catalog": CATALOG_NAMES})
        self.token = pn.widgets.PasswordInput(label="API token", css_classes=_css(f"{self.PREFIX}-token"), width=240,
                                              visible=token_required)
        self.button = pn.widgets.Button(label=self.BUTTON, color="primary", css_classes=_css(f"{self.PREFIX}-submit"))
        self.button.on_click(self.submit)
        self.alert = _error_alert(f"{self.PREFIX}-error")
        # never hidden: a table first laid out while hidden shows no rows (SlickGrid)
        self.answer = pn.Column(sizing_mode="stretch_width")
        self.panes = []
        self.progress = ""  # what a queued computation reports while it runs

    def sync_url(self):
        """Every field as <prefix>_<field> in the URL, and <prefix>_shown."""
        for name, widget in self.form.widgets.items():
            sync_url(widget, {"value": f"{self.PREFIX}_{name}"})
        sync_url(self, {"shown": f"{self.PREFIX}_shown"})

    async def submit(self, event=None):
        """Send the form's body; draw the answer, or show why there is none."""
        try:
            body = self.form.body()
        except ValueError as exc:
            return _show(self.alert, f"**Input not readable**: {exc}")
        await self._compute(self._request(body))

    async def _compute(self, answer):
        """Await the coroutine `answer` (the document) with the plots greyed and the seconds counted."""
        token = await self._begin(self.panes)
        ticker = asyncio.ensure_future(self._count_seconds(token))
        try:
            doc = await answer
        except ApiError as exc:
            return await self._end(token, self.panes, _show, self.alert, f"**Not computed** ({exc.status}):\n\n{exc}")
        finally:
            ticker.cancel()
        await self._end(token, self.panes, self._show_answer, doc)

    async def _count_seconds(self, token: int):
        started = time.monotonic()
        while not self._stale(token):
            await asyncio.sleep(1.0)
            progress = f" ({self.progress})" if self.progress else ""
            self.busy_note.object = f"⏳ *computing… {time.monotonic() - started:.0f} s{progress}*"

    def _set_busy(self, panes, busy: bool):
        super()._set_busy(panes, busy)
        self.button.disabled = busy
        self.busy_note.object = "⏳ *computing…*"

    def _show_answer(self, doc: dict):
        _show(self.alert, "")
        self._draw(doc)
        self.shown = True

    def _layout(self):
        """The form on the left; the alert, the busy note, the summary and the answer on the right."""
        controls = pn.Column(f"#### {self.TITLE}", *self.form.layout(), self.token, self.button, width=270,
                             css_classes=_css(f"{self.PREFIX}-form"))
        return pn.Row(controls, pn.Column(self.alert, self.busy_note, self.summary, self.answer,
                                          sizing_mode="stretch_width"), sizing_mode="stretch_width")


class SelectionSection(ComputeSection):
    """Which bodies a model must contain, as a job of the queue (POST /api/selections, its progress polled, then
    GET /api/selections/{id}/result): the ranking table with the selected set marked, the greedy steps against
    the limit 100 F and the global-solve confirmation of the borderline bodies. The job's id is in the URL
    (`select_job`): a shared URL shows that job's result without computing it again."""

    job = param.String("", doc="the selection job shown (GET /api/selections/{id})")

    MODEL, PREFIX, TITLE, BUTTON = SelectionConfig, "select", "Selection", "Select bodies"
    JOB_POLL_S = 0.5
    DEFAULTS = {"accuracy_uas": 1.0, "fraction": 0.01, "sources": 2000}

    def __init__(self, client: ApiClient, token_required: bool = False, **params):
        super().__init__(client, token_required, **params)
        self.summary = pn.pane.Markdown("Set E and F and press **Select bodies**.", css_classes=_css("select-summary"))
        self.ranking_table, self.ranking = plots.ranking_table()
        self.steps = plots.SelectionStepsPlot()
        self.confirmation_table, self.confirmation = plots.confirmation_table()
        self.confirmation_text = pn.pane.Markdown("", css_classes=_css("select-confirmation-text"))
        self.panes = [_bokeh(self.ranking_table, "select-ranking"), _bokeh(self.steps.figure, "select-steps"),
                      _bokeh(self.confirmation_table, "select-confirmation")]

    def sync_url(self):
        super().sync_url()
        sync_url(self, {"job": f"{self.PREFIX}_job"})

    async def _request(self, body: dict) -> dict:
        created = await self.client.submit_selection(body, token=self.token.value)
        self.job = created["id"]
        return await self._job_result(created["id"])

    async def show_job(self):
        """The result of the URL's job (waiting for it while it runs)."""
        await self._compute(self._job_result(self.job))

    async def _job_result(self, job_id: str) -> dict:
        """Poll the job until it ends (its stage and progress shown); its document when done."""
        try:
            while (state := await self.client.selection_job(job_id))["status"] in ACTIVE:
                self.progress = compute.progress_text(state)
                await asyncio.sleep(self.JOB_POLL_S)
        finally:
            self.progress = ""
        if state["status"] != "done":
            raise ApiError(409, {"detail": f"selection {job_id} {state['status']}: {state.get('error') or ''}"})
        return await self.client.selection_result(job_id)

    def _draw(self, doc: dict):
        self.summary.object = compute.selection_summary(doc)
        self.ranking.data = compute.ranking_rows(doc)
        self.ranking_table.height = TABLE_HEADER_PX + TABLE_ROW_PX * len(doc["ranking"])
        for column in self.ranking_table.columns:
            if column.field == "E_percent":
                column.title = f"{compute.accuracy_text(doc)} alone [%]"
        self.steps.update(doc)
        self.confirmation.data = compute.confirmation_rows(doc)
        self.confirmation_text.object = compute.confirmation_text(doc)
        self.confirmation_table.height = TABLE_HEADER_PX + TABLE_ROW_PX * max(1, len(doc["confirmation"]))

    def panel(self):
        ranking, steps, confirmation = self.panes
        self.answer.objects = ["#### Ranking: each body alone", pn.Row(ranking), "#### Greedy steps", pn.Row(steps),
                               "#### Confirmation with the global solve", self.confirmation_text, pn.Row(confirmation)]
        return self._layout()


class CrossSectionSection(ComputeSection):
    """One body's cross section (POST /api/cross-section): 2 m / d and the cap radius against the date, and the
    fractions of the sky and of the catalogue deflected beyond the level at least once."""

    MODEL, PREFIX, TITLE, BUTTON = CrossSectionConfig, "cross", "Cross section", "Compute cross section"
    DEFAULTS = {"level_uas": 10.0}

    def __init__(self, client: ApiClient, token_required: bool = False, **params):
        super().__init__(client, token_required, **params)
        self.summary = pn.pane.Markdown("Choose a body and a level and press **Compute cross section**.",
                                        css_classes=_css("cross-summary"))
        self.plots = plots.CrossSectionPlots()
        self.panes = [_bokeh(self.plots.deflection, "cross-deflection"), _bokeh(self.plots.cap, "cross-cap")]

    async def _request(self, body: dict) -> dict:
        return await self.client.cross_section(body, token=self.token.value)

    def _draw(self, doc: dict):
        self.summary.object = compute.cross_section_summary(doc)
        self.plots.update(doc)

    def panel(self):
        self.answer.objects = [pn.Row(*self.panes)]
        return self._layout()


def bodies_page(selection: SelectionSection, cross_section: CrossSectionSection) -> pn.viewable.Viewable:
    """The 'Which bodies' tab: the selection, then one body's cross section."""
    return pn.Column(pn.pane.Markdown(BODIES_TEXT, width=900), selection.panel(),
                     pn.pane.Markdown(CROSS_SECTION_TEXT, width=900), cross_section.panel(),
                     sizing_mode="stretch_width")


class Navigation(param.Parameterized):
    """The open tab, by name, mirrored in the URL (?tab=results)."""

    tab = param.Selector(default=TABS[0], objects=list(TABS))


def dashboard(client: ApiClient, token_required: bool = False) -> pn.viewable.Viewable:
    """One session's dashboard: the six pages in tabs, the run list polled every RUNS_POLL_MS."""
    run_list = RunList(client)
    track, encounter = TrackPage(client), EncounterPage(client)
    runs = RunsPage(client, run_list, RunForm(client, token_required))
    navigation = Navigation()
    tabs = pn.Tabs(("Track", track.panel()), ("Encounter", encounter.panel()), ("Runs", runs.panel()), dynamic=True,
                   css_classes=_css("tabs"), sizing_mode="stretch_width")

    def open_track(source: dict, missing: list[str]):
        """The Track of a run's source: its parameters, the run's period and the run's missing bodies (the Sun
        when none of them is a deflecting body), in one update (one redraw)."""
        bodies = [body for body in missing if body in DEFAULT_BODIES] or ["sun"]
        track.param.update(ra=source["ra_deg"], dec=source["dec_deg"], parallax=source["parallax_mas"],
                           pmra=source["pmra_mas_yr"], pmdec=source["pmdec_mas_yr"], epoch=source["epoch_jyear"],
                           start=source["start_jyear"], end=source["end_jyear"], bodies=bodies)
        navigation.tab = "track"

    results = ResultsPage(client, run_list, open_track=open_track)
    effects = EffectsPage(client)
    selection, cross_section = SelectionSection(client, token_required), CrossSectionSection(client, token_required)
    tabs.extend([("Results", results.panel()), ("Which effects matter", effects.panel()),
                 ("Which bodies", bodies_page(selection, cross_section))])
    tabs.param.watch(lambda event: setattr(navigation, "tab", TABS[event.new]), "active")
    navigation.param.watch(lambda event: setattr(tabs, "active", TABS.index(event.new)), "tab")

    sync_url(navigation, {"tab": "tab"})  # ?tab=results&run=<id>&parameter=... (the links of the tables)
    sync_url(results, {name: name for name in (*ResultsPage.INPUTS, "compare", "lookup")})
    sync_url(effects, {name: f"effects_{name}" for name in EffectsPage.INPUTS})
    sync_url(track, {name: f"track_{name}" for name in TrackPage.INPUTS})
    sync_url(encounter, {name: f"encounter_{name}" for name in (*EncounterPage.INPUTS, "zoom_days")})
    selection.sync_url()  # select_<field>, cross_<field>; select_shown=true computes on open
    cross_section.sync_url()

    async def start():  # in turn, so that no two large document patches are in flight at once
        tabs.active = TABS.index(navigation.tab)
        await track.refresh()
        await encounter.refresh()
        await run_list.poll()
        await effects.load()
        if selection.job:  # a shared selection: its job's result
            await selection.show_job()
        elif selection.shown:
            await selection.submit()
        if cross_section.shown:
            await cross_section.submit()
        pn.state.add_periodic_callback(run_list.schedule_poll, period=RUNS_POLL_MS)

    pn.state.onload(start)
    header = pn.pane.Markdown("## gaiarel: which parts of the relativity model matter for a Gaia-like catalogue  "
                              "· [API docs](/docs)")
    return pn.Column(header, tabs, sizing_mode="stretch_width")
