"""The catalogue-error experiment end to end: config -> catalogue -> transits -> observations (generating
model) -> AGIS-lite solve (fitting model) -> errors -> statistics and HEALPix maps -> run folder.

Run folder: stats.json (architecture.md), errors.fits (one row per source), maps/<parameter>.fits.
"""

import json
import platform
import time
from dataclasses import fields, replace
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import numpy as np
from astropy.table import Table

from core import constants as const
from core.catalog import load_catalog
from core.config import RunConfig
from core.ephemeris import default_ephemeris
from core.grem import RelativityModel
from core.observations import SourceParameters, design_partials, field_angles_of, occulted_transits, wrap_difference
from core.observer import GaiaLikeObserver
from core.scanning import ScanningLaw
from core.skymap import median_maps, write_maps
from core.solver import AttitudeSplines, LinearSystem, fit_frame, solve_pcg, solve_simple_iteration
from core.stats import PARAMETERS, error_statistics
from core.time import iso_to_jd
from core.transits import find_transits

# The stages reported to progress(stage, fraction), in order.
STAGES = ("catalogue", "transits", "partials", "observations", "solve", "secondaries", "statistics", "write")
# Target number of AL observations per attitude knot interval (agis.md: 50-150), and the allowed knot range.
OBSERVATIONS_PER_KNOT = 100
KNOT_SECONDS_RANGE = (10.0, 86_400.0)
# Iterative mode: Gaussian perturbation of the start values (uas, uas/yr) and the outer-iteration limit.
ITERATIVE_START_SIGMA_UAS = 1000.0
ITERATIVE_MAX_OUTER = 10
# Secondary sources are solved in batches of this many (bounds memory at ~1 GB per 1e5 sources).
SECONDARY_BATCH_SOURCES = 100_000


def _noop(stage, fraction):
    return None


def generating_model(config, eph):
    """The FULL model plus the configured extra deflectors (present in the generating model only)."""
    model = RelativityModel.full(eph)
    for i, extra in enumerate(config.extra_deflectors):
        model = model.with_deflector(
            f"extra-{i + 1}", extra.mass_mjup * const.GM_PER_JUPITER_MASS_KM3_S2,
            tuple(np.array([extra.x_au, extra.y_au, extra.z_au]) * const.AU_KM),
            (extra.vx_kms, extra.vy_kms, extra.vz_kms))
    return model


def fitting_model(config, eph):
    """The FULL model less the configured missing effects."""
    return RelativityModel.full(eph).without(*config.missing)


def automatic_knot_seconds(n_transits, duration_s):
    """Knot interval giving ~OBSERVATIONS_PER_KNOT AL observations per interval, clipped to KNOT_SECONDS_RANGE."""
    rate = n_transits / duration_s
    return float(np.clip(OBSERVATIONS_PER_KNOT / max(rate, 1e-12), *KNOT_SECONDS_RANGE))


def _residual_uas(angles_a, angles_b):
    (eta_a, zeta_a), (eta_b, zeta_b) = angles_a, angles_b
    return np.stack([wrap_difference(eta_a, eta_b), zeta_a - zeta_b], axis=-1) / const.UAS


def parameter_errors_uas(fitted, truth):
    """fitted - truth (N, 5) in uas and uas/yr, with d alpha* = d alpha cos delta."""
    d_ra = np.remainder(fitted.ra_rad - truth.ra_rad + np.pi, 2 * np.pi) - np.pi
    return np.stack([
        d_ra * np.cos(truth.dec_rad) / const.UAS, (fitted.dec_rad - truth.dec_rad) / const.UAS,
        (fitted.parallax_mas - truth.parallax_mas) * 1e3, (fitted.pmra_mas_yr - truth.pmra_mas_yr) * 1e3,
        (fitted.pmdec_mas_yr - truth.pmdec_mas_yr) * 1e3], axis=-1)


