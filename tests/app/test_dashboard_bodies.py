"""The 'Which bodies' tab without a browser: forms generated from the models, and the selection and the cross
section drawn from real answers of the API (the selection as a job: POST /api/selections, its progress and its
result; the cross section computed in the request; an app in process, small configurations), compared with the
core's own documents."""

import contextlib
from typing import Literal

import numpy as np
import param
import pytest
from fastapi.testclient import TestClient
from pydantic import BaseModel, Field

from app.dashboard import compute, forms, plots
from app.dashboard.collect import ApiClient
from app.dashboard.pages import CrossSectionSection, RunForm, SelectionSection, _accepts, _query_value
from core.experiment.cross_section import CrossSectionConfig, run_cross_section
from core.experiment.scenarios import PRESET_NAMES
from core.experiment.selection import CANDIDATE_NAMES, SelectionConfig, run_selection
from core.vocabulary import CATALOG_NAMES, MINOR_BODY_NAMES
from tests.app.test_dashboard_plots import _run

# E = 1 uas, F = 1 %, Jupiter and Ceres on 1000 uniform sources: Jupiter is needed, Ceres is not.
SMALL_SELECTION = {"candidates": ["jupiter", "ceres"], "sources": 1000, "catalog": "uniform"}
SMALL_CROSS_SECTION = {"body": "saturn", "level_uas": 100.0, "sources": 2000, "catalog": "uniform"}


@contextlib.contextmanager
def _api(tmp, **settings):
    """An ApiClient of a real app, started (its own data folder, no shipped runs; one job worker process: the
    selection is a job of the queue)."""
    from app.main import create_app
    from app.settings import Settings

    (tmp / "static").mkdir()
    app = create_app(Settings(data_dir=tmp / "data", static_runs_dir=tmp / "static", **settings))
    with TestClient(app):
        yield ApiClient(app)


@pytest.fixture(scope="module")
def api(tmp_path_factory):
    with _api(tmp_path_factory.mktemp("bodies")) as api:
        yield api


def _filled(section, values: dict):
    for name, value in values.items():
        section.form.widgets[name].value = value
    return section


@pytest.fixture(scope="module")
def selection(api):
    """(the section after submitting the small selection, the core's document of the same body)."""
    section = _filled(SelectionSection(api), SMALL_SELECTION)
    _run(section.submit())
    return section, run_selection(SelectionConfig(**section.form.body()))


def test_the_selection_form_is_generated_from_the_model():
    widgets = SelectionSection(None).form.widgets
    assert list(widgets) == list(SelectionConfig.model_fields)
    assert widgets["candidates"].options == list(CANDIDATE_NAMES) == widgets["candidates"].value
    assert widgets["scenario"].options == list(PRESET_NAMES) and widgets["catalog"].options == list(CATALOG_NAMES)
    assert widgets["fraction"].description.endswith("[allowed: > 0, ≤ 1]")
    assert widgets["accuracy_uas"].label == "accuracy [µas]"
    body = SelectionSection(None).form.body()
    assert body["accuracy_uas"] == 1.0 and body["fraction"] == 0.01 and body["bodies"] == []
    SelectionConfig(**body)  # a valid selection as it stands


def test_choices_follow_the_models_literal_without_a_dashboard_change():
    class Widened(BaseModel):
        missing: list[Literal["jupiter", "ceres", "alpha-cen"]] = Field(default_factory=lambda: ["ceres"], max_length=1)
        body: Literal["jupiter", "ceres"] | None = "jupiter"

    missing, body = forms.field_widget(Widened, "missing", "t"), forms.field_widget(Widened, "body", "t")
    assert missing.options == ["jupiter", "ceres", "alpha-cen"] and missing.value == ["ceres"]
    assert missing.max_items == 1
    assert body.options == ["jupiter", "ceres"] and body.value == "jupiter"
    form = RunForm(None)
    for kind, model in RunForm.KINDS.items():
        enum = model.model_json_schema()["properties"]["missing"]["items"]["enum"]
        assert form.fields[kind]["missing"].options == enum
    assert set(MINOR_BODY_NAMES) <= set(form.fields["analytic"]["missing"].options)


def test_a_user_body_is_read_as_on_the_command_line():
    section = SelectionSection(None)
    section.form.widgets["bodies"].value = "name=vesta,gm_km3_s2=17.29,a_au=2.36,e=0.09"
    body = section.form.body()
    assert body["bodies"] == [{"name": "vesta", "gm_km3_s2": 17.29, "a_au": 2.36, "e": 0.09}]
    assert SelectionConfig(**body).bodies[0].a_au == 2.36
    cross = CrossSectionSection(None)
    cross.form.widgets["user_body"].value = "name=vesta,gm_km3_s2=17.29,a_au=2.36"
    assert CrossSectionConfig(**cross.form.body()).user_body.name == "vesta"
    section.form.widgets["bodies"].value = "name=vesta,mass=1"
    _run(section.submit())  # refused before any request (the client is None)
    assert section.alert.visible and "Input not readable" in section.alert.object and "mass=1" in section.alert.object


def test_the_selection_is_a_job_whose_id_is_the_shared_state(api, selection):
    section, _ = selection
    assert section.job and section.shown and not section.progress  # the job's id goes to the URL (select_job)
    shared = SelectionSection(api, job=section.job)  # a session opened with ?select_job=<id>
    _run(shared.show_job())
    assert shared.shown and shared.summary.object == section.summary.object  # its result, not a new computation
    assert shared.ranking.data["body"] == section.ranking.data["body"]


