"""The compiled synthesis pass against core.physics.grem's vectorised model, its quadrupole bound and its parallel
path."""

from dataclasses import replace

import numba
import numpy as np
import pytest

from core.experiment.config import RunConfig
from core.experiment.pipeline import fitting_model, generating_model, prepare
from core.physics import constants as const
from core.physics.grem import RelativityModel, coordinate_direction, quadrupole_deflection, unit
from core.survey.scanning import field_angles
from core.survey.synthesis import QUADRUPOLE_BOUND_FACTOR, QUADRUPOLE_SKIP_UAS, ModelSet, state_grid, synthesise
from core.survey.transits import Transits, find_transits

UAS = const.UAS
ONE_YEAR = dict(start="2014-01-01T00:00", end="2015-01-01T00:00")


@pytest.fixture(scope="module")
def survey():
    """1500 uniform sources over a year, with an extra deflector, and their transits."""
    extra = [{"mass_mjup": 1000.0, "x_au": 0.0, "y_au": 0.0, "z_au": 100.0, "vx_kms": 5.0}]
    setup = prepare(RunConfig(sources=1500, catalog="uniform", missing=["jupiter", "quadrupoles"],
                              extra_deflectors=extra, observer="sun-earth-line", **ONE_YEAR))  # `observer` fixture
    transits = find_transits(setup.law, setup.catalog.unit_vectors(), setup.start_jd, setup.end_jd)
    return setup, transits


def reference_angles(setup, transits, model, observer):
    """Field angles from core.physics.grem's vectorised model and core.survey.scanning.field_angles, transit by
    transit."""
    t = transits.t_jd
    x_obs, v_obs = observer.state(t)
    k = coordinate_direction(*setup.truth.take(transits.source_index), setup.truth.epoch_jd, t, x_obs)
    s = model.observed_direction(k, t, x_obs, v_obs)
    eta, zeta, _ = field_angles(setup.law.attitude_matrix(t), s, transits.fov,
                                basic_angle_rad=setup.law.basic_angle_rad)
    return np.stack([eta, zeta], axis=-1), model.occulted(k, t, x_obs)


def test_angles_of_each_model_match_the_vectorised_grem(survey, eph, observer):
    setup, transits = survey
    models = [generating_model(setup.config, eph), fitting_model(setup.config, eph),
              RelativityModel.full(eph).without("relativistic-aberration")]
    syn = synthesise(setup.truth, transits, ModelSet.of(models, setup.start_jd, setup.end_jd, eph), setup.law,
                     setup.observer)
    for j, model in enumerate(models):
        expected, occulted = reference_angles(setup, transits, model, observer)
        # float64 rounding of unit vectors (~5e-5 uas) plus skipped quadrupoles (<= 1e-4 uas per planet)
        assert np.abs(syn.angles[j] - expected).max() < 5e-4 * UAS
        if j == 0:
            np.testing.assert_array_equal(syn.occulted, occulted)


def test_differences_are_model_zero_minus_model_j_in_uas(survey):
    setup, transits = survey
    raw = synthesise(setup.truth, transits, setup.models, setup.law, setup.observer).angles
    diff = synthesise(setup.truth, transits, setup.models, setup.law, setup.observer, differences=True).angles
    assert diff.shape == (1, len(transits), 2)
    np.testing.assert_allclose(diff[0], (raw[0] - raw[1]) / UAS, rtol=0, atol=1e-9)
    # the missing Jupiter and quadrupoles and the extra deflector leave mas-level differences
    assert 100 < np.abs(diff[0]).max() < 1e6


def test_parallel_and_serial_passes_are_identical(survey):
    setup, transits = survey
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        serial = synthesise(setup.truth, transits, setup.models, setup.law, setup.observer, partials=True)
    finally:
        numba.set_num_threads(before)
    parallel = synthesise(setup.truth, transits, setup.models, setup.law, setup.observer, partials=True)
    assert before >= 1
    for a, b in ((serial.angles, parallel.angles), (serial.source_partials, parallel.source_partials),
                 (serial.attitude_axes, parallel.attitude_axes), (serial.occulted, parallel.occulted)):
        np.testing.assert_array_equal(a, b)