class Experiment:
    """The prepared pieces of one run (catalogue, law, transits, models, linear system)."""

    def __init__(self, config, progress=_noop):
        self.config = config
        self.timings = {}
        tick = time.perf_counter()
        self.eph = default_ephemeris()
        self.start_jd, self.end_jd = float(iso_to_jd(config.start)), float(iso_to_jd(config.end))
        self.eph.check_span([self.start_jd, self.end_jd])
        progress("catalogue", 0.0)
        self.catalog = load_catalog(config.catalog, n=config.sources, seed=config.seed)
        self.truth = SourceParameters(self.catalog.ra_rad, self.catalog.dec_rad, self.catalog.parallax_mas,
                                      self.catalog.pmra_mas_yr, self.catalog.pmdec_mas_yr,
                                      0.5 * (self.start_jd + self.end_jd))
        self.timings["catalogue"] = time.perf_counter() - tick
        tick = time.perf_counter()
        progress("transits", 0.0)
        self.law = ScanningLaw(self.start_jd, self.end_jd)
        self.observer = GaiaLikeObserver(self.eph)
        transits = find_transits(self.law, self.catalog.unit_vectors(), self.start_jd, self.end_jd,
                                 progress=lambda f: progress("transits", f))
        self.generating = generating_model(config, self.eph)
        self.fitting = fitting_model(config, self.eph)  # may be replaced to refit the same data
        self.generated = None  # field angles with the generating model, once computed
        hidden = occulted_transits(self.truth, transits, self.generating, self.observer)
        self.all_transits = _subset(transits, ~hidden) if hidden.any() else transits
        self.n_occulted = int(hidden.sum())
        # Primaries determine the attitude (linear mode); the others are solved afterwards with it fixed.
        n = len(self.catalog)
        self.primary_sources = None
        if config.mode == "linear" and n > config.primary_sources and not config.fix_attitude:
            chosen = np.random.default_rng(config.seed + 2).choice(n, config.primary_sources, replace=False)
            self.primary_sources = np.zeros(n, dtype=bool)
            self.primary_sources[chosen] = True
            self.transits = _subset(self.all_transits, self.primary_sources[self.all_transits.source_index])
        else:
            self.transits = self.all_transits
        self.timings["transits"] = time.perf_counter() - tick
        tick = time.perf_counter()
        progress("partials", 0.0)
        duration_s = (self.end_jd - self.start_jd) * const.SECONDS_PER_DAY
        self.knot_seconds = config.knot_seconds or automatic_knot_seconds(len(self.transits), duration_s)
        self.splines = AttitudeSplines(self.start_jd, self.end_jd, self.knot_seconds)
        self.system = self.linear_system(self.transits, fit_attitude=not config.fix_attitude)
        self.timings["partials"] = time.perf_counter() - tick

    def linear_system(self, transits, fit_attitude):
        """The design equations of these transits at the true parameters (all sources as unknowns)."""
        partials = design_partials(self.truth, transits, self.law, self.observer)
        first, weights = self.splines.basis(transits.t_jd)
        return LinearSystem(transits.source_index, partials.source, first, weights, partials.attitude_axes,
                            np.array([1.0, 1.0 / self.config.sigma_ac_over_al**2]), len(self.catalog),
                            self.splines.n_coefficients, fit_attitude=fit_attitude)

    def solve_secondaries(self, solution, progress=_noop):
        """Secondary sources in batches, each one 5x5 solve with the attitude of the primary solution.

        Batches of SECONDARY_BATCH_SOURCES keep the memory of their observations and partials bounded.
        """
        secondary = np.flatnonzero(~self.primary_sources)
        in_batch = np.zeros(len(self.catalog), dtype=bool)
        for lo in range(0, secondary.size, SECONDARY_BATCH_SOURCES):
            in_batch[:] = False
            in_batch[secondary[lo:lo + SECONDARY_BATCH_SOURCES]] = True
            transits = _subset(self.all_transits, in_batch[self.all_transits.source_index])
            generated, fitted = field_angles_of(self.truth, transits, [self.generating, self.fitting], self.law,
                                                self.observer)
            system = self.linear_system(transits, fit_attitude=True)
            residual = _residual_uas(generated, fitted) - system.apply_attitude(solution.attitude_uas)
            system.fit_attitude = False
            batch = solve_simple_iteration(system, residual, 1)
            solution.source_uas[in_batch] = batch.source_uas[in_batch]
            solution.solvable[in_batch] = batch.solvable[in_batch]
            progress("secondaries", min((lo + SECONDARY_BATCH_SOURCES) / secondary.size, 1.0))
        return solution

    def observe(self, progress=_noop):
        """Field angles of every transit with the generating model at the true parameters."""
        return field_angles_of(self.truth, self.transits, [self.generating], self.law, self.observer,
                               progress=lambda f: progress("observations", f))[0]

    def solve_linear(self, residual_uas, progress=_noop):
        """PCG or simple iteration on the primaries' system."""
        solve = solve_pcg if self.config.solver == "pcg" else solve_simple_iteration
        return solve(self.system, residual_uas, self.config.max_iterations, self.config.tolerance_uas,
                     progress=lambda f: progress("solve", f))

    def run_linear(self, progress=_noop):
        """Errors (N, 5) of the linear-mismatch mode: solve J x = (full - truncated prediction at truth).

        The generating model's field angles are kept, so assigning another `fitting` model and calling this
        again refits the same observations at the cost of the fitting model alone.
        """
        tick = time.perf_counter()
        report = lambda f: progress("observations", f)  # noqa: E731
        if self.generated is None:  # one pass for both models; later refits reuse the generated data
            self.generated, fitted = field_angles_of(self.truth, self.transits, [self.generating, self.fitting],
                                                     self.law, self.observer, progress=report)
        else:
            fitted = field_angles_of(self.truth, self.transits, [self.fitting], self.law, self.observer,
                                     progress=report)[0]
        generated = self.generated
        self.timings["observations"] = time.perf_counter() - tick
        tick = time.perf_counter()
        solution = self.solve_linear(_residual_uas(generated, fitted), progress)
        self.timings["solve"] = time.perf_counter() - tick
        if self.primary_sources is not None:
            tick = time.perf_counter()
            solution = self.solve_secondaries(solution, progress)
            self.timings["secondaries"] = time.perf_counter() - tick
        return solution.source_uas, solution

    def run_iterative(self, progress=_noop):
        """Errors (N, 5) from perturbed start values, iterating the non-linear fitting model to convergence."""
        tick = time.perf_counter()
        observed = self.observe(progress)
        self.timings["observations"] = time.perf_counter() - tick
        tick = time.perf_counter()
        rng = np.random.default_rng(self.config.seed + 1)
        current = self.truth.corrected(rng.normal(0.0, ITERATIVE_START_SIGMA_UAS, (len(self.catalog), 5)))
        attitude_uas = np.zeros((self.splines.n_coefficients, 3))
        history = []
        for outer in range(1, ITERATIVE_MAX_OUTER + 1):
            correction = lambda t, c=attitude_uas * const.UAS: self.splines.evaluate(c, t)  # noqa: E731
            computed = field_angles_of(current, self.transits, [self.fitting], self.law, self.observer,
                                       attitude_correction=correction)[0]
            solution = self.solve_linear(_residual_uas(observed, computed))
            current = current.corrected(solution.source_uas)
            attitude_uas = attitude_uas + solution.attitude_uas
            update = float(max(np.abs(solution.source_uas).max(), np.abs(solution.attitude_uas).max(initial=0.0)))
            history.append({"iteration": outer, "max_update_uas": update,
                            "rms_residual_uas": solution.convergence[-1]["rms_residual_uas"]})
            progress("solve", outer / ITERATIVE_MAX_OUTER)
            if update < self.config.tolerance_uas:
                break
        self.timings["solve"] = time.perf_counter() - tick
        solution.convergence = history
        return parameter_errors_uas(current, self.truth), solution


