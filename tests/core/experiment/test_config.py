"""RunConfig and ExtraDeflector: defaults, normalisation, JSON round trip, errors naming field and range,
strict types, physical validation of extra deflectors, and the cost limits (core.experiment.cost) applied with a
context."""

import pytest
from pydantic import ValidationError

from core.experiment.config import EFFECTS, ExtraDeflector, RunConfig, describe_errors, validate_run_config
from core.experiment.cost import MIN_OBSERVATIONS_PER_KNOT, CostLimits, estimate_cost


def test_defaults_are_the_cli_defaults():
    config = RunConfig()
    assert (config.sources, config.catalog, config.missing) == (100_000, "gaia-bright", ["jupiter"])
    assert (config.start, config.end) == ("2014-01-01T00:00", "2019-01-01T00:00")
    assert (config.mode, config.solver) == ("linear", "pcg")
    assert (config.fix_attitude, config.keep_parallax_zero_point, config.knot_seconds) == (False, False, None)
    assert (config.sigma_ac_over_al, config.max_iterations, config.tolerance_uas, config.seed) == (5.0, 200, 1e-4, 0)
    assert config.extra_deflectors == []


def test_json_round_trip():
    config = RunConfig(
        sources=5000, catalog="uniform", missing=["sun", "quadrupoles"], mode="iterative", knot_seconds=120,
        extra_deflectors=[ExtraDeflector(mass_mjup=1000, x_au=0, y_au=0, z_au=100)],
    )
    assert RunConfig.model_validate_json(config.model_dump_json()) == config
    assert RunConfig.model_validate(config.model_dump(mode="json")) == config


@pytest.mark.parametrize(("missing", "expected"), [
    ("none", []), (["none"], []), ([], []), ("sun,jupiter", ["sun", "jupiter"]), (list(EFFECTS), list(EFFECTS)),
])
def test_missing_forms(missing, expected):
    assert RunConfig(missing=missing).missing == expected


def test_iso_dates_are_normalised():
    config = RunConfig(start="2014-01-01", end="2014-07-01 12:30:15")
    assert (config.start, config.end) == ("2014-01-01T00:00", "2014-07-01T12:30:15")


def test_catalog_may_be_a_path():
    assert RunConfig(catalog="/data/my-stars.csv").catalog == "/data/my-stars.csv"


@pytest.mark.parametrize(("kwargs", "field", "words"), [
    ({"sources": 0}, "sources", "greater than 0"),
    ({"sources": -3}, "sources", "greater than 0"),
    ({"missing": ["pluto"]}, "missing", "'relativistic-aberration'"),
    ({"missing": ["none", "sun"]}, "missing", "'sun'"),
    ({"missing": ["sun", "sun"]}, "missing", "repeated: sun"),
    ({"start": "soon"}, "start", "ISO date"),
    ({"start": "20140101x"}, "start", "ISO date"),
    ({"start": "2014-01-01T00:00+02:00"}, "start", "time zone"),
    ({"start": "1850-01-01", "end": "1900-01-01"}, "start", "1899-08-28..2053-09-09"),
    ({"end": "2054-01-01"}, "end", "1899-08-28..2053-09-09"),
    ({"start": "1899-07-29"}, "start", "less 30 days"),  # exactly the DE421 start: retarded times reach before it
    ({"start": "2050-01-01", "end": "2053-10-09"}, "end", "1899-08-28..2053-09-09"),
    ({"start": "2019-01-01T00:00"}, "end", "after start"),
    ({"start": "2016-01-01", "end": "2015-01-01"}, "end", "after start"),
    ({"mode": "fast"}, "mode", "'linear' or 'iterative'"),
    ({"solver": "lu"}, "solver", "'pcg' or 'si'"),
    ({"knot_seconds": 0}, "knot_seconds", "greater than or equal to 10"),
    ({"knot_seconds": 1}, "knot_seconds", "greater than or equal to 10"),
    ({"knot_seconds": 5e-324}, "knot_seconds", "greater than or equal to 10"),
    ({"knot_seconds": 1e6}, "knot_seconds", "less than or equal to 86400"),
    ({"sigma_ac_over_al": -1}, "sigma_ac_over_al", "greater than or equal to 0.1"),
    ({"sigma_ac_over_al": 1e-300}, "sigma_ac_over_al", "greater than or equal to 0.1"),
    ({"max_iterations": 10**12}, "max_iterations", "less than or equal to 10000"),
    ({"tolerance_uas": 1e-300}, "tolerance_uas", "greater than or equal to"),
    ({"sources": True}, "sources", "valid integer"),
    ({"sources": 2.0}, "sources", "valid integer"),
    ({"seed": False}, "seed", "valid integer"),
    ({"fix_attitude": 1}, "fix_attitude", "valid boolean"),
    ({"knot_seconds": True}, "knot_seconds", "valid number"),
    ({"sigma_ac_over_al": float("inf")}, "sigma_ac_over_al", "finite"),
    ({"max_iterations": 0}, "max_iterations", "greater than or equal to 1"),
    ({"tolerance_uas": 0}, "tolerance_uas", "greater than or equal to"),
    ({"seed": -1}, "seed", "greater than or equal to 0"),
    ({"catalog": ""}, "catalog", "at least 1"),
    ({"colour": "red"}, "colour", "Extra inputs"),
    ({"extra_deflectors": [{"mass_mjup": 0, "x_au": 0, "y_au": 0, "z_au": 1}]}, "extra_deflectors.0.mass_mjup",
     "greater than 0"),
    ({"extra_deflectors": [{"mass_mjup": 1e30, "x_au": 0, "y_au": 0, "z_au": 100}]},
     "extra_deflectors.0.mass_mjup", "less than or equal to 10000"),
    ({"extra_deflectors": [{"mass_mjup": 1, "x_au": 1e300, "y_au": 0, "z_au": 0}]}, "extra_deflectors.0.x_au",
     "0.1..100000 au"),
    ({"extra_deflectors": [{"mass_mjup": 1, "x_au": 0, "y_au": 0, "z_au": 0}]}, "extra_deflectors.0.x_au",
     "distance from the barycentre is 0 au"),
    ({"extra_deflectors": [{"mass_mjup": 1, "x_au": 0, "y_au": 0, "z_au": 50, "vy_kms": 1e6}]},
     "extra_deflectors.0.vy_kms", "at most 2997.92458 km/s"),
    ({"extra_deflectors": [{"mass_mjup": 1, "x_au": 0, "y_au": 0, "z_au": 50, "vz_kms": True}]},
     "extra_deflectors.0.vz_kms", "valid number"),
])
def test_errors_name_the_field_and_the_range(kwargs, field, words):
    with pytest.raises(ValidationError) as info:
        RunConfig(**kwargs)
    message = describe_errors(info.value)
    assert message.startswith(field), message
    assert words in message


