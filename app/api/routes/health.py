"""/api/health: liveness and run counts."""

from fastapi import APIRouter

from app import __version__
from app.api.deps import RunServiceDep
from app.schemas import Health

router = APIRouter(tags=["health"])


@router.get("/health", response_model=Health)
def get_health(service: RunServiceDep) -> Health:
    """The service is up; how many runs are in each status."""
    return Health(version=__version__, runs=service.status_counts())
