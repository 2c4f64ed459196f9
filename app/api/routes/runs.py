"""/api/runs: submit, list, inspect, cancel or remove runs, and read a finished run's results."""

from typing import Annotated, Literal

from fastapi import APIRouter, Path, Query, Request, Response
from fastapi.responses import FileResponse

from app.api.deps import MAX_OFFSET, PageDep, RunServiceDep, TokenDep
from app.api.problems import AUTH_RESPONSES, PROBLEM_RESPONSES, QUEUE_RESPONSES
from app.jobs.store import RUN_ID_RE
from app.schemas import ErrorTable, MapParameter, RunCreate, RunCreated, RunDeletion, RunList, RunPublic, SkyMap, Stats

router = APIRouter(prefix="/runs", tags=["runs"], responses=PROBLEM_RESPONSES)

RunId = Annotated[str, Path(pattern=f"^{RUN_ID_RE.pattern}$", description="run id (uuid hex or precomputed name)")]


@router.post("", status_code=202, response_model=RunCreated, dependencies=[TokenDep],
             responses=AUTH_RESPONSES | QUEUE_RESPONSES)
def create_run(run: RunCreate, service: RunServiceDep, request: Request, response: Response) -> RunCreated:
    """Queue a catalogue-error run (the fields of `gaiarel solve`).

    422 names the field and the range or limit: every option's range, and the service's cost limits (sources,
    estimated observations and memory, iterations, span; see GET /api/limits); 429 when the queue is full.
    """
    created = service.create(run)
    response.headers["Location"] = request.url_for("get_run", run_id=created.id).path
    return created


@router.get("", response_model=RunList)
def list_runs(service: RunServiceDep, page: PageDep) -> RunList:
    """Runs, newest first, precomputed ones included."""
    return service.page(page.offset, page.limit)


@router.get("/{run_id}", response_model=RunPublic)
def get_run(run_id: RunId, service: RunServiceDep) -> RunPublic:
    """A run's status, stage, progress, timestamps and error."""
    return service.get(run_id)


@router.delete("/{run_id}", response_model=RunDeletion, dependencies=[TokenDep], responses=AUTH_RESPONSES)
def delete_run(run_id: RunId, service: RunServiceDep) -> RunDeletion:
    """Cancel a queued or running run, or remove a finished one with its artefacts (precomputed: 409)."""
    return service.delete(run_id)


@router.get("/{run_id}/stats", response_model=Stats, response_model_exclude_unset=True)
def get_stats(run_id: RunId, service: RunServiceDep) -> dict:
    """The run's stats.json (409 until it is done)."""
    return service.stats(run_id)


@router.get("/{run_id}/errors", response_model=ErrorTable)
def get_errors(
    run_id: RunId,
    service: RunServiceDep,
    offset: Annotated[int, Query(ge=0, le=MAX_OFFSET)] = 0,
    limit: Annotated[int, Query(ge=1, le=100_000)] = 10_000,
) -> ErrorTable:
    """Per-source errors (errors.fits) as columns, rows offset..offset+limit."""
    return service.errors(run_id, offset, limit)


@router.get(
    "/{run_id}/maps/{parameter}",
    response_model=SkyMap,
    responses={200: {"content": {"application/fits": {"schema": {"type": "string", "format": "binary"}}}}},
)
def get_map(
    run_id: RunId,
    parameter: MapParameter,
    service: RunServiceDep,
    format: Literal["json", "fits"] = "json",
):
    """A HEALPix map of one parameter's errors: the FITS file, or JSON values with null for empty pixels."""
    if format == "fits":
        path = service.map_file(run_id, parameter)
        return FileResponse(path, media_type="application/fits", filename=f"{run_id}-{parameter}.fits")
    return service.map_json(run_id, parameter)
