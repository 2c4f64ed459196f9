"""SQLite store of jobs (WAL mode), shared by the server process and its worker processes.

One table, `runs`, holds every kind of job: a run (`kind` 'run', one pipeline), a study (`kind` 'study',
core.experiment.study: one refit per truncation) and a deflector selection (`kind` 'selection',
core.experiment.selection). They share the queue, the concurrency limit and the leases. When a
study finishes, each of its truncations is recorded as a done run (`study_id` the study, `label` its folder
inside the study's folder), listed and served like any other run. Besides the overall progress a running job
records its stage's own progress and, while solving, its solver iteration; a job may carry a name, and a
done one whether its solve converged.

Status transitions: queued -> running | cancelled; running -> done | failed | cancelled | queued (re-queued
after a restart). done, failed and cancelled are final. A claimed run carries a random lease; a worker's
progress and result are recorded only while the run is still running under that lease, so a cancelled or
re-queued run can never be overwritten by a stale worker.
"""

import hashlib
import json
import re
import secrets
import sqlite3
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import datetime, UTC
from pathlib import Path
from typing import NamedTuple

RUN_ID_RE = re.compile(r"[a-z0-9-]{1,64}")
STATUSES = ("queued", "running", "done", "failed", "cancelled")
ACTIVE_STATUSES = ("queued", "running")
KINDS = ("run", "study", "selection")
# A study's truncation label names its folder inside the study's folder (core.experiment.study: effects joined by '+').
LABEL_RE = re.compile(r"[a-z0-9][a-z0-9+-]{0,199}")

_SCHEMA = """
CREATE TABLE IF NOT EXISTS runs (
    id TEXT PRIMARY KEY,
    config TEXT NOT NULL,
    status TEXT NOT NULL CHECK (status IN ('queued', 'running', 'done', 'failed', 'cancelled')),
    stage TEXT,
    progress REAL NOT NULL DEFAULT 0 CHECK (progress BETWEEN 0 AND 1),
    created_at TEXT NOT NULL,
    started_at TEXT,
    finished_at TEXT,
    error TEXT,
    read_only INTEGER NOT NULL DEFAULT 0,
    lease TEXT,
    kind TEXT NOT NULL DEFAULT 'run' CHECK (kind IN ('run', 'study', 'selection')),
    study_id TEXT,
    label TEXT,
    name TEXT,
    stage_progress REAL,
    iteration INTEGER,
    converged INTEGER,
    damaged TEXT
);
"""
# Columns added since the first release of the table: (name, declaration), added to an older file on start-up.
_ADDED_COLUMNS = (
    ("kind", "TEXT NOT NULL DEFAULT 'run' CHECK (kind IN ('run', 'study', 'selection'))"),
    ("study_id", "TEXT"),
    ("label", "TEXT"),
    ("name", "TEXT"),
    ("stage_progress", "REAL"),
    ("iteration", "INTEGER"),
    ("converged", "INTEGER"),
    ("damaged", "TEXT"),
)
_INDEXES = """
CREATE INDEX IF NOT EXISTS runs_by_status ON runs (status, created_at);
CREATE INDEX IF NOT EXISTS runs_by_created ON runs (created_at);
CREATE INDEX IF NOT EXISTS runs_by_kind ON runs (kind, created_at);
CREATE INDEX IF NOT EXISTS runs_by_study ON runs (study_id);
"""


def _widen_kinds(conn: sqlite3.Connection) -> None:
    """Rebuild a runs table whose `kind` CHECK predates some of KINDS (SQLite cannot alter a constraint): copy
    the rows into a table of the current schema, in one transaction."""
    table_sql = conn.execute("SELECT sql FROM sqlite_master WHERE type = 'table' AND name = 'runs'").fetchone()[0]
    if all(f"'{kind}'" in table_sql for kind in KINDS):
        return
    columns = ", ".join(row["name"] for row in conn.execute("PRAGMA table_info(runs)"))
    conn.execute("BEGIN IMMEDIATE")
    try:
        conn.execute("ALTER TABLE runs RENAME TO runs_before_widening")
        conn.execute(_SCHEMA.replace("CREATE TABLE IF NOT EXISTS", "CREATE TABLE"))
        conn.execute(f"INSERT INTO runs ({columns}) SELECT {columns} FROM runs_before_widening")
        conn.execute("DROP TABLE runs_before_widening")
    except BaseException:
        conn.execute("ROLLBACK")
        raise
    conn.execute("COMMIT")


def is_valid_run_id(run_id: str) -> bool:
    """True for ids that may name a run folder: 1-64 of [a-z0-9-] (uuid hex ids and precomputed names)."""
    return isinstance(run_id, str) and RUN_ID_RE.fullmatch(run_id) is not None


