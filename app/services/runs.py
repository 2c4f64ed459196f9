"""Runs: submission, listing, cancellation and removal, and reading a finished run's artefacts."""

import json
import logging
import math
import shutil
import uuid
from dataclasses import asdict
from datetime import datetime, UTC
from pathlib import Path

from app.jobs.store import (
    ACTIVE_STATUSES, LABEL_RE, ReadOnlyEntry, RunRecord, RunStore, is_valid_run_id, run_path, study_run_id,
)
from app.jobs.workers import JobManager, is_analytic
from app.schemas import AnalyticCreate, JobState, RunCreate, RunCreated, RunDeletion, RunList, RunPublic, Stats
from pydantic import ValidationError

from app.services import results
from app.services.errors import Conflict, InvalidInput, NotFound, QueueFull
from app.settings import Settings
from core.products import runfolder
from core.experiment.config import validate_run_config

log = logging.getLogger(__name__)


def job_folder(settings: Settings, record: RunRecord) -> Path:
    """Where a job's artefacts live: a run's folder, a study's folder, or a study run's folder inside its study's
    (the shipped folder for read-only jobs, DATA_DIR/runs or DATA_DIR/studies otherwise)."""
    if record.study_id is not None:
        if not (record.label and LABEL_RE.fullmatch(record.label)):
            raise ValueError(f"run {record.id} has an invalid label {record.label!r}")
        base = settings.static_runs_dir if record.read_only else settings.studies_dir
        return run_path(base, record.study_id) / record.label
    if record.read_only:
        return run_path(settings.static_runs_dir, record.id)
    base = {"study": settings.studies_dir, "selection": settings.selections_dir}.get(record.kind, settings.runs_dir)
    return run_path(base, record.id)


def _read_json(path: Path) -> dict | None:
    try:
        document = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        log.warning("precomputed %s: %s is damaged: %s", path.parent.name, path.name, exc)
        return None
    return document if isinstance(document, dict) else None


def read_json_document(path: Path) -> dict:
    """A job folder's JSON document (stats.json, study.json); DamagedArtefact naming it unless a JSON object."""
    with results.reading(path.name):
        document = json.loads(path.read_text())
        if not isinstance(document, dict):
            raise ValueError(f"a JSON object was expected, got {type(document).__name__}")
    return document


def _stamp(path: Path) -> str:
    return datetime.fromtimestamp(path.stat().st_mtime, UTC).isoformat(timespec="milliseconds")


def _converged(stats: dict) -> bool:
    """Whether a run folder's solve converged (stats.json without the key: the analytic model, solved directly)."""
    return bool(stats.get("converged", True))


def precomputed_entries(folder: Path) -> dict[str, ReadOnlyEntry]:
    """The shipped jobs in folder: every <name>/stats.json is a run, every <name>/study.json a study whose
    rows' run folders <name>/<label>/stats.json are its runs (id '<name>-<label>')."""
    entries = {}
    for child in sorted(folder.iterdir()) if folder.is_dir() else ():
        if not is_valid_run_id(child.name):
            continue
        if runfolder.stats_path(child).is_file():
            stats = _read_json(runfolder.stats_path(child))
            if stats is None:  # listed as damaged: its results answer 409 naming the file
                entries[child.name] = ReadOnlyEntry({}, _stamp(runfolder.stats_path(child)),
                                                    damaged=f"{runfolder.STATS_FILE}: not a readable JSON object")
            else:
                config = stats.get("config")
                entries[child.name] = ReadOnlyEntry(config if isinstance(config, dict) else {},
                                                    _stamp(runfolder.stats_path(child)), converged=_converged(stats))
        elif (child / "study.json").is_file():
            study = _read_json(child / "study.json")
            if study is None:
                continue
            rows = [row for row in study.get("rows") or () if isinstance(row, dict)]
            entries[child.name] = ReadOnlyEntry(study.get("config") or {}, _stamp(child / "study.json"), "study",
                                                converged=all(_converged(row) for row in rows))
            for row in study.get("rows") or ():
                label = row.get("run") if isinstance(row, dict) else None
                stats = runfolder.stats_path(child / str(label))
                if not (isinstance(label, str) and LABEL_RE.fullmatch(label) and stats.is_file()):
                    continue
                run_stats = _read_json(stats)
                if run_stats is not None:
                    entries[study_run_id(child.name, label)] = ReadOnlyEntry(
                        run_stats.get("config") or {}, _stamp(stats), "run", child.name, label, _converged(run_stats))
    return entries


