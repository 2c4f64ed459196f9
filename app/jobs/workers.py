"""Worker processes: one 'spawn' process per running job (a run, a study or a deflector selection), supervised by a
thread of the server.

The server's event loop never computes. A run whose config is an analytic-model one ("model": "analytic")
runs core.experiment.analytic instead of the pipeline. `JobManager` claims queued runs from the store (at most
`max_concurrent_jobs` at once), starts `run_job` in a fresh process for each, terminates a process when
its run is cancelled or runs past the wall-time limit (the run then ends failed with that reason), and
fails a run whose process dies without recording a result. A worker exits on its own if the server
process dies, so a killed server leaves no orphan computing. Core's errors (ValueError, among them
core.solver.SingularSystemError, whose message says what to change) end the run failed with their message.
"""

import contextlib
import json
import logging
import multiprocessing
import os
import threading
import time
import traceback
from multiprocessing.process import BaseProcess
from pathlib import Path

from app.jobs.store import RunStore, StudyRun, run_path, study_run_id
from core.vocabulary import STAGES as PIPELINE_STAGES

log = logging.getLogger(__name__)

SUPERVISE_INTERVAL_S = 0.25
PROGRESS_INTERVAL_S = 0.2
RESTART_REASON = "interrupted by server restart"
UNSOLVABLE_HINT = ("use more sources, a longer period (start..end), a longer knot_seconds, or fix_attitude")
SHUTDOWN_REASON = "interrupted by server shutdown"
THREAD_ENV_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")
# The stages core.experiment.selection.run_selection reports, in order (confirm only with confirm_sources > 0).
SELECTION_STAGES = ("transits", "solve", "confirm")
# Where a selection job writes its document (the `gaiarel select --json` document) in its folder.
SELECTION_FILE = "selection.json"


def overall_progress(stage: str, fraction: float, stages: tuple[str, ...] = PIPELINE_STAGES) -> float:
    """A stage and its own fraction -> progress of the whole job, 0..1 (0 for a stage not listed); `stages`
    are the job's stages in order (core.experiment.pipeline.run_pipeline's by default)."""
    if stage == "done":
        return 1.0
    if stage not in stages:
        return 0.0  # the store keeps the progress reached so far
    return (stages.index(stage) + min(max(float(fraction), 0.0), 1.0)) / len(stages)


class _ProgressReporter:
    """The pipeline's progress callback: writes to the store at most every PROGRESS_INTERVAL_S per stage.

    With `count_iterations`, each call in the solve stage is one solver iteration (core.solver.agis reports
    once per iteration; a study's count runs on over its truncations, an iterative run's counts outer
    iterations), recorded as the run's `iteration`."""

    def __init__(self, store: RunStore, run_id: str, lease: str, count_iterations: bool = True,
                 stages: tuple[str, ...] = PIPELINE_STAGES):
        self.store, self.run_id, self.lease, self.count_iterations = store, run_id, lease, count_iterations
        self.stages = stages
        self._stage, self._last, self._iterations = None, 0.0, 0

    def __call__(self, stage: str, fraction: float) -> None:
        stage = str(stage)
        solving = self.count_iterations and stage == "solve"
        self._iterations += solving
        now = time.monotonic()
        if stage != self._stage or fraction >= 1.0 or now - self._last >= PROGRESS_INTERVAL_S:
            self.store.report_progress(self.run_id, self.lease, stage, overall_progress(stage, fraction, self.stages),
                                       fraction,
                                       self._iterations if solving else None)
            self._stage, self._last = stage, now


def _exit_with_parent() -> None:
    parent = multiprocessing.parent_process()
    if parent is not None:
        threading.Thread(target=lambda: (parent.join(), os._exit(3)), daemon=True).start()


def failure_message(exc: BaseException) -> str:
    """The `error` of a failed run: core's own message for its errors, never a bare LinAlgError."""
    from numpy.linalg import LinAlgError

    message = " ".join(str(exc).split())
    if isinstance(exc, LinAlgError):  # a singular system that core did not diagnose itself
        return f"the system of equations could not be solved ({message or 'singular'}); {UNSOLVABLE_HINT}"
    if isinstance(exc, MemoryError):
        return "the worker ran out of memory; use fewer sources, a shorter period or a longer knot_seconds"
    if isinstance(exc, ValueError) and message:  # core's field-named errors (SingularSystemError among them)
        return message
    return f"{type(exc).__name__}: {message or 'no message'}"


