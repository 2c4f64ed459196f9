"""API schemas, one family per resource: runs, run results, GREM tools, health, problems."""

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, StringConstraints

from app.jobs.store import STATUSES
from core.experiment.config import (CATALOG_NAMES, AnalyticConfig, Effect, ExtraDeflector, KeplerianBody, RunConfig,
                                    StudyConfig)
from core.physics.observer import DEFAULT_OBSERVER, OBSERVERS
from core.vocabulary import PARAMETERS

RunStatus = Literal[STATUSES]
MapParameter = Literal[PARAMETERS]


# --- problems (RFC 9457) ---------------------------------------------------------------------------------

class ProblemField(BaseModel):
    """One invalid input: where it is and what is wrong."""

    loc: list[str | int]
    msg: str
    type: str


class Problem(BaseModel):
    """An RFC 9457 problem details document (media type application/problem+json)."""

    type: str = "about:blank"
    title: str
    status: int
    detail: str
    instance: str | None = None
    errors: list[ProblemField] | None = None


# --- runs ------------------------------------------------------------------------------------------------

# A job's readable name, given at submission; the default is derived from its config (app.services.runs.default_name).
JobName = Annotated[str, StringConstraints(min_length=1, max_length=120)] | None
NAME_DESCRIPTION = ("a readable name; default: from the missing effects, extra deflectors and the number of sources, "
                    "e.g. 'no jupiter, 1e5 src'")


# Over HTTP user bodies are given by GM and elements: an SPK kernel would be a path on the server.
SERVED_BODIES_DESCRIPTION = "user bodies by GM and heliocentric osculating elements, in the generating model only"
# The longest lists a submission may hold (each user body or extra deflector adds work at every transit; each
# combination of a study one refit).
MAX_USER_BODIES = 20
MAX_EXTRA_DEFLECTORS = 20
MAX_COMBINATIONS = 100
ServedBodies = Annotated[list[KeplerianBody], Field(max_length=MAX_USER_BODIES, description=SERVED_BODIES_DESCRIPTION)]
ExtraDeflectors = Annotated[list[ExtraDeflector], Field(max_length=MAX_EXTRA_DEFLECTORS)]


class RunCreate(RunConfig):
    """A run to submit: the fields of `gaiarel solve`, and a name; the catalogue must be a built-in name and user
    bodies are given by their elements."""

    catalog: Literal[CATALOG_NAMES] = "gaia-bright"
    bodies: ServedBodies = Field(default_factory=list)
    extra_deflectors: ExtraDeflectors = Field(default_factory=list)
    name: JobName = Field(None, description=NAME_DESCRIPTION)


class AnalyticCreate(AnalyticConfig):
    """An analytic-model run to submit: the fields of `gaiarel analytic`, and a name; a built-in catalogue."""

    catalog: Literal[CATALOG_NAMES] = "gaia-bright"
    bodies: list[KeplerianBody] = Field(default_factory=list, max_length=1, description=SERVED_BODIES_DESCRIPTION)
    name: JobName = Field(None, description=NAME_DESCRIPTION)


class JobCreated(BaseModel):
    """The answer to a submission (of a run or a study)."""

    id: str
    status: Literal["queued"] = "queued"


RunCreated = StudyCreated = JobCreated


class JobState(BaseModel):
    """A job's state (a run or a study): progress 0..1 of the whole job; error holds why it failed or was
    re-queued."""

    id: str
    name: str = Field(description="the name given at submission, or one derived from the config")
    kind: Literal["run", "analytic", "study-row", "study"] = Field(
        description="a solve (run), an analytic-model run, a study's truncation (study-row) or a study")
    status: RunStatus
    stage: str | None
    progress: float = Field(ge=0, le=1, description="of the whole job, each stage counting equally")
    stage_progress: float | None = Field(None, ge=0, le=1, description="within the current stage")
    iteration: int | None = Field(None, description="solver iterations so far while solving (a study: over its "
                                  "truncations), else null")
    elapsed_s: float | None = Field(None, description="seconds since it started (until it finished); null when "
                                    "not started, precomputed, or computed as part of a study")
    eta_s: float | None = Field(None, description="estimated seconds left while running: elapsed_s (1 - progress) "
                                "/ progress, a rough guide; null when unknown")
    converged: bool | None = Field(None, description="whether the solver converged (analytic: true, solved "
                                   "directly); null until done")
    config: dict[str, Any]
    created_at: str
    started_at: str | None
    finished_at: str | None
    error: str | None
    read_only: bool
    damaged: str | None = Field(None, description="a file of the done job's folder that could not be read, and "
                                "why: its results are not served (409 naming the file)")


