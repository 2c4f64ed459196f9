"""The runs shipped in the package (app/data/runs) are fresh: written by the current code's schema, with the
configs, truncations and stats.json keys `gaiarel precompute` with its defaults would write today; their stats
match their (mean) maps, they record their provenance, and they fit the size budget."""

import functools
import json

import healpy as hp
import numpy as np
import pytest
from astropy.table import Table

from app.jobs.store import RunRecord, study_run_id
from app.precompute import ANALYTIC_NAME, DEFAULT_SOURCES, FICTITIOUS_DEFLECTOR, SIZE_BUDGET_BYTES, STUDY_NAME
from app.services.runs import job_folder, precomputed_entries
from app.settings import PACKAGED_STATIC_RUNS_DIR, Settings
from core.experiment.config import AnalyticConfig, RunConfig, StudyConfig
from core.products import runfolder
from core.products.runfolder import SCHEMA_VERSION
from core.products.skymap import pixel_counts
from core.products.stats import KAPPA
from core.vocabulary import PARAMETERS, TRUNCATABLE

ENTRIES = precomputed_entries(PACKAGED_STATIC_RUNS_DIR)
SETTINGS = Settings(data_dir="/nonexistent", static_runs_dir=PACKAGED_STATIC_RUNS_DIR)


def _folder(run_id):
    entry = ENTRIES[run_id]
    record = RunRecord(run_id, entry.config, "done", "done", 1.0, "", "", "", None, True, entry.kind, entry.study_id,
                       entry.label)
    return job_folder(SETTINGS, record)


SHIPPED_RUNS = sorted(run_id for run_id, entry in ENTRIES.items() if entry.kind == "run")


def _stats(run_id):
    return json.loads((_folder(run_id) / "stats.json").read_text())


def test_something_is_shipped_within_the_budget():
    assert SHIPPED_RUNS and any(entry.kind == "study" for entry in ENTRIES.values())
    size = sum(path.stat().st_size for path in PACKAGED_STATIC_RUNS_DIR.rglob("*") if path.is_file())
    assert size <= SIZE_BUDGET_BYTES, f"{size / 1e6:.1f} MB shipped"


@pytest.mark.parametrize("run_id", SHIPPED_RUNS)
def test_a_shipped_run_has_the_current_schema_and_its_provenance(run_id):
    stats = json.loads((_folder(run_id) / "stats.json").read_text())
    assert stats["schema_version"] == SCHEMA_VERSION
    assert {"command", "versions", "git"} <= stats["provenance"].keys()
    assert stats["provenance"]["command"].startswith("gaiarel precompute")
    assert len(Table.read(_folder(run_id) / "errors.fits")) == stats["shipped_sources"] <= stats["n_sources"]


def assert_maps_match_stats(run_dir, stats, counts):
    """A run folder's mean maps against its stats.json, given the number of mapped sources per pixel (RING, at
    the maps' nside). Exact properties of a mean, up to the float32 rounding of shipped maps (relative 6e-8;
    1e-6 allowed): each pixel lies within the parameter's [min, max]; the count-weighted mean of the pixels is
    the mean of the sources, which lies within one standard deviation of their median (|mean - median| <= std);
    and the count-weighted variance of the pixel means about it is at most the sources' variance (the law of
    total variance). A map of another run or parameter fails them."""
    assert runfolder.map_statistic(stats) == "mean"
    for name in PARAMETERS:
        values = runfolder.read_parameter_map(run_dir, name)
        assert values.size == counts.size, name
        seen = counts > 0
        assert np.all((values != hp.UNSEEN) == seen), name  # a value exactly where sources are
        summary = stats["parameters"][name]
        slack = 1e-6 * max(abs(summary["min"]), abs(summary["max"])) + 1e-12
        assert summary["min"] - slack <= values[seen].min() and values[seen].max() <= summary["max"] + slack, name
        weights = counts[seen] / counts.sum()
        mean = weights @ values[seen]
        assert abs(mean - summary["median"]) <= summary["std"] * (1 + 1e-6) + slack, (name, mean, summary)
        assert weights @ (values[seen] - mean) ** 2 <= summary["std"] ** 2 * (1 + 1e-5) + slack**2, name


@functools.lru_cache(maxsize=4)
def _catalogue_counts(catalog, sources, seed, nside):
    source = runfolder.catalogue(catalog, sources, seed)
    return pixel_counts(source.ra_rad, source.dec_rad, nside)