def test_extra_deflector_spec():
    deflector = ExtraDeflector.from_spec("mass_mjup=1000,x_au=0,y_au=0,z_au=100")
    assert deflector.to_dict() == {
        "mass_mjup": 1000.0, "x_au": 0.0, "y_au": 0.0, "z_au": 100.0, "vx_kms": 0.0, "vy_kms": 0.0, "vz_kms": 0.0,
    }
    assert ExtraDeflector.from_spec(" mass_mjup = 2 , x_au=1, y_au=2, z_au=3, vz_kms=-4").vz_kms == -4.0


@pytest.mark.parametrize(("spec", "words"), [
    ("mass_mjup=1000,x_au=0", "z_au"),
    ("mass=3,x_au=0,y_au=0,z_au=1", "KEY=VALUE"),
    ("mass_mjup=heavy,x_au=0,y_au=0,z_au=1", "mass_mjup must be a number"),
    ("mass_mjup=1,mass_mjup=2,x_au=0,y_au=0,z_au=1", "given twice"),
    ("mass_mjup=-1,x_au=0,y_au=0,z_au=1", "mass_mjup: Input should be greater than 0"),
    ("", "KEY=VALUE"),
])
def test_extra_deflector_bad_spec(spec, words):
    with pytest.raises(ValueError, match=words):
        ExtraDeflector.from_spec(spec)


def test_deflector_limits_are_inclusive():
    deflector = ExtraDeflector(mass_mjup=1e4, x_au=0.0, y_au=1e5, z_au=0.0, vx_kms=2_997.92458)
    assert (deflector.mass_mjup, deflector.y_au, deflector.vx_kms) == (1e4, 1e5, 2_997.92458)
    assert RunConfig(sigma_ac_over_al=1e3, knot_seconds=10, tolerance_uas=1e-8).knot_seconds == 10.0


# --- cost limits (validated with context={"limits": ...}) ------------------------------------------------

LIMITS = CostLimits()


def refusal(**fields) -> str:
    with pytest.raises(ValidationError) as info:
        validate_run_config(fields, LIMITS)
    return describe_errors(info.value)


def test_without_limits_only_the_ranges_apply():
    config = RunConfig(sources=1, max_iterations=5000)  # direct use (tests, benches, notebooks)
    assert (config.sources, config.max_iterations) == (1, 5000)


def test_a_small_run_within_the_limits_is_accepted():
    config = validate_run_config({"sources": 2000, "catalog": "uniform", "end": "2014-07-01T00:00"}, LIMITS)
    assert config == RunConfig(sources=2000, catalog="uniform", end="2014-07-01T00:00")


