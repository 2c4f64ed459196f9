"""Bodies outside the FULL model in the solve: shipped minor bodies and star lenses named in `missing`, and user
bodies given by elements or by an SPK kernel, all in the generating model only."""

import numpy as np
import pytest
from astropy.table import Table
from pydantic import ValidationError

from core.experiment.analytic import run_analytic
from core.experiment.config import AnalyticConfig, KeplerianBody, RunConfig, SpkBody, StudyConfig
from core.experiment.pipeline import fitting_model, generating_model, run_pipeline
from core.physics import constants as const
from core.physics.ephemeris import default_ephemeris
from core.physics.microlensing import PARSEC_KM, einstein_radius_rad, major_image_shift_rad, shipped_star_lenses
from core.physics.minor_bodies import shipped_minor_bodies
from core.physics.grem import angular_distance, normal_triad
from core.solver import Frame
from core.vocabulary import DEFAULT_BODIES
from tests.core.physics.spk_file import write_type2_kernel

COLUMNS = ("d_ra_cosdec_uas", "d_dec_uas", "d_parallax_uas", "d_pmra_uas_yr", "d_pmdec_uas_yr")
YEAR = dict(start="2014-01-01T00:00", end="2015-01-01T00:00")
CERES = shipped_minor_bodies()["ceres"]
CERES_ELEMENTS = {"epoch_jd": CERES.elements.epoch_jd, "a_au": CERES.elements.a_au, "e": CERES.elements.e,
                  "i_deg": CERES.elements.i_deg, "node_deg": CERES.elements.node_deg,
                  "peri_deg": CERES.elements.peri_deg, "mean_anomaly_deg": CERES.elements.mean_anomaly_deg}


def _errors(folder):
    table = Table.read(folder / "errors.fits")
    return np.stack([np.asarray(table[c], dtype=float) for c in COLUMNS], axis=1)


def test_a_named_minor_body_or_star_is_in_the_generating_model_only():
    eph = default_ephemeris()
    for name, components in (("ceres", ("ceres",)), ("alpha-cen", ("alpha-cen-A", "alpha-cen-B"))):
        config = RunConfig(missing=[name, "jupiter"])
        generating, fitting = generating_model(config, eph), fitting_model(config, eph)
        assert generating.body_names[-len(components):] == components and name in generating.effects
        assert fitting.body_names == tuple(b for b in DEFAULT_BODIES if b != "jupiter")


def test_a_user_body_name_may_not_shadow_a_built_in_one_and_bodies_are_distinct():
    with pytest.raises(ValidationError, match="taken by a built-in"):
        KeplerianBody(name="ceres", gm_km3_s2=1.0, a_au=2.5)
    rock = {"name": "rock", "gm_km3_s2": 1.0, "a_au": 2.5}
    with pytest.raises(ValidationError, match="repeated: rock"):
        RunConfig(bodies=[rock, rock])
    with pytest.raises(ValidationError, match="not both"):
        StudyConfig(combinations=[["jupiter", "ceres"]], only=[])


@pytest.fixture(scope="module")
def ceres_runs(tmp_path_factory):
    """One year, 3000 uniform sources, fixed attitude: Ceres named as missing, and Ceres given as a user body
    by its elements and by an SPK kernel (type 2, relative to the Sun) fitted to its two-body orbit."""
    out = tmp_path_factory.mktemp("ceres")
    kernel = out / "ceres.bsp"
    start_jd, end_jd = 2456658.5 - 40, 2457023.5 + 40
    write_type2_kernel(kernel, lambda t: CERES.elements.heliocentric_state(t)[0], 2000001, 10, start_jd, end_jd)
    common = dict(sources=3000, catalog="uniform", seed=5, fix_attitude=True, **YEAR)
    mass = {"gm_km3_s2": CERES.gm_km3_s2, "radius_km": CERES.radius_km}
    configs = {
        "named": RunConfig(missing=["ceres"], **common),
        "elements": RunConfig(missing=[], bodies=[KeplerianBody(name="my-ceres", **mass, **CERES_ELEMENTS)], **common),
        "spk": RunConfig(missing=[], bodies=[SpkBody(name="spk-ceres", **mass, spk_path=str(kernel),
                                                     spk_target=2000001)], **common),
    }
    for key, config in configs.items():
        run_pipeline(config, out / key)
    return {key: _errors(out / key) for key in configs}


def test_ceres_by_name_by_elements_and_by_spk_kernel_give_the_same_errors(ceres_runs):
    named = ceres_runs["named"]
    largest = np.nanmax(np.abs(named))
    assert 1e-7 < largest < 1e-2  # an asteroid: tiny, but there
    np.testing.assert_array_equal(ceres_runs["elements"], named)  # the same deflector, built from the same elements
    # The kernel's Chebyshev fit and its Hermite interpolation differ from the two-body state by < 1 m.
    assert np.nanmax(np.abs(ceres_runs["spk"] - named)) < 1e-3 * largest


