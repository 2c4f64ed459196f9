"""RunConfig and ExtraDeflector: defaults, normalisation, JSON round trip, errors naming field and range."""

import pytest
from pydantic import ValidationError

from core.config import EFFECTS, ExtraDeflector, RunConfig, describe_errors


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
    ({"start": "1850-01-01", "end": "1900-01-01"}, "start", "1899-07-29..2053-10-09"),
    ({"end": "2054-01-01"}, "end", "1899-07-29..2053-10-09"),
    ({"start": "2019-01-01T00:00"}, "end", "after start"),
    ({"start": "2016-01-01", "end": "2015-01-01"}, "end", "after start"),
    ({"mode": "fast"}, "mode", "'linear' or 'iterative'"),
    ({"solver": "lu"}, "solver", "'pcg' or 'si'"),
    ({"knot_seconds": 0}, "knot_seconds", "greater than 0"),
    ({"sigma_ac_over_al": -1}, "sigma_ac_over_al", "greater than 0"),
    ({"sigma_ac_over_al": float("inf")}, "sigma_ac_over_al", "finite"),
    ({"max_iterations": 0}, "max_iterations", "greater than or equal to 1"),
    ({"tolerance_uas": 0}, "tolerance_uas", "greater than 0"),
    ({"seed": -1}, "seed", "greater than or equal to 0"),
    ({"catalog": ""}, "catalog", "at least 1"),
    ({"colour": "red"}, "colour", "Extra inputs"),
    ({"extra_deflectors": [{"mass_mjup": 0, "x_au": 0, "y_au": 0, "z_au": 1}]}, "extra_deflectors.0.mass_mjup",
     "greater than 0"),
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
