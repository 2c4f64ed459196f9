"""The catalogue-error experiment end to end: config -> catalogue -> transits -> observations (generating
model) -> AGIS-lite solve (fitting model) -> errors -> statistics and HEALPix maps -> run folder.

The stages are plain functions over a `Setup` (what `prepare` derives from a RunConfig):
    prepare -> observe (primaries: transits + one synthesis pass for both models, occultation and partials)
    -> solve -> solve_secondaries (streamed in batches, attitude fixed) -> write_run.
Run folder: stats.json (docs/statistics.md), errors.fits (one row per source), maps/<parameter>.fits.
"""

import time
from dataclasses import dataclass, fields, replace

import healpy as hp
import numpy as np

from core.experiment.config import KNOT_SECONDS_RANGE, RunConfig
from core.experiment import global_fit
from core.experiment.cost import SECONDARY_BATCH_SOURCES, automatic_knot_seconds
from core.physics import constants as const
from core.physics.deflectors import named_deflectors
from core.physics.ephemeris import default_ephemeris
from core.physics.grem import RelativityModel
from core.physics.observer import gaia_observer
from core.products.runfolder import write_run
from core.solver import (
    AttitudeSplines,
    BlockPreconditioner,
    Frame,
    LinearSystem,
    deflation_space,
    solve_pcg,
    solve_simple_iteration,
)
from core.solver.global_parameters import GlobalElimination
from core.survey.observations import SourceParameters
from core.survey.scanning import ScanningLaw, wrap_pi
from core.survey.synthesis import ModelSet, state_grid, synthesise
from core.survey.transits import find_transits
from core.survey.truth import survey
from core.vocabulary import ADDABLE_BODIES, STAGES  # noqa: F401  (STAGES re-exported: the stages run_pipeline reports)

# Iterative mode: Gaussian perturbation of the start values (uas, uas/yr) and the outer-iteration limit.
ITERATIVE_START_SIGMA_UAS = 1000.0
ITERATIVE_MAX_OUTER = 10
# HEALPix resolution of the sky order in which sources are processed (cache locality).
SKY_ORDER_NSIDE = 128


def no_progress(stage, fraction):
    return None


def generating_model(config, eph):
    """The FULL model plus the minor bodies and star lenses named in config.missing, the extra deflectors and
    the user bodies (all present in the generating model only)."""
    added = [name for name in config.missing if name in ADDABLE_BODIES]
    model = RelativityModel.full(eph).with_deflectors(*(d for name in added for d in named_deflectors(eph, name)))
    for i, extra in enumerate(config.extra_deflectors):
        model = extra.added_to(model, f"extra-{i + 1}")
    return model.with_deflectors(*(body.deflector(eph) for body in config.bodies))


def fitting_model(config, eph):
    """The FULL model less the configured missing effects (the added bodies are not in it anyway)."""
    return RelativityModel.full(eph).without(*(name for name in config.missing if name not in ADDABLE_BODIES))


def angle_differences_uas(angles_a, angles_b):
    """(eta, zeta) a - b, (M, 2) in uas, for angle arrays (M, 2) in rad (eta wrapped to (-pi, pi])."""
    return np.stack([wrap_pi(angles_a[:, 0] - angles_b[:, 0]), angles_a[:, 1] - angles_b[:, 1]], axis=-1) / const.UAS


@dataclass(frozen=True)
class Setup:
    """What one run derives from its RunConfig before observing: catalogue, truth, law, observer, models and
    the split into primary sources (determine the attitude) and secondary ones (solved with it fixed)."""

    config: RunConfig
    start_jd: float
    end_jd: float
    catalog: object
    truth: SourceParameters
    law: ScanningLaw
    observer: object  # HermiteGrid of the Gaia-like observer (core.survey.synthesis.state_grid)
    models: ModelSet  # [generating, fitting]
    primary: np.ndarray  # int64 indices of the primary sources (empty when the attitude is fixed)
    secondary: np.ndarray  # int64 indices of the others
    reference: np.ndarray = None  # int64 indices of the reference sources (known parallax), among the primaries

    @property
    def duration_s(self):
        return (self.end_jd - self.start_jd) * const.SECONDS_PER_DAY


