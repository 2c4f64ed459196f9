"""gaiarel study: every truncation refitted on one set of observations equals its own solve."""

import csv
import json

import numpy as np
import pytest
from astropy.table import Table
from pydantic import ValidationError

from core.experiment.config import StudyConfig
from core.experiment.pipeline import run_pipeline
from core.experiment.study import run_study

COMMON = dict(sources=600, catalog="uniform", end="2015-01-01T00:00", seed=3, primary_sources=400)
EXTRA = {"mass_mjup": 1000.0, "x_au": 0.0, "y_au": 0.0, "z_au": 100.0}
# A user body: a 1000-Ceres-mass body on an orbit near Jupiter's (to make its errors visible).
ROCK = {"name": "rock", "gm_km3_s2": 6.26e4, "radius_km": 500.0, "a_au": 5.2, "e": 0.05, "i_deg": 1.3,
        "node_deg": 100.0, "peri_deg": 270.0, "mean_anomaly_deg": 60.0}
COLUMNS = ("d_ra_cosdec_uas", "d_dec_uas", "d_parallax_uas", "d_pmra_uas_yr", "d_pmdec_uas_yr")


def _errors(folder):
    table = Table.read(folder / "errors.fits")
    return np.stack([np.asarray(table[c]) for c in COLUMNS], axis=1)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("study")
    config = StudyConfig(only=["jupiter", "sun", "quadrupoles", "alpha-cen"],
                         combinations=[["saturn", "uranus"], ["ceres", "pallas"]], extra_deflectors=[EXTRA],
                         bodies=[ROCK], **COMMON)
    return config, run_study(config, out), out


def test_each_row_equals_a_separate_solve(study, tmp_path):
    config, document, out = study
    assert [row["label"] for row in document["rows"]] == ["jupiter", "sun", "quadrupoles", "alpha-cen",
                                                          "saturn+uranus", "ceres+pallas", "extra-1", "rock"]
    for truncation, row in zip(config.truncations(), document["rows"], strict=True):
        if row["label"] in ("alpha-cen", "ceres+pallas", "extra-1", "rock"):  # the added bodies have a signal
            assert row["max_abs_error"] > 1e-5, row["label"]
        alone = run_pipeline(config.run_config(truncation), tmp_path / row["label"])
        assert np.nanmax(np.abs(_errors(out / row["run"]) - _errors(tmp_path / row["label"]))) < 1e-6
        assert row["E_percent"] == alone["E_percent"] and row["max_abs_error"] == alone["max_abs_error"]
        stats = json.loads((out / row["run"] / "stats.json").read_text())
        assert stats["config"] == alone["config"] and stats["study"] == row["label"]


def test_study_table_files(study):
    _, document, out = study
    on_disk = json.loads((out / "study.json").read_text())
    assert on_disk["rows"] == document["rows"] and on_disk["kappa"] == document["kappa"]
    assert {"catalogue", "transits", "synthesis", "solve", "secondaries", "statistics", "total"} <= set(
        on_disk["timings_s"])
    with open(out / "study.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert [r["label"] for r in rows] == [r["label"] for r in document["rows"]]
    sun = next(r for r in rows if r["label"] == "sun")
    assert float(sun["E_percent_0.1"]) == 100.0 and float(sun["parallax_zero_point_uas"]) < -1000
    # the missing Sun dwarfs Jupiter, which dwarfs the quadrupoles
    table = {r["label"]: r for r in document["rows"]}
    assert table["sun"]["max_abs_error"] > table["jupiter"]["max_abs_error"] > table["quadrupoles"]["max_abs_error"]


@pytest.mark.parametrize("fields, where", [
    ({"only": ["pluto"]}, "only.0"),
    ({"only": []}, "only"),
    ({"only": ["sun", "sun"]}, "only"),
    ({"combinations": [["sun"]]}, "combinations"),
    ({"missing": ["sun"]}, "missing"),
    ({"mode": "iterative"}, "mode"),
])
def test_bad_study_configs_name_the_field(fields, where):
    with pytest.raises(ValidationError) as info:
        StudyConfig(**{**COMMON, **fields})
    assert where in {".".join(str(p) for p in e["loc"]) for e in info.value.errors()}
