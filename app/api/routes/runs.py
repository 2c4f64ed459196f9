"""/api/runs: submit, list, inspect, cancel or remove runs, and read a finished run's results."""

import asyncio
from typing import Annotated, Literal

from fastapi import APIRouter, Path, Query, Request, Response
from fastapi.responses import FileResponse

from app.api.deps import PageDep, RunServiceDep, SlotsDep, TokenDep
from app.api.problems import AUTH_RESPONSES, BUSY_RESPONSES, PROBLEM_RESPONSES, QUEUE_RESPONSES
from app.api.strict import strict_body
from app.jobs.store import RUN_ID_RE
from app.schemas import (
    ErrorQuery,
    ErrorTable,
    MapParameter,
    RunCreate,
    RunCreated,
    RunDeletion,
    RunList,
    RunPublic,
    SkyMap,
    SourceDetail,
    Stats,
)
from app.services import results

router = APIRouter(prefix="/runs", tags=["runs"], responses=PROBLEM_RESPONSES)

RunId = Annotated[str, Path(pattern=f"^{RUN_ID_RE.pattern}$", description="run id (uuid hex or precomputed name)")]


@router.post("", status_code=202, response_model=RunCreated, dependencies=[TokenDep, strict_body(RunCreate)],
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


_FILE_RESPONSES = {200: {"content": {media_type: {"schema": {"type": "string", "format": "binary"}}
                                     for _, media_type, _ in results.DOWNLOADS.values()}}}


@router.get("/{run_id}/errors", response_model=ErrorTable, responses=_FILE_RESPONSES | BUSY_RESPONSES)
async def get_errors(run_id: RunId, query: Annotated[ErrorQuery, Query()], service: RunServiceDep,
                     slots: SlotsDep):
    """Per-source errors (errors.fits) of the rows passing the filters (a HEALPix pixel, a cone, a source id),
    rows offset..offset+limit: JSON columns, or a CSV, FITS or VOTable download of at most max_download_rows
    rows (X-Total-Count: the rows selected). 429 while every download slot is busy."""
    results.check_download(query)
    with slots.download.admitted():  # a busy server refuses before it reads anything
        folder, _ = await asyncio.to_thread(service.folder_and_stats, run_id)
        content, media_type, suffix, total = await slots.download.submit(results.error_answer, folder, query)
    if suffix is None:
        return Response(content, media_type=media_type)
    return Response(content, media_type=media_type,
                    headers={"Content-Disposition": f'attachment; filename="{run_id}-errors.{suffix}"',
                             "X-Total-Count": str(total)})


@router.get("/{run_id}/sources/{source_id}", response_model=SourceDetail)
def get_source(run_id: RunId, source_id: int, service: RunServiceDep) -> SourceDetail:
    """One source of the run's errors table: parameters at the run's reference epoch, errors and the run's
    period (404 when the table does not hold it: a shipped table keeps only the most affected sources)."""
    return results.source(*service.folder_and_stats(run_id), source_id)


@router.get("/{run_id}/maps/{parameter}", response_model=SkyMap,
            responses={200: {"content": {"application/fits": {"schema": {"type": "string", "format": "binary"}}}}})
def get_map(
    run_id: RunId,
    parameter: MapParameter,
    service: RunServiceDep,
    format: Literal["json", "fits"] = "json",
    nside: Annotated[int | None, Query(description="a power of two 1..64; default: the finest with >= 10 "
                                       "sources per non-empty pixel on average")] = None,
):
    """A HEALPix map of one parameter's errors: the shipped FITS file (nside 64), or JSON at `nside`: per-pixel
    means with null for empty pixels, the number of sources per pixel and the run's numerical floor."""
    if format == "fits":
        path = service.map_file(run_id, parameter)
        return FileResponse(path, media_type="application/fits", filename=f"{run_id}-{parameter}.fits")
    return results.sky_map(*service.folder_and_stats(run_id), parameter, nside)
