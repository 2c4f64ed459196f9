"""POST /api/selection, /api/cross-section and /api/star-lensing in process: the documents of the core, and 422s
naming the field."""

import pytest

from core.experiment.cross_section import CrossSectionConfig, run_cross_section
from core.experiment.selection import SelectionConfig, run_selection
from core.experiment.star_lensing import StarLensingConfig, run_star_lensing

SMALL = {"sources": 2000, "catalog": "uniform"}


@pytest.fixture
def idle_client(make_client):
    return make_client(start_jobs=False)


def test_selection_returns_the_core_document(idle_client):
    body = {"accuracy_uas": 1.0, "fraction": 0.01, "candidates": ["jupiter", "saturn"], **SMALL}
    response = idle_client.post("/api/selection", json=body)
    assert response.status_code == 200, response.text
    doc = response.json()
    core = run_selection(SelectionConfig(**body))
    assert doc["selected"] == core["selected"] == ["jupiter"]
    assert [r["E_percent"] for r in doc["ranking"]] == [r["E_percent"] for r in core["ranking"]]
    # every key of the core's document reaches the client (the response model drops none): intervals, support
    assert doc.keys() == core.keys() and doc["support"] == core["support"]
    assert doc["ranking"][0].keys() == core["ranking"][0].keys()
    assert doc["E_percent_left_ci95"] == core["E_percent_left_ci95"]


def test_selection_over_the_api_limit_names_the_field(idle_client):
    response = idle_client.post("/api/selection", json={"accuracy_uas": 1.0, "fraction": 0.01, "sources": 10**6})
    assert response.status_code == 422
    assert "sources" in response.text


def test_selection_invalid_fraction_is_422(idle_client):
    response = idle_client.post("/api/selection", json={"accuracy_uas": 1.0, "fraction": 5})
    assert response.status_code == 422 and "fraction" in response.text


def test_cross_section_returns_the_core_document(idle_client):
    body = {"body": "saturn", "level_uas": 100.0, **SMALL}
    response = idle_client.post("/api/cross-section", json=body)
    assert response.status_code == 200, response.text
    core = run_cross_section(CrossSectionConfig(**body))
    doc = response.json()
    assert doc["sky_fraction"] == core["sky_fraction"] and doc["catalog_fraction"] == core["catalog_fraction"]
    assert len(doc["series"]["t_jd"]) == len(core["series"]["t_jd"])


def test_cross_section_bad_level_is_422(idle_client):
    response = idle_client.post("/api/cross-section", json={"body": "saturn", "level_uas": 0})
    assert response.status_code == 422 and "level_uas" in response.text


def test_star_lensing_returns_the_core_document(idle_client):
    body = {"offset_arcsec": 30.0, "source_distance_pc": 500.0, "end": "2015-01-01T00:00"}
    response = idle_client.post("/api/star-lensing", json=body)
    assert response.status_code == 200, response.text
    doc, core = response.json(), run_star_lensing(StarLensingConfig(**body))
    assert doc["errors"] == core["errors"] and doc["source"]["parallax_mas"] == 2.0
    assert len(doc["series"]["t_jd"]) == len(doc["series"]["north_uas"]) == 366


def test_openapi_lists_the_routes(idle_client):
    paths = idle_client.get("/openapi.json").json()["paths"]
    assert {"/api/selection", "/api/cross-section", "/api/star-lensing"} <= set(paths)


@pytest.mark.parametrize("path, body, field", [
    ("/api/cross-section", {"level_uas": 1e300}, "level_uas"),
    ("/api/cross-section", {"level_uas": 1.0, "user_body": {"name": "x", "gm_km3_s2": 1.0, "a_au": 1e-200}}, "a_au"),
    ("/api/selection", {"accuracy_uas": 1e-300, "fraction": 0.1}, "accuracy_uas"),
    ("/api/selection", {"accuracy_uas": 1.0, "fraction": 0.1,
                        "bodies": [{"name": "x", "gm_km3_s2": 1e300, "a_au": 2.0}]}, "gm_km3_s2"),
    ("/api/selection", {"accuracy_uas": 1.0, "fraction": 0.1,
                        "bodies": [{"name": "x", "gm_km3_s2": 1.0, "spk_path": "/etc/passwd", "spk_target": 5}]},
     "spk_path"),
    ("/api/star-lensing", {"source_distance_pc": 1.0}, "source_distance_pc"),
    ("/api/star-lensing", {"step_days": 0.01}, "step_days"),  # 182,000 samples: above max_track_samples
    ("/api/star-lensing", {"start": "1950-01-01T00:00", "step_days": 10.0}, "end"),  # 69 years: above max_span_days
    ("/api/star-lensing", {"star": {"ra_deg": 1.0, "dec_deg": 1.0, "mass_msun": 1.0, "distance_pc": 5.0},
                           "offset_arcsec": 1e-9}, "offset_arcsec"),
    ("/api/star-lensing", {"star": {"ra_deg": 10.0, "dec_deg": 0.0, "mass_msun": -1.0, "distance_pc": 5.0}},
     "mass_msun"),
])
def test_out_of_range_inputs_are_422_naming_the_field(idle_client, path, body, field):
    response = idle_client.post(path, json=body)
    assert response.status_code == 422 and field in response.text