@pytest.mark.parametrize("run_id", SHIPPED_RUNS)
def test_a_shipped_runs_stats_match_its_maps(run_id):
    """The shipped errors.fits holds only the top sources: the sources per pixel come from the run's catalogue,
    regenerated from its config (every source of a shipped run is solved, so all of them are mapped)."""
    stats = _stats(run_id)
    config = stats["config"]
    assert stats["n_sources"] == config["sources"]
    nside = hp.npix2nside(runfolder.read_parameter_map(_folder(run_id), PARAMETERS[0]).size)
    counts = _catalogue_counts(config["catalog"], config["sources"], config["seed"], nside)
    assert_maps_match_stats(_folder(run_id), stats, counts)


def test_the_map_check_holds_for_a_fresh_precompute(small_precompute):
    """The same check on runs precompute writes now (shipped folder), with the sources per pixel from the full
    errors table (the solved sources, NaN-free rows): the check itself is exercised on today's schema."""
    out, full = small_precompute
    for name in ("jupiter", "extra-1"):
        errors = Table.read(runfolder.errors_path(full / STUDY_NAME / name))
        solved = np.isfinite(np.asarray(errors["d_dec_uas"], float))
        nside = hp.npix2nside(runfolder.read_parameter_map(out / STUDY_NAME / name, PARAMETERS[0]).size)
        counts = pixel_counts(np.radians(np.asarray(errors["ra_deg"], float)[solved]),
                              np.radians(np.asarray(errors["dec_deg"], float)[solved]), nside)
        assert_maps_match_stats(out / STUDY_NAME / name, runfolder.read_stats(out / STUDY_NAME / name), counts)


# --- freshness: what `gaiarel precompute` with its defaults would write today ----------------------------------

def _default_configs():
    """The configs app.precompute.precompute builds with its defaults (no option given)."""
    study = StudyConfig(sources=DEFAULT_SOURCES, catalog="uniform", only=list(TRUNCATABLE),
                        extra_deflectors=[FICTITIOUS_DEFLECTOR], seed=0)
    analytic = AnalyticConfig(sources=DEFAULT_SOURCES, catalog="uniform", missing=["jupiter"], seed=0,
                              start=study.start, end=study.end)
    return study, analytic


def test_the_shipped_runs_were_made_by_precompute_with_its_defaults():
    study_doc = json.loads((PACKAGED_STATIC_RUNS_DIR / STUDY_NAME / "study.json").read_text())
    assert study_doc["provenance"]["command"] == "gaiarel precompute"
    assert _stats(ANALYTIC_NAME)["provenance"]["command"] == "gaiarel precompute"


def _as_today(model, config: dict) -> dict:
    """A shipped config read with today's model and dumped again: a field added since with a default that
    changes nothing reads as that default; a field renamed (extra fields are forbidden) or re-defaulted (the
    shipped value differs) shows."""
    return model.model_validate(config).model_dump(mode="json")


def test_the_shipped_study_has_todays_config_and_every_truncation():
    """The study's config, read with today's StudyConfig, equals that of the defaults, its rows are every effect
    of core.vocabulary.TRUNCATABLE plus the fictitious deflector, and each row's run holds the RunConfig a separate
    `gaiarel solve` would use."""
    study, _ = _default_configs()
    document = json.loads((PACKAGED_STATIC_RUNS_DIR / STUDY_NAME / "study.json").read_text())
    assert _as_today(StudyConfig, document["config"]) == study.model_dump(mode="json")
    assert [row["label"] for row in document["rows"]] == [*TRUNCATABLE, "extra-1"]
    assert document["kappa"] == list(KAPPA)
    for truncation, row in zip(study.truncations(), document["rows"], strict=True):
        stats = _stats(study_run_id(STUDY_NAME, row["run"]))
        assert row["label"] == truncation.label
        assert _as_today(RunConfig, stats["config"]) == study.run_config(truncation).model_dump(mode="json")


def test_the_shipped_analytic_run_has_todays_config():
    _, analytic = _default_configs()
    assert _as_today(AnalyticConfig, _stats(ANALYTIC_NAME)["config"]) == analytic.model_dump(mode="json")


@pytest.mark.parametrize("run_id", SHIPPED_RUNS)
def test_a_shipped_run_has_the_keys_precompute_writes_today(run_id, small_precompute):
    """The same stats.json keys (and parameters, thresholds) as a run precompute writes now on a small case."""
    out, _ = small_precompute
    fresh = (json.loads((out / ANALYTIC_NAME / "stats.json").read_text()) if run_id == ANALYTIC_NAME
             else json.loads((out / STUDY_NAME / "jupiter" / "stats.json").read_text()))
    stats = _stats(run_id)
    assert stats.keys() == fresh.keys()
    assert list(stats["parameters"]) == list(PARAMETERS) == list(fresh["parameters"])
    assert stats["kappa"] == fresh["kappa"] == list(KAPPA)
    assert stats["schema_version"] == fresh["schema_version"] == SCHEMA_VERSION
