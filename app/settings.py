"""Service settings: one pydantic-settings object read from GAIAREL_* environment variables."""

import json
import os
import sys
from importlib import resources
from pathlib import Path
from typing import Annotated

from pydantic import Field, SecretStr, field_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

from core.experiment.cost import DAYS_PER_YEAR, CostLimits

# Host names served when GAIAREL_TRUSTED_HOSTS is not set: the loopback names (DNS rebinding protection).
LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "::1", "[::1]")

# The shipped runs and studies: package data of `app` (app/data/runs), carried by every install of the package
# (wheel, plain `pip install .` or editable), so the default needs no environment variable.
PACKAGED_STATIC_RUNS_DIR = Path(str(resources.files("app") / "data" / "runs"))


def default_data_dir() -> Path:
    """Per-user data folder: ~/.local/share/gaiarel ($XDG_DATA_HOME), ~/Library/... on macOS, %LOCALAPPDATA%."""
    if sys.platform == "win32":
        base = Path(os.environ.get("LOCALAPPDATA", Path.home() / "AppData" / "Local"))
    elif sys.platform == "darwin":
        base = Path.home() / "Library" / "Application Support"
    else:
        base = Path(os.environ.get("XDG_DATA_HOME") or Path.home() / ".local" / "share")
    return base / "gaiarel"


class Settings(BaseSettings):
    """GAIAREL_DATA_DIR, GAIAREL_API_TOKEN, GAIAREL_MAX_SOURCES, ... (see each field)."""

    model_config = SettingsConfigDict(env_prefix="GAIAREL_", extra="ignore")

    data_dir: Path = Field(default_factory=default_data_dir, description="runs/<id>/ artefacts and the job database")
    database_path: Path | None = Field(None, description="SQLite job store; default DATA_DIR/jobs.sqlite3")
    api_token: SecretStr | None = Field(None, description="if set, POST and DELETE need 'Authorization: Bearer TOKEN'")
    max_sources: int = Field(200_000, gt=0, description="largest `sources` a submitted run may ask for")
    max_observations: float = Field(2e7, gt=0, description="largest estimated number of observations of a run "
                                    "(about 18 per source and year)")
    max_memory_gib: float = Field(8.0, gt=0, description="largest estimated peak memory of a run's worker, GiB")
    max_iterations: int = Field(1_000, ge=1, le=10_000, description="largest solver iteration limit of a run")
    max_span_years: float = Field(20.0, gt=0, le=154, description="longest observing period of a run, years")
    run_time_limit_s: float = Field(3_600.0, gt=0, description="wall-time limit of one run; past it the run "
                                    "ends failed and its worker is stopped")
    max_queued_runs: int = Field(20, ge=1, description="runs waiting to start; a submission beyond is refused "
                                 "with 429 and Retry-After")
    max_track_samples: int = Field(40_000, ge=1_000, description="largest /api/track or /api/encounter "
                                   "response: time samples x bodies")
    retry_after_s: int = Field(60, ge=1, description="the Retry-After of a 429 (queue full)")
    request_budget_s: float = Field(30.0, gt=0, le=600, description="largest price (core.experiment.cost, seconds) "
                                    "of a selection, cross section or star lensing computed inside a request; "
                                    "above it 422 naming the field")
    request_slots: int = Field(2, ge=1, le=32, description="heavy requests of each kind served at once (selection, "
                               "cross section and star lensing; track and encounter; error pages and downloads), "
                               "in request worker processes; one more answers 429 with Retry-After")
    trusted_hosts: Annotated[list[str], NoDecode] = Field(
        default_factory=lambda: list(LOOPBACK_HOSTS), description="Host header values served (others: 400), "
        "comma-separated or JSON; '*' serves any; the dashboard's websocket also needs its Origin among them "
        "(or in CORS_ORIGINS)")
    max_concurrent_jobs: int = Field(1, ge=1, description="worker processes computing at once; others queue")
    workers: int | None = Field(None, ge=1, description="numerical threads per worker process; default: library's")
    dask_scheduler: str | None = Field(None, description="Dask scheduler address (tcp://HOST:8786) on which runs "
                                       "are computed (docs/cluster.md); default: in the job's worker process")
    requeue_interrupted: bool = Field(False, description="re-queue runs interrupted by a restart instead of failing")
    cors_origins: Annotated[list[str], NoDecode] = Field(
        default_factory=list, description="allowed CORS origins, comma-separated or JSON; empty = CORS off"
    )
    static_runs_dir: Path = Field(PACKAGED_STATIC_RUNS_DIR, description="precomputed runs (<dir>/<name>/stats.json) "
                                  "and studies (<dir>/<name>/study.json); default: the package's app/data/runs")
    max_body_bytes: int = Field(64 * 1024, gt=0, description="largest accepted request body (413 above)")

    @field_validator("cors_origins", "trusted_hosts", mode="before")
    @classmethod
    def _split_origins(cls, value):
        if isinstance(value, str):
            text = value.strip()
            return json.loads(text) if text.startswith("[") else [o.strip() for o in text.split(",") if o.strip()]
        return value

    @property
    def cost_limits(self) -> CostLimits:
        """The cost limits every submitted run is validated against (core.experiment.cost)."""
        return CostLimits(max_sources=self.max_sources, max_observations=self.max_observations,
                          max_memory_bytes=self.max_memory_gib * 2**30, max_iterations=self.max_iterations,
                          max_span_days=self.max_span_years * DAYS_PER_YEAR)

    @property
    def db_path(self) -> Path:
        """Where the SQLite job store lives."""
        return self.database_path or self.data_dir / "jobs.sqlite3"

    @property
    def runs_dir(self) -> Path:
        """Folder holding one sub-folder of artefacts per submitted run."""
        return self.data_dir / "runs"

    @property
    def studies_dir(self) -> Path:
        """Folder holding one study folder (study.json and a run folder per truncation) per submitted study."""
        return self.data_dir / "studies"

    @property
    def selections_dir(self) -> Path:
        """Folder holding one folder (selection.json) per deflector-selection job."""
        return self.data_dir / "selections"
