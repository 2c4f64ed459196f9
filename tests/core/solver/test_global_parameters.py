"""Global parameters fitted with the sources and the attitude (core.solver.global_parameters, docs/solver.md):
truth in simulation (a known parallax offset, data generated with gamma != 1) and a degenerate case."""

from dataclasses import replace

import numpy as np
import pytest

from core.experiment import global_fit
from core.experiment.config import RunConfig
from core.experiment.pipeline import attitude_splines, linear_system, observe, prepare, refit_linear, solve
from core.physics.grem import RelativityModel
from core.solver import BlockPreconditioner, Frame, deflation_space
from core.solver.global_parameters import GlobalElimination
from core.survey.synthesis import ModelSet

SMALL = dict(sources=1500, catalog="uniform", start="2014-01-01T00:00", end="2015-01-01T00:00", knot_seconds=7200.0,
             reference_fraction=0.05)


@pytest.fixture(scope="module")
def primaries():
    """The primaries' observations of a 1500-source, one-year run with the zero-point and gamma requested, the
    parallax partials before the references' were zeroed, and the eliminated global block."""
    setup = prepare(RunConfig(missing=["jupiter"], global_parameters=["parallax_zero_point", "ppn_gamma"], **SMALL))
    obs = observe(setup, setup.primary)
    splines = attitude_splines(setup, len(obs.transits))
    parallax_partials = obs.source_partials[:, :, 2].copy()
    names, columns, prior, notes = global_fit.global_columns(setup.config, setup.reference, obs)
    system = linear_system(setup, obs, splines, source_prior=prior)
    pre = BlockPreconditioner(system)
    frame = Frame(setup.catalog.ra_rad[setup.primary], setup.catalog.dec_rad[setup.primary])
    deflation = deflation_space(system, pre, frame.restricted(pre.solvable))
    config = setup.config.model_copy(update={"tolerance_uas": 1e-6})

    def solve_it(residual):
        return solve(replace(setup, config=config), system, residual, frame=frame, preconditioner=pre,
                     deflation=deflation)

    elimination = GlobalElimination.of(system, names, columns, solve_it, pre, notes)
    return setup, obs, system, parallax_partials, elimination, solve_it


def test_a_known_parallax_offset_is_recovered_by_the_references(primaries):
    """Data: every source's parallax shifted by 37 uas (the AL and AC signal of that shift). The references, whose
    parallax is known, anchor it: fitted 37 uas, and every other source's parallax carries the offset alone."""
    setup, obs, system, parallax_partials, elimination, solve_it = primaries
    residual = 37.0 * parallax_partials
    y, source, attitude = elimination.fit(system, residual, solve_it(residual))
    assert y[0] == pytest.approx(37.0, abs=1e-4)
    assert abs(y[1]) < 1e-8  # gamma untouched
    is_reference = np.isin(obs.index, setup.reference)
    others = ~is_reference & BlockPreconditioner(system).solvable
    np.testing.assert_allclose(source[others, 2], 37.0, atol=1e-3)
    frame_free = Frame(setup.catalog.ra_rad[obs.index], setup.catalog.dec_rad[obs.index]).remove(source)[2]
    assert np.abs(frame_free[:, [0, 1, 3, 4]]).max() < 1e-3
    report = global_fit.report(elimination, y, setup.config, np.count_nonzero(is_reference))
    zp = report["parallax_zero_point_uas"]
    assert zp["determined"] and zp["sigma"] > 0 and 0 <= zp["correlation_with_attitude"] < 1
    assert zp["n_reference_sources"] == np.count_nonzero(is_reference) > 30


def test_formal_uncertainty_is_the_scatter_of_noisy_data(primaries):
    """sigma from S^-1 sigma_AL^2 against the spread of the fitted zero-point over 40 realisations of Gaussian
    AL noise (sigma_AL = 100 uas, AC noise sigma_AL * sigma_AC/sigma_AL): within 40 % (20 draws: +-16 %)."""
    setup, obs, system, parallax_partials, elimination, solve_it = primaries
    rng = np.random.default_rng(5)
    scale = np.array([1.0, setup.config.sigma_ac_over_al]) * setup.config.sigma_al_uas
    draws = [elimination.fit(system, noise, solve_it(noise))[0] for noise in
             (rng.normal(0.0, 1.0, parallax_partials.shape) * scale for _ in range(20))]
    report = elimination.report(np.zeros(2), setup.config.sigma_al_uas)
    spread = np.std(np.array(draws), axis=0)
    assert spread[0] == pytest.approx(report["parallax_zero_point"]["sigma"], rel=0.4)
    assert spread[1] == pytest.approx(report["ppn_gamma"]["sigma"], rel=0.4)


def test_gamma_is_recovered_from_data_generated_with_gamma_not_one(primaries):
    """Generating model: FULL with every GM times (1 + gamma) / 2, gamma = 1 + 2e-4 (the 1PN deflection of each
    body, monopole and quadrupole, scales so); fitting model: FULL (gamma = 1). The fitted gamma within 1 %."""
    setup = primaries[0]
    from core.physics.ephemeris import default_ephemeris

    eph = default_ephemeris()
    delta = 2e-4
    full = RelativityModel.full(eph)
    scaled = replace(full, deflectors=tuple(replace(d, gm_km3_s2=d.gm_km3_s2 * (1 + delta / 2))
                                            for d in full.deflectors))
    # the scaled bodies keep their names; ModelSet unites deflectors by name, so give the scaled ones new names
    scaled = replace(scaled, deflectors=tuple(replace(d, name=d.name + "-gamma") for d in scaled.deflectors))
    models = ModelSet.of([scaled, full, RelativityModel()], setup.start_jd, setup.end_jd, eph)
    refits = refit_linear(replace(setup, models=models), [1.0])
    gamma = refits.global_parameters[0]["ppn_gamma"]
    assert gamma["determined"]
    assert gamma["value"] - 1.0 == pytest.approx(delta, rel=0.01)
    assert abs(refits.global_parameters[0]["parallax_zero_point_uas"]["value"]) < 0.05 * 4.7e3 * delta


def test_without_reference_sources_the_zero_point_is_reported_not_determined(tmp_path):
    """No known parallax: the zero-point is exactly degenerate with the parallaxes. It is 'not determined' (no
    number) and the statistics remove the robust estimate instead."""
    from core.experiment.pipeline import run_pipeline

    config = RunConfig(missing=["earth"], **{**SMALL, "reference_fraction": 0.0})
    doc = run_pipeline(config, tmp_path)
    zp = doc["global_parameters"]["parallax_zero_point_uas"]
    assert zp["determined"] is False and zp["value"] is None and zp["sigma"] is None
    assert "degenerate" in zp["note"]
    assert doc["parallax_zero_point_note"].startswith("removed: estimated")


def test_a_column_in_the_span_of_the_sources_is_degenerate(primaries):
    """The parallax shift of every source (not only the references) lies in the span of the parallaxes: S ~ 0."""
    setup, obs, system, parallax_partials, elimination, solve_it = primaries
    is_reference = np.isin(obs.index, setup.reference)[obs.transits.source_index]
    column = parallax_partials * ~is_reference[:, None]
    pre = BlockPreconditioner(system)
    degenerate = GlobalElimination.of(system, ["shift"], column[None], solve_it, pre)
    assert "shift" in degenerate.notes and "degenerate" in degenerate.notes["shift"]
    assert degenerate.report(np.zeros(1), 100.0)["shift"]["value"] is None