class RunService:
    """The runs resource over the job store, the job manager and the artefact folders."""

    def __init__(self, settings: Settings, store: RunStore, manager: JobManager):
        self.settings, self.store, self.manager = settings, store, manager

    def sync_precomputed(self) -> None:
        """List the shipped runs and studies of static_runs_dir as read-only done jobs."""
        self.store.sync_read_only(precomputed_entries(self.settings.static_runs_dir))

    def create(self, run: RunCreate) -> RunCreated:
        """Queue a run: refused (422 naming the field and the limit) beyond the cost limits, 429 if the queue is
        full."""
        config = run.model_dump(exclude={"name"})
        return RunCreated(id=self.queue_job(lambda: validate_run_config(config, self.settings.cost_limits),
                                            name=run.name))

    def create_analytic(self, run: AnalyticCreate) -> RunCreated:
        """Queue an analytic-model run (core.experiment.analytic), held to the cost limits of a solve of the same
        catalogue and period with the attitude fixed (it keeps every source's transits at once); 422 naming the
        field, 429 if the queue is full."""
        from core.experiment.config import AnalyticConfig

        def validate():
            config = AnalyticConfig.model_validate(run.model_dump(exclude={"name"}))
            validate_run_config({"sources": config.sources, "catalog": config.catalog, "start": config.start,
                                 "end": config.end, "missing": [], "fix_attitude": True}, self.settings.cost_limits)
            return config

        return RunCreated(id=self.queue_job(validate, name=run.name))

    def queue_job(self, validate, kind: str = "run", name: str | None = None) -> str:
        """Queue a job (run or study) named `name` whose config validate() returns, checked against the cost
        limits (422 naming the field); 429 if the queue is full. Returns its id."""
        try:
            config = validate().model_dump(mode="json")
        except ValidationError as exc:
            raise InvalidInput.from_validation_error(exc) from None
        record = self.store.add(uuid.uuid4().hex, config, max_queued=self.settings.max_queued_runs, kind=kind,
                                name=name)
        if record is None:
            raise QueueFull(f"{self.settings.max_queued_runs} jobs are already queued (limit max_queued_runs); "
                            f"retry in {self.settings.retry_after_s} s", self.settings.retry_after_s)
        self.manager.wake()
        return record.id

    def page(self, offset: int, limit: int) -> RunList:
        """Runs, newest first."""
        records, count = self.store.page(offset, limit)
        return RunList(data=[public_run(record) for record in records], count=count)

    def get(self, run_id: str) -> RunPublic:
        """One run's state."""
        return public_run(self._record(run_id))

    def status_counts(self) -> dict[str, int]:
        """Number of runs in each status."""
        return self.store.count_by_status()

    def delete(self, run_id: str) -> RunDeletion:
        """Cancel a queued or running run; remove a finished one and its artefacts. Precomputed runs: 409."""
        record = self._record(run_id)
        if record.read_only:
            raise Conflict(f"run {run_id} is precomputed and read-only")
        if record.study_id is not None:
            raise Conflict(f"run {run_id} is part of study {record.study_id}; DELETE /api/studies/{record.study_id}")
        return RunDeletion(id=run_id, action=self.cancel_or_remove(record))

    def cancel_or_remove(self, record: RunRecord) -> str:
        """Cancel an active writable job ('cancelled'), or remove a finished one with its folder ('removed')."""
        if record.read_only:
            raise Conflict(f"{record.kind} {record.id} is precomputed and read-only")
        if record.status in ACTIVE_STATUSES and self.manager.cancel(record.id):
            return "cancelled"
        if self.store.delete(record.id):  # also when it finished while we tried to cancel it
            shutil.rmtree(job_folder(self.settings, record), ignore_errors=True)
            return "removed"
        raise Conflict(f"{record.kind} {record.id} changed state; retry")

    def stats(self, run_id: str) -> dict:
        """The stats.json document of a done run (DamagedArtefact unless it fits the Stats schema)."""
        document = self.folder_and_stats(run_id)[1]
        with results.reading(runfolder.STATS_FILE):
            Stats.model_validate(document)
        return document

    def folder_and_stats(self, run_id: str) -> tuple[Path, dict]:
        """The folder and stats.json document of a done run (DamagedArtefact unless it is a JSON object)."""
        path = self._artefact(run_id, runfolder.stats_path)
        return path.parent, read_json_document(path)

    def map_file(self, run_id: str, parameter: str) -> Path:
        """Path of a done run's HEALPix map of one parameter, once read back whole (DamagedArtefact otherwise)."""
        path = self._artefact(run_id, lambda folder: runfolder.map_path(folder, parameter))
        results.read_map(path.parent.parent, parameter)
        return path

    def _record(self, run_id: str) -> RunRecord:
        record = self.store.get(run_id, kind="run") if is_valid_run_id(run_id) else None
        if record is None:
            raise NotFound(f"no run {run_id!r}")
        return record

    def _artefact(self, run_id: str, locate) -> Path:
        """The file `locate(run folder)` (a core.products.runfolder path function) of a done run."""
        record = self._record(run_id)
        if record.status != "done":
            raise Conflict(f"run {run_id} is {record.status}, not done")
        path = locate(job_folder(self.settings, record))
        if not path.is_file():
            raise NotFound(f"run {run_id} has no {path.relative_to(job_folder(self.settings, record))}")
        return path


