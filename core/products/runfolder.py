"""The run folder: the one place that writes and reads every artefact of a run.

    <run>/stats.json           the statistics, config, convergence, timings and versions (schema_version)
    <run>/errors.fits          one row per source: source_id, ra_deg, dec_deg, parallax_mas, pmra_mas_yr,
                               pmdec_mas_yr, n_obs, d_<parameter>
    <run>/maps/<parameter>.fits HEALPix (RING, equatorial) mean error per pixel, one per parameter

Errors are in uas (uas/yr for proper motions), frame-free and, where the zero-point rule allows it, with the
global parallax zero-point removed (docs/statistics.md). Schema 2 folders (still read) hold the median per
pixel and no proper motions in errors.fits: `map_statistic` says which, and `catalogue` regenerates a run's
(seeded) catalogue, which also gives the sources behind a reduced (shipped) errors table.
"""

import json
import platform
import time
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import numpy as np
from astropy.table import Table

from core.physics.ephemeris import default_ephemeris
from core.products.skymap import mean_maps, read_map, write_maps
from core.solver import Frame
from core.products.stats import error_statistics, parallax_zero_point_decision
from core.survey.catalog import load_catalog
from core.vocabulary import PARAMETERS

# Version of the run-folder layout and of stats.json's keys; readers check it (shipped runs must match).
# 3: maps hold the mean per pixel (2: the median), errors.fits has pmra_mas_yr and pmdec_mas_yr.
SCHEMA_VERSION = 3
STATS_FILE = "stats.json"
ERRORS_FILE = "errors.fits"
MAPS_FOLDER = "maps"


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
    """errors.fits: one row per source (source_id, ra_deg, dec_deg, parallax_mas, pmra_mas_yr, pmdec_mas_yr, n_obs,
    d_<parameter>)."""
    table = Table({
        "source_id": catalog.source_id, "ra_deg": np.degrees(catalog.ra_rad), "dec_deg": np.degrees(catalog.dec_rad),
        "parallax_mas": catalog.parallax_mas, "pmra_mas_yr": catalog.pmra_mas_yr,
        "pmdec_mas_yr": catalog.pmdec_mas_yr, "n_obs": n_obs.astype(np.int32),
        **{f"d_{name}": errors_uas[:, i] for i, name in enumerate(PARAMETERS)},
    })
    table.write(path, format="fits", overwrite=True)


