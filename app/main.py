"""The FastAPI application factory."""

import asyncio
from contextlib import asynccontextmanager

from fastapi import FastAPI
from fastapi.middleware.cors import CORSMiddleware

from app import __version__
from app.api.docs import install_offline_docs
from app.api.middleware import BodySizeLimit, BusyGate, HostAndOriginCheck
from app.api.problems import install_problem_handlers
from app.api.routes import api_router, selection
from app.dashboard.collect import IN_PROCESS_HOST
from app.dashboard.server import mount_dashboard
from app.jobs.lock import ServerLocks
from app.jobs.store import RunStore
from app.jobs.workers import RESTART_REASON, JobManager
from app.services.compute import RequestSlots
from app.services.runs import RunService
from app.services.selection_jobs import SelectionJobService
from app.services.studies import StudyService
from app.settings import Settings


def create_app(settings: Settings | None = None) -> FastAPI:
    """Build the app; its lifespan locks the data folder and the job database (DataDirLocked if another server
    holds either), then
    recovers interrupted runs and studies, lists precomputed ones and runs the job manager."""
    settings = settings or Settings()
    store = RunStore(settings.db_path)
    manager = JobManager(store, settings.runs_dir, settings.max_concurrent_jobs, threads=settings.workers,
                         time_limit_s=settings.run_time_limit_s, studies_dir=settings.studies_dir,
                         dask_scheduler=settings.dask_scheduler, selections_dir=settings.selections_dir)
    service = RunService(settings, store, manager)
    studies = StudyService(service)
    slots = RequestSlots(settings.request_slots)

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        with ServerLocks(settings.data_dir, settings.db_path):  # before any recovery: never fail another's live runs
            store.initialize()
            store.recover_interrupted(requeue=settings.requeue_interrupted, reason=RESTART_REASON)
            service.sync_precomputed()
            manager.start()
            await asyncio.to_thread(slots.warm().join, 120)  # request workers up (and named, niced) before serving
            try:
                yield
            finally:
                await asyncio.to_thread(manager.stop, settings.requeue_interrupted)

    app = FastAPI(
        title="gaiarel",
        version=__version__,
        description="Catalogue errors of a truncated Gaia relativity model: runs, results and GREM tools.",
        lifespan=lifespan,
        docs_url=None,
        redoc_url=None,  # both served from local assets: install_offline_docs
    )
    install_offline_docs(app)
    app.state.settings = settings
    app.state.run_service = service
    app.state.study_service = studies
    app.state.selection_service = SelectionJobService(service)
    app.state.slots = slots
    install_problem_handlers(app)
    app.include_router(api_router)
    app.include_router(selection.router, prefix="/api")
    mount_dashboard(app)
    if settings.cors_origins:
        app.add_middleware(
            CORSMiddleware, allow_origins=settings.cors_origins, allow_methods=["GET", "POST", "DELETE"],
            allow_headers=["Authorization", "Content-Type"],
        )
    app.add_middleware(BusyGate, slots=slots)
    app.add_middleware(BodySizeLimit, max_bytes=settings.max_body_bytes)
    app.add_middleware(HostAndOriginCheck, trusted_hosts=settings.trusted_hosts,
                       allowed_origins=settings.cors_origins, in_process_host=IN_PROCESS_HOST)
    return app
