"""/api/studies: submit, list, inspect, cancel or remove studies (every truncation refitted on one set of
observations); each truncation's results are a run under /api/runs."""

from typing import Annotated

from fastapi import APIRouter, Path, Request, Response

from app.api.deps import PageDep, StudyServiceDep, TokenDep
from app.api.problems import AUTH_RESPONSES, PROBLEM_RESPONSES, QUEUE_RESPONSES
from app.api.strict import strict_body
from app.jobs.store import RUN_ID_RE
from app.schemas import StudyCreate, StudyCreated, StudyDeletion, StudyList, StudyPublic

router = APIRouter(prefix="/studies", tags=["studies"], responses=PROBLEM_RESPONSES)

StudyId = Annotated[str, Path(pattern=f"^{RUN_ID_RE.pattern}$", description="study id (uuid hex or shipped name)")]


@router.post("", status_code=202, response_model=StudyCreated, dependencies=[TokenDep, strict_body(StudyCreate)],
             responses=AUTH_RESPONSES | QUEUE_RESPONSES)
def create_study(study: StudyCreate, service: StudyServiceDep, request: Request, response: Response) -> StudyCreated:
    """Queue a study (the fields of `gaiarel study`: those of a run plus `only` and `combinations`).

    422 names the field: an unknown effect, an empty `only` with nothing else to refit, an effect given twice, and
    the service's cost limits as for runs (GET /api/limits); 429 when the queue (shared with runs) is full.
    """
    created = service.create(study)
    response.headers["Location"] = request.url_for("get_study", study_id=created.id).path
    return created


@router.get("", response_model=StudyList)
def list_studies(service: StudyServiceDep, page: PageDep) -> StudyList:
    """Studies, newest first, shipped ones included (without their tables)."""
    return service.page(page.offset, page.limit)


@router.get("/{study_id}", response_model=StudyPublic)
def get_study(study_id: StudyId, service: StudyServiceDep) -> StudyPublic:
    """A study's status, stage, progress and error; once done, its table (study.json) and its runs."""
    return service.get(study_id)


@router.delete("/{study_id}", response_model=StudyDeletion, dependencies=[TokenDep], responses=AUTH_RESPONSES)
def delete_study(study_id: StudyId, service: StudyServiceDep) -> StudyDeletion:
    """Cancel a queued or running study, or remove a finished one with its runs and artefacts (shipped: 409)."""
    return service.delete(study_id)