def _count(n: int) -> str:
    """A number of sources as in '1e5', '2e4', '1.5e4'."""
    mantissa, exponent = f"{n:.2e}".split("e")
    return f"{float(mantissa):g}e{int(exponent)}"


def default_name(record: RunRecord) -> str:
    """A readable name from a job's config: what the fitting model lacks (or the analytic deflector, or a study's
    number of truncations) and the number of sources, e.g. 'no jupiter, 1e5 src'."""
    config = record.config
    extras = [f"+{e['mass_mjup']:g} MJup at {math.hypot(e['x_au'], e['y_au'], e['z_au']):g} au"
              for e in config.get("extra_deflectors") or ()] + [f"+{b['name']}" for b in config.get("bodies") or ()]
    missing = config.get("missing") or []
    if record.kind == "study":
        what = f"study of {len(config.get('only') or ()) + len(config.get('combinations') or ()) + len(extras)} " \
               "truncations"
    elif is_analytic(config):
        what = "analytic " + ", ".join(missing + extras)
    else:
        what = ", ".join(([f"no {'+'.join(missing)}"] if missing else []) + extras) or "full model"
    sources = config.get("sources")
    return f"{what}, {_count(sources)} src" if isinstance(sources, int) and sources > 0 else what


def public_kind(record: RunRecord) -> str:
    """'study', 'study-row' (a study's truncation), 'analytic' or 'run'."""
    if record.kind == "study":
        return "study"
    if record.study_id is not None:
        return "study-row"
    return "analytic" if is_analytic(record.config) else "run"


def _seconds_between(start: str, end: str | None) -> float:
    stop = datetime.fromisoformat(end) if end else datetime.now(UTC)
    return max((stop - datetime.fromisoformat(start)).total_seconds(), 0.0)


def job_state(record: RunRecord) -> dict:
    """The JobState fields of a job record: stored ones, the name (or its default), kind, elapsed time and ETA."""
    fields = {name: value for name, value in asdict(record).items() if name in JobState.model_fields}
    timed = record.started_at is not None and not record.read_only and record.study_id is None
    elapsed = _seconds_between(record.started_at, record.finished_at) if timed else None
    running = record.status == "running" and elapsed is not None and record.progress > 0
    return fields | {
        "name": record.name or default_name(record), "kind": public_kind(record), "elapsed_s": elapsed,
        "eta_s": elapsed * (1.0 - record.progress) / record.progress if running else None,
    }


def public_run(record: RunRecord) -> RunPublic:
    """A run record as the API shows it."""
    return RunPublic(**job_state(record), study_id=record.study_id, label=record.label)