def _subset(transits, mask):
    return replace(transits, **{f.name: getattr(transits, f.name)[mask] for f in fields(transits)})


def _versions():
    import healpy
    import jplephem
    import scipy

    try:
        gaiarel = version("gaiarel")
    except PackageNotFoundError:  # pragma: no cover - running from a source tree
        gaiarel = "source"
    return {"gaiarel": gaiarel, "python": platform.python_version(), "numpy": np.__version__,
            "scipy": scipy.__version__, "healpy": healpy.__version__, "jplephem": jplephem.__version__,
            "ephemeris": default_ephemeris().name}


def write_errors_table(path, catalog, errors_uas, n_obs):
    """errors.fits: one row per source (source_id, ra_deg, dec_deg, parallax_mas, n_obs, d_<parameter>)."""
    table = Table({
        "source_id": catalog.source_id, "ra_deg": np.degrees(catalog.ra_rad), "dec_deg": np.degrees(catalog.dec_rad),
        "parallax_mas": catalog.parallax_mas, "n_obs": n_obs.astype(np.int32),
        **{f"d_{name}": errors_uas[:, i] for i, name in enumerate(PARAMETERS)},
    })
    table.write(path, format="fits", overwrite=True)


def write_run(run_dir, catalog, errors_uas, solvable, n_obs, *, remove_frame=True, keep_parallax_zero_point=False,
              extra=None):
    """Statistics, maps and the run folder from per-source errors (N, 5) in uas, uas/yr; returns stats.json.

    The frame rotation (orientation + spin) is fitted over the solvable sources and removed when
    `remove_frame`; the global parallax zero-point is removed unless `keep_parallax_zero_point`. `extra` holds
    the run's own keys (config, n_observations, convergence, timings_s, ...), merged into the document.
    """
    run_dir = Path(run_dir)
    ra, dec = catalog.ra_rad[solvable], catalog.dec_rad[solvable]
    if remove_frame:
        eps, omega, frame_free = fit_frame(ra, dec, errors_uas[solvable])
    else:
        eps, omega, frame_free = np.zeros(3), np.zeros(3), errors_uas[solvable]
    stats = error_statistics(frame_free, remove_parallax_zero_point=not keep_parallax_zero_point)
    cleaned = frame_free.copy()
    if not keep_parallax_zero_point:
        cleaned[:, 2] -= stats["parallax_zero_point_uas"]
    run_dir.mkdir(parents=True, exist_ok=True)
    write_maps(run_dir / "maps", median_maps(ra, dec, cleaned))
    per_source = np.full_like(errors_uas, np.nan)
    per_source[solvable] = cleaned
    write_errors_table(run_dir / "errors.fits", catalog, per_source, n_obs)
    document = {"n_sources": int(np.count_nonzero(solvable)), **stats,
                "frame": {"orientation_uas": eps.tolist(), "spin_uas_yr": omega.tolist()},
                **(extra or {}), "versions": _versions()}
    (run_dir / "stats.json").write_text(json.dumps(document, indent=1))
    return document