class RunPublic(JobState):
    """A run's state: progress 0..1 of the whole run; error holds why it failed or was re-queued."""

    study_id: str | None = Field(None, description="the study this run is a truncation of (GET /api/studies/{id})")
    label: str | None = Field(None, description="the truncation's label in its study")


class RunList(BaseModel):
    """A page of runs, newest first, with the total count."""

    data: list[RunPublic]
    count: int


class JobDeletion(BaseModel):
    """What DELETE did: cancelled an active run or study, or removed a finished one with its artefacts (a
    study: with its runs)."""

    id: str
    action: Literal["cancelled", "removed"]


RunDeletion = StudyDeletion = JobDeletion


# --- studies ---------------------------------------------------------------------------------------------

class StudyCreate(StudyConfig):
    """A study to submit: the fields of `gaiarel study`, and a name; the catalogue must be a built-in name and user
    bodies are given by their elements (each adds a row)."""

    catalog: Literal[CATALOG_NAMES] = "gaia-bright"
    bodies: ServedBodies = Field(default_factory=list)
    extra_deflectors: ExtraDeflectors = Field(default_factory=list)
    combinations: list[list[Effect]] = Field(default_factory=list, max_length=MAX_COMBINATIONS,
                                             description="further truncations, each leaving several effects out")
    name: JobName = Field(None, description=NAME_DESCRIPTION)


class StudyRow(BaseModel):
    """One truncation of a study's table; run_id is its run (GET /api/runs/{run_id}/stats, maps, errors)."""

    model_config = ConfigDict(extra="allow")

    label: str
    missing: list[str]
    extra_deflectors: list[dict[str, Any]]
    bodies: list[dict[str, Any]] = Field([], description="the user body of this row (GM and elements or SPK)")
    E_percent: list[float | None]
    max_abs_error: float | None
    parallax_zero_point_uas: float | None
    E_percent_raw: list[float | None]
    converged: bool
    iterations: int
    run: str = Field(description="the run folder inside the study's folder")
    run_id: str | None = Field(None, description="the run's id in the API")


class StudyTable(BaseModel):
    """study.json: E%(kappa), max |error|, zero-point and raw E% per truncation, with config and timings."""

    model_config = ConfigDict(extra="allow")

    config: dict[str, Any]
    kappa: list[float]
    n_sources: int
    n_observations: int
    rows: list[StudyRow]
    timings_s: dict[str, Any] | None = None


class StudyPublic(JobState):
    """A study's state; once done, its table and its runs (one per truncation)."""

    table: StudyTable | None = Field(None, description="study.json, when done")
    runs: list[RunPublic] | None = Field(None, description="the truncations' runs, when done")


class StudyList(BaseModel):
    """A page of studies, newest first, with the total count (each without its table and runs)."""

    data: list[StudyPublic]
    count: int


# --- selections (jobs) -----------------------------------------------------------------------------------

class SelectionJob(BaseModel):
    """A deflector-selection job's state: progress 0..1 over its stages (transits, solve, confirm); once done its
    document is at GET /api/selections/{id}/result."""

    id: str
    status: RunStatus
    stage: str | None
    progress: float = Field(ge=0, le=1, description="of the whole selection, each stage counting equally")
    stage_progress: float | None = Field(None, ge=0, le=1, description="within the current stage")
    elapsed_s: float | None = Field(None, description="seconds since it started (until it finished)")
    eta_s: float | None = Field(None, description="estimated seconds left while running; null when unknown")
    config: dict[str, Any]
    created_at: str
    started_at: str | None
    finished_at: str | None
    error: str | None


class SelectionJobList(BaseModel):
    """A page of selections, newest first, with the total count."""

    data: list[SelectionJob]
    count: int


# --- run results -----------------------------------------------------------------------------------------

class ParameterStats(BaseModel):
    """Summary of one parameter's errors."""

    model_config = ConfigDict(extra="allow")

    median: float | None = None
    std: float | None = None
    max_abs: float | None = None
    q1: float | None = None
    q3: float | None = None
    min: float | None = None
    max: float | None = None


