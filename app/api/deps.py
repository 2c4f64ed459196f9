"""Dependencies injected into the routes (settings, services, bearer-token check)."""

import secrets
from typing import Annotated

from fastapi import Depends, Query, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from starlette.exceptions import HTTPException

from app.services.compute import RequestSlots
from app.services.runs import RunService
from app.services.selection_jobs import SelectionJobService
from app.services.studies import StudyService
from app.settings import Settings

_bearer = HTTPBearer(auto_error=False, description="needed for POST and DELETE when GAIAREL_API_TOKEN is set")


def get_settings(request: Request) -> Settings:
    """The app's settings."""
    return request.app.state.settings


def get_run_service(request: Request) -> RunService:
    """The app's runs service."""
    return request.app.state.run_service


def get_study_service(request: Request) -> StudyService:
    """The app's studies service."""
    return request.app.state.study_service


def get_selection_service(request: Request) -> SelectionJobService:
    """The app's selection-jobs service."""
    return request.app.state.selection_service


def get_slots(request: Request) -> RequestSlots:
    """The app's slots for heavy requests."""
    return request.app.state.slots


SettingsDep = Annotated[Settings, Depends(get_settings)]
RunServiceDep = Annotated[RunService, Depends(get_run_service)]
StudyServiceDep = Annotated[StudyService, Depends(get_study_service)]
SelectionServiceDep = Annotated[SelectionJobService, Depends(get_selection_service)]
SlotsDep = Annotated[RequestSlots, Depends(get_slots)]


MAX_OFFSET = 2**31 - 1


class PageQuery:
    """offset and limit of a paged list (GET /api/runs, GET /api/studies)."""

    def __init__(self, offset: Annotated[int, Query(ge=0, le=MAX_OFFSET)] = 0,
                 limit: Annotated[int, Query(ge=1, le=1000)] = 100):
        self.offset, self.limit = offset, limit


PageDep = Annotated[PageQuery, Depends()]


def require_token(
    settings: SettingsDep, credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)]
) -> None:
    """401 unless the API token is unset or presented as 'Authorization: Bearer TOKEN'."""
    token = settings.api_token
    if token is None:
        return
    presented = credentials.credentials if credentials and credentials.scheme.lower() == "bearer" else ""
    if not secrets.compare_digest(presented.encode(), token.get_secret_value().encode()):
        raise HTTPException(401, detail="missing or wrong bearer token", headers={"WWW-Authenticate": "Bearer"})


TokenDep = Depends(require_token)
