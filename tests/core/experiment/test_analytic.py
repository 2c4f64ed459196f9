"""The analytic error model: zero signal, agreement with the fixed-attitude solve, the infinite limit, orbits, and
its command (app.cli.main in process)."""

import json

import numpy as np
import pytest
from astropy.table import Table
from scipy import stats

from app.cli import main
from core.experiment.analytic import (
    along_scan_rows,
    analytic_errors,
    fitted_circular_orbit,
    infinite_limit_errors,
    on_orbit,
    random_scan_angles,
    scan_directions,
    scan_projected_partials,
    single_deflector_model,
)
from core.experiment.config import AnalyticConfig, ExtraDeflector, RunConfig
from core.experiment.pipeline import attitude_splines, generating_model, linear_system, observe, prepare
from core.physics import constants as const
from core.physics.deflectors import named_deflectors
from core.physics.grem import Deflector, coordinate_direction, direction_partials, normal_triad, ra_dec, unit
from core.physics.grem.source import time_since_epoch_yr
from core.physics.time import iso_to_jd
from core.solver import solve_simple_iteration
from core.survey.catalog import radec_to_unit, uniform_catalog
from core.survey.scanning import ScanningLaw
from core.survey.transits import find_transits

START, END = "2014-01-01T00:00", "2015-01-01T00:00"
T0, T1 = float(iso_to_jd(START)), float(iso_to_jd(END))
FIVE_YEARS = float(iso_to_jd("2019-01-01T00:00"))
GOLDEN_ANGLE_RAD = np.pi * (3.0 - np.sqrt(5.0))


def truth_of(catalog, t0_jd, t1_jd):
    return catalog.parameters_at(0.5 * (t0_jd + t1_jd))


def uniform_observations(n_sources, n_times, t0_jd, t1_jd):
    """n_times uniformly spaced (midpoint) times for every source, golden-angle scan angles."""
    t = t0_jd + (np.arange(n_times) + 0.5) * (t1_jd - t0_jd) / n_times
    src = np.repeat(np.arange(n_sources, dtype=np.int32), n_times)
    theta = np.mod(GOLDEN_ANGLE_RAD * np.arange(src.size), 2 * np.pi) - np.pi
    return src, np.tile(t, n_sources), theta


@pytest.fixture(scope="module")
def jupiter(eph):
    return named_deflectors(eph, "jupiter")[0]


def test_zero_deflection_gives_exactly_zero_errors(eph, observer, jupiter):
    catalog = uniform_catalog(20, seed=1)
    massless = Deflector("massless", 0.0, 0.0, jupiter.state)
    src, t, theta = uniform_observations(20, 200, T0, FIVE_YEARS)
    finite = analytic_errors(truth_of(catalog, T0, FIVE_YEARS), src, t, theta, massless, observer)
    assert finite.solvable.all() and np.all(finite.errors_uas == 0.0)
    assert np.all(infinite_limit_errors(catalog.ra_rad, catalog.dec_rad, massless, observer, T0, FIVE_YEARS) == 0.0)


def test_scan_projected_partials_equal_the_grem_partials(observer):
    catalog = uniform_catalog(50, seed=2)
    params = truth_of(catalog, T0, FIVE_YEARS)
    src, t, theta = uniform_observations(50, 40, T0, FIVE_YEARS)
    ra, dec, plx, pmra, pmdec = params.take(src)
    x_obs = observer.state(t)[0]
    k = coordinate_direction(ra, dec, plx, pmra, pmdec, params.epoch_jd, t, x_obs)
    e_alpha, e_delta, l = normal_triad(ra, dec)
    tau = time_since_epoch_yr(l, t, params.epoch_jd, x_obs)
    s = scan_directions(k, theta)
    expected = np.einsum("mki,mi->mk", direction_partials(k, ra, dec, tau, x_obs), s)
    np.testing.assert_allclose(scan_projected_partials(s, e_alpha, e_delta, tau, x_obs), expected, atol=1e-12)


def test_extra_deflector_is_the_solve_one(eph):
    extra = ExtraDeflector(mass_mjup=1000.0, x_au=0.0, y_au=0.0, z_au=100.0)
    (ours,) = AnalyticConfig(missing=[], extra_deflectors=[extra]).deflectors(eph)
    theirs = generating_model(RunConfig(missing=[], extra_deflectors=[extra]), eph).deflectors[-1]
    assert (ours.name, ours.gm_km3_s2) == (theirs.name, theirs.gm_km3_s2)
    np.testing.assert_array_equal(ours.state(np.array([T0]))[0], theirs.state(np.array([T0]))[0])
    with pytest.raises(ValueError, match="pluto"):
        named_deflectors(eph, "pluto")