@pytest.mark.parametrize(("fields", "field", "words"), [
    ({"sources": 200_001}, "sources", "less than or equal to 200000 (limit max_sources)"),
    ({"max_iterations": 1001}, "max_iterations", "less than or equal to 1000 (limit max_iterations)"),
    ({"sources": 5000, "start": "1900-01-01", "end": "2053-01-01"}, "end", "at most 7305 days (limit max_span_days)"),
    ({"sources": 2000, "end": "2014-01-01T00:00:00.000001"}, "end", "at least 180 days"),
    ({"sources": 2000, "end": "2014-01-01T00:01"}, "end", "at least 180 days"),
    ({"sources": 1}, "sources", "at least 10 sources"),
    ({"sources": 100, "end": "2015-01-01T00:00"}, "sources", "observations per attitude knot interval"),
    ({"sources": 2000, "end": "2014-07-01T00:00", "knot_seconds": 10}, "knot_seconds",
     "observations per attitude knot interval of 10 s"),
    ({"sources": 180_000, "end": "2021-01-01T00:00"}, "sources", "(limit max_observations)"),
])
def test_cost_limits_name_the_field_and_the_limit(fields, field, words):
    message = refusal(**fields)
    assert message.startswith(f"{field}: "), message
    assert words in message


@pytest.mark.parametrize(("fields", "field"), [
    ({"sources": 200_000}, "sources"),  # ~4.2 GiB, mostly observations
    ({"sources": 20_000, "end": "2034-01-01T00:00", "knot_seconds": 60}, "knot_seconds"),  # mostly attitude
])
def test_the_memory_limit_names_what_dominates(fields, field):
    with pytest.raises(ValidationError) as info:
        validate_run_config(fields, CostLimits(max_memory_bytes=2**30))
    message = describe_errors(info.value)
    assert message.startswith(f"{field}: ~") and "at most 1.0 GiB (limit max_memory)" in message, message


def test_fixed_attitude_needs_no_knots():
    config = validate_run_config({"sources": 100, "end": "2015-01-01T00:00", "fix_attitude": True}, LIMITS)
    cost = estimate_cost(config)
    assert (cost.knot_seconds, cost.attitude_coefficients, cost.observations_per_knot) == (None, 0, None)


def test_estimate_of_the_shipped_runs():
    # static/runs: 20,000 sources over 2014-2019 had 1,816,961 observations and automatic knots of 8683 s.
    cost = estimate_cost(RunConfig(sources=20_000))
    assert cost.observations == pytest.approx(1_816_961, rel=0.01)
    assert cost.knot_seconds == pytest.approx(8683, rel=0.01)
    assert cost.observations_per_knot == pytest.approx(100.0)
    assert 0.61e9 <= cost.memory_bytes <= 1.3 * 0.61e9  # measured peak RSS 0.61 GB: over-estimated, not by much


def test_automatic_knots_are_clipped_and_checked():
    cost = estimate_cost(RunConfig(sources=500, end="2015-01-01T00:00"))
    assert cost.knot_seconds == 86_400.0
    assert cost.observations_per_knot == pytest.approx(500 * 18.2 / 365.25, rel=1e-3)
    assert cost.observations_per_knot >= MIN_OBSERVATIONS_PER_KNOT


def test_automatic_knot_seconds_aims_at_100_observations_per_interval_within_the_range():
    from core.experiment.config import KNOT_SECONDS_RANGE
    from core.experiment.cost import AUTOMATIC_OBSERVATIONS_PER_KNOT, automatic_knot_seconds

    # 1e6 observations over 1e8 s: 0.01 per second, so 100 observations take 1e4 s
    assert automatic_knot_seconds(1e6, 1e8) == pytest.approx(AUTOMATIC_OBSERVATIONS_PER_KNOT / 0.01)
    assert automatic_knot_seconds(1.0, 1e8) == KNOT_SECONDS_RANGE[1]
    assert automatic_knot_seconds(1e12, 1e8) == KNOT_SECONDS_RANGE[0]


def test_a_study_is_priced_with_its_truncations():
    from core.experiment.config import StudyConfig
    from core.experiment.cost import BYTES_PER_TRUNCATION_OBSERVATION, BYTES_PER_TRUNCATION_SOURCE

    common = dict(sources=100_000, catalog="uniform")
    one, study = estimate_cost(RunConfig(**common)), estimate_cost(StudyConfig(**common))
    truncations = len(StudyConfig(**common).truncations())
    expected = (truncations - 1) * (BYTES_PER_TRUNCATION_OBSERVATION * one.system_observations
                                    + BYTES_PER_TRUNCATION_SOURCE * common["sources"])
    assert truncations == 12 and study.memory_bytes - one.memory_bytes == pytest.approx(expected)