def prepare(config: RunConfig, progress=no_progress) -> Setup:
    """Catalogue, scanning law, observer and models of a run; the primaries drawn with the run's seed."""
    eph = default_ephemeris()
    progress("catalogue", 0.0)
    observed = survey(config)
    start_jd, end_jd, catalog, truth = observed.start_jd, observed.end_jd, observed.catalog, observed.truth
    n = len(catalog)
    # Sources in sky order (nested HEALPix): neighbours on a scan are neighbours in memory.
    everyone = np.argsort(hp.vec2pix(SKY_ORDER_NSIDE, *catalog.unit_vectors().T, nest=True), kind="stable")
    is_primary = np.zeros(n, dtype=bool)
    if config.mode == "iterative":
        is_primary[:] = True
    elif config.fix_attitude:
        pass
    elif n > config.primary_sources:
        is_primary[np.random.default_rng(config.seed + 2).choice(n, config.primary_sources, replace=False)] = True
    else:
        is_primary[:] = True
    models = ModelSet.of([generating_model(config, eph), fitting_model(config, eph),
                          *global_fit.global_models(config)], start_jd, end_jd, eph)
    observer = state_grid(gaia_observer(eph, config.observer).state, start_jd, end_jd, eph)
    primary = everyone[is_primary[everyone]]
    return Setup(config, start_jd, end_jd, catalog, truth, observed.law, observer, models, primary,
                 everyone[~is_primary[everyone]], global_fit.reference_sources(config, primary))


@dataclass
class Observations:
    """The visible transits of a set of sources (source_index local to that set) and their synthesis."""

    index: np.ndarray  # global indices of the sources
    transits: object  # core.survey.transits.Transits, occulted transits removed
    angles: np.ndarray  # (n_models, M, 2) rad, or with differences (n_models - 1, M, 2) model 0 - j in uas
    source_partials: np.ndarray  # (M, 2, 5)
    attitude_axes: np.ndarray  # (M, 3)
    n_occulted: int
    seconds: dict  # wall time of "transits" and "synthesis"

    def n_obs(self):
        return np.bincount(self.transits.source_index, minlength=len(self.index))


def _subset(transits, mask):
    return replace(transits, **{f.name: getattr(transits, f.name)[mask] for f in fields(transits)})


def observe(setup: Setup, index, models=None, differences=True, progress=no_progress, stage="transits"):
    """Transits of the sources `index` and one synthesis pass (each model's angles, or model 0 - model j in
    uas with `differences`; occultation by model 0; partials). `models` defaults to [generating, fitting]."""
    models = models or setup.models
    tick = time.perf_counter()
    transits = find_transits(setup.law, setup.catalog.subset(index).unit_vectors(), setup.start_jd, setup.end_jd,
                             progress=lambda f: progress(stage, f))
    middle = time.perf_counter()
    syn = synthesise(setup.truth.subset(index), transits, models, setup.law, setup.observer, partials=True,
                     differences=differences,
                     progress=lambda f: progress("synthesis" if stage == "transits" else stage, f))
    visible = ~syn.occulted
    angles, partials, axes = syn.angles, syn.source_partials, syn.attitude_axes
    if not visible.all():  # rare: copy only then
        transits, angles, partials, axes = (_subset(transits, visible), angles[:, visible], partials[visible],
                                            axes[visible])
    seconds = {"transits": middle - tick, "synthesis": time.perf_counter() - middle}
    return Observations(np.asarray(index), transits, angles, partials, axes, int(syn.occulted.sum()), seconds)


def linear_system(setup: Setup, obs: Observations, splines: AttitudeSplines, fit_attitude=True, source_prior=None):
    """The design equations of these observations at the true parameters."""
    return LinearSystem(obs.transits.source_index, obs.source_partials, splines.knot_coordinate(obs.transits.t_jd),
                        obs.attitude_axes, np.array([1.0, 1.0 / setup.config.sigma_ac_over_al**2]),
                        len(obs.index), splines.n_intervals, fit_attitude=fit_attitude, source_prior=source_prior)