def test_a_user_body_from_a_kernel_without_it_is_refused_naming_the_kernel(tmp_path):
    kernel = tmp_path / "other.bsp"
    write_type2_kernel(kernel, lambda t: CERES.elements.heliocentric_state(t)[0], 2000001, 10, 2456658.5, 2456700.5)
    body = SpkBody(name="vesta", gm_km3_s2=17.29, spk_path=str(kernel), spk_target=2000004)
    with pytest.raises(ValueError, match="spk_path: .*no segment for NAIF code 2000004"):
        body.deflector(default_ephemeris())


@pytest.fixture(scope="module")
def alpha_cen_sources(tmp_path_factory):
    """A CSV catalogue of 60 sources 0.3-3 deg from alpha Cen A (distant: parallax 0.01 mas)."""
    lens = shipped_star_lenses()["alpha-cen"]
    ra0, dec0 = np.radians(lens.components[0][1:3])
    rng = np.random.default_rng(4)
    rho, angle = np.radians(rng.uniform(0.3, 3.0, 60)), rng.uniform(0, 2 * np.pi, 60)
    e_alpha, e_delta, l0 = normal_triad(ra0, dec0)
    directions = (np.cos(rho)[:, None] * l0 + np.sin(rho)[:, None] * (np.cos(angle)[:, None] * e_delta
                                                                        + np.sin(angle)[:, None] * e_alpha))
    path = tmp_path_factory.mktemp("lens") / "near-alpha-cen.csv"
    Table({"source_id": np.arange(60) + 1, "ra": np.degrees(np.arctan2(directions[:, 1], directions[:, 0])) % 360,
           "dec": np.degrees(np.arcsin(directions[:, 2])), "parallax": np.full(60, 0.01)}).write(path)
    return path, directions


def test_alpha_cen_in_the_solve_shifts_positions_by_the_point_lens_law_only(alpha_cen_sources, tmp_path):
    """Each source's position error is the summed point-lens shift of A and B (static lenses; the observer's
    ~0.75" parallactic motion changes it by < 1e-3): exactly so in the analytic model (AL only, no frame), and in
    the fixed-attitude solve less the frame rotation its stats remove (60 sources in one corner of the sky
    take a visible rotation); parallax and proper-motion errors are < 1e-2 of it."""
    path, directions = alpha_cen_sources
    common = dict(sources=60, catalog=str(path), seed=0, **YEAR)
    run_pipeline(RunConfig(missing=["alpha-cen"], fix_attitude=True, **common), tmp_path / "solve")
    run_analytic(AnalyticConfig(missing=["alpha-cen"], **common), tmp_path / "analytic")
    solve, analytic = _errors(tmp_path / "solve"), _errors(tmp_path / "analytic")
    lens = shipped_star_lenses()["alpha-cen"]
    expected = np.zeros((60, 3))
    for _, ra_deg, dec_deg, mass_msun in lens.components:
        towards = normal_triad(np.radians(ra_deg), np.radians(dec_deg))[2]
        theta = angular_distance(directions, towards)
        theta_e = einstein_radius_rad(const.GM_KM3_S2["sun"] * mass_msun, lens.distance_pc * PARSEC_KM)
        away = directions - towards
        away -= np.sum(away * directions, axis=1)[:, None] * directions  # tangent, away from the lens
        away /= np.linalg.norm(away, axis=1)[:, None]
        expected += major_image_shift_rad(theta, theta_e)[:, None] * away
    table = Table.read(path)
    e_alpha, e_delta, _ = normal_triad(np.radians(np.asarray(table["ra"])), np.radians(np.asarray(table["dec"])))
    expected_uas = np.stack([np.sum(expected * e_alpha, 1), np.sum(expected * e_delta, 1)], axis=1) / const.UAS
    size = np.linalg.norm(expected_uas, axis=1)
    assert size.min() > 1.0  # 1-13 uas at 0.3-3 deg
    np.testing.assert_allclose(analytic[:, :2], expected_uas, atol=1e-3 * size.max())
    _, _, frame_free = Frame(np.radians(np.asarray(table["ra"])), np.radians(np.asarray(table["dec"]))).remove(
        np.concatenate([expected_uas, np.zeros((60, 3))], axis=1))
    np.testing.assert_allclose(solve[:, :2], frame_free[:, :2], atol=1e-2 * size.max())
    for errors in (solve, analytic):
        assert np.max(np.abs(errors[:, 2:]) / size[:, None]) < 1e-2
