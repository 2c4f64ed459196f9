"""/api/selection, /api/cross-section and /api/star-lensing: which bodies a relativity model must contain, a
body's cross section, and a nearby star lensing one source (as `gaiarel select|cross-section|lens --json`), computed
in the request within a budget; /api/selections: the selection as a job of the queue, with progress."""

from typing import Annotated, Any, Literal

from fastapi import APIRouter, Path, Request, Response
from pydantic import BaseModel, Field

from app.api.deps import PageDep, SelectionServiceDep, SettingsDep, SlotsDep, TokenDep
from app.api.problems import AUTH_RESPONSES, BUSY_RESPONSES, PROBLEM_RESPONSES, QUEUE_RESPONSES
from app.api.strict import strict_body
from app.jobs.store import RUN_ID_RE
from app.schemas import JobCreated, JobDeletion, SelectionJob, SelectionJobList, ServedBodies
from app.services import selection as service
from core.experiment.config import KeplerianBody
from core.experiment.cross_section import CrossSectionConfig
from core.experiment.scenarios import MissionScenario
from core.experiment.selection import CANDIDATE_NAMES, SelectionConfig
from core.experiment.star_lensing import StarLensingConfig
from core.vocabulary import CATALOG_NAMES

router = APIRouter(tags=["selection"], responses=PROBLEM_RESPONSES)


class SelectionRequest(SelectionConfig):
    """The fields of `gaiarel select`; a built-in catalogue, user bodies by their elements (at most
    app.schemas.MAX_USER_BODIES)."""

    catalog: Literal[CATALOG_NAMES] = "gaia-bright"
    candidates: list[Literal[CANDIDATE_NAMES]] = Field(default_factory=lambda: list(CANDIDATE_NAMES),
                                                     max_length=len(CANDIDATE_NAMES), description="candidate bodies")
    bodies: ServedBodies = Field(default_factory=list)


class CrossSectionRequest(CrossSectionConfig):
    """The fields of `gaiarel cross-section`; a built-in catalogue, a user body by its elements."""

    catalog: Literal[CATALOG_NAMES] = "gaia-bright"
    user_body: KeplerianBody | None = Field(None, description="a body given by GM and elements instead")


Interval = Annotated[list[float], Field(min_length=2, max_length=2, description="Wilson 95 % interval, percent")]


class RankedBody(BaseModel):
    name: str
    gm_km3_s2: float
    E_percent: float
    E_percent_ci95: Interval
    max_abs_error_uas: float
    max_abs_error_source_id: int | None
    borderline: bool = Field(description="100 F lies inside the interval (or E% within borderline_factor of it)")


class SelectionStep(BaseModel):
    added: str | None
    E_percent_left: float


class Confirmation(BaseModel):
    """One global solve of a whole left-out set and what it did to the selection."""

    name: str
    left_out: list[str]
    n_sources: int
    analytic_E_percent: float
    solve_E_percent: float
    solve_E_percent_ci95: Interval
    agree: bool
    action: str


class Support(BaseModel):
    """How strongly the analytic answer holds: its sources and E%(rest) with its interval against 100 F."""

    n_sources: int
    E_percent_left: float
    E_percent_left_ci95: Interval
    limit_percent: float
    confident: bool
    statement: str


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
    zero_point: Literal["removed", "kept"]
    ranking: list[RankedBody]
    selected: list[str]
    left_out: list[str]
    steps: list[SelectionStep]
    E_percent_left: float
    E_percent_left_ci95: Interval
    minimal_proven: bool
    confirmation: list[Confirmation]
    confirmation_note: str | None
    changed_by_confirmation: bool
    support: Support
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


@router.post("/selection", response_model=Selection, dependencies=[TokenDep, strict_body(SelectionRequest)],
             responses=AUTH_RESPONSES | BUSY_RESPONSES)
async def post_selection(config: SelectionRequest, settings: SettingsDep, slots: SlotsDep):
    """Rank the candidate bodies by E%(E) from the analytic model and return the minimal set a model must
    contain so that at most `fraction` of the sources have an error >= `accuracy_uas`; borderline candidates
    are confirmed with the global solve when `confirm_sources` > 0. Computed in the request: priced first
    (422 naming `sources`, `bodies` or `confirm_sources` beyond request_budget_s; POST /api/selections runs it
    as a job), 429 while every compute slot is busy."""
    service.check_selection(config, settings.max_sources, settings.request_budget_s)
    return await slots.compute.json(Selection, service.selection, config)


