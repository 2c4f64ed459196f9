"""AGIS-lite: partials against finite differences, solver agreement, frame handling, end-to-end checks."""

import json
from dataclasses import fields, replace
from pathlib import Path

import healpy as hp
import numba
import numpy as np
import pytest
from astropy.table import Table

from core.experiment.config import KNOT_SECONDS_RANGE, RunConfig
from core.experiment.cost import MIN_OBSERVATIONS_PER_KNOT, estimate_cost
from core.experiment.pipeline import attitude_splines, linear_system, observe, prepare, run_pipeline
from core.physics import constants as const
from core.solver import (
    AttitudeSplines,
    Frame,
    SingularSystemError,
    fit_frame,
    frame_rotation_design,
    solve_pcg,
    solve_simple_iteration,
)
from core.solver.normal_equations import BlockPreconditioner, LinearSystem
from core.survey.synthesis import synthesise

SHORT = dict(catalog="uniform", start="2014-01-01T00:00", end="2015-01-01T00:00")
PARAMETER_COLUMNS = ("d_ra_cosdec_uas", "d_dec_uas", "d_parallax_uas", "d_pmra_uas_yr", "d_pmdec_uas_yr")
REFERENCE = Path(__file__).parents[2] / "data" / "reference_jupiter_1e4_seed7.npz"
SOLVER_FLOOR_UAS = RunConfig.model_fields["tolerance_uas"].default  # the solve stops there: 1e-4 uas
BEFORE_ISSUE_11 = Path(__file__).parents[2] / "data" / "errors_1c7636e_jupiter_1e4_seed7.npz"


@pytest.fixture(scope="module")
def jupiter():
    """1500 uniform sources over a year, Jupiter missing: setup, observations, splines, system, frame."""
    setup = prepare(RunConfig(sources=1500, missing=["jupiter"], **SHORT))
    obs = observe(setup, setup.primary)
    splines = attitude_splines(setup, len(obs.transits))
    frame = Frame(setup.catalog.ra_rad[setup.primary], setup.catalog.dec_rad[setup.primary])
    return setup, obs, splines, linear_system(setup, obs, splines), frame


def _errors(path):
    table = Table.read(path)
    return np.stack([np.asarray(table[name]) for name in PARAMETER_COLUMNS], axis=1), table


