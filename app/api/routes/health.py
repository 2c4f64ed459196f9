"""/api/health: liveness and run counts; /api/limits: what the service accepts."""

import asyncio

from fastapi import APIRouter

from app import __version__
from app.api.deps import RunServiceDep, SettingsDep
from app.schemas import Health, Limits

router = APIRouter(tags=["health"])

LIMIT_FIELDS = tuple(Limits.model_fields)


@router.get("/health", response_model=Health)
async def get_health(service: RunServiceDep) -> Health:
    """The service is up; how many runs are in each status. Answered off the request thread pool, so requests
    that hold its threads never delay it."""
    return Health(version=__version__, runs=await asyncio.to_thread(service.status_counts))


@router.get("/limits", response_model=Limits)
def get_limits(settings: SettingsDep) -> Limits:
    """The limits every submitted run and every track is checked against."""
    return Limits(**{name: getattr(settings, name) for name in LIMIT_FIELDS})
