"""/api/track, /api/encounter, /api/limb: the GREM tools of the command line."""

from typing import Annotated

from fastapi import APIRouter, Query

from app.api.deps import SettingsDep, SlotsDep
from app.api.problems import BUSY_RESPONSES, PROBLEM_RESPONSES
from app.schemas import Encounter, EncounterQuery, LimbRow, Track, TrackQuery
from app.services import grem

router = APIRouter(tags=["grem"], responses=PROBLEM_RESPONSES)


@router.get("/track", response_model=Track, responses=BUSY_RESPONSES)
async def get_track(query: Annotated[TrackQuery, Query()], settings: SettingsDep, slots: SlotsDep):
    """One source's path on the sky for k and n (as `gaiarel track --json`); at most max_track_samples values
    (time samples x bodies, GET /api/limits); 429 while every track slot is busy."""
    grem.check_track(query, settings.max_track_samples)
    return await slots.track.json(Track, grem.track, query)


@router.get("/encounter", response_model=Encounter, responses=BUSY_RESPONSES)
async def get_encounter(query: Annotated[EncounterQuery, Query()], settings: SettingsDep, slots: SlotsDep):
    """Construct a close encounter and its track (as `gaiarel encounter --json`); the 20-day window around tc
    counts 20001 samples towards max_track_samples; 429 while every track slot is busy."""
    grem.check_encounter(query, settings.max_track_samples)
    return await slots.track.json(Encounter, grem.encounter, query)


@router.get("/limb", response_model=list[LimbRow])
def get_limb() -> list[dict]:
    """Light deflection at the limb of the Sun and the giant planets."""
    return grem.limb()
