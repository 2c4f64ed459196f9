"""A finished run's results as the API serves them: sky maps at any nside with counts and the numerical floor,
the per-source errors filtered by pixel, cone or source id (as JSON pages or CSV, FITS, VOTable downloads),
and one source's parameters, errors and the run's period.

Where a run folder does not itself hold what a request needs (a shipped errors table keeps only the most
affected sources; schema-2 tables lack proper motions), the run's catalogue is regenerated from its config
(core.products.runfolder.catalogue) once per folder and the little that is needed is kept: the number of
sources per nside-64 pixel and the proper motions of the table's rows. The caches are single-flight: concurrent
first reads wait for one build.
"""

import functools
import io
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import healpy as hp
import numpy as np
from astropy.table import Table

from app.schemas import ErrorQuery, ErrorTable, SkyMap, SourceDetail
from app.services.errors import DamagedArtefact, InvalidInput, NotFound, ServiceError
from core.physics.time import iso_to_jd, jd_to_julian_epoch
from core.products import runfolder
from core.products.skymap import NSIDE, UNITS, default_nside, degrade, pixel_counts
from core.vocabulary import PARAMETERS

ERROR_COLUMNS = tuple(f"d_{name}" for name in PARAMETERS)
PROPER_MOTION_COLUMNS = ("pmra_mas_yr", "pmdec_mas_yr")
# The most rows of one CSV, FITS or VOTable download (a VOTable of 20,000 rows takes ~3-6 s to write); larger
# selections are paged with offset.
MAX_DOWNLOAD_ROWS = 20_000
# Downloads: astropy format, media type and file suffix.
DOWNLOADS = {"csv": ("ascii.csv", "text/csv", "csv"), "fits": ("fits", "application/fits", "fits"),
             "votable": ("votable", "application/x-votable+xml", "vot")}


@dataclass(frozen=True)
class RunIndex:
    """What a run folder's errors table may lack: sources per nside-64 RING pixel of its maps, and the proper
    motions (n_rows, 2) mas/yr of the table's rows (None when the table has them)."""

    counts: np.ndarray
    proper_motions: np.ndarray | None


@contextmanager
def reading(file: str) -> Iterator[None]:
    """Any failure to read or use `file` (its name in the run folder) is a DamagedArtefact naming it."""
    try:
        yield
    except ServiceError:
        raise
    except Exception as exc:
        raise DamagedArtefact(file, exc) from exc


def _finite_rows(table) -> np.ndarray:
    return np.all([np.isfinite(np.asarray(table[name], dtype=np.float64)) for name in ERROR_COLUMNS], axis=0)


def single_flight(maxsize: int):
    """lru_cache(maxsize) whose concurrent first calls with the same arguments compute once: the others wait for
    that result (20 concurrent cold reads of one shipped run regenerate its catalogue once, not 20 times)."""
    def decorate(function):
        cached = lru_cache(maxsize=maxsize)(function)
        locks: dict[tuple, threading.Lock] = {}
        guard = threading.Lock()

        @functools.wraps(function)
        def once(*args):
            with guard:
                lock = locks.setdefault(args, threading.Lock())
            with lock:
                return cached(*args)

        once.cache_clear = cached.cache_clear
        return once

    return decorate