def test_source_and_attitude_partials_match_finite_differences(jupiter):
    setup, obs, splines, system, _ = jupiter
    sel = np.arange(0, len(obs.transits), max(len(obs.transits) // 300, 1))
    transits = replace(obs.transits, **{f.name: getattr(obs.transits, f.name)[sel] for f in fields(obs.transits)})
    params = setup.truth.subset(setup.primary)
    fitting = setup.models.select([1])

    def angles(delta=None, attitude=None):
        return synthesise(params, transits, fitting, setup.law, setup.observer, delta_uas=delta,
                          attitude=attitude).angles[0]

    base = angles()
    step = 10.0  # uas
    for k in range(5):
        delta = np.zeros((len(params.ra_rad), 5))
        delta[:, k] = step
        numerical = (angles(delta=delta) - base) / const.UAS / step
        np.testing.assert_allclose(system.source_partials[sel, :, k], numerical, atol=2e-5)
    # the attitude rows: a rotation theta of the SRS, put on every spline coefficient (the splines sum to 1)
    rows = np.stack([system.apply_attitude(np.tile(np.eye(3)[c], (system.n_coefficients, 1)))[sel]
                     for c in range(3)], axis=-1)
    for c in range(3):
        coefficients = np.tile(np.eye(3)[c] * step, (system.n_coefficients, 1))
        numerical = (angles(attitude=(splines, coefficients)) - base) / const.UAS / step
        np.testing.assert_allclose(rows[:, :, c], numerical, atol=2e-5)


def test_spline_basis_is_a_partition_of_unity():
    splines = AttitudeSplines(2456658.5, 2456668.5, 3600.0)
    t = np.linspace(2456658.5, 2456668.5, 1001)
    first, w = splines.basis(t)
    np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=1e-15)
    assert first.max() + 3 < splines.n_coefficients and np.all(w >= -1e-15)


def test_normal_product_equals_scatter_of_apply(jupiter):
    _, _, _, system, _ = jupiter
    rng = np.random.default_rng(2)
    x_src, x_att = rng.normal(size=(system.n_sources, 5)), rng.normal(size=(system.n_coefficients, 3))
    fused = system.normal_product(x_src, x_att)
    two_pass = system.scatter(system.apply(x_src, x_att))
    for a, b in zip(fused, two_pass, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-9 * np.abs(b).max())
    many = system.normal_products(np.stack([x_src, 2 * x_src]), np.stack([x_att, 2 * x_att]))
    np.testing.assert_allclose(many[0][1], 2 * many[0][0], rtol=1e-12, atol=1e-9 * np.abs(fused[0]).max())


def test_serial_and_parallel_products_agree(jupiter):
    _, _, _, system, _ = jupiter
    rng = np.random.default_rng(4)
    x_src, x_att = rng.normal(size=(system.n_sources, 5)), rng.normal(size=(system.n_coefficients, 3))
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        serial = system.normal_product(x_src, x_att), system.attitude_band(), system.source_blocks()
    finally:
        numba.set_num_threads(before)
    parallel = system.normal_product(x_src, x_att), system.attitude_band(), system.source_blocks()
    # the same sums in another order: equal to rounding
    for a, b in zip((*serial[0], serial[1], serial[2]), (*parallel[0], parallel[1], parallel[2]), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-11, atol=1e-11 * np.abs(a).max())


def test_attitude_band_matches_the_dense_normal_matrix(jupiter):
    _, _, _, system, _ = jupiter
    n = 3 * system.n_coefficients
    columns = np.eye(n)[:, :60]  # the first 20 coefficients
    dense = np.stack([system.scatter(system.apply_attitude(c.reshape(-1, 3)))[1].reshape(-1) for c in columns.T], 1)
    band = system.attitude_band()
    u = band.shape[0] - 1
    for j in range(60):
        for i in range(max(0, j - u), j + 1):
            assert band[u + i - j, j] == pytest.approx(dense[i, j], rel=1e-10, abs=1e-12 * np.abs(dense).max())


def test_pcg_and_simple_iteration_agree(jupiter):
    _, obs, _, system, frame = jupiter
    r = obs.angles[0]
    pcg = solve_pcg(system, r, max_iterations=300, tolerance_uas=1e-7, frame=frame)
    si = solve_simple_iteration(system, r, max_iterations=3000, tolerance_uas=1e-7, frame=frame)
    ok = pcg.solvable
    _, _, a = frame.restricted(ok).remove(pcg.source_uas)
    _, _, b = frame.restricted(ok).remove(si.source_uas)
    assert np.abs(a[ok]).max() > 1.0  # Jupiter missing leaves uas-level errors
    assert np.abs(a[ok] - b[ok]).max() < 1e-4
    assert pcg.converged and si.converged and pcg.iterations < si.iterations / 5


def test_deflated_pcg_converges_monotonically_and_faster_than_plain(jupiter):
    _, obs, _, system, frame = jupiter
    deflated = solve_pcg(system, obs.angles[0], max_iterations=300, tolerance_uas=1e-6, frame=frame)
    plain = solve_pcg(system, obs.angles[0], max_iterations=300, tolerance_uas=1e-6)
    rms = np.array([h["rms_residual_uas"] for h in deflated.convergence])
    assert np.all(np.diff(rms) <= 1e-9 * rms[0])  # CG minimises the residual over a growing space
    assert deflated.converged and deflated.iterations < plain.iterations
    # the frame-free solutions agree
    ok = deflated.solvable
    a = frame.restricted(ok).remove(deflated.source_uas)[2][ok]
    b = frame.restricted(ok).remove(plain.source_uas)[2][ok]
    assert np.abs(a - b).max() < 1e-3


def test_iteration_cap_is_reported_not_hidden(jupiter):
    _, obs, _, system, frame = jupiter
    capped = solve_pcg(system, obs.angles[0], max_iterations=3, tolerance_uas=1e-6, frame=frame)
    assert not capped.converged and capped.iterations == 3 and capped.criterion_value > 1e-6
    summary = capped.summary(1e-6)
    assert summary["converged"] is False and summary["iterations"] == 3
    assert "frame-free" in summary["convergence_criterion"]


def test_capped_run_says_so_in_stats(tmp_path):
    doc = run_pipeline(RunConfig(sources=600, missing=["jupiter"], max_iterations=2, **SHORT), tmp_path)
    assert doc["converged"] is False and doc["iterations"] == 2 and doc["criterion_value_uas"] > doc["tolerance_uas"]


def test_singular_attitude_is_a_clear_error():
    # two observations for 10 knot intervals: the attitude band cannot be factorised
    system = LinearSystem(np.zeros(2, np.int32), np.ones((2, 2, 5)), np.array([0.5, 0.6]),
                          np.tile([1.0, 0.0, 0.0], (2, 1)), np.array([1.0, 0.04]), 1, 10)
    with pytest.raises(SingularSystemError, match="knot"):
        BlockPreconditioner(system)


@pytest.fixture(scope="module")
def reference_run(tmp_path_factory):
    """The fixed 1e4-source, 5-year, Jupiter-missing run (seed 7): (stats.json document, errors (N, 5), table)."""
    out = tmp_path_factory.mktemp("reference-run")
    doc = run_pipeline(RunConfig(sources=10_000, missing=["jupiter"], seed=7, observer="sun-earth-line",
                                       global_parameters=[]), out)
    errors, table = _errors(out / "errors.fits")
    return doc, errors, table


def test_errors_equal_the_reference_solution(reference_run):
    """The fixed run equals the solution of the previous solver (non-deflated PCG run to 1e-7 uas), frame-free
    and zero-point removed, to < 1e-3 uas in every parameter."""
    doc, errors, table = reference_run
    reference = np.load(REFERENCE)
    np.testing.assert_array_equal(np.asarray(table["source_id"]), reference["source_id"])
    np.testing.assert_array_equal(np.asarray(table["n_obs"]), reference["n_obs"])
    assert doc["converged"]
    assert np.abs(errors - reference["errors_uas"]).max() < 1e-3


def test_errors_equal_those_before_the_layered_core(reference_run):
    """The fixed run against its errors at commit 1c7636e (before the issue-11 restructuring), same sources in
    the same order: equal to the solver's floor, 1e-4 uas. On the machine that wrote the file they are equal bit
    for bit, but not on another CPU: one ulp of an observed unit direction is 2.2e-16 rad = 4.6e-5 uas, and
    numpy's SIMD transcendental functions and numba's FMA contraction round differently on CPUs with and without
    AVX-512 (measured on an AVX2-only AMD EPYC: 2.5e-5 uas). The bound is the solve's own convergence tolerance,
    the smallest difference a result of the experiment can claim. Regenerate the file only for an intended change
    of results (np.savez_compressed(path, errors_uas=...) from this run), saying so in the commit."""
    _, errors, _ = reference_run
    before = np.load(BEFORE_ISSUE_11)["errors_uas"]
    assert np.abs(errors - before).max() < SOLVER_FLOOR_UAS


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


def test_iterative_floor_over_five_years_is_below_1e_4_uas(tmp_path):
    # corrections to reference values: only the rounding of the field angles (~2e-5 uas per observation) is left
    doc = run_pipeline(RunConfig(sources=1000, catalog="uniform", missing=[], mode="iterative"), tmp_path)
    assert doc["max_abs_error_raw"] < 1e-4


def test_linear_and_iterative_modes_agree(tmp_path):
    # the iterative mode fits no global parameters: the linear run removes the zero-point afterwards too
    common = dict(sources=800, missing=["jupiter"], tolerance_uas=1e-6, max_iterations=200, global_parameters=[],
                  **SHORT)
    linear = run_pipeline(RunConfig(mode="linear", **common), tmp_path / "lin")
    iterative = run_pipeline(RunConfig(mode="iterative", **common), tmp_path / "it")
    a, _ = _errors(tmp_path / "lin" / "errors.fits")
    b, _ = _errors(tmp_path / "it" / "errors.fits")
    # positions and parallaxes to 3e-4 uas, proper motions (one year only) to 1e-3 uas/yr: the rounding floor
    assert np.abs(a - b)[:, :3].max() < 3e-4 and np.abs(a - b)[:, 3:].max() < 1e-3
    assert np.abs(a).max() > 5.0
    assert linear["max_abs_error"] == pytest.approx(iterative["max_abs_error"], rel=1e-4)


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
    # E% counts the sources above each kappa: a source near a threshold may cross it. Measured (seed 0): at most
    # 13 of the 1500 sources (0.87 points, kappa = 1 uas), <= 0.13 points at the other thresholds.
    np.testing.assert_allclose(split["E_percent"], everyone["E_percent"], rtol=0, atol=1.0)
    assert split["max_abs_error"] == pytest.approx(everyone["max_abs_error"], rel=0.01)  # measured 0.5 %


def test_automatic_knots_give_100_observations_per_interval(jupiter):
    """The knot interval the pipeline chooses (core.experiment.cost.automatic_knot_seconds) holds 100 of the run's
    own AL observations per interval on average, every interval has data, and the cost model predicted the
    interval before observing; with fewer than 100 observations a day it is clipped to one day."""
    clipped_setup, clipped_obs, clipped, _, _ = jupiter  # 1500 sources: ~75 observations a day
    assert clipped.knot_seconds == KNOT_SECONDS_RANGE[1]
    setup = prepare(RunConfig(sources=3000, missing=["jupiter"], **SHORT))
    obs = observe(setup, setup.primary)
    splines = attitude_splines(setup, len(obs.transits))
    assert setup.config.knot_seconds is None and KNOT_SECONDS_RANGE[0] < splines.knot_seconds < KNOT_SECONDS_RANGE[1]
    assert len(obs.transits) / (setup.duration_s / splines.knot_seconds) == pytest.approx(100.0, rel=1e-12)
    for run_setup, run_obs, run_splines in ((setup, obs, splines), (clipped_setup, clipped_obs, clipped)):
        counts = np.bincount(np.floor(run_splines.knot_coordinate(run_obs.transits.t_jd)).astype(int),
                             minlength=run_splines.n_intervals)
        assert counts.size == run_splines.n_intervals and counts.min() >= MIN_OBSERVATIONS_PER_KNOT
        assert estimate_cost(run_setup.config).knot_seconds == pytest.approx(run_splines.knot_seconds, rel=0.05)


def test_the_ac_weight_scales_the_ac_rows_of_the_normal_equations(jupiter):
    """sigma_ac_over_al = s weighs the AC rows by 1/s^2 = (sigma_AL/sigma_AC)^2: the normal matrix is the AL
    part plus 1/s^2 times the AC part, in the source blocks (against numpy sums over the observations), the
    attitude band and the products."""
    setup, obs, splines, _, _ = jupiter
    systems = {s: linear_system(replace(setup, config=setup.config.model_copy(update={"sigma_ac_over_al": s})),
                                obs, splines) for s in (1.0, 3.0)}
    al, ac = (replace(systems[1.0], row_weights=np.array(w)) for w in ([1.0, 0.0], [0.0, 1.0]))
    np.testing.assert_array_equal(systems[3.0].row_weights, [1.0, 1.0 / 9.0])
    # independent: sum over observations of P_r^T P_r for each row r, scattered to the sources
    p = systems[1.0].source_partials
    per_row = np.zeros((2, systems[1.0].n_sources, 5, 5))
    for r in range(2):
        np.add.at(per_row[r], systems[1.0].source_index, np.einsum("mi,mj->mij", p[:, r], p[:, r]))
    for s, system in systems.items():
        blocks = system.source_blocks()
        np.testing.assert_allclose(blocks, per_row[0] + per_row[1] / s**2, rtol=1e-10,
                                   atol=1e-10 * np.abs(blocks).max())
        band = system.attitude_band()
        np.testing.assert_allclose(band, al.attitude_band() + ac.attitude_band() / s**2, rtol=1e-10,
                                   atol=1e-10 * np.abs(band).max())
    rng = np.random.default_rng(9)
    x_src, x_att = rng.normal(size=(al.n_sources, 5)), rng.normal(size=(al.n_coefficients, 3))
    for got, a, c in zip(systems[3.0].normal_product(x_src, x_att), al.normal_product(x_src, x_att),
                         ac.normal_product(x_src, x_att), strict=True):
        np.testing.assert_allclose(got, a + c / 9.0, rtol=1e-10, atol=1e-10 * np.abs(got).max())
    y = obs.angles[0]
    for got, a, c in zip(systems[3.0].scatter(y), al.scatter(y), ac.scatter(y), strict=True):
        np.testing.assert_allclose(got, a + c / 9.0, rtol=1e-10, atol=1e-10 * np.abs(got).max())


def test_iterative_mode_with_an_extra_deflector_agrees_with_the_linear_mode(tmp_path):
    """A 1000 M_Jup body at 100 au left out of the fitting model: the non-linear (iterative) solution equals the
    linearised one to < 2e-3 uas (uas/yr) against errors up to ~1.7 mas; measured 8e-4 (pmra). The second-order
    terms are ~(1e-8 rad)^2; what is left is each mode's solver floor at tolerance 1e-4 uas."""
    extra = [{"mass_mjup": 1000.0, "x_au": 0.0, "y_au": 0.0, "z_au": 100.0}]
    common = dict(sources=400, missing=[], extra_deflectors=extra, tolerance_uas=1e-4, global_parameters=[],
                  **SHORT)  # the iterative mode fits no global parameters
    linear = run_pipeline(RunConfig(mode="linear", **common), tmp_path / "lin")
    iterative = run_pipeline(RunConfig(mode="iterative", **common), tmp_path / "it")
    a, _ = _errors(tmp_path / "lin" / "errors.fits")
    b, _ = _errors(tmp_path / "it" / "errors.fits")
    assert np.abs(a).max() > 1000.0  # the deflector's signal is in the errors
    assert np.abs(a - b).max() < 2e-3
    assert iterative["E_percent"] == linear["E_percent"]
    assert iterative["max_abs_error"] == pytest.approx(linear["max_abs_error"], rel=1e-8)
