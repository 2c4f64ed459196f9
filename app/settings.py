"""Service settings: one pydantic-settings object read from GAIAREL_* environment variables."""

import json
import os
import sys
from pathlib import Path
from typing import Annotated

from pydantic import Field, SecretStr, field_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

# <repo>/static/runs, found relative to this package (a source checkout or an editable install).
PACKAGED_STATIC_RUNS_DIR = Path(__file__).resolve().parents[1] / "static" / "runs"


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
    max_sources: int = Field(1_000_000, gt=0, description="largest `sources` a submitted run may ask for")
    max_concurrent_jobs: int = Field(1, ge=1, description="worker processes computing at once; others queue")
    workers: int | None = Field(None, ge=1, description="numerical threads per worker process; default: library's")
    requeue_interrupted: bool = Field(False, description="re-queue runs interrupted by a restart instead of failing")
    cors_origins: Annotated[list[str], NoDecode] = Field(
        default_factory=list, description="allowed CORS origins, comma-separated or JSON; empty = CORS off"
    )
    static_runs_dir: Path = Field(PACKAGED_STATIC_RUNS_DIR, description="precomputed runs: <dir>/<name>/stats.json")
    max_body_bytes: int = Field(64 * 1024, gt=0, description="largest accepted request body (413 above)")

    @field_validator("cors_origins", mode="before")
    @classmethod
    def _split_origins(cls, value):
        if isinstance(value, str):
            text = value.strip()
            return json.loads(text) if text.startswith("[") else [o.strip() for o in text.split(",") if o.strip()]
        return value

    @property
    def db_path(self) -> Path:
        """Where the SQLite job store lives."""
        return self.database_path or self.data_dir / "jobs.sqlite3"

    @property
    def runs_dir(self) -> Path:
        """Folder holding one sub-folder of artefacts per submitted run."""
        return self.data_dir / "runs"