def test_quadrupole_bound_holds_and_is_not_loose():
    """|dn_Q| <= 48 m J2 R^2 / b^3 for every geometry, observer near or far, body in front or behind."""
    rng = np.random.default_rng(3)
    n = 20_000
    k = unit(rng.normal(size=(n, 3)))
    pole = unit(rng.normal(size=3))
    distance_km = 10 ** rng.uniform(5.5, 9.5, n)
    x_ob = unit(rng.normal(size=(n, 3))) * distance_km[:, None]
    gm, j2, radius = const.GM_KM3_S2["jupiter"], const.J2["jupiter"], const.J2_REFERENCE_RADIUS_KM["jupiter"]
    dn = np.linalg.norm(quadrupole_deflection(k, x_ob, gm, j2, radius, pole), axis=-1)
    impact = np.linalg.norm(np.cross(k, x_ob), axis=-1)
    bound = QUADRUPOLE_BOUND_FACTOR * gm / const.C_KMS**2 * j2 * radius**2 / impact**3
    ratio = dn / bound
    assert ratio.max() <= 1.0
    # the far-observer maximum is 4 m J2 R^2 / b^3 (1/12 of the bound); near observers reach a little more
    assert 0.08 < ratio.max() < 0.2


def test_skipped_quadrupoles_contribute_less_than_the_threshold(survey, eph, observer):
    """With the quadrupoles in the models: every difference to the exact vectorised model is below the skip
    threshold plus rounding, although most quadrupole terms are skipped."""
    setup, transits = survey
    model = RelativityModel.full(eph)
    expected, _ = reference_angles(setup, transits, model, observer)
    got = synthesise(setup.truth, transits, ModelSet.of([model], setup.start_jd, setup.end_jd, eph), setup.law,
                     setup.observer).angles[0]
    assert np.abs(got - expected).max() < (4 * QUADRUPOLE_SKIP_UAS + 1e-4) * UAS


def test_corrections_are_applied_relative_to_the_reference(survey):
    setup, transits = survey
    delta = np.random.default_rng(5).normal(0.0, 1000.0, (len(setup.catalog), 5))
    relative = synthesise(setup.truth, transits, setup.models.select([1]), setup.law, setup.observer,
                          delta_uas=delta).angles[0]
    absolute = synthesise(setup.truth.corrected(delta), transits, setup.models.select([1]), setup.law,
                          setup.observer).angles[0]
    # the same prediction; the absolute route rounds ra, dec at 1 rad (~5e-5 uas) and adds a second-order term
    assert np.abs(relative - absolute).max() < 1e-3 * UAS


def test_observer_grid_must_share_the_model_nodes(survey, eph, observer):
    setup, transits = survey
    other = state_grid(observer.state, setup.start_jd - 30.0, setup.end_jd, eph)
    with pytest.raises(ValueError, match="grid nodes"):
        synthesise(setup.truth, transits, setup.models, setup.law, other)


def test_quadrupoles_are_computed_close_to_a_giant_planet(eph, observer):
    """Sources 30 arcsec to 1 deg from Jupiter: the quadrupole term is there (up to ~1000 uas) and exact."""
    t0, t1 = 2456658.5, 2457023.5
    setup = prepare(RunConfig(sources=600, catalog="uniform", missing=[], observer="sun-earth-line", **ONE_YEAR))
    t = np.linspace(t0 + 10, t1 - 10, 400)
    x_obs = observer.state(t)[0]
    toward = unit(eph.state("jupiter", t)[0] - x_obs)
    offset = unit(np.cross(toward, [0.0, 0.0, 1.0])) * np.geomspace(1.5e-4, 1.7e-2, t.size)[:, None]
    u = unit(toward + offset)
    params = type(setup.truth)(np.arctan2(u[:, 1], u[:, 0]), np.arcsin(u[:, 2]), np.zeros(t.size),
                               np.zeros(t.size), np.zeros(t.size), 0.5 * (t0 + t1))
    transits = Transits(np.arange(t.size, dtype=np.int32), t, np.zeros(t.size, np.int8), np.zeros(t.size),
                        np.zeros(t.size))
    full, no_quadrupoles = RelativityModel.full(eph), RelativityModel.full(eph).without("quadrupoles")
    syn = synthesise(params, transits, ModelSet.of([full, no_quadrupoles], t0, t1, eph), setup.law,
                     setup.observer)
    here = replace(setup, truth=params)
    expected = [reference_angles(here, transits, model, observer)[0] for model in (full, no_quadrupoles)]
    for j in range(2):
        assert np.abs(syn.angles[j] - expected[j]).max() < 5e-4 * UAS
    quadrupole = np.abs(syn.angles[0] - syn.angles[1]).max(axis=-1) / UAS
    assert quadrupole.max() > 100.0 and np.count_nonzero(quadrupole > 1e-3) > 100