def run_path(base: Path, run_id: str) -> Path:
    """base/run_id, refusing any id that is not a valid run id (never a path built from raw input)."""
    if not is_valid_run_id(run_id):
        raise ValueError(f"invalid run id {run_id!r}")
    return base / run_id


def study_run_id(study_id: str, label: str) -> str:
    """The run id of one truncation of a study: '<study id>-<label>' ('+' as '-'), hashed if over 64 characters."""
    if not LABEL_RE.fullmatch(label):
        raise ValueError(f"invalid truncation label {label!r}")
    run_id = f"{study_id}-{label.replace('+', '-')}"
    if len(run_id) > 64:
        run_id = f"{study_id[:40]}-{hashlib.sha256(f'{study_id}/{label}'.encode()).hexdigest()[:20]}"
    return run_id


def utc_now() -> str:
    """Current UTC time as an ISO string to the millisecond."""
    return datetime.now(UTC).isoformat(timespec="milliseconds")


@dataclass(frozen=True)
class RunRecord:
    """One row of the runs table."""

    id: str
    config: dict
    status: str
    stage: str | None
    progress: float
    created_at: str
    started_at: str | None
    finished_at: str | None
    error: str | None
    read_only: bool
    kind: str = "run"
    study_id: str | None = None
    label: str | None = None
    name: str | None = None  # given at submission (None: the API derives one from the config)
    stage_progress: float | None = None  # 0..1 within the current stage
    iteration: int | None = None  # solver iterations so far while in the solve stage
    converged: bool | None = None  # whether the solve converged, once done
    damaged: str | None = None  # a file of the done job's folder that could not be read, and why

    @classmethod
    def from_row(cls, row: sqlite3.Row) -> "RunRecord":
        converged = row["converged"]
        return cls(
            id=row["id"], config=json.loads(row["config"]), status=row["status"], stage=row["stage"],
            progress=row["progress"], created_at=row["created_at"], started_at=row["started_at"],
            finished_at=row["finished_at"], error=row["error"], read_only=bool(row["read_only"]),
            kind=row["kind"], study_id=row["study_id"], label=row["label"], name=row["name"],
            stage_progress=row["stage_progress"], iteration=row["iteration"],
            converged=None if converged is None else bool(converged), damaged=row["damaged"],
        )


class ReadOnlyEntry(NamedTuple):
    """A precomputed (shipped) run or study: its config, when it was made and, for a study's run, the study."""

    config: dict
    finished_at: str
    kind: str = "run"
    study_id: str | None = None
    label: str | None = None
    converged: bool | None = None
    damaged: str | None = None  # its stats.json could not be read: listed, its results answer 409


class StudyRun(NamedTuple):
    """One truncation of a finished study, recorded as a done run."""

    id: str
    config: dict
    label: str
    converged: bool | None = None


@dataclass(frozen=True)
class Claim:
    """A run taken off the queue, with the lease its worker must present."""

    record: RunRecord
    lease: str


