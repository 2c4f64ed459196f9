"""AGIS-lite: partials against finite differences, solver agreement, frame handling, end-to-end checks."""

import json

import healpy as hp
import numpy as np
import pytest
from astropy.table import Table

from core import constants as const
from core.config import RunConfig
from core.observations import field_angles_of
from core.pipeline import Experiment, run_pipeline
from core.solver import AttitudeSplines, fit_frame, frame_rotation_design, solve_pcg, solve_simple_iteration

SHORT = dict(catalog="uniform", start="2014-01-01T00:00", end="2015-01-01T00:00")


@pytest.fixture(scope="module")
def jupiter_experiment():
    return Experiment(RunConfig(sources=1500, missing=["jupiter"], **SHORT))


def test_source_and_attitude_partials_match_finite_differences(jupiter_experiment):
    ex = jupiter_experiment
    sel = np.arange(0, len(ex.transits), max(len(ex.transits) // 300, 1))
    from dataclasses import fields, replace

    transits = replace(ex.transits, **{f.name: getattr(ex.transits, f.name)[sel] for f in fields(ex.transits)})
    model = ex.fitting
    base = field_angles_of(ex.truth, transits, [model], ex.law, ex.observer)[0]
    step = 10.0  # uas
    src_partials = ex.system.source_partials[sel]
    for k in range(5):
        delta = np.zeros((len(ex.catalog), 5))
        delta[:, k] = step
        moved = field_angles_of(ex.truth.corrected(delta), transits, [model], ex.law, ex.observer)[0]
        for row in range(2):
            numerical = (moved[row] - base[row]) / const.UAS / step
            np.testing.assert_allclose(src_partials[:, row, k], numerical, atol=2e-5)
    axes = ex.system.attitude_axes[sel]
    for c in range(3):
        theta = np.zeros(3)
        theta[c] = step * const.UAS
        moved = field_angles_of(ex.truth, transits, [model], ex.law, ex.observer,
                                attitude_correction=lambda t: np.tile(theta, (len(t), 1)))[0]
        for row in range(2):
            numerical = (moved[row] - base[row]) / const.UAS / step
            np.testing.assert_allclose(axes[:, row, c], numerical, atol=2e-5)


def test_spline_basis_is_a_partition_of_unity():
    splines = AttitudeSplines(2456658.5, 2456668.5, 3600.0)
    t = np.linspace(2456658.5, 2456668.5, 1001)
    first, w = splines.basis(t)
    np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=1e-15)
    assert first.max() + 3 < splines.n_coefficients and np.all(w >= -1e-15)


def test_pcg_and_simple_iteration_agree(jupiter_experiment):
    ex = jupiter_experiment
    generated, fitted = field_angles_of(ex.truth, ex.transits, [ex.generating, ex.fitting], ex.law, ex.observer)
    from core.pipeline import _residual_uas

    r = _residual_uas(generated, fitted)
    pcg = solve_pcg(ex.system, r, max_iterations=300, tolerance_uas=1e-7)
    si = solve_simple_iteration(ex.system, r, max_iterations=3000, tolerance_uas=1e-7)
    ok = pcg.solvable
    _, _, a = fit_frame(ex.catalog.ra_rad[ok], ex.catalog.dec_rad[ok], pcg.source_uas[ok])
    _, _, b = fit_frame(ex.catalog.ra_rad[ok], ex.catalog.dec_rad[ok], si.source_uas[ok])
    assert np.abs(a).max() > 1.0  # Jupiter missing leaves uas-level errors
    assert np.abs(a - b).max() < 1e-3
    assert len(pcg.convergence) < len(si.convergence)
    # the residual never grows along the PCG history
    rms = [h["rms_residual_uas"] for h in pcg.convergence]
    assert rms[-1] <= rms[0]


def test_fit_frame_removes_a_rigid_rotation():
    rng = np.random.default_rng(7)
    n = 5000
    ra, dec = rng.uniform(0, 2 * np.pi, n), np.arcsin(rng.uniform(-1, 1, n))
    eps, omega = np.array([3.0, -2.0, 5.0]), np.array([0.4, 0.1, -0.7])
    design = frame_rotation_design(ra, dec)
    noise = rng.normal(0, 0.01, (n, 5))
    errors = noise.copy()
    errors[:, 0:2] += design @ eps
    errors[:, 3:5] += design @ omega
    eps_fit, omega_fit, cleaned = fit_frame(ra, dec, errors)
    np.testing.assert_allclose(eps_fit, eps, atol=1e-3)
    np.testing.assert_allclose(omega_fit, omega, atol=1e-3)
    assert np.abs(cleaned - noise).max() < 1e-3


@pytest.mark.parametrize("mode, solver", [("linear", "pcg"), ("linear", "si"), ("iterative", "pcg")])
def test_identical_models_reproduce_the_truth(tmp_path, mode, solver):
    config = RunConfig(sources=800, missing=[], mode=mode, solver=solver, tolerance_uas=1e-6, **SHORT)
    doc = run_pipeline(config, tmp_path)
    assert doc["max_abs_error_raw"] < 1e-3


def test_linear_and_iterative_modes_agree(tmp_path):
    common = dict(sources=800, missing=["jupiter"], tolerance_uas=1e-6, max_iterations=200, **SHORT)
    linear = run_pipeline(RunConfig(mode="linear", **common), tmp_path / "lin")
    iterative = run_pipeline(RunConfig(mode="iterative", **common), tmp_path / "it")
    a = Table.read(tmp_path / "lin" / "errors.fits")
    b = Table.read(tmp_path / "it" / "errors.fits")
    for name in ("d_ra_cosdec_uas", "d_dec_uas", "d_parallax_uas", "d_pmra_uas_yr", "d_pmdec_uas_yr"):
        diff = np.abs(np.asarray(a[name]) - np.asarray(b[name]))
        # iterative mode carries absolute angles, whose float64 rounding (~5e-5 uas) limits it to ~1e-3 uas
        assert np.all(diff < np.maximum(0.01 * np.abs(np.asarray(a[name])), 3e-3))
    assert linear["max_abs_error"] == pytest.approx(iterative["max_abs_error"], rel=0.01)


def test_run_folder_layout(tmp_path):
    doc = run_pipeline(RunConfig(sources=600, missing=["jupiter"], **SHORT), tmp_path)
    on_disk = json.loads((tmp_path / "stats.json").read_text())
    assert on_disk["n_sources"] == doc["n_sources"] == 600
    for key in ("config", "n_observations", "kappa", "E_percent", "max_abs_error", "E_percent_raw",
                "max_abs_error_raw", "parallax_zero_point_uas", "frame", "parameters", "histograms",
                "convergence", "timings_s", "versions"):
        assert key in on_disk
    assert RunConfig.model_validate(on_disk["config"]).missing == ["jupiter"]
    table = Table.read(tmp_path / "errors.fits")
    assert len(table) == 600 and "n_obs" in table.colnames
    for name in on_disk["parameters"]:
        values, header = hp.read_map(tmp_path / "maps" / f"{name}.fits", h=True)
        header = dict(header)
        assert hp.npix2nside(values.size) == 64 and header["ORDERING"] == "RING"


def test_fictitious_deflector_errors_and_attitude_strips(tmp_path):
    extra = [{"mass_mjup": 1000.0, "x_au": 0.0, "y_au": 0.0, "z_au": 100.0}]
    # knots well below the 6 h spin period, so that the attitude can absorb per-scan residuals
    common = dict(sources=4000, missing=[], extra_deflectors=extra, knot_seconds=1800.0, **SHORT)
    run_pipeline(RunConfig(**common), tmp_path / "fitted")
    run_pipeline(RunConfig(fix_attitude=True, **common), tmp_path / "fixed")
    fitted, fixed = Table.read(tmp_path / "fitted" / "errors.fits"), Table.read(tmp_path / "fixed" / "errors.fits")
    dec = np.asarray(fixed["dec_deg"])
    direct = np.hypot(np.asarray(fixed["d_ra_cosdec_uas"]), np.asarray(fixed["d_dec_uas"]))
    # the indirect (attitude-coupled) error: fitted minus fixed attitude, source by source
    indirect = np.hypot(np.asarray(fitted["d_ra_cosdec_uas"]) - np.asarray(fixed["d_ra_cosdec_uas"]),
                        np.asarray(fitted["d_dec_uas"]) - np.asarray(fixed["d_dec_uas"]))
    pole, strip, between = dec > 70, (dec > -30) & (dec < -5), (dec > 10) & (dec < 40)
    # direct errors concentrate near the north celestial pole
    assert np.median(direct[pole]) > 3 * np.median(direct[between])
    # attitude fitting passes residuals to the other field of view, 106.5 deg from the pole (dec ~ -16.5 deg)
    assert np.median(indirect[strip]) > 1.2 * np.median(indirect[between])
    assert np.median(indirect[pole]) > 3 * np.median(indirect[between])


def test_secondary_sources_match_a_solution_with_all_primaries(tmp_path):
    common = dict(sources=1500, missing=["jupiter"], tolerance_uas=1e-6, max_iterations=400, **SHORT)
    everyone = run_pipeline(RunConfig(**common), tmp_path / "all")
    split = run_pipeline(RunConfig(primary_sources=1000, **common), tmp_path / "split")
    assert split["n_sources"] == everyone["n_sources"] == 1500
    # fewer primaries change the attitude solution slightly: the positions of the secondaries and the
    # statistics stay the same to within the attitude-noise level
    a = Table.read(tmp_path / "all" / "errors.fits")
    b = Table.read(tmp_path / "split" / "errors.fits")
    for name in ("d_ra_cosdec_uas", "d_dec_uas"):
        diff = np.abs(np.asarray(a[name]) - np.asarray(b[name]))
        assert np.median(diff) < 0.05 * np.median(np.abs(np.asarray(a[name])))
    np.testing.assert_allclose(split["E_percent"][1:], everyone["E_percent"][1:], atol=3.0)
    assert split["max_abs_error"] == pytest.approx(everyone["max_abs_error"], rel=0.05)