class Stats(BaseModel):
    """The stats.json document of a finished run (docs/statistics.md, section Run folder); further keys are
    passed through."""

    model_config = ConfigDict(extra="allow")

    config: dict[str, Any] | None = None
    n_sources: int | None = None
    n_observations: int | None = None
    kappa: list[float] | None = None
    E_percent: list[float | None] | None = None
    max_abs_error: float | None = None
    E_percent_raw: list[float | None] | None = None
    max_abs_error_raw: float | None = None
    parallax_zero_point_uas: float | None = None
    parallax_zero_point_removed: bool | None = Field(None, description="whether the zero-point was removed")
    parallax_zero_point_note: str | None = Field(None, description="why it was (or was not) removed")
    frame: dict[str, Any] | None = None
    parameters: dict[str, ParameterStats] | None = None
    histograms: dict[str, Any] | None = None
    convergence: list[dict[str, Any]] | None = None
    timings_s: dict[str, Any] | None = None
    versions: dict[str, Any] | None = None


class ErrorTable(BaseModel):
    """Rows offset..offset+limit of errors.fits, as columns; count is the total number of rows."""

    count: int
    offset: int
    limit: int
    columns: dict[str, list[float | int | None]]


class ErrorQuery(BaseModel):
    """Filters of a run's per-source errors (all optional, combined with AND), paging and the answer's format."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    offset: int = Field(0, ge=0, le=2**31 - 1, description="first row of the page or download")
    limit: int = Field(10_000, ge=1, le=100_000, description="rows of the JSON page (up to 100,000) or of the "
                       "download (up to max_download_rows, 20,000)")
    format: Literal["json", "csv", "fits", "votable"] = Field(
        "json", description="json: a page of columns; csv, fits, votable: the same page as a download (header "
        "X-Total-Count: the rows selected)")
    nside: int | None = Field(None, description="with pixel: the sources in one HEALPix pixel (RING, equatorial; "
                              "a power of two 1..64)")
    pixel: int | None = Field(None, ge=0, description="with nside: RING pixel index")
    ra_deg: float | None = Field(None, ge=0, lt=360, description="with dec_deg and radius_deg: a cone (ICRS)")
    dec_deg: float | None = Field(None, ge=-90, le=90)
    radius_deg: float | None = Field(None, gt=0, le=180)
    source_id: int | None = Field(None, description="one source")


class SkyMap(BaseModel):
    """A HEALPix map of one parameter's errors at some nside: the per-pixel mean of the sources in each pixel
    (null for an empty pixel, whose count is 0) and the number of sources per pixel."""

    parameter: MapParameter
    unit: Literal["uas", "uas/yr"]
    nside: int
    ordering: Literal["RING"]
    frame: Literal["equatorial"]
    statistic: Literal["mean", "median"] = Field(
        description="what the nside-64 map holds per pixel (coarser pixels: the count-weighted mean of it); "
        "'median' for runs written before run-folder schema 3")
    values: list[float | None]
    counts: list[int]
    numerical_floor: float = Field(description="|values| below this are numerical noise: the solver's tolerance "
                                   "(iterative solves), else the float64 rounding of the largest error")


class SourceDetail(BaseModel):
    """One source of a run: its parameters at the run's reference epoch, observations, errors and the run's
    observing period (Julian epochs)."""

    source_id: int
    ra_deg: float
    dec_deg: float
    parallax_mas: float
    pmra_mas_yr: float
    pmdec_mas_yr: float
    epoch_jyear: float = Field(description="reference epoch of the parameters: the middle of the period")
    n_obs: int
    errors: dict[MapParameter, float | None] = Field(description="uas and uas/yr; null if not solvable")
    start_jyear: float
    end_jyear: float


# --- GREM tools (track, encounter, limb) -----------------------------------------------------------------

OBSERVER_HELP = ("the observer's orbit: 'lissajous-l2' (Gaia's Lissajous orbit about L2) or 'sun-earth-line' "
                 "(the point L2 itself)")


class TrackQuery(BaseModel):
    """One source and the period of its track (Julian epochs); bodies as 'sun,jupiter'."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    ra: float = Field(ge=0, lt=360, description="deg")
    dec: float = Field(ge=-90, le=90, description="deg")
    parallax: float = Field(ge=0, le=1_000, description="mas")
    pmra: float = Field(0.0, ge=-1e5, le=1e5, description="mas/yr")
    pmdec: float = Field(0.0, ge=-1e5, le=1e5, description="mas/yr")
    epoch: float = Field(2016.0, ge=1900, le=2053, description="Julian epoch of the parameters")
    start: float = Field(ge=1900, le=2053, description="Julian epoch")
    end: float = Field(ge=1900, le=2053, description="Julian epoch")
    step_days: float = Field(1.0, gt=0, le=3_650)
    bodies: str = Field("sun", pattern=r"^[a-z]+(,[a-z]+)*$", max_length=200)
    observer: Literal[OBSERVERS] = Field(DEFAULT_OBSERVER, description=OBSERVER_HELP)