@pytest.fixture(scope="module")
def close_approach_catalog(tmp_path_factory, jupiter, observer):
    """A source 60" from Jupiter when the scanning law observes it, plus 300 uniform ones (CSV catalogue)."""
    t_c = np.arange(T0 + 1.0, T1 - 1.0, 0.05)
    x_ob = single_deflector_model(jupiter).body_positions(t_c, observer.state(t_c)[0])[0]
    ra, dec = ra_dec(unit(x_ob))
    dec = dec + 60.0 * const.ARCSEC
    transits = find_transits(ScanningLaw(T0, T1), radec_to_unit(ra, dec), T0, T1)
    best = transits.source_index[np.argmin(np.abs(transits.t_jd - t_c[transits.source_index]))]
    others = uniform_catalog(300, seed=3)
    path = tmp_path_factory.mktemp("catalogue") / "close.csv"
    Table({"source_id": np.r_[10**12, others.source_id], "ra": np.degrees(np.r_[ra[best], others.ra_rad]),
           "dec": np.degrees(np.r_[dec[best], others.dec_rad]), "parallax": np.r_[5.0, others.parallax_mas]}
          ).write(path)
    return path


def test_close_jupiter_approach_matches_the_fixed_attitude_solve(close_approach_catalog, jupiter, observer):
    # AL only, as the analytic model: the solve's AC weight (sigma_AL/sigma_AC)^2 made negligible
    setup = prepare(RunConfig(sources=301, catalog=str(close_approach_catalog), missing=["jupiter"],
                              fix_attitude=True, sigma_ac_over_al=1e3, start=START, end=END,
                              observer="sun-earth-line"))  # the observer of the `observer` fixture
    everyone = setup.secondary  # with the attitude fixed, every source is solved on its own
    obs = observe(setup, everyone)
    system = linear_system(setup, obs, attitude_splines(setup, len(obs.transits)), fit_attitude=False)
    full = solve_simple_iteration(system, obs.angles[0], 1).source_uas
    tr, truth = obs.transits, setup.truth.subset(everyone)
    monopole = analytic_errors(truth, tr.source_index, tr.t_jd, tr.theta_rad, jupiter, observer)
    with_j2 = analytic_errors(truth, tr.source_index, tr.t_jd, tr.theta_rad, jupiter, observer, quadrupole=True)
    i = int(np.flatnonzero(setup.catalog.source_id[everyone] == 10**12)[0])
    assert np.abs(full[i]).min() > 1000.0  # uas, uas/yr: strongly affected
    np.testing.assert_allclose(monopole.errors_uas[i], full[i], rtol=0.05)
    # the J2 Jupiter takes with it out of the solve is the ~1 % left
    np.testing.assert_allclose(with_j2.errors_uas[i], full[i], rtol=0.002)
    assert np.all(np.abs(monopole.errors_uas - full) < 0.05 * np.abs(full) + 0.1)


def test_infinite_limit_agrees_with_many_uniform_observations(observer, jupiter):
    catalog = uniform_catalog(40, seed=4)
    n_times = 20_000
    src, t, theta = uniform_observations(len(catalog), n_times, T0, FIVE_YEARS)
    finite = analytic_errors(truth_of(catalog, T0, FIVE_YEARS), src, t, theta, jupiter, observer,
                             fit_parallax=False)
    limit = infinite_limit_errors(catalog.ra_rad, catalog.dec_rad, jupiter, observer, T0, FIVE_YEARS,
                                  nodes_per_day=n_times / (FIVE_YEARS - T0))
    assert np.all(finite.errors_uas[:, 2] == 0.0) and np.all(limit[:, 2] == 0.0)
    scale = np.abs(limit).max(axis=1)
    assert scale.min() > 0.01  # uas: every source is measurably affected
    assert np.all(np.abs(finite.errors_uas - limit).max(axis=1) < 1e-3 * scale)


def test_circular_orbits_reproduce_jupiters_distance(eph, observer):
    jupiter_orbit = fitted_circular_orbit(lambda t: eph.state("jupiter", t), T0, FIVE_YEARS)
    observer_orbit = fitted_circular_orbit(observer.state, T0, FIVE_YEARS)
    assert jupiter_orbit.radius_km / const.AU_KM == pytest.approx(5.2, abs=0.25)
    assert observer_orbit.period_days == pytest.approx(365.25, abs=1.0)
    t = np.linspace(T0, FIVE_YEARS, 3000)
    exact = np.linalg.norm(eph.state("jupiter", t)[0] - observer.state(t)[0], axis=-1)
    circular = np.linalg.norm(jupiter_orbit.state(t)[0] - observer_orbit.state(t)[0], axis=-1)
    assert np.abs(circular / exact - 1.0).max() < 0.05
    # the circular orbits drive the infinite limit like the ephemeris does
    catalog = uniform_catalog(200, seed=5)
    model = on_orbit(named_deflectors(eph, "jupiter")[0], jupiter_orbit)
    approx = infinite_limit_errors(catalog.ra_rad, catalog.dec_rad, model, observer_orbit, T0, FIVE_YEARS)
    ephemeris = infinite_limit_errors(catalog.ra_rad, catalog.dec_rad, named_deflectors(eph, "jupiter")[0], observer,
                                      T0, FIVE_YEARS)
    assert np.std(approx[:, 0]) == pytest.approx(np.std(ephemeris[:, 0]), rel=0.2)