def write_run(run_dir, catalog, errors_uas, solvable, n_obs, *, remove_frame=True, keep_parallax_zero_point=False,
              extra=None, fitted_zero_point_uas=None):
    """Statistics, maps and the run folder from per-source errors (N, 5) in uas, uas/yr; returns stats.json.

    The frame rotation (orientation + spin) is fitted over the solvable sources and removed when
    `remove_frame`; the global parallax zero-point is removed where core.products.stats' rule allows it (enough sources
    over the whole sky) unless `keep_parallax_zero_point`, and stats.json says which and why. The zero-point
    removed is `fitted_zero_point_uas` (the solve's determined global parameter) where given, else the robust
    estimate `parallax_zero_point_uas`. `extra` holds
    the run's own keys (config, n_observations, convergence, timings_s, ...), merged into the document.
    """
    started = time.perf_counter()
    run_dir = Path(run_dir)
    ra, dec = catalog.ra_rad[solvable], catalog.dec_rad[solvable]
    if remove_frame:
        eps, omega, frame_free = Frame(ra, dec).remove(errors_uas[solvable])
    else:
        eps, omega, frame_free = np.zeros(3), np.zeros(3), errors_uas[solvable]
    zero_point = parallax_zero_point_decision(ra, dec, keep=keep_parallax_zero_point)
    if fitted_zero_point_uas is not None:  # the solve determined it: removed whatever the sky coverage
        zero_point = {"parallax_zero_point_removed": not keep_parallax_zero_point, "parallax_zero_point_note": (
            "not removed: keep_parallax_zero_point was requested" if keep_parallax_zero_point else
            f"removed: {fitted_zero_point_uas:.6g} uas fitted in the solve "
            "(global_parameters.parallax_zero_point_uas)")}
    removed = zero_point["parallax_zero_point_removed"]
    stats = error_statistics(frame_free, remove_parallax_zero_point=removed, source_id=catalog.source_id[solvable],
                             fitted_zero_point_uas=fitted_zero_point_uas)
    cleaned = frame_free.copy()
    if removed:
        cleaned[:, 2] -= stats["parallax_zero_point_uas"] if fitted_zero_point_uas is None else fitted_zero_point_uas
    run_dir.mkdir(parents=True, exist_ok=True)
    write_maps(run_dir / MAPS_FOLDER, mean_maps(ra, dec, cleaned))
    per_source = np.full_like(errors_uas, np.nan)
    per_source[solvable] = cleaned
    write_errors_table(run_dir / ERRORS_FILE, catalog, per_source, n_obs)
    document = {"schema_version": SCHEMA_VERSION, "n_sources": int(np.count_nonzero(solvable)), **stats, **zero_point,
                "frame": {"orientation_uas": eps.tolist(), "spin_uas_yr": omega.tolist()},
                **(extra or {}), "versions": _versions()}
    timings = document.get("timings_s")
    if timings is not None:  # the statistics stage is this function; "total" is the caller's wall time so far
        timings["statistics"] = round(time.perf_counter() - started, 3)
        timings["total"] = round(timings.get("total", 0.0) + timings["statistics"], 3)
    (run_dir / STATS_FILE).write_text(json.dumps(document, indent=1))
    return document


def stats_path(run_dir):
    """Path of a run folder's stats.json."""
    return Path(run_dir) / STATS_FILE


def read_stats(run_dir):
    """The stats.json document of a run folder."""
    return json.loads(stats_path(run_dir).read_text())


def errors_path(run_dir):
    """Path of a run folder's errors.fits."""
    return Path(run_dir) / ERRORS_FILE


def read_errors(run_dir):
    """The errors.fits table of a run folder (astropy Table)."""
    return Table.read(errors_path(run_dir))


def map_path(run_dir, parameter):
    """Path of one parameter's HEALPix map in a run folder."""
    return Path(run_dir) / MAPS_FOLDER / f"{parameter}.fits"


def read_parameter_map(run_dir, parameter):
    """One parameter's HEALPix map (RING, float64) of a run folder."""
    return read_map(map_path(run_dir, parameter))


def map_statistic(stats):
    """'mean' or 'median': what a run folder's maps hold per pixel (from its stats.json schema_version)."""
    return "median" if stats.get("schema_version", SCHEMA_VERSION) < 3 else "mean"


def catalogue(catalog, sources, seed):
    """The catalogue a run was made from (core.survey.catalog.Catalog), regenerated from its config's `catalog`,
    `sources` and `seed`: the same three give the same sources."""
    return load_catalog(catalog, n=sources, seed=seed)


def numerical_floor(stats):
    """The level (uas, uas/yr) below which a run's errors are numerical noise: the solver's tolerance (no
    iteration changed any source unknown by more) for an iterative solve, else the float64 rounding of the
    largest error (direct 5x5 solves: the analytic model, a fixed attitude)."""
    if stats.get("convergence") and stats.get("tolerance_uas") is not None:
        return float(stats["tolerance_uas"])
    return float(np.finfo(np.float64).eps * (stats.get("max_abs_error_raw") or stats.get("max_abs_error") or 0.0))


def load_run(run_dir):
    """(stats.json document, errors.fits table) of a run folder; ValueError naming the folder if unreadable."""
    try:
        return read_stats(run_dir), read_errors(run_dir)
    except (OSError, ValueError) as exc:
        raise ValueError(f"{run_dir} is not a readable run folder (stats.json and errors.fits): {exc}") from None