@router.post("/cross-section", response_model=CrossSection,
             dependencies=[TokenDep, strict_body(CrossSectionRequest)], responses=AUTH_RESPONSES | BUSY_RESPONSES)
async def post_cross_section(config: CrossSectionRequest, settings: SettingsDep, slots: SlotsDep):
    """A body's 2 m / |x_oB(t)| over the mission and the fractions of the sky and of a catalogue whose
    deflection exceeds `level_uas` at least once. Priced first (422 at `sources` beyond request_budget_s), 429
    while every compute slot is busy."""
    service.check_cross_section(config, settings.max_sources, settings.request_budget_s)
    return await slots.compute.json(CrossSection, service.cross_section, config)


class LensSeries(BaseModel):
    t_jd: list[float]
    east_uas: list[float]
    north_uas: list[float]


class StarLensing(BaseModel):
    """A star lensing one background source: the deflection over the mission (east and north of the source, uas)
    and the errors of the five parameters (analytic model and fixed-attitude solve) it causes when left out."""

    config: StarLensingConfig
    lens: dict[str, Any]
    source: dict[str, Any]
    point_lens_shift_uas: dict[str, float]
    weak_field: bool
    closest_component_einstein_radii: float
    deflection: dict[str, float]
    series: LensSeries
    errors: dict[Literal["analytic", "solve"], dict[str, float] | None] = Field(
        description="per model the five errors (uas, uas/yr), null when the source is too poorly observed")
    timings_s: dict[str, float]


@router.post("/star-lensing", response_model=StarLensing, dependencies=[TokenDep, strict_body(StarLensingConfig)],
             responses=AUTH_RESPONSES | BUSY_RESPONSES)
async def post_star_lensing(config: StarLensingConfig, settings: SettingsDep, slots: SlotsDep):
    """A shipped lens (alpha-cen) or a user star deflecting a source at `offset_arcsec` and `position_angle_deg`
    from it at `source_distance_pc`: the deflection over the period and the position, parallax and
    proper-motion errors of the analytic model and of the solve with the attitude fixed. Priced first (422 at
    `end` beyond request_budget_s), 429 while every compute slot is busy."""
    service.check_star_lensing(config, settings.max_track_samples, settings.cost_limits.max_span_days,
                               settings.request_budget_s)
    return await slots.compute.json(StarLensing, service.star_lensing, config)


SelectionId = Annotated[str, Path(pattern=f"^{RUN_ID_RE.pattern}$", description="selection id (uuid hex)")]


@router.post("/selections", status_code=202, response_model=JobCreated,
             dependencies=[TokenDep, strict_body(SelectionRequest)],
             responses=AUTH_RESPONSES | QUEUE_RESPONSES)
def create_selection(config: SelectionRequest, service: SelectionServiceDep, request: Request,
                     response: Response) -> JobCreated:
    """Queue a deflector selection (the body of POST /api/selection) as a job: computed in a worker process with
    progress; 422 names the field (sources and confirm_sources up to max_sources), 429 when the queue is full."""
    created = service.create(config)
    response.headers["Location"] = request.url_for("get_selection", selection_id=created.id).path
    return created


@router.get("/selections", response_model=SelectionJobList)
def list_selections(service: SelectionServiceDep, page: PageDep) -> SelectionJobList:
    """Selection jobs, newest first."""
    return service.page(page.offset, page.limit)


@router.get("/selections/{selection_id}", response_model=SelectionJob)
def get_selection(selection_id: SelectionId, service: SelectionServiceDep) -> SelectionJob:
    """A selection job's status, stage, progress, timestamps and error."""
    return service.get(selection_id)


@router.get("/selections/{selection_id}/result", response_model=Selection)
def get_selection_result(selection_id: SelectionId, service: SelectionServiceDep) -> dict:
    """The selection document (as POST /api/selection returns it) of a done selection; 409 until done."""
    return service.result(selection_id)


@router.delete("/selections/{selection_id}", response_model=JobDeletion, dependencies=[TokenDep],
               responses=AUTH_RESPONSES)
def delete_selection(selection_id: SelectionId, service: SelectionServiceDep) -> JobDeletion:
    """Cancel a queued or running selection, or remove a finished one with its document."""
    return service.delete(selection_id)