# The automatic knot interval is never shorter than this (s): below it the attitude absorbs the Sun-fixed
# pattern of a missing Sun or Earth and the parallax zero-point (correlation with the attitude 0.49 at 1800 s,
# 0.99 at 877 s), so zero-points and E% move with the knots; from 3600 s on the fitted zero-points are stable
# (docs/solver.md, section Convergence study). A configured knot_seconds is used as given.
MIN_AUTOMATIC_KNOT_SECONDS = 3600.0


def attitude_splines(setup: Setup, n_transits):
    """The attitude spline basis: the configured knot interval, or the automatic one for n_transits (~100
    observations per interval, at least MIN_AUTOMATIC_KNOT_SECONDS)."""
    knot = setup.config.knot_seconds or max(automatic_knot_seconds(n_transits, setup.duration_s),
                                            MIN_AUTOMATIC_KNOT_SECONDS)
    return AttitudeSplines(setup.start_jd, setup.end_jd, knot)


def solve(setup: Setup, system, residual_uas, progress=no_progress, frame=None, preconditioner=None,
          deflation=None):
    """PCG (deflated when `frame` is given; `deflation` reuses its directions) or simple iteration, as
    configured, on the primaries' system."""
    report = lambda f: progress("solve", f)  # noqa: E731
    limits = (setup.config.max_iterations, setup.config.tolerance_uas)
    if setup.config.solver == "pcg":
        return solve_pcg(system, residual_uas, *limits, report, preconditioner, frame, deflation)
    return solve_simple_iteration(system, residual_uas, *limits, report, preconditioner, frame)


def secondary_batch(setup: Setup, batch, splines, attitudes_uas, signs, gamma=None):
    """Observe the sources `batch` and solve each with the attitude fixed (one exact 5x5 solve per truncation);
    `gamma` (k,): the fitted change of PPN gamma per truncation, whose signal (half the deflection) is removed.

    Returns (errors (k, len(batch), 5) in uas, solvable (len(batch),), n_obs (len(batch),), occulted transits).
    """
    obs = observe(setup, batch, stage="secondaries")
    system = linear_system(setup, obs, splines, fit_attitude=False)
    pre = BlockPreconditioner(system)
    errors = np.empty((len(signs), len(batch), 5))
    for j, sign in enumerate(signs):
        residual = sign * obs.angles[j] - system.apply_attitude(attitudes_uas[j])
        if gamma is not None and gamma[j]:
            residual -= gamma[j] * 0.5 * obs.angles[-1]
        errors[j] = solve_simple_iteration(system, residual, 1, preconditioner=pre).source_uas
    return errors, pre.solvable, obs.n_obs(), obs.n_occulted


def secondary_batches(setup: Setup):
    """The secondary sources in sky-ordered batches of SECONDARY_BATCH_SOURCES: [(first position, indices)]."""
    return [(lo, setup.secondary[lo:lo + SECONDARY_BATCH_SOURCES])
            for lo in range(0, len(setup.secondary), SECONDARY_BATCH_SOURCES)]


def solve_secondaries(setup: Setup, splines, attitudes_uas, signs, errors_uas, n_obs, progress=no_progress,
                      gamma=None):
    """Observe and solve the secondary sources in batches with the attitude fixed.

    The k = len(signs) truncations are the differences model 0 - model j of setup.models (times signs[j]);
    attitudes_uas (k, n_coefficients, 3) are their attitude solutions; errors_uas (k, N, 5) and n_obs (N,)
    are filled. Returns (solvable mask of the secondaries, number of observations, number of occulted
    transits). `gamma` (k,): the fitted PPN gamma changes (see secondary_batch).
    """
    solvable = np.zeros(len(setup.secondary), dtype=bool)
    n_observations = n_occulted = 0
    for lo, batch in secondary_batches(setup):
        errors_uas[:, batch], solvable[lo:lo + len(batch)], n_obs[batch], occulted = secondary_batch(
            setup, batch, splines, attitudes_uas, signs, gamma)
        n_observations += int(n_obs[batch].sum())
        n_occulted += occulted
        progress("secondaries", min((lo + len(batch)) / len(setup.secondary), 1.0))
    return solvable, n_observations, n_occulted