def test_the_ranking_marks_the_selected_set_of_the_api_answer(selection):
    section, core = selection
    ranking = section.ranking.data
    assert ranking["body"] == [row["name"] for row in core["ranking"]] == ["jupiter", "ceres"]
    assert ranking["model"] == [compute.SELECTED, compute.LEFT_OUT] and core["selected"] == ["jupiter"]
    assert ranking["E_percent"] == [row["E_percent"] for row in core["ranking"]]
    assert ranking["E_percent"][0] > 1.0 >= ranking["E_percent"][1]  # Jupiter alone is above 100 F = 1 %
    titles = {column.field: column.title for column in section.ranking_table.columns}
    assert titles["E_percent"] == "E%(1 µas) alone [%]" and titles["gm_km3_s2"] == "GM [km³/s²]"
    assert section.ranking_table.height == 30 + 26 * 2
    summary = section.summary.object
    assert "The model must contain: **jupiter**" in summary and "proven minimal" in summary
    assert "1000 sources (uniform)" in summary and f"{core['n_observations']} AL observations" in summary
    assert "No borderline candidate" in section.confirmation_text.object and section.confirmation.data["body"] == []
    assert section.shown and not section.button.disabled and not section.busy_note.visible
    assert not section.alert.visible


def test_the_greedy_steps_are_drawn_against_the_limit(selection):
    section, core = selection
    steps = section.steps
    assert list(steps.figure.x_range.factors) == ["all left out", "+ jupiter"]
    np.testing.assert_array_equal(steps.source.data["E_percent_left"], [s["E_percent_left"] for s in core["steps"]])
    assert steps.limit.data["y"] == [1.0] and steps.legend.items[0].label.value == "limit 100·F = 1 %"
    assert steps.source.data["colour"] == [plots.ABOVE_COLOUR, plots.WITHIN_COLOUR]
    floor = steps.bars.glyph.bottom
    assert 0 < floor < 1.0 and steps.figure.y_range.start == floor  # a log axis: zero is drawn at its floor
    assert core["steps"][-1]["E_percent_left"] == 0.0 and steps.source.data["top"][-1] == floor
    assert steps.source.data["label"] == [compute.percent_text(core["steps"][0]["E_percent_left"]), "0 %"]
    assert steps.figure.y_range.end > core["steps"][0]["E_percent_left"]
    assert steps.figure.title.text.startswith("E%(1 µas) of the bodies left out")


def test_an_api_problem_is_shown_naming_the_field(api):
    # beyond what the API computes inside a request (its time budget)
    section = _filled(SelectionSection(api), {**SMALL_SELECTION, "sources": 1_000_000})
    _run(section.submit())
    assert section.alert.visible and "Not computed** (422)" in section.alert.object
    assert "sources: " in section.alert.object  # the field that drives the cost
    assert not section.shown and not section.button.disabled


def test_the_token_field_is_sent_when_the_service_requires_one(tmp_path):
    with _api(tmp_path, api_token="secret") as api:
        section = _filled(CrossSectionSection(api, token_required=True), SMALL_CROSS_SECTION)
        assert section.token.visible and not CrossSectionSection(api).token.visible
        _run(section.submit())
        assert "Not computed** (401)" in section.alert.object and not section.shown
        section.token.value = "secret"
        _run(section.submit())
        assert section.shown and not section.alert.visible


def test_the_cross_section_is_drawn_against_the_date(api):
    section = _filled(CrossSectionSection(api), SMALL_CROSS_SECTION)
    _run(section.submit())
    core = run_cross_section(CrossSectionConfig(**SMALL_CROSS_SECTION))
    data = section.plots.source.data
    np.testing.assert_allclose(data["t"], (np.asarray(core["series"]["t_jd"]) - 2440587.5) * 86_400_000.0)
    assert data["cap_radius_deg"] == core["series"]["cap_radius_deg"]
    x_range, y_range = section.plots.deflection.x_range, section.plots.cap.y_range
    assert (x_range.start, x_range.end) == (data["t"][0], data["t"][-1])
    assert y_range.start < min(data["cap_radius_deg"]) < max(data["cap_radius_deg"]) < y_range.end
    summary = section.summary.object
    assert "saturn: deflection ≥ 100 µas at least once over 2014-01-01 .. 2019-01-01" in summary
    assert f"**sky**: {compute.percent_text(100 * core['sky_fraction'])}" in summary
    affected = round(core["catalog_fraction"] * 2000)
    assert f"{affected} of 2000 uniform sources" in summary and section.shown


def test_dates_and_query_values():
    assert compute.jd_to_unix_ms(2440587.5) == 0.0 and compute.iso_date(2451545.0) == "2000-01-01"
    assert _query_value("['jupiter', 'ceres']", param.List()) == ["jupiter", "ceres"]  # as Panel rewrites lists
    assert not _accepts(param.Number(), "abc") and not _accepts(param.Selector(objects=["a"]), "b")
    assert _accepts(param.Number(), 2.0)  # a refused value of a hand-edited URL is left out, not applied
    assert _query_value('["jupiter"]', param.List()) == ["jupiter"]
    assert _query_value("nominal", param.Selector()) == "nominal"
    assert _query_value("123", param.String()) == "123"
