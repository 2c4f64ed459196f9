"""Studies: every truncation of the model refitted on one set of observations (core.experiment.study), as a job.

A study is queued, claimed and computed like a run (same store, queue, workers and limits; `kind` 'study').
Once done, each truncation is a done run of its own (GET /api/runs/{id}/stats, /errors, /maps), listed with
the other runs, and the study answers with its table (study.json) and those runs.
"""

from app.jobs.store import RunRecord, is_valid_run_id, study_run_id
from app.schemas import StudyCreate, StudyCreated, StudyDeletion, StudyList, StudyPublic, StudyTable
from app.services.errors import InvalidInput, NotFound
from app.services.results import reading
from app.services.runs import RunService, job_folder, job_state, public_run, read_json_document
from core.experiment.config import StudyConfig


class StudyService:
    """The studies resource, over the runs service's store, job manager and folders."""

    def __init__(self, runs: RunService):
        self.runs = runs
        self.settings, self.store = runs.settings, runs.store

    def create(self, study: StudyCreate) -> StudyCreated:
        """Queue a study: 422 naming the field (unknown effect, empty or repeated list, cost limits), 429 if the
        queue is full."""
        limits, config = self.settings.cost_limits, study.model_dump(exclude={"name"})

        def validate() -> StudyConfig:
            validated = StudyConfig.model_validate(config, context={"limits": limits})
            check_distinct_labels(validated)
            return validated

        return StudyCreated(id=self.runs.queue_job(validate, kind="study", name=study.name))

    def page(self, offset: int, limit: int) -> StudyList:
        """Studies, newest first (without their tables)."""
        records, count = self.store.page(offset, limit, kind="study")
        return StudyList(data=[_public(record) for record in records], count=count)

    def get(self, study_id: str) -> StudyPublic:
        """A study's state; when done, its table (each row with its run's id) and its runs."""
        record = self._record(study_id)
        if record.status != "done":
            return _public(record)
        path = job_folder(self.settings, record) / "study.json"
        if not path.is_file():
            raise NotFound(f"study {study_id} has no study.json")
        document = read_json_document(path)
        with reading(path.name):
            for row in document.get("rows") or ():
                row["run_id"] = study_run_id(record.id, row["run"])
            table = StudyTable.model_validate(document)
        runs = {run.id: run for run in self.store.study_runs(record.id)}
        ordered = [runs[row.run_id] for row in table.rows if row.run_id in runs]
        return _public(record, table=table, runs=[public_run(run) for run in ordered])

    def delete(self, study_id: str) -> StudyDeletion:
        """Cancel a queued or running study; remove a finished one with its runs and folder. Precomputed: 409."""
        return StudyDeletion(id=study_id, action=self.runs.cancel_or_remove(self._record(study_id)))

    def _record(self, study_id: str) -> RunRecord:
        record = self.store.get(study_id, kind="study") if is_valid_run_id(study_id) else None
        if record is None:
            raise NotFound(f"no study {study_id!r}")
        return record


def _row_fields(config: StudyConfig) -> list[tuple]:
    """The request field of each truncation of config.truncations(), in the same order."""
    return ([("only", i) for i in range(len(config.only))]
            + [("combinations", i) for i in range(len(config.combinations))]
            + [("extra_deflectors", i) for i in range(len(config.extra_deflectors))]
            + [("bodies", i, "name") for i in range(len(config.bodies))])


def check_distinct_labels(config: StudyConfig) -> None:
    """422 at the field of the first truncation whose run id would repeat an earlier one's (the run id writes a
    label's '+' as '-': combinations [sun, jupiter] twice, or a user body named 'sun-jupiter' beside it)."""
    seen: dict[str, str] = {}
    for truncation, field in zip(config.truncations(), _row_fields(config), strict=True):
        key = truncation.label.replace("+", "-")
        if key in seen:
            where = ".".join(str(part) for part in field)
            raise InvalidInput(f"{where}: the truncation {truncation.label!r} has the same run id as "
                               f"{seen[key]!r}; give each truncation once, and user bodies names that no "
                               "combination's label takes", ("body", *field))
        seen[key] = truncation.label


def _public(record: RunRecord, **extra) -> StudyPublic:
    return StudyPublic(**job_state(record), **extra)