@dataclass
class Refits:
    """Linear solutions of k truncations refitted on one set of observations (k = 1 for a plain run)."""

    errors_uas: np.ndarray  # (k, N, 5)
    solvable: np.ndarray  # bool (N,)
    n_obs: np.ndarray  # (N,)
    solutions: list  # k Solutions of the primaries' solve, or [] when the attitude is fixed
    n_observations: int
    n_occulted: int
    knot_seconds: float | None
    global_parameters: list = None  # k stats.json global_parameters blocks, or None when none were fitted

    def convergence(self, j, tolerance_uas):
        """The stats.json convergence keys of truncation j."""
        if not self.solutions:
            return {"converged": True, "convergence_criterion": "no attitude: one exact 5x5 solve per source",
                    "criterion_value_uas": 0.0, "tolerance_uas": tolerance_uas, "iterations": 1, "convergence": []}
        solution = self.solutions[j]
        return {**solution.summary(tolerance_uas), "convergence": solution.convergence}


@dataclass
class PrimaryFits:
    """The primaries' solve of k truncations (attitude fitted), in the order of setup.primary."""

    errors_uas: np.ndarray  # (k, n_primary, 5)
    solvable: np.ndarray  # bool (n_primary,)
    n_obs: np.ndarray  # (n_primary,)
    solutions: list  # k Solutions (source_uas as errors_uas[j])
    n_observations: int
    n_occulted: int
    splines: AttitudeSplines
    global_parameters: list = None  # k stats.json blocks (global_fit.report), or None
    gamma: np.ndarray = None  # (k,) fitted change of PPN gamma (for the secondaries), or None


def solve_primaries(setup: Setup, signs, progress=no_progress, clock=None):
    """Observe the primaries once and solve them per truncation model 0 - model j (times signs[j]) with the
    attitude: one shared preconditioner and deflation space. Returns PrimaryFits."""
    clock = clock or StageClock()
    obs = observe(setup, setup.primary, progress=progress)
    clock.record(obs.seconds)
    splines = attitude_splines(setup, len(obs.transits))
    names, columns, prior, notes = [], None, None, {}
    if global_fit.fits_globals(setup.config):  # before the system: the references' parallax partials are zeroed
        names, columns, prior, notes = global_fit.global_columns(setup.config, setup.reference, obs)
    system = linear_system(setup, obs, splines, source_prior=prior)
    frame = Frame(setup.catalog.ra_rad[setup.primary], setup.catalog.dec_rad[setup.primary])
    n_obs, n_observations, n_occulted = obs.n_obs(), len(obs.transits), obs.n_occulted
    is_reference = np.isin(obs.index, setup.reference if setup.reference is not None else [])
    residuals = obs.angles
    del obs  # the transits are no longer needed: the system holds what the solve reads
    pre = BlockPreconditioner(system)
    deflation = None
    if setup.config.solver == "pcg" and len(signs) + len(names) > 1:  # one deflation space for every right-hand side
        deflation = deflation_space(system, pre, frame.restricted(pre.solvable))
    solutions = []
    for j, sign in enumerate(signs):
        def report(stage, f, j=j):
            progress(stage, (j + f) / len(signs))

        residual = residuals[j] if sign == 1.0 else sign * residuals[j]  # no copy in the common case
        solutions.append(solve(setup, system, residual, report, frame, pre, deflation))
    blocks, gamma = None, None
    if names:
        elimination = GlobalElimination.of(system, names, columns, lambda c: solve(
            setup, system, c, frame=frame, preconditioner=pre, deflation=deflation), pre, notes)
        blocks, gamma = [], np.zeros(len(signs))
        for j, sign in enumerate(signs):
            y, solutions[j].source_uas, solutions[j].attitude_uas = elimination.fit(system, sign * residuals[j],
                                                                                    solutions[j])
            fitted = dict(zip(names, y, strict=True))
            # a reference's raw parallax error is the offset itself (its catalogue parallax is the truth)
            solutions[j].source_uas[is_reference, 2] = fitted.get("parallax_zero_point", 0.0)
            gamma[j] = fitted.get("ppn_gamma", 0.0)
            blocks.append(global_fit.report(elimination, y, setup.config, np.count_nonzero(is_reference)))
    errors = np.stack([solution.source_uas for solution in solutions])
    return PrimaryFits(errors, pre.solvable, n_obs, solutions, n_observations, n_occulted, splines, blocks, gamma)


