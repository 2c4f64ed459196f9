"""/api/track, /api/encounter, /api/limb: the GREM tools of the command line."""

from typing import Annotated

from fastapi import APIRouter, Query

from app.api.deps import SettingsDep
from app.api.problems import PROBLEM_RESPONSES
from app.schemas import Encounter, EncounterQuery, LimbRow, Track, TrackQuery
from app.services import grem

router = APIRouter(tags=["grem"], responses=PROBLEM_RESPONSES)


@router.get("/track", response_model=Track)
def get_track(query: Annotated[TrackQuery, Query()], settings: SettingsDep) -> dict:
    """One source's path on the sky for k and n (as `gaiarel track --json`); at most max_track_samples values
    (time samples x bodies, GET /api/limits)."""
    return grem.track(query, settings.max_track_samples)


@router.get("/encounter", response_model=Encounter)
def get_encounter(query: Annotated[EncounterQuery, Query()], settings: SettingsDep) -> dict:
    """Construct a close encounter and its track (as `gaiarel encounter --json`); the 20-day window around tc
    counts 20001 samples towards max_track_samples."""
    return grem.encounter(query, settings.max_track_samples)


@router.get("/limb", response_model=list[LimbRow])
def get_limb() -> list[dict]:
    """Light deflection at the limb of the Sun and the giant planets."""
    return grem.limb()