class EncounterQuery(BaseModel):
    """A close encounter of a source with a body at epoch tc, offset (eps_ra, eps_dec) arcsec from its centre."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    body: str = Field("jupiter", pattern=r"^[a-z]+$", max_length=20)
    tc: float = Field(ge=1900, le=2053, description="Julian epoch of closest approach")
    eps_ra: float = Field(ge=-3_600, le=3_600, description="arcsec")
    eps_dec: float = Field(ge=-3_600, le=3_600, description="arcsec")
    parallax: float = Field(0.0, ge=0, le=1_000, description="mas")
    pmra: float = Field(0.0, ge=-1e5, le=1e5, description="mas/yr")
    pmdec: float = Field(0.0, ge=-1e5, le=1e5, description="mas/yr")
    epoch: float = Field(2016.0, ge=1900, le=2053)
    start: float = Field(ge=1900, le=2053)
    end: float = Field(ge=1900, le=2053)
    step_days: float | None = Field(None, gt=0, le=3_650, description="null = automatic")
    observer: Literal[OBSERVERS] = Field(DEFAULT_OBSERVER, description=OBSERVER_HELP)


class SkyTrack(BaseModel):
    """Directions along a track, deg."""

    ra_deg: list[float]
    dec_deg: list[float]


class BodyTrack(BaseModel):
    """Angular distance to one body and its deflection along a track."""

    model_config = ConfigDict(extra="allow")

    psi_deg: list[float]
    deflection_mas: list[float]


class Track(BaseModel):
    """The `gaiarel track --json` document: coordinate direction k and observed direction n over time."""

    model_config = ConfigDict(extra="allow")

    t_jd: list[float]
    observer_km: list[list[float]]
    observer_kms: list[list[float]]
    k: SkyTrack
    n: SkyTrack
    deflection_mas: list[float]
    per_body: dict[str, BodyTrack]
    gm_km3_s2: dict[str, float]
    observer: Literal[OBSERVERS] = Field(description="the observer's orbit the track was computed for")
    warnings: list[str] = Field(default_factory=list, description="set-ups not to take at face value: the source "
                                "occulted by a body at some sample, the solar elongation outside Gaia's 45-135 deg "
                                "band (a track: at any sample; an encounter: at t_c), an encounter's source inside "
                                "the disc at t_c, a duration clipped by the finely sampled window")


class Encounter(Track):
    """The `gaiarel encounter --json` document: the constructed source and its track."""

    source: dict[str, Any]
    psi_tc_arcsec: float
    body_radius_tc_arcsec: float
    peak_deflection_mas: float
    days_above_1mas: float
    days_above_0p1mas: float
    solar_elongation_tc_deg: float = Field(description="angle between the source and the Sun at t_c")
    window_clipped: dict[Literal["days_above_1mas", "days_above_0p1mas"], bool] = Field(
        description="true where the deflection is still above the level at the edge of the finely sampled window, "
        "so that the duration is only a lower bound")


class LimbRow(BaseModel):
    """Light deflection at the limb of one body."""

    body: str
    gm_km3_s2: float
    radius_km: float
    limb_deflection_mas: float


# --- health ----------------------------------------------------------------------------------------------

class Limits(BaseModel):
    """The service's limits (GAIAREL_* settings): a run or a track beyond any of them is refused with a 422
    naming the field and the limit; a full queue answers 429. Option ranges are in the RunCreate schema."""

    max_sources: int
    max_observations: float = Field(description="estimated observations of a run (about 18 per source-year)")
    max_memory_gib: float = Field(description="estimated peak memory of a run's worker")
    max_iterations: int
    max_span_years: float
    run_time_limit_s: float = Field(description="a run computing longer ends failed")
    max_queued_runs: int
    max_track_samples: int = Field(description="time samples x bodies of /api/track and /api/encounter")
    request_budget_s: float = Field(description="largest price in seconds of a selection, cross section or star "
                                    "lensing computed in the request (POST /api/selections: no such budget)")
    request_slots: int = Field(description="heavy requests of each kind served at once; one more: 429")


class Health(BaseModel):
    """Liveness and the number of runs in each status."""

    status: Literal["ok"] = "ok"
    version: str
    runs: dict[RunStatus, int]