def is_analytic(config: dict) -> bool:
    """Whether a run's stored config is an analytic-model run (core.experiment.analytic.AnalyticConfig)."""
    return config.get("model") == "analytic"


def _compute_study(run_id: str, run_dir: Path, config: dict, progress, scheduler: str | None = None
                   ) -> list[StudyRun]:
    """Run core.experiment.study into run_dir (on the Dask `scheduler` when given); the truncations' runs to
    record (id, config from its stats.json, label, converged)."""
    from core.experiment.config import StudyConfig
    from core.experiment.study import run_study

    with _cluster(scheduler) as cluster:
        document = run_study(StudyConfig.model_validate(config), run_dir, progress, cluster=cluster)
    return [StudyRun(study_run_id(run_id, row["run"]), json.loads((run_dir / row["run"] / "stats.json").read_text())
                     ["config"], row["run"], bool(row["converged"])) for row in document["rows"]]


def _compute_selection(run_dir: Path, config: dict, progress) -> None:
    """Run core.experiment.selection and write its document to run_dir/SELECTION_FILE (atomically)."""
    from core.experiment.selection import SelectionConfig, run_selection

    document = run_selection(SelectionConfig.model_validate(config), progress)
    partial = run_dir / f"{SELECTION_FILE}.partial"
    partial.write_text(json.dumps(document))
    partial.replace(run_dir / SELECTION_FILE)


def _cluster(scheduler: str | None):
    """The Dask cluster a run computes on: None (this process) or a client of `scheduler`, closed after."""
    if scheduler is None:
        return contextlib.nullcontext()
    from core.experiment.cluster import cluster_client  # imports Dask only when a scheduler is configured

    return cluster_client(scheduler)


def _compute_run(run_dir: Path, config: dict, progress, scheduler: str | None = None) -> bool:
    """Run the pipeline (on the Dask `scheduler` when given; progress is still reported from this process), or
    the analytic model for an analytic config, into run_dir; whether it converged (the analytic model solves
    each source directly: True)."""
    if is_analytic(config):
        from core.experiment.analytic import run_analytic
        from core.experiment.config import AnalyticConfig

        run_analytic(AnalyticConfig.model_validate(config), run_dir, progress)
        return True
    from core.experiment.config import RunConfig
    from core.experiment.pipeline import run_pipeline

    with _cluster(scheduler) as cluster:
        return bool(run_pipeline(RunConfig.model_validate(config), run_dir, progress, cluster=cluster)["converged"])


def run_job(db_path: str, run_id: str, lease: str, run_dir: str, config: dict, kind: str = "run",
            scheduler: str | None = None) -> None:
    """Process entry point: run the pipeline or the analytic model (a run), core.experiment.study (a study) or
    core.experiment.selection (a selection) into run_dir and record done (with whether it converged, and a
    study's runs) or failed in the store."""
    _exit_with_parent()
    store = RunStore(Path(db_path))
    study_runs = []
    try:
        Path(run_dir).mkdir(parents=True, exist_ok=True)
        selecting = kind == "selection"
        progress = _ProgressReporter(store, run_id, lease, count_iterations=not (selecting or is_analytic(config)),
                                     stages=SELECTION_STAGES if selecting else PIPELINE_STAGES)
        if selecting:
            _compute_selection(Path(run_dir), config, progress)
            converged = None
        elif kind == "study":
            study_runs = _compute_study(run_id, Path(run_dir), config, progress, scheduler)
            converged = all(run.converged for run in study_runs)
        else:
            converged = _compute_run(Path(run_dir), config, progress, scheduler)
    except Exception as exc:
        traceback.print_exc()
        store.finish(run_id, lease, "failed", error=failure_message(exc)[:2000])
    else:
        store.finish(run_id, lease, "done", study_runs=study_runs, converged=converged)


