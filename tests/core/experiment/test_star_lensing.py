"""Star microlensing of one background source: the deflection over the mission against the point-lens law,
the errors of the analytic model against those of the fixed-attitude solve, and errors that vanish far from
the lens."""

import numpy as np
import pytest
from pydantic import ValidationError

from core.experiment.star_lensing import StarLensingConfig, UserStar, run_star_lensing
from core.physics import constants as const
from core.physics.microlensing import PARSEC_KM

YEAR = dict(start="2014-01-01T00:00", end="2016-01-01T00:00")
POSITION = ("ra_cosdec_uas", "dec_uas")
MOTION = ("parallax_uas", "pmra_uas_yr", "pmdec_uas_yr")


def _lensing(**fields):
    return run_star_lensing(StarLensingConfig(**{**YEAR, **fields}))


def test_far_from_the_lens_the_shift_is_the_point_lens_one_and_only_a_position_error():
    doc = _lensing(offset_arcsec=3600.0, position_angle_deg=30.0)
    expected = np.hypot(doc["point_lens_shift_uas"]["east"], doc["point_lens_shift_uas"]["north"])
    assert 3.0 < expected < 3.8  # theta_E^2 / theta = 0.110"^2 / 1 deg
    mean = np.hypot(doc["deflection"]["mean_east_uas"], doc["deflection"]["mean_north_uas"])
    assert mean == pytest.approx(expected, rel=1e-3)
    for errors in doc["errors"].values():
        shift = np.hypot(*(errors[p] for p in POSITION))
        assert shift == pytest.approx(expected, rel=2e-3)
        assert max(abs(errors[p]) for p in MOTION) < 1e-3


def test_errors_vanish_thirty_degrees_away():
    """0.13 uas of constant shift; what varies is below 1e-4 uas (two roundings of a unit direction)."""
    doc = _lensing(offset_arcsec=30 * 3600.0)
    for errors in doc["errors"].values():
        assert 0.1 < np.hypot(*(errors[p] for p in POSITION)) < 0.2
        assert max(abs(errors[p]) for p in MOTION) < 1e-4


def test_close_to_alpha_cen_the_analytic_model_and_the_solve_agree():
    doc = _lensing(offset_arcsec=60.0, position_angle_deg=0.0, source_distance_pc=1000.0)
    analytic, solve = doc["errors"]["analytic"], doc["errors"]["solve"]
    size = np.hypot(analytic["ra_cosdec_uas"], analytic["dec_uas"])
    assert size > 100  # ~0.2 mas at 1'
    for p in POSITION:
        assert solve[p] == pytest.approx(analytic[p], abs=1e-2 * size)
    # The lens's 0.75" parallax moves the separation: a parallax error of ~1 uas, fitted alike by both.
    assert 0.3 < abs(solve["parallax_uas"]) < 5 and solve["parallax_uas"] == pytest.approx(analytic["parallax_uas"],
                                                                                           rel=0.15)
    assert doc["weak_field"] and doc["deflection"]["variation_uas"] > 1.0


def test_a_nearer_source_is_deflected_by_the_factor_one_minus_dl_over_ds():
    """theta_E^2 scales by 1 - D_L / D_S; GREM's mean deflection over the period follows the point-lens shift
    (the source's own 100 mas parallax changes the separation by < 1e-3 of 2')."""
    far = _lensing(offset_arcsec=120.0, end="2014-03-01T00:00")
    near = _lensing(offset_arcsec=120.0, end="2014-03-01T00:00", source_distance_pc=10.0)
    ratio = near["point_lens_shift_uas"]["north"] / far["point_lens_shift_uas"]["north"]
    assert ratio == pytest.approx(1 - (1000 / 750.81) / 10.0, rel=1e-5)
    for doc in (near, far):
        assert doc["deflection"]["mean_north_uas"] == pytest.approx(doc["point_lens_shift_uas"]["north"], rel=2e-3)
    assert near["source"]["parallax_mas"] == 100.0


def test_a_user_star_is_a_point_lens_of_its_mass_and_distance():
    star = UserStar(name="sun-like", ra_deg=100.0, dec_deg=20.0, mass_msun=1.0, distance_pc=10.0)
    doc = _lensing(star=star, offset_arcsec=20.0, end="2014-03-01T00:00")
    theta_e = np.sqrt(4 * const.GM_KM3_S2["sun"] / const.C_KMS**2 / (10.0 * PARSEC_KM)) / const.ARCSEC
    assert doc["lens"]["einstein_radius_arcsec"] == pytest.approx(theta_e, rel=1e-12)
    assert doc["lens"]["name"] == "sun-like" and doc["source"]["ra_deg"] == pytest.approx(100.0, abs=0.01)
    shift = np.hypot(doc["point_lens_shift_uas"]["east"], doc["point_lens_shift_uas"]["north"])
    assert shift == pytest.approx(0.5 * (np.sqrt(20.0**2 + 4 * theta_e**2) - 20.0) / 1e-6, rel=1e-9)


def test_a_source_in_front_of_the_lens_is_refused_and_the_strong_field_flagged():
    with pytest.raises(ValidationError, match="source_distance_pc"):
        StarLensingConfig(source_distance_pc=1.0)
    star = UserStar(ra_deg=100.0, dec_deg=20.0, mass_msun=1.0, distance_pc=10.0)  # theta_E = 0.0285"
    assert not _lensing(star=star, offset_arcsec=0.05, end="2014-02-01T00:00")["weak_field"]


def test_a_source_on_a_component_is_refused_and_an_unobserved_one_is_not_solved():
    with pytest.raises(ValueError, match="the source lies 1e-06\" from star"):
        _lensing(star=UserStar(ra_deg=10.0, dec_deg=0.0, mass_msun=1.0, distance_pc=5.0), offset_arcsec=1e-6)
    doc = _lensing(end="2014-01-03T00:00")  # two days: too few transits for five parameters
    assert doc["errors"] == {"analytic": None, "solve": None} and doc["source"]["n_transits"] < 5