@single_flight(maxsize=2)
def _catalogue_index(catalog: str, sources: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(sources per nside-64 pixel, sorted source ids, their proper motions (n, 2) mas/yr) of a regenerated
    catalogue; the truncations of a study share it."""
    regenerated = runfolder.catalogue(catalog, sources, seed)
    order = np.argsort(regenerated.source_id)
    return (pixel_counts(regenerated.ra_rad, regenerated.dec_rad, NSIDE), regenerated.source_id[order],
            np.column_stack([regenerated.pmra_mas_yr, regenerated.pmdec_mas_yr])[order])


@single_flight(maxsize=16)
def _run_index(folder: str, stamp: float) -> RunIndex:
    """The RunIndex of a run folder (cached per folder and stats.json modification time `stamp`): counts from
    the table's solved rows when it holds all of them, else from the regenerated catalogue."""
    with reading(runfolder.STATS_FILE):
        stats = runfolder.read_stats(folder)
        config = stats["config"]
        n_sources = stats.get("n_sources")
    with reading(runfolder.ERRORS_FILE):
        table = runfolder.read_errors(folder)
        solved = _finite_rows(table)
        complete = np.count_nonzero(solved) == n_sources
        has_pm = set(PROPER_MOTION_COLUMNS) <= set(table.colnames)
        counts = pixel_counts(np.radians(table["ra_deg"][solved]), np.radians(table["dec_deg"][solved])) \
            if complete else None
        source_ids = np.asarray(table["source_id"])
    if complete and has_pm:
        return RunIndex(counts, None)
    with reading(runfolder.STATS_FILE):  # its config regenerates the catalogue
        catalogue_counts, ids, proper_motions = _catalogue_index(config["catalog"], config["sources"],
                                                                 config["seed"])
    with reading(runfolder.ERRORS_FILE):
        rows = None if has_pm else proper_motions[np.searchsorted(ids, source_ids)]
    return RunIndex(catalogue_counts if counts is None else counts, rows)


def run_index(folder: Path) -> RunIndex:
    """The (cached) RunIndex of a done run's folder."""
    return _run_index(str(folder), runfolder.stats_path(folder).stat().st_mtime)


def map_name(parameter: str) -> str:
    """A parameter's map file, relative to the run folder."""
    return runfolder.map_path("", parameter).as_posix()


def read_map(folder: Path, parameter: str) -> np.ndarray:
    """A parameter's nside-64 map of a run folder; DamagedArtefact naming the file unless it reads as one."""
    with reading(map_name(parameter)):
        values = np.asarray(runfolder.read_parameter_map(folder, parameter), dtype=np.float64)
        if values.shape != (hp.nside2npix(NSIDE),):
            raise ValueError(f"{values.size} pixels, not the {hp.nside2npix(NSIDE)} of nside {NSIDE}")
    return values


def check_nside(nside: int | None, field: tuple) -> None:
    """422 at `field` unless nside is None or a power of two from 1 to 64."""
    if nside is not None and not (1 <= nside <= NSIDE and not nside & (nside - 1)):
        raise InvalidInput(f"nside: must be a power of two from 1 to {NSIDE}, got {nside}", field)


def sky_map(folder: Path, stats: dict, parameter: str, nside: int | None) -> SkyMap:
    """One parameter's map at `nside` (default: the finest with >= 10 sources per non-empty pixel on average):
    per-pixel means (null where empty), the number of sources per pixel and the run's numerical floor."""
    check_nside(nside, ("query", "nside"))
    counts64 = run_index(folder).counts
    nside = nside or default_nside(counts64)
    with reading(map_name(parameter)):
        values, counts = degrade(read_map(folder, parameter), counts64, nside)
    empty = (values == hp.UNSEEN) | ~np.isfinite(values)
    out = values.astype(object)
    out[empty] = None
    return SkyMap(parameter=parameter, unit=UNITS[parameter], nside=nside, ordering="RING", frame="equatorial",
                  statistic=runfolder.map_statistic(stats), values=out.tolist(), counts=counts.tolist(),
                  numerical_floor=runfolder.numerical_floor(stats))


def _selection(table, query: ErrorQuery) -> np.ndarray:
    """Rows of the table that pass the query's filters (bool mask)."""
    keep = np.ones(len(table), dtype=bool)
    ra, dec = np.radians(np.asarray(table["ra_deg"])), np.radians(np.asarray(table["dec_deg"]))
    if query.source_id is not None:
        keep &= np.asarray(table["source_id"]) == query.source_id
    if query.pixel is not None:
        keep &= hp.ang2pix(query.nside, 0.5 * np.pi - dec, ra) == query.pixel
    if query.radius_deg is not None:
        centre = hp.ang2vec(np.radians(90.0 - query.dec_deg), np.radians(query.ra_deg))
        keep &= hp.ang2vec(0.5 * np.pi - dec, ra) @ centre >= np.cos(np.radians(query.radius_deg))
    return keep


def _columns(table, rows: np.ndarray, proper_motions: np.ndarray | None) -> dict[str, np.ndarray]:
    """The table's columns at `rows` (indices), with the proper motions (of the run index) added where missing."""
    columns = {name: np.asarray(table[name][rows]) for name in table.colnames}
    if proper_motions is not None:
        at = list(columns).index("parallax_mas") + 1
        items = list(columns.items())
        added = [(name, proper_motions[rows, i]) for i, name in enumerate(PROPER_MOTION_COLUMNS)]
        columns = dict(items[:at] + added + items[at:])
    return columns


def _check_filters(query: ErrorQuery) -> None:
    if (query.nside is None) != (query.pixel is None):
        field = "pixel" if query.pixel is None else "nside"
        raise InvalidInput(f"{field}: give nside and pixel together", ("query", field))
    check_nside(query.nside, ("query", "nside"))
    if query.pixel is not None and query.pixel >= hp.nside2npix(query.nside):
        raise InvalidInput(f"pixel: must be below {hp.nside2npix(query.nside)} at nside {query.nside}, got "
                           f"{query.pixel}", ("query", "pixel"))
    cone = {"ra_deg": query.ra_deg, "dec_deg": query.dec_deg, "radius_deg": query.radius_deg}
    missing = [name for name, value in cone.items() if value is None]
    if len(missing) not in (0, 3):
        raise InvalidInput(f"{missing[0]}: a cone needs ra_deg, dec_deg and radius_deg", ("query", missing[0]))


def selected_rows(folder: Path, query: ErrorQuery) -> dict[str, np.ndarray]:
    """The errors table's rows that pass the query's filters, as columns (all of them, no paging)."""
    _check_filters(query)
    with reading(runfolder.ERRORS_FILE):
        table = Table.read(runfolder.errors_path(folder), memmap=True)
        rows = np.flatnonzero(_selection(table, query))
        has_pm = set(PROPER_MOTION_COLUMNS) <= set(table.colnames)
    proper_motions = None if has_pm else run_index(folder).proper_motions  # a schema-2 table lacks them
    with reading(runfolder.ERRORS_FILE):
        return _columns(table, rows, proper_motions)


def _plain(values: np.ndarray) -> list:
    if values.dtype.kind != "f":
        return values.tolist()
    out = values.astype(object)
    out[~np.isfinite(values)] = None
    return out.tolist()


def error_page(columns: dict[str, np.ndarray], offset: int, limit: int) -> ErrorTable:
    """Rows offset..offset+limit of selected columns as JSON columns (non-finite values as null)."""
    count = len(next(iter(columns.values()))) if columns else 0
    return ErrorTable(count=count, offset=offset, limit=limit,
                      columns={name: _plain(values[offset:offset + limit]) for name, values in columns.items()})


def check_download(query: ErrorQuery) -> None:
    """422 at limit for a download of more than MAX_DOWNLOAD_ROWS rows (JSON pages: up to ErrorQuery's 100,000)."""
    if query.format != "json" and query.limit > MAX_DOWNLOAD_ROWS:
        raise InvalidInput(f"limit: a {query.format} download holds at most {MAX_DOWNLOAD_ROWS} rows (limit "
                           f"max_download_rows; page with offset), got {query.limit}", ("query", "limit"))


def error_download(columns: dict[str, np.ndarray], file_format: str, offset: int, limit: int
                   ) -> tuple[bytes, str, str, int]:
    """(content, media type, file suffix, rows selected) of rows offset..offset+limit of selected columns in a
    download format (csv, fits, votable)."""
    astropy_format, media_type, suffix = DOWNLOADS[file_format]
    total = len(next(iter(columns.values()))) if columns else 0
    columns = {name: values[offset:offset + limit] for name, values in columns.items()}
    table = Table(columns, units={name: _unit(name) for name in columns if _unit(name)})
    buffer = io.StringIO() if file_format == "csv" else io.BytesIO()
    table.write(buffer, format=astropy_format)
    content = buffer.getvalue()
    return content.encode() if isinstance(content, str) else content, media_type, suffix, total


def error_answer(folder: Path, query: ErrorQuery) -> tuple[bytes, str, str | None, int]:
    """(content, media type, file suffix or None for a JSON page, rows selected) of a run folder's errors for
    `query`: what GET /api/runs/{id}/errors answers, computed in a request worker."""
    columns = selected_rows(folder, query)
    if query.format == "json":
        page = error_page(columns, query.offset, query.limit)
        return page.model_dump_json().encode(), "application/json", None, page.count
    return error_download(columns, query.format, query.offset, query.limit)


def _unit(column: str) -> str | None:
    """The unit a column's name states (ra_deg: deg, d_pmra_uas_yr: uas/yr, ...); None for counts and ids."""
    for ending, unit in (("_uas_yr", "uas/yr"), ("_mas_yr", "mas/yr"), ("_uas", "uas"), ("_mas", "mas"),
                         ("_deg", "deg")):
        if column.endswith(ending):
            return unit
    return None


def source(folder: Path, stats: dict, source_id: int) -> SourceDetail:
    """One source of a run's errors table: its parameters at the run's reference epoch (the middle of the
    period), observations, five errors and the run's period (Julian epochs); NotFound if the table lacks it."""
    columns = selected_rows(folder, ErrorQuery(source_id=source_id))
    if not len(columns["source_id"]):
        raise NotFound(f"the errors table of this run does not hold source {source_id} (a shipped table keeps "
                       f"only the most affected sources)")
    row = {name: _plain(values[:1])[0] for name, values in columns.items()}
    with reading(runfolder.STATS_FILE):
        start, end = (float(jd_to_julian_epoch(iso_to_jd(stats["config"][key]))) for key in ("start", "end"))
    return SourceDetail(**{name: row[name] for name in SourceDetail.model_fields if name in row},
                        epoch_jyear=0.5 * (start + end), start_jyear=start, end_jyear=end,
                        errors={name: row[f"d_{name}"] for name in PARAMETERS})
