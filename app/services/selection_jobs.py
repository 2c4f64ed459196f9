"""Deflector selections as jobs (core.experiment.selection): queued, claimed and computed in a worker process like
runs and studies (same store, queue, concurrency limit, wall-time limit; `kind` 'selection'), with progress over
the stages transits, solve and confirm. Once done, the job's folder holds selection.json, the document of
`gaiarel select --json` (and of the synchronous POST /api/selection).
"""

import json

from app.jobs.store import RunRecord, is_valid_run_id
from app.jobs.workers import SELECTION_FILE
from app.schemas import JobCreated, JobDeletion, SelectionJob, SelectionJobList
from app.services.errors import Conflict, NotFound
from app.services.runs import RunService, job_folder, job_state
from app.services.selection import check_at_most
from core.experiment.selection import SelectionConfig


class SelectionJobService:
    """The selections resource, over the runs service's store, job manager and folders."""

    def __init__(self, runs: RunService):
        self.runs, self.settings, self.store = runs, runs.settings, runs.store

    def create(self, request) -> JobCreated:
        """Queue a selection (a SelectionRequest): 422 naming the field beyond max_sources, 429 if the queue is full."""
        config = SelectionConfig.model_validate(request.model_dump())
        for field in ("sources", "confirm_sources"):
            check_at_most(getattr(config, field), self.settings.max_sources, field)
        return JobCreated(id=self.runs.queue_job(lambda: config, kind="selection"))

    def page(self, offset: int, limit: int) -> SelectionJobList:
        """Selections, newest first."""
        records, count = self.store.page(offset, limit, kind="selection")
        return SelectionJobList(data=[public_selection(record) for record in records], count=count)

    def get(self, selection_id: str) -> SelectionJob:
        """A selection's state."""
        return public_selection(self._record(selection_id))

    def result(self, selection_id: str) -> dict:
        """The selection document of a done selection (409 before; 404 if its file is missing)."""
        record = self._record(selection_id)
        if record.status != "done":
            raise Conflict(f"selection {selection_id} is {record.status}, not done")
        path = job_folder(self.settings, record) / SELECTION_FILE
        try:
            return json.loads(path.read_text())
        except FileNotFoundError:
            raise NotFound(f"selection {selection_id} has no {SELECTION_FILE}") from None
        except (OSError, ValueError) as exc:
            raise Conflict(f"selection {selection_id}: {SELECTION_FILE} is damaged ({exc})") from None

    def delete(self, selection_id: str) -> JobDeletion:
        """Cancel a queued or running selection, or remove a finished one with its folder."""
        return JobDeletion(id=selection_id, action=self.runs.cancel_or_remove(self._record(selection_id)))

    def _record(self, selection_id: str) -> RunRecord:
        record = self.store.get(selection_id, kind="selection") if is_valid_run_id(selection_id) else None
        if record is None:
            raise NotFound(f"no selection {selection_id!r}")
        return record


def public_selection(record: RunRecord) -> SelectionJob:
    """A selection record as the API shows it."""
    state = job_state(record)
    return SelectionJob(**{name: state[name] for name in SelectionJob.model_fields})