def refit_linear(setup: Setup, signs, progress=no_progress, clock=None, cluster=None):
    """Linear mode for the k = len(signs) truncations model 0 - model j of setup.models (times signs[j]): the
    primaries are observed once and solved per truncation (attitude fitted), the secondaries are streamed.

    `cluster`: None runs in this process; a `distributed.Client` or core.experiment.cluster.DaskCluster runs
    the same stages over chunks of sources on that Dask cluster (the same numbers, docs/cluster.md)."""
    clock = clock or StageClock()
    primaries, secondaries = solve_primaries, solve_secondaries
    if cluster is not None:
        from core.experiment.cluster import as_cluster  # Dask is imported only for cluster runs
        primaries, secondaries = as_cluster(cluster).solve_primaries, as_cluster(cluster).solve_secondaries
    n = len(setup.catalog)
    errors = np.zeros((len(signs), n, 5))
    solvable = np.zeros(n, dtype=bool)
    n_obs = np.zeros(n, dtype=np.int64)
    solutions, n_observations, n_occulted, knot_seconds, blocks, gamma = [], 0, 0, None, None, None
    splines = AttitudeSplines(setup.start_jd, setup.end_jd, KNOT_SECONDS_RANGE[1])  # attitude fixed: unused
    attitudes = np.zeros((len(signs), splines.n_coefficients, 3))
    if len(setup.primary):
        fits = primaries(setup, signs, progress, clock)
        errors[:, setup.primary], solvable[setup.primary], n_obs[setup.primary] = (fits.errors_uas, fits.solvable,
                                                                                   fits.n_obs)
        solutions, n_observations, n_occulted = fits.solutions, fits.n_observations, fits.n_occulted
        splines, knot_seconds = fits.splines, fits.splines.knot_seconds
        blocks, gamma = getattr(fits, "global_parameters", None), getattr(fits, "gamma", None)
        attitudes = np.stack([solution.attitude_uas for solution in solutions])
        clock.lap("solve")
    if len(setup.secondary):
        ok, m, occ = (secondaries(setup, splines, attitudes, signs, errors, n_obs, progress, gamma) if gamma is not None
                      else secondaries(setup, splines, attitudes, signs, errors, n_obs, progress))
        solvable[setup.secondary] = ok
        n_observations, n_occulted = n_observations + m, n_occulted + occ
        clock.lap("secondaries")
    if blocks is None and setup.config.global_parameters:
        reason = ("not fitted: the attitude is fixed (each source solved alone)" if setup.config.fix_attitude
                  else "not fitted: no primary sources" if not len(setup.primary) else "not fitted on a Dask cluster")
        blocks = [global_fit.not_fitted(setup.config, reason)] * len(signs)
    return Refits(errors, solvable, n_obs, solutions, n_observations, n_occulted, knot_seconds, blocks)


def run_iterative(setup: Setup, obs: Observations, system, splines, frame, progress=no_progress):
    """Errors (N, 5) from perturbed start values, iterating the non-linear fitting model to convergence.

    Parameters are kept as corrections (uas) to reference values, so their rounding floor is ~1e-5 uas.
    """
    observed = obs.angles[0]
    fitting = setup.models.select([1])
    params = setup.truth.subset(obs.index)
    splines_att = (splines, np.zeros((system.n_coefficients, 3)))
    delta = np.random.default_rng(setup.config.seed + 1).normal(0.0, ITERATIVE_START_SIGMA_UAS, (len(obs.index), 5))
    history, solution = [], None
    for outer in range(1, ITERATIVE_MAX_OUTER + 1):
        computed = synthesise(params, obs.transits, fitting, setup.law, setup.observer, delta_uas=delta,
                              attitude=splines_att).angles[0]
        solution = solve(setup, system, angle_differences_uas(observed, computed), frame=frame)
        delta = delta + solution.source_uas
        splines_att = (splines_att[0], splines_att[1] + solution.attitude_uas)
        update = float(np.abs(frame.restricted(solution.solvable).remove(solution.source_uas)[2][solution.solvable])
                       .max(initial=0.0)) if frame is not None else float(np.abs(solution.source_uas).max(initial=0.0))
        history.append({"iteration": outer, "max_update_uas": update,
                        "rms_residual_uas": solution.convergence[-1]["rms_residual_uas"]})
        progress("solve", outer / ITERATIVE_MAX_OUTER)
        if update < setup.config.tolerance_uas:
            break
    solution.convergence = history
    solution.converged = bool(history[-1]["max_update_uas"] < setup.config.tolerance_uas)
    solution.criterion_value = history[-1]["max_update_uas"]
    return delta, solution