class RunStore:
    """Runs table in one SQLite file; a fresh connection per call, safe across threads and processes."""

    def __init__(self, path: Path):
        self.path = Path(path)

    @contextmanager
    def _connect(self) -> Iterator[sqlite3.Connection]:
        conn = sqlite3.connect(self.path, timeout=30.0, isolation_level=None)
        try:
            conn.row_factory = sqlite3.Row
            conn.execute("PRAGMA busy_timeout = 30000")
            yield conn
        finally:
            conn.close()

    @contextmanager
    def _transaction(self) -> Iterator[sqlite3.Connection]:
        with self._connect() as conn:
            conn.execute("BEGIN IMMEDIATE")
            try:
                yield conn
            except BaseException:
                conn.execute("ROLLBACK")
                raise
            conn.execute("COMMIT")

    def initialize(self) -> None:
        """Create the file and table if needed and switch the database to WAL mode."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with self._connect() as conn:
            conn.execute("PRAGMA journal_mode = WAL")
            conn.executescript(_SCHEMA)
            present = {row["name"] for row in conn.execute("PRAGMA table_info(runs)")}
            for name, declaration in _ADDED_COLUMNS:
                if name not in present:
                    conn.execute(f"ALTER TABLE runs ADD COLUMN {name} {declaration}")
            _widen_kinds(conn)
            conn.executescript(_INDEXES)

    def journal_mode(self) -> str:
        """The database's journal mode ('wal' once initialised)."""
        with self._connect() as conn:
            return conn.execute("PRAGMA journal_mode").fetchone()[0]

    def add(self, run_id: str, config: dict, max_queued: int | None = None, kind: str = "run",
            name: str | None = None) -> RunRecord | None:
        """Insert a new queued job (run or study); None (nothing inserted) if max_queued jobs are already queued."""
        if kind not in KINDS:
            raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
        with self._transaction() as conn:
            if max_queued is not None and (
                conn.execute("SELECT count(*) FROM runs WHERE status = 'queued'").fetchone()[0] >= max_queued
            ):
                return None
            conn.execute(
                "INSERT INTO runs (id, config, status, created_at, kind, name) VALUES (?, ?, 'queued', ?, ?, ?)",
                (run_id, json.dumps(config), utc_now(), kind, name),
            )
        return self.get(run_id)

    def get(self, run_id: str, kind: str | None = None) -> RunRecord | None:
        """The job (of that kind, if given), or None."""
        with self._connect() as conn:
            row = conn.execute("SELECT * FROM runs WHERE id = ? AND (? IS NULL OR kind = ?)",
                               (run_id, kind, kind)).fetchone()
        return RunRecord.from_row(row) if row else None

    def page(self, offset: int = 0, limit: int = 100, kind: str = "run") -> tuple[list[RunRecord], int]:
        """A page of jobs of one kind, newest first, and their total count."""
        with self._connect() as conn:
            rows = conn.execute(
                "SELECT * FROM runs WHERE kind = ? ORDER BY created_at DESC, rowid DESC LIMIT ? OFFSET ?",
                (kind, limit, offset),
            ).fetchall()
            count = conn.execute("SELECT count(*) FROM runs WHERE kind = ?", (kind,)).fetchone()[0]
        return [RunRecord.from_row(row) for row in rows], count

    def study_runs(self, study_id: str) -> list[RunRecord]:
        """The runs recorded for a study's truncations, in the study's table order."""
        with self._connect() as conn:
            rows = conn.execute("SELECT * FROM runs WHERE study_id = ? ORDER BY rowid", (study_id,)).fetchall()
        return [RunRecord.from_row(row) for row in rows]

    def count_by_status(self, kind: str = "run") -> dict[str, int]:
        """Number of jobs of one kind in each status."""
        with self._connect() as conn:
            rows = conn.execute("SELECT status, count(*) FROM runs WHERE kind = ? GROUP BY status", (kind,)).fetchall()
        return {status: 0 for status in STATUSES} | {row[0]: row[1] for row in rows}

    def claim_next(self, max_running: int) -> Claim | None:
        """Atomically move the oldest queued run to running, unless max_running runs already run."""
        lease = secrets.token_hex(16)
        with self._transaction() as conn:
            if conn.execute("SELECT count(*) FROM runs WHERE status = 'running'").fetchone()[0] >= max_running:
                return None
            row = conn.execute(
                "SELECT id FROM runs WHERE status = 'queued' ORDER BY created_at, rowid LIMIT 1"
            ).fetchone()
            if row is None:
                return None
            conn.execute(
                "UPDATE runs SET status = 'running', stage = 'starting', progress = 0, stage_progress = 0, "
                "iteration = NULL, started_at = ?, lease = ? WHERE id = ?",
                (utc_now(), lease, row["id"]),
            )
            record = RunRecord.from_row(conn.execute("SELECT * FROM runs WHERE id = ?", (row["id"],)).fetchone())
        return Claim(record, lease)

    def report_progress(self, run_id: str, lease: str, stage: str, progress: float, stage_progress: float = 0.0,
                        iteration: int | None = None) -> bool:
        """Record a running run's stage, progress and progress within the stage (neither decreasing within its
        stage) and its solver iteration (None outside the solve); False if the lease is stale."""
        fraction = min(max(float(progress), 0.0), 1.0)
        within = min(max(float(stage_progress), 0.0), 1.0)
        with self._connect() as conn:
            cursor = conn.execute(
                "UPDATE runs SET stage = ?, progress = max(progress, ?), stage_progress = CASE WHEN stage = ? "
                "THEN max(coalesce(stage_progress, 0), ?) ELSE ? END, iteration = ? "
                "WHERE id = ? AND lease = ? AND status = 'running'",
                (stage, fraction, stage, within, within, iteration, run_id, lease),
            )
        return cursor.rowcount == 1

    def finish(self, run_id: str, lease: str, status: str, error: str | None = None,
               study_runs: list[StudyRun] = (), converged: bool | None = None) -> bool:
        """Move a running job to done or failed (with whether its solve converged); False if it is no longer
        running under this lease.

        `study_runs` (a study done) are recorded in the same transaction as done runs of this study."""
        if status not in ("done", "failed"):
            raise ValueError(f"finish: status must be done or failed, got {status!r}")
        progress = "1" if status == "done" else "progress"
        stamp = utc_now()
        with self._transaction() as conn:
            cursor = conn.execute(
                f"UPDATE runs SET status = ?, stage = ?, progress = {progress}, stage_progress = {progress}, "
                "iteration = NULL, converged = ?, finished_at = ?, error = ?, lease = NULL "
                "WHERE id = ? AND lease = ? AND status = 'running'",
                (status, status, converged, stamp, error, run_id, lease),
            )
            if cursor.rowcount == 1 and status == "done":
                conn.executemany(
                    "INSERT INTO runs (id, config, status, stage, progress, stage_progress, created_at, started_at, "
                    "finished_at, kind, study_id, label, converged) "
                    "VALUES (?, ?, 'done', 'done', 1, 1, ?, ?, ?, 'run', ?, ?, ?)",
                    [(run.id, json.dumps(run.config), stamp, stamp, stamp, run_id, run.label, run.converged)
                     for run in study_runs],
                )
        return cursor.rowcount == 1

    def cancel(self, run_id: str) -> bool:
        """Move a queued or running run to cancelled; False if it is not active."""
        with self._connect() as conn:
            cursor = conn.execute(
                "UPDATE runs SET status = 'cancelled', stage = 'cancelled', finished_at = ?, lease = NULL "
                "WHERE id = ? AND status IN ('queued', 'running') AND read_only = 0",
                (utc_now(), run_id),
            )
        return cursor.rowcount == 1

    def delete(self, run_id: str) -> bool:
        """Remove a finished, writable job's record (a study's with its runs); False if there is none."""
        with self._transaction() as conn:
            cursor = conn.execute(
                "DELETE FROM runs WHERE id = ? AND read_only = 0 AND status IN ('done', 'failed', 'cancelled')",
                (run_id,),
            )
            if cursor.rowcount == 1:
                conn.execute("DELETE FROM runs WHERE study_id = ? AND read_only = 0", (run_id,))
        return cursor.rowcount == 1

    def mark_damaged(self, run_id: str, what: str) -> None:
        """Record that a file of a done job's folder could not be read (`what`: the file and why)."""
        with self._connect() as conn:
            conn.execute("UPDATE runs SET damaged = ? WHERE id = ? AND status = 'done'", (what[:500], run_id))

    def recover_interrupted(self, requeue: bool, reason: str) -> list[str]:
        """Fail (or re-queue) every run left running, recording the reason; returns their ids."""
        with self._transaction() as conn:
            ids = [row[0] for row in conn.execute("SELECT id FROM runs WHERE status = 'running'")]
            if requeue:
                conn.execute(
                    "UPDATE runs SET status = 'queued', stage = NULL, progress = 0, stage_progress = NULL, "
                    "iteration = NULL, started_at = NULL, lease = NULL, error = ? WHERE status = 'running'",
                    (f"{reason}; re-queued",),
                )
            else:
                conn.execute(
                    "UPDATE runs SET status = 'failed', stage = 'failed', finished_at = ?, lease = NULL, error = ? "
                    "WHERE status = 'running'",
                    (utc_now(), reason),
                )
        return ids

    def sync_read_only(self, runs: dict[str, tuple]) -> None:
        """Make the read-only done jobs exactly `runs` (id -> ReadOnlyEntry, or (config, finished_at) for a plain
        run); writable jobs win ids."""
        entries = {run_id: ReadOnlyEntry(*value) for run_id, value in runs.items()}
        with self._transaction() as conn:
            stale = [row[0] for row in conn.execute("SELECT id FROM runs WHERE read_only = 1") if row[0] not in entries]
            conn.executemany("DELETE FROM runs WHERE id = ?", [(run_id,) for run_id in stale])
            conn.executemany(
                "INSERT INTO runs (id, config, status, stage, progress, stage_progress, created_at, started_at, "
                "finished_at, read_only, kind, study_id, label, converged, damaged) "
                "VALUES (?, ?, 'done', 'done', 1, 1, ?, ?, ?, 1, ?, ?, ?, ?, ?) "
                "ON CONFLICT (id) DO UPDATE SET config = excluded.config, created_at = excluded.created_at, "
                "started_at = excluded.started_at, finished_at = excluded.finished_at, kind = excluded.kind, "
                "study_id = excluded.study_id, label = excluded.label, converged = excluded.converged, "
                "damaged = excluded.damaged "
                "WHERE runs.read_only = 1",
                [(run_id, json.dumps(e.config), e.finished_at, e.finished_at, e.finished_at, e.kind, e.study_id,
                  e.label, e.converged, e.damaged) for run_id, e in entries.items()],
            )
