"""The configuration of one catalogue-error run, shared by `gaiarel solve`, the REST API and the pipeline.

`RunConfig` is validated on construction and round-trips through JSON (`model_dump(mode="json")`,
`model_validate_json`). Validation messages name the field and its valid range or values; use
`describe_errors` for a one-line summary of a `pydantic.ValidationError`.
"""

from datetime import datetime
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, ValidationInfo, field_validator

from core.catalog import CATALOG_NAMES  # noqa: F401  (re-exported: the REST schema takes names only)
from core.constants import DEFAULT_BODIES

# Effects that can be left out of the fitting (truncated) model.
EFFECTS = DEFAULT_BODIES + ("quadrupoles", "relativistic-aberration")
Effect = Literal[EFFECTS]


# Span of the JPL DE421 kernel (JD 2414864.5 .. 2471184.5), as TDB calendar dates.
EPHEMERIS_START = datetime(1899, 7, 29)
EPHEMERIS_END = datetime(2053, 10, 9)


def canonical_iso(value: str, field: str) -> datetime:
    try:
        stamp = datetime.fromisoformat(str(value).strip())
    except ValueError:
        raise ValueError(f"{field} must be an ISO date such as 2014-01-01T00:00, got {value!r}") from None
    if stamp.tzinfo is not None:
        raise ValueError(f"{field} must be a TDB calendar date without a time zone, got {value!r}")
    if not EPHEMERIS_START <= stamp <= EPHEMERIS_END:
        raise ValueError(
            f"{field} must lie inside the DE421 span {EPHEMERIS_START:%Y-%m-%d}..{EPHEMERIS_END:%Y-%m-%d}, "
            f"got {value!r}"
        )
    return stamp


def format_iso(stamp: datetime) -> str:
    return stamp.isoformat(timespec="minutes" if stamp.second == stamp.microsecond == 0 else "auto")


class ExtraDeflector(BaseModel):
    """A hypothetical point-mass deflector, present in the generating model only (barycentric, ICRS)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    mass_mjup: float = Field(gt=0, description="mass in Jupiter masses")
    x_au: float = Field(description="barycentric position, au")
    y_au: float
    z_au: float
    vx_kms: float = Field(0.0, description="barycentric velocity, km/s")
    vy_kms: float = 0.0
    vz_kms: float = 0.0

    @classmethod
    def from_spec(cls, spec: str) -> "ExtraDeflector":
        """Parse the CLI form 'mass_mjup=1000,x_au=0,y_au=0,z_au=100'; raise ValueError on bad input."""
        values = {}
        for item in str(spec).split(","):
            key, sep, text = item.partition("=")
            key = key.strip()
            if not sep or key not in cls.model_fields:
                raise ValueError(
                    f"extra deflector: {item.strip()!r} is not KEY=VALUE with KEY one of {', '.join(cls.model_fields)}"
                )
            if key in values:
                raise ValueError(f"extra deflector: {key} given twice")
            try:
                values[key] = float(text)
            except ValueError:
                raise ValueError(f"extra deflector: {key} must be a number, got {text.strip()!r}") from None
        try:
            return cls(**values)
        except ValidationError as exc:
            raise ValueError(f"extra deflector: {describe_errors(exc)}") from None

    def to_dict(self) -> dict:
        """Plain JSON-compatible dict of all fields."""
        return self.model_dump(mode="json")


class ObservingPeriod(BaseModel):
    """Start and end of the observations, ISO TDB calendar dates inside the DE421 span, end after start."""

    start: str = Field("2014-01-01T00:00", validate_default=True, description="start of the observations, ISO (TDB)")
    end: str = Field("2019-01-01T00:00", validate_default=True, description="end of the observations, ISO (TDB), after start")

    @field_validator("start")
    @classmethod
    def _check_start(cls, value: str) -> str:
        return format_iso(canonical_iso(value, "start"))

    @field_validator("end")
    @classmethod
    def _check_end(cls, value: str, info: ValidationInfo) -> str:
        stamp = canonical_iso(value, "end")
        if "start" in info.data and stamp <= datetime.fromisoformat(info.data["start"]):
            raise ValueError(f"end must be after start ({info.data['start']}), got {value!r}")
        return format_iso(stamp)


class RunConfig(ObservingPeriod):
    """Everything needed to (re)run one catalogue-error experiment; defaults are the CLI's."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    sources: int = Field(100_000, gt=0, description="number of sources (the caller enforces the maximum)")
    catalog: str = Field("gaia-bright", min_length=1, description="'gaia-bright', 'uniform' or a file path")
    missing: list[Effect] = Field(
        default_factory=lambda: ["jupiter"],
        description="effects left out of the fitting model; [] (or 'none') means identical models",
    )
    extra_deflectors: list[ExtraDeflector] = Field(default_factory=list)
    start: str = Field("2014-01-01T00:00", validate_default=True, description="start of observations, ISO (TDB)")
    end: str = Field("2019-01-01T00:00", validate_default=True, description="end of observations, ISO, after start")
    mode: Literal["linear", "iterative"] = "linear"
    solver: Literal["pcg", "si"] = "pcg"
    fix_attitude: bool = False
    keep_parallax_zero_point: bool = False
    knot_seconds: float | None = Field(None, gt=0, description="attitude knot interval, s; null = automatic")
    sigma_ac_over_al: float = Field(5.0, gt=0)
    primary_sources: int = Field(
        200_000, gt=0, description="at most this many (random) primary sources determine the attitude; the "
        "others are solved afterwards with the attitude fixed, one 5x5 system each")
    max_iterations: int = Field(200, ge=1)
    tolerance_uas: float = Field(1e-4, gt=0)
    seed: int = Field(0, ge=0)

    @field_validator("missing", mode="before")
    @classmethod
    def _split_missing(cls, value):
        if isinstance(value, str):
            value = [item.strip() for item in value.split(",") if item.strip()]
        if isinstance(value, list | tuple) and list(value) == ["none"]:
            return []
        return value

    @field_validator("missing")
    @classmethod
    def _unique_missing(cls, value: list[str]) -> list[str]:
        duplicates = sorted({item for item in value if value.count(item) > 1})
        if duplicates:
            raise ValueError(f"each effect may be given once; repeated: {', '.join(duplicates)}")
        return value



def describe_errors(exc: ValidationError) -> str:
    """One line naming each invalid field and why, e.g. 'sources: Input should be greater than 0'."""
    parts = []
    for error in exc.errors():
        location = ".".join(str(part) for part in error["loc"]) or "config"
        parts.append(f"{location}: {error['msg'].removeprefix('Value error, ')}")
    return "; ".join(parts)
