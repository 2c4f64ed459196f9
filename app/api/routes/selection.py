"""/api/selection and /api/cross-section: which bodies a relativity model must contain, and a body's cross
section (as `gaiarel select --json` and `gaiarel cross-section --json`)."""

from typing import Literal

from fastapi import APIRouter
from pydantic import BaseModel, Field

from app.api.deps import SettingsDep, TokenDep
from app.api.problems import AUTH_RESPONSES, PROBLEM_RESPONSES
from app.schemas import SERVED_BODIES_DESCRIPTION
from app.services import selection as service
from core.experiment.config import KeplerianBody
from core.experiment.cross_section import CrossSectionConfig
from core.experiment.scenarios import MissionScenario
from core.experiment.selection import SelectionConfig
from core.vocabulary import CATALOG_NAMES

router = APIRouter(tags=["selection"], responses=PROBLEM_RESPONSES)


class SelectionRequest(SelectionConfig):
    """The fields of `gaiarel select`; a built-in catalogue, user bodies by their elements."""

    catalog: Literal[CATALOG_NAMES] = "gaia-bright"
    bodies: list[KeplerianBody] = Field(default_factory=list, description=SERVED_BODIES_DESCRIPTION)


class CrossSectionRequest(CrossSectionConfig):
    """The fields of `gaiarel cross-section`; a built-in catalogue, a user body by its elements."""

    catalog: Literal[CATALOG_NAMES] = "gaia-bright"
    user_body: KeplerianBody | None = Field(None, description="a body given by GM and elements instead")


class RankedBody(BaseModel):
    name: str
    gm_km3_s2: float
    E_percent: float
    max_abs_error_uas: float
    borderline: bool


class SelectionStep(BaseModel):
    added: str | None
    E_percent_left: float


class Confirmation(BaseModel):
    name: str
    n_sources: int
    analytic_E_percent: float
    solve_E_percent: float
    agree: bool


class Selection(BaseModel):
    """The selected set (`selected`, the bodies a fitting model must contain) and how it was found."""

    config: SelectionConfig
    scenario: MissionScenario
    accuracy_uas: float
    fraction: float
    limit_percent: float
    n_sources: int
    n_observations: int
    parallax_zero_point_removed: bool
    ranking: list[RankedBody]
    selected: list[str]
    left_out: list[str]
    steps: list[SelectionStep]
    E_percent_left: float
    minimal_proven: bool
    confirmation: list[Confirmation]
    confirmation_note: str | None
    timings_s: dict[str, float]


class Range(BaseModel):
    min: float
    max: float


class CrossSectionSeries(BaseModel):
    t_jd: list[float]
    two_m_over_d_uas: list[float]
    cap_radius_deg: list[float]


class CrossSection(BaseModel):
    """2 m / |x_oB| over the mission and the fractions of the sky and of a catalogue deflected beyond a level."""

    config: CrossSectionConfig
    body: str
    gm_km3_s2: float
    level_uas: float
    t_start_jd: float
    t_end_jd: float
    n_nodes: int
    nside: int
    resolved: bool
    sky_fraction: float
    band_estimate_fraction: float
    catalog_fraction: float
    n_catalog_sources: int
    cap_radius_deg: Range
    two_m_over_d_uas: Range
    series: CrossSectionSeries


@router.post("/selection", response_model=Selection, dependencies=[TokenDep], responses=AUTH_RESPONSES)
def post_selection(config: SelectionRequest, settings: SettingsDep) -> dict:
    """Rank the candidate bodies by E%(E) from the analytic model and return the minimal set a model must
    contain so that at most `fraction` of the sources have an error >= `accuracy_uas`; borderline candidates
    are confirmed with the global solve when `confirm_sources` > 0. Computed in the request (sizes capped: 422
    names the field)."""
    return service.selection(config, settings.max_sources)


@router.post("/cross-section", response_model=CrossSection, dependencies=[TokenDep], responses=AUTH_RESPONSES)
def post_cross_section(config: CrossSectionRequest, settings: SettingsDep) -> dict:
    """A body's 2 m / |x_oB(t)| over the mission and the fractions of the sky and of a catalogue whose
    deflection exceeds `level_uas` at least once."""
    return service.cross_section(config, settings.max_sources)