def run_pipeline(config: RunConfig, run_dir, progress=None):
    """Run one experiment and write its folder; returns the stats.json document.

    `progress(stage, fraction)` is called as the stages advance (catalogue, transits, partials, observations,
    solve, statistics, write).
    """
    progress = progress or _noop
    start = time.perf_counter()
    experiment = Experiment(config, progress)
    if config.mode == "linear":
        errors, solution = experiment.run_linear(progress)
    else:
        errors, solution = experiment.run_iterative(progress)
    progress("statistics", 0.0)
    n_obs = np.bincount(experiment.all_transits.source_index, minlength=len(experiment.catalog))
    extra = {
        "config": config.model_dump(mode="json"),
        "n_observations": int(len(experiment.all_transits)),
        "n_primary_sources": int(len(experiment.catalog) if experiment.primary_sources is None
                                 else experiment.primary_sources.sum()),
        "convergence": solution.convergence,
        "knot_seconds": experiment.knot_seconds,
        "n_occulted_transits": experiment.n_occulted,
        "timings_s": {k: round(v, 3) for k, v in experiment.timings.items()},
    }
    extra["timings_s"]["total"] = round(time.perf_counter() - start, 3)
    progress("write", 0.0)
    document = write_run(run_dir, experiment.catalog, errors, solution.solvable, n_obs,
                         keep_parallax_zero_point=config.keep_parallax_zero_point, extra=extra)
    progress("done", 1.0)
    return document
