"""The convergence study (core.experiment.convergence): one study per knot interval and number of primaries,
and its table."""

import csv
import json

from core.experiment.config import StudyConfig
from core.experiment.convergence import TABLE_KAPPA, run_convergence


def test_the_convergence_study_refits_every_setting(tmp_path):
    config = StudyConfig(sources=1500, catalog="uniform", end="2015-01-01T00:00", only=["earth"],
                         reference_fraction=0.05)
    document = run_convergence(config, [14400.0, 28800.0], [1500], tmp_path)
    assert [s["knot_seconds"] for s in document["settings"]] == [14400.0, 28800.0]
    assert [(r["label"], r["knot_seconds"]) for r in document["rows"]] == [("earth", 14400.0), ("earth", 28800.0)]
    for setting, row in zip(document["settings"], document["rows"], strict=True):
        study = json.loads((tmp_path / setting["folder"] / "study.json").read_text())
        assert study["knot_seconds"] == setting["knot_seconds"]
        assert row["E_percent"] == [study["rows"][0]["E_percent"][study["kappa"].index(k)] for k in TABLE_KAPPA]
        assert row["fitted_zero_point_sigma_uas"] > 0 and 0 <= row["zero_point_correlation_with_attitude"] < 1
    with open(tmp_path / "convergence.csv", newline="") as handle:
        table = list(csv.DictReader(handle))
    assert len(table) == 2 and float(table[1]["knot_seconds"]) == 28800.0
    first = {key: float(table[0][key]) for key in ("E_percent_1_ci95_lo", "E_percent_1", "E_percent_1_ci95_hi")}
    assert first["E_percent_1_ci95_lo"] <= first["E_percent_1"] <= first["E_percent_1_ci95_hi"]


def test_automatic_knots_are_never_shorter_than_the_floor():
    """~100 observations per interval, but at least MIN_AUTOMATIC_KNOT_SECONDS (chosen from the convergence
    study); a configured interval is used as given."""
    from types import SimpleNamespace

    from core.experiment.cost import automatic_knot_seconds
    from core.experiment.pipeline import MIN_AUTOMATIC_KNOT_SECONDS, attitude_splines

    span = 5 * 365.25 * 86400.0
    setup = SimpleNamespace(config=SimpleNamespace(knot_seconds=None), start_jd=2456658.5,
                            end_jd=2456658.5 + span / 86400.0, duration_s=span)
    many = 1e8  # transits: ~160 s automatically
    assert automatic_knot_seconds(many, span) < MIN_AUTOMATIC_KNOT_SECONDS
    assert attitude_splines(setup, many).knot_seconds == MIN_AUTOMATIC_KNOT_SECONDS
    assert attitude_splines(setup, 1e6).knot_seconds == automatic_knot_seconds(1e6, span) > 3600.0
    setup.config.knot_seconds = 877.0
    assert attitude_splines(setup, many).knot_seconds == 877.0
