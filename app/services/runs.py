"""Runs: submission, listing, cancellation and removal, and reading a finished run's artefacts."""

import json
import logging
import shutil
import uuid
from dataclasses import asdict
from datetime import datetime, timezone
from pathlib import Path

import healpy
import numpy as np
from astropy.io import fits

from app.jobs.store import ACTIVE_STATUSES, RunRecord, RunStore, is_valid_run_id, run_path
from app.jobs.workers import JobManager
from app.schemas import ErrorTable, RunCreate, RunCreated, RunDeletion, RunList, RunPublic, SkyMap
from pydantic import ValidationError

from app.services.errors import Conflict, InvalidInput, NotFound, QueueFull
from app.settings import Settings
from core.config import validate_run_config

log = logging.getLogger(__name__)


def _nulls_for_missing(values: np.ndarray, missing: np.ndarray) -> list:
    out = values.astype(object)
    out[missing] = None
    return out.tolist()


class RunService:
    """The runs resource over the job store, the job manager and the artefact folders."""

    def __init__(self, settings: Settings, store: RunStore, manager: JobManager):
        self.settings, self.store, self.manager = settings, store, manager

    def sync_precomputed(self) -> None:
        """List every <static_runs_dir>/<name>/stats.json as a read-only done run."""
        runs = {}
        folder = self.settings.static_runs_dir
        for child in sorted(folder.iterdir()) if folder.is_dir() else ():
            stats = child / "stats.json"
            if not (is_valid_run_id(child.name) and stats.is_file()):
                continue
            try:
                config = json.loads(stats.read_text()).get("config") or {}
            except (OSError, ValueError, AttributeError) as exc:
                log.warning("skipping precomputed run %s: %s", child.name, exc)
                continue
            stamp = datetime.fromtimestamp(stats.stat().st_mtime, timezone.utc).isoformat(timespec="milliseconds")
            runs[child.name] = (config if isinstance(config, dict) else {}, stamp)
        self.store.sync_read_only(runs)

    def create(self, run: RunCreate) -> RunCreated:
        """Queue a run: refused (422 naming the field and the limit) beyond the cost limits, 429 if the queue is full."""
        try:
            config = validate_run_config(run.model_dump(), self.settings.cost_limits).model_dump(mode="json")
        except ValidationError as exc:
            raise InvalidInput.from_validation_error(exc) from None
        record = self.store.add(uuid.uuid4().hex, config, max_queued=self.settings.max_queued_runs)
        if record is None:
            raise QueueFull(f"{self.settings.max_queued_runs} runs are already queued (limit max_queued_runs); "
                            f"retry in {self.settings.retry_after_s} s", self.settings.retry_after_s)
        self.manager.wake()
        return RunCreated(id=record.id)

    def page(self, offset: int, limit: int) -> RunList:
        """Runs, newest first."""
        records, count = self.store.page(offset, limit)
        return RunList(data=[_public(record) for record in records], count=count)

    def get(self, run_id: str) -> RunPublic:
        """One run's state."""
        return _public(self._record(run_id))

    def status_counts(self) -> dict[str, int]:
        """Number of runs in each status."""
        return self.store.count_by_status()

    def delete(self, run_id: str) -> RunDeletion:
        """Cancel a queued or running run; remove a finished one and its artefacts. Precomputed runs: 409."""
        record = self._record(run_id)
        if record.read_only:
            raise Conflict(f"run {run_id} is precomputed and read-only")
        if record.status in ACTIVE_STATUSES and self.manager.cancel(run_id):
            return RunDeletion(id=run_id, action="cancelled")
        if self.store.delete(run_id):  # also when it finished while we tried to cancel it
            shutil.rmtree(run_path(self.settings.runs_dir, run_id), ignore_errors=True)
            return RunDeletion(id=run_id, action="removed")
        raise Conflict(f"run {run_id} changed state; retry")

    def stats(self, run_id: str) -> dict:
        """The stats.json document of a done run."""
        return json.loads(self._artefact(run_id, "stats.json").read_text())

    def errors(self, run_id: str, offset: int, limit: int) -> ErrorTable:
        """Rows of errors.fits as JSON columns (non-finite values as null)."""
        path = self._artefact(run_id, "errors.fits")
        with fits.open(path, memmap=True) as hdul:
            table = hdul[1].data
            count = 0 if table is None else len(table)
            rows = table[offset:offset + limit] if count else None
            columns = {}
            for name in hdul[1].columns.names:
                values = np.asarray(rows[name]) if count else np.empty(0)
                finite = np.isfinite(values) if values.dtype.kind == "f" else np.ones(values.shape, bool)
                columns[name] = _nulls_for_missing(values, ~finite)
        return ErrorTable(count=count, offset=offset, limit=limit, columns=columns)

    def map_file(self, run_id: str, parameter: str) -> Path:
        """Path of a done run's HEALPix map of one parameter."""
        return self._artefact(run_id, f"maps/{parameter}.fits")

    def map_json(self, run_id: str, parameter: str) -> SkyMap:
        """A done run's HEALPix map of one parameter, RING ordered, empty pixels as null."""
        values = healpy.read_map(self.map_file(run_id, parameter), nest=False, dtype=np.float64)
        empty = ~np.isfinite(values) | (values == healpy.UNSEEN)
        return SkyMap(
            parameter=parameter, nside=healpy.npix2nside(values.size), ordering="RING",
            values=_nulls_for_missing(values, empty),
        )

    def _record(self, run_id: str) -> RunRecord:
        record = self.store.get(run_id) if is_valid_run_id(run_id) else None
        if record is None:
            raise NotFound(f"no run {run_id!r}")
        return record

    def _artefact(self, run_id: str, name: str) -> Path:
        record = self._record(run_id)
        if record.status != "done":
            raise Conflict(f"run {run_id} is {record.status}, not done")
        base = self.settings.static_runs_dir if record.read_only else self.settings.runs_dir
        path = run_path(base, run_id) / name
        if not path.is_file():
            raise NotFound(f"run {run_id} has no {name}")
        return path


def _public(record: RunRecord) -> RunPublic:
    return RunPublic(**asdict(record))