class StageClock:
    """Wall time per stage (s), the `timings_s` of stats.json."""

    def __init__(self):
        self.timings = {}
        self._tick = time.perf_counter()

    def lap(self, stage):
        """Charge the time since the last lap to `stage`."""
        now = time.perf_counter()
        self.timings[stage] = round(self.timings.get(stage, 0.0) + now - self._tick, 3)
        self._tick = now

    def record(self, seconds):
        """Charge measured times {stage: s} (which together cover the time since the last lap)."""
        for stage, value in seconds.items():
            self.timings[stage] = round(self.timings.get(stage, 0.0) + value, 3)
        self._tick = time.perf_counter()


def run_pipeline(config: RunConfig, run_dir, progress=None, cluster=None):
    """Run one experiment and write its folder; returns the stats.json document.

    `progress(stage, fraction)` is called as the stages advance (STAGES, in order). `cluster`: None (in this
    process) or a Dask cluster handle (see refit_linear; linear mode with the PCG solver only).
    """
    progress = progress or no_progress
    if cluster is not None:
        from core.experiment.cluster import as_cluster
        as_cluster(cluster).check(config)
    start = time.perf_counter()
    clock = StageClock()
    setup = prepare(config, progress)
    clock.lap("catalogue")
    if config.mode == "linear":
        refits = refit_linear(setup, [1.0], progress, clock, cluster)
        errors, solvable, n_obs = refits.errors_uas[0], refits.solvable, refits.n_obs
        convergence = refits.convergence(0, config.tolerance_uas)
        n_observations, n_occulted, knot_seconds = refits.n_observations, refits.n_occulted, refits.knot_seconds
        blocks = refits.global_parameters
    else:
        obs = observe(setup, setup.primary, differences=False, progress=progress)
        clock.record(obs.seconds)
        splines = attitude_splines(setup, len(obs.transits))
        system = linear_system(setup, obs, splines, fit_attitude=not config.fix_attitude)
        frame = Frame(setup.catalog.ra_rad[setup.primary], setup.catalog.dec_rad[setup.primary])
        n_observations, n_occulted, knot_seconds = len(obs.transits), obs.n_occulted, splines.knot_seconds
        n = len(setup.catalog)  # results in catalogue order (the primaries are in sky order)
        errors, solvable, n_obs = np.zeros((n, 5)), np.zeros(n, dtype=bool), np.zeros(n, dtype=np.int64)
        n_obs[setup.primary] = obs.n_obs()
        errors[setup.primary], solution = run_iterative(setup, obs, system, splines, frame, progress)
        solvable[setup.primary] = solution.solvable
        convergence = {**solution.summary(config.tolerance_uas), "convergence": solution.convergence}
        clock.lap("solve")
        blocks = [global_fit.not_fitted(config, "not fitted in iterative mode")] if config.global_parameters else None
    progress("statistics", 0.0)
    extra = {
        "config": config.model_dump(mode="json"),
        "n_observations": int(n_observations),
        "n_primary_sources": int(len(setup.primary)),
        **convergence,
        "knot_seconds": knot_seconds,
        "n_occulted_transits": int(n_occulted),
        "timings_s": {**clock.timings, "total": round(time.perf_counter() - start, 3)},
        **({"global_parameters": blocks[0]} if blocks else {}),
    }
    progress("write", 0.0)
    document = write_run(run_dir, setup.catalog, errors, solvable, n_obs,
                         keep_parallax_zero_point=config.keep_parallax_zero_point, extra=extra,
                         fitted_zero_point_uas=global_fit.fitted_zero_point_uas(blocks[0] if blocks else None))
    progress("done", 1.0)
    return document
