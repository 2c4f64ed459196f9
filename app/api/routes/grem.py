"""/api/track, /api/encounter, /api/limb: the GREM tools of the command line."""

from typing import Annotated

from fastapi import APIRouter, Query

from app.api.problems import PROBLEM_RESPONSES
from app.schemas import Encounter, EncounterQuery, LimbRow, Track, TrackQuery
from app.services import grem

router = APIRouter(tags=["grem"], responses=PROBLEM_RESPONSES)


@router.get("/track", response_model=Track)
def get_track(query: Annotated[TrackQuery, Query()]) -> dict:
    """One source's path on the sky for k and n (as `gaiarel track --json`)."""
    return grem.track(query)


@router.get("/encounter", response_model=Encounter)
def get_encounter(query: Annotated[EncounterQuery, Query()]) -> dict:
    """Construct a close encounter and its track (as `gaiarel encounter --json`)."""
    return grem.encounter(query)


@router.get("/limb", response_model=list[LimbRow])
def get_limb() -> list[dict]:
    """Light deflection at the limb of the Sun and the giant planets."""
    return grem.limb()