class JobManager:
    """Starts queued runs in worker processes, at most max_concurrent of them at once."""

    def __init__(self, store: RunStore, runs_dir: Path, max_concurrent: int, threads: int | None = None,
                 time_limit_s: float | None = None, studies_dir: Path | None = None, dask_scheduler: str | None = None,
                 selections_dir: Path | None = None):
        self.store, self.runs_dir, self.max_concurrent, self.threads = store, runs_dir, max_concurrent, threads
        self.dask_scheduler = dask_scheduler  # runs are computed on this Dask scheduler when set
        self.studies_dir = studies_dir or Path(runs_dir).parent / "studies"
        self.selections_dir = selections_dir or Path(runs_dir).parent / "selections"
        self.time_limit_s = time_limit_s
        self._context = multiprocessing.get_context("spawn")
        self._processes: dict[str, tuple[BaseProcess, str, float]] = {}
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stopping = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        """Start supervising (call once, after the store's start-up recovery)."""
        if self.threads:  # inherited by every spawned worker; this server process itself never computes
            os.environ.update({name: str(self.threads) for name in THREAD_ENV_VARS})
        self._thread = threading.Thread(target=self._supervise, name="gaiarel-jobs", daemon=True)
        self._thread.start()

    def stop(self, requeue: bool) -> None:
        """Stop supervising, terminate running workers and fail or re-queue their runs."""
        self._stopping.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join()
        with self._lock:
            for process, _, _ in self._processes.values():
                _terminate(process)
            self._processes.clear()
        self.store.recover_interrupted(requeue=requeue, reason=SHUTDOWN_REASON)

    def wake(self) -> None:
        """Look at the queue now rather than at the next tick."""
        self._wake.set()

    def cancel(self, run_id: str) -> bool:
        """Cancel a queued or running run, terminating its worker; False if it was not active."""
        with self._lock:
            cancelled = self.store.cancel(run_id)
            if cancelled and run_id in self._processes:
                self._processes[run_id][0].terminate()
        self._wake.set()
        return cancelled

    def job_base(self, kind: str) -> Path:
        """The folder holding one sub-folder per job of this kind (runs, studies, selections)."""
        return {"study": self.studies_dir, "selection": self.selections_dir}.get(kind, self.runs_dir)

    def _supervise(self) -> None:
        while not self._stopping.is_set():
            try:
                with self._lock:
                    self._reap()
                    self._enforce_time_limit()
                    self._fill()
            except Exception:  # keep supervising through a transient store error (e.g. a locked database)
                log.exception("job supervisor")
            self._wake.wait(SUPERVISE_INTERVAL_S)
            self._wake.clear()

    def _reap(self) -> None:
        for run_id, (process, lease, _) in list(self._processes.items()):
            if process.exitcode is None:
                continue
            process.join()
            del self._processes[run_id]
            self.store.finish(run_id, lease, "failed", error=f"worker process exited with code {process.exitcode}")

    def _enforce_time_limit(self) -> None:
        if self.time_limit_s is None:
            return
        now = time.monotonic()
        for run_id, (process, lease, started) in list(self._processes.items()):
            if now - started <= self.time_limit_s:
                continue
            reason = (f"stopped after the wall-time limit of {self.time_limit_s:g} s (run_time_limit_s); "
                      "use fewer sources or a shorter period")
            if self.store.finish(run_id, lease, "failed", error=reason):
                log.warning("run %s: %s", run_id, reason)
            _terminate(process)
            del self._processes[run_id]

    def _fill(self) -> None:
        while len(self._processes) < self.max_concurrent and not self._stopping.is_set():
            claim = self.store.claim_next(self.max_concurrent)
            if claim is None:
                return
            run_id, kind = claim.record.id, claim.record.kind
            run_dir = run_path(self.job_base(kind), run_id)
            process = self._context.Process(
                target=run_job,
                args=(str(self.store.path), run_id, claim.lease, str(run_dir), claim.record.config, kind,
                      self.dask_scheduler),
                name=f"gaiarel-run-{run_id}",
                daemon=False,
            )
            process.start()
            self._processes[run_id] = (process, claim.lease, time.monotonic())


def _terminate(process: BaseProcess, grace_s: float = 5.0) -> None:
    process.terminate()
    process.join(grace_s)
    if process.exitcode is None:
        process.kill()
        process.join()