def test_random_scan_angles_and_rows(eph, observer, jupiter):
    """Seeded uniform angles in [-pi, pi); the AL rows they give are (sin theta, cos theta) in alpha*, delta."""
    theta = random_scan_angles(20_000, seed=6)
    assert theta.shape == (20_000,) and theta.dtype == np.float64
    assert theta.min() >= -np.pi and theta.max() < np.pi
    np.testing.assert_array_equal(random_scan_angles(20_000, seed=6), theta)
    assert not np.array_equal(random_scan_angles(20_000, seed=7), theta)
    assert stats.kstest(theta, "uniform", args=(-np.pi, 2 * np.pi)).pvalue > 1e-3
    catalog = uniform_catalog(5, seed=6)
    src, t, _ = uniform_observations(5, 100, T0, T1)
    theta = random_scan_angles(src.size, seed=6)
    b, o = along_scan_rows(truth_of(catalog, T0, T1), src, t, theta, single_deflector_model(jupiter), observer)
    assert b.shape == (500, 5) and o.shape == (500,) and np.all(np.isfinite(o))
    # S = sin theta e_alpha + cos theta e_delta at k, which differs from the catalogue direction by the parallax
    # and proper-motion displacement (< 1e-6 rad here)
    np.testing.assert_allclose(b[:, 0], np.sin(theta), atol=1e-6)
    np.testing.assert_allclose(b[:, 1], np.cos(theta), atol=1e-6)


SHORT = ["--sources", "300", "--catalog", "uniform", "--start", START, "--end", END]


def test_analytic_cli_json_and_run_folder(tmp_path, capsys):
    assert main(["analytic", *SHORT, "--scan-angles", "random", "--out", str(tmp_path / "a"), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    for key in ("config", "n_sources", "n_observations", "kappa", "E_percent", "max_abs_error", "parameters",
                "parallax_zero_point_uas", "frame", "histograms", "timings_s", "versions"):
        assert key in doc
    assert doc["config"]["model"] == "analytic" and doc["config"]["scan_angles"] == "random"
    assert doc["n_sources"] == 300 and doc["n_observations"] > 300 * 10
    assert doc["frame"] == {"orientation_uas": [0.0, 0.0, 0.0], "spin_uas_yr": [0.0, 0.0, 0.0]}
    assert (tmp_path / "a" / "errors.fits").is_file() and (tmp_path / "a" / "maps" / "dec_uas.fits").is_file()
    assert main(["analytic", *SHORT, "--infinite", "--no-retarded", "--out", str(tmp_path / "b")]) == 0
    out = capsys.readouterr().out
    # 300 sources are too few to estimate a global parallax zero-point: the table says it was kept
    assert "E% (zero-point kept)" in out and "pmdec_uas_yr" in out
    config = json.loads((tmp_path / "b" / "stats.json").read_text())["config"]
    assert config["infinite"] is True and config["retarded_time"] is False


@pytest.mark.parametrize("args, option", [
    (["--missing", "pluto"], "--missing"),
    (["--sources", "0"], "--sources"),
    (["--start", "2015-01-01T00:00", "--end", "2014-01-01T00:00"], "--end"),
    (["--scan-angles", "sideways"], "--scan-angles"),
    (["--missing", "saturn", "--extra-deflector", "mass_mjup=1,x_au=0,y_au=0,z_au=1"], "--missing"),
])
def test_analytic_cli_bad_input_exits_2(tmp_path, capsys, args, option):
    assert main(["analytic", "--out", str(tmp_path), *args]) == 2
    err = capsys.readouterr().err
    assert option in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


def test_one_source_keeps_its_parallax_error(tmp_path, capsys):
    # A single source cannot define a global parallax zero-point: its own error must not be removed as one.
    path = tmp_path / "one.csv"
    Table({"source_id": [1], "ra": [145.19], "dec": [14.77], "parallax": [0.75]}).write(path)
    status = main(["analytic", "--sources", "1", "--catalog", str(path), "--missing", "jupiter",
                   "--out", str(tmp_path / "run"), "--json"])
    assert status == 0, capsys.readouterr().err
    doc = json.loads(capsys.readouterr().out)
    assert doc["parallax_zero_point_removed"] is False
    assert doc["parallax_zero_point_note"].startswith("not removed: 1 sources, fewer than the 1000")
    assert doc["max_abs_error"] == doc["max_abs_error_raw"] and doc["E_percent"] == doc["E_percent_raw"]
    parallax = doc["parameters"]["parallax_uas"]
    assert parallax["max_abs"] == abs(doc["parallax_zero_point_uas"]) > 1.0  # the raw error, not zero
    stored = json.loads((tmp_path / "run" / "stats.json").read_text())
    assert stored["parallax_zero_point_note"] == doc["parallax_zero_point_note"]
