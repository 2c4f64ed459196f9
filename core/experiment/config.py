"""The configuration of one catalogue-error run, shared by `gaiarel solve`, the REST API and the pipeline.

`RunConfig` is validated on construction and round-trips through JSON (`model_dump(mode="json")`,
`model_validate_json`). Validation messages name the field and its valid range or values; use
`describe_errors` for a one-line summary of a `pydantic.ValidationError`.

Every option has a static range here (the single source of the ranges: the CLI, the REST API and the
dashboard form all validate through these models). Integers and booleans are strict (no `true` for 1, no
`2.0` for 2). Validated with `context={"limits": core.experiment.cost.CostLimits(...)}`, a `RunConfig` is also checked
against the cost model (`core.experiment.cost.cost_problems`: configured maxima of sources, observations, memory,
iterations and span, and whether the run can be solved at all); the errors name the field and the limit.
"""

import math
from datetime import datetime, timedelta
from typing import Literal, NamedTuple

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)
from pydantic_core import InitErrorDetails, PydanticCustomError

from core.experiment.cost import CostLimits, cost_problems
from core.physics import constants as const
from core.physics.observer import DEFAULT_OBSERVER, OBSERVERS
from core.vocabulary import (  # noqa: F401  (re-exported for the REST schemas)
    ADDABLE_BODIES,
    CATALOG_NAMES,
    DEFAULT_BODIES,
    EFFECTS,
    TRUNCATABLE,
)

Effect = Literal[TRUNCATABLE]


# Span of the JPL DE421 kernel (JD 2414864.5 .. 2471184.5), as TDB calendar dates.
EPHEMERIS_START = datetime(1899, 7, 29)
EPHEMERIS_END = datetime(2053, 10, 9)
# Observations keep this far inside the kernel: retarded times, light times and the interpolation of body
# states reach outside the observing period (by days for the outer planets).
EPHEMERIS_MARGIN_DAYS = 30
PERIOD_START = EPHEMERIS_START + timedelta(days=EPHEMERIS_MARGIN_DAYS)
PERIOD_END = EPHEMERIS_END - timedelta(days=EPHEMERIS_MARGIN_DAYS)

# Documented ranges of the run options (see the Field descriptions).
KNOT_SECONDS_RANGE = (10.0, 86_400.0)  # attitude knot interval, s (automatic values are clipped to it too)
SIGMA_AC_OVER_AL_RANGE = (0.1, 1_000.0)  # AC weight (sigma_AL / sigma_AC)^2 from 1e-6 to 100
TOLERANCE_UAS_RANGE = (1e-8, 1e3)
MAX_ITERATIONS_CAP = 10_000  # static cap; services configure a lower one (CostLimits.max_iterations)
# Extra (fictitious) deflectors: mass, distance from the barycentre at J2000 and speed.
MASS_MJUP_MAX = 1e4  # about 9.5 solar masses
DISTANCE_AU_RANGE = (0.1, 1e5)
# 1 % of the speed of light: the deflector moves uniformly and the model's retarded time assumes v << c.
SPEED_KMS_MAX = 2_997.92458


def canonical_iso(value: str, field: str) -> datetime:
    try:
        stamp = datetime.fromisoformat(str(value).strip())
    except ValueError:
        raise ValueError(f"{field} must be an ISO date such as 2014-01-01T00:00, got {value!r}") from None
    if stamp.tzinfo is not None:
        raise ValueError(f"{field} must be a TDB calendar date without a time zone, got {value!r}")
    if not PERIOD_START <= stamp <= PERIOD_END:
        raise ValueError(
            f"{field} must lie within {PERIOD_START:%Y-%m-%d}..{PERIOD_END:%Y-%m-%d} (the DE421 span less "
            f"{EPHEMERIS_MARGIN_DAYS} days at each end), got {value!r}"
        )
    return stamp


def format_iso(stamp: datetime) -> str:
    return stamp.isoformat(timespec="minutes" if stamp.second == stamp.microsecond == 0 else "auto")


class ExtraDeflector(BaseModel):
    """A hypothetical point-mass deflector, present in the generating model only (barycentric, ICRS)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    mass_mjup: float = Field(gt=0, le=MASS_MJUP_MAX, strict=True, description="mass in Jupiter masses")
    x_au: float = Field(strict=True, description=(
        f"barycentric position at J2000, au; distance {DISTANCE_AU_RANGE[0]:g}..{DISTANCE_AU_RANGE[1]:g} au"))
    y_au: float = Field(strict=True)
    z_au: float = Field(strict=True)
    vx_kms: float = Field(0.0, strict=True, description=f"barycentric velocity, km/s; speed <= {SPEED_KMS_MAX} "
                          "(0.01 c)")
    vy_kms: float = Field(0.0, strict=True)
    vz_kms: float = Field(0.0, strict=True)

    @model_validator(mode="after")
    def _physical(self):
        problems = []
        position = (self.x_au, self.y_au, self.z_au)
        distance = math.hypot(*position)
        if not DISTANCE_AU_RANGE[0] <= distance <= DISTANCE_AU_RANGE[1]:
            field = ("x_au", "y_au", "z_au")[max(range(3), key=lambda i: abs(position[i]))]
            problems.append((field, f"the distance from the barycentre is {distance:.6g} au; it must be within "
                                    f"{DISTANCE_AU_RANGE[0]:g}..{DISTANCE_AU_RANGE[1]:g} au"))
        velocity = (self.vx_kms, self.vy_kms, self.vz_kms)
        speed = math.hypot(*velocity)
        if speed > SPEED_KMS_MAX:
            field = ("vx_kms", "vy_kms", "vz_kms")[max(range(3), key=lambda i: abs(velocity[i]))]
            problems.append((field, f"the speed is {speed:.6g} km/s; it must be at most {SPEED_KMS_MAX} km/s "
                                    "(0.01 c)"))
        raise_field_errors(type(self).__name__, problems, self)
        return self

    @classmethod
    def from_spec(cls, spec: str) -> "ExtraDeflector":
        """Parse the CLI form 'mass_mjup=1000,x_au=0,y_au=0,z_au=100'; raise ValueError on bad input."""
        return validated_spec(cls, parse_spec(spec, cls.model_fields, "extra deflector"), "extra deflector")

    def to_dict(self) -> dict:
        """Plain JSON-compatible dict of all fields."""
        return self.model_dump(mode="json")

    def added_to(self, model, name: str):
        """`model` (a RelativityModel) with this body added as deflector `name`: GM from the mass in Jupiter
        masses, BCRS position at J2000 in km, uniform velocity in km/s."""
        return model.with_deflector(name, self.mass_mjup * const.GM_PER_JUPITER_MASS_KM3_S2,
                                    tuple(c * const.AU_KM for c in (self.x_au, self.y_au, self.z_au)),
                                    (self.vx_kms, self.vy_kms, self.vz_kms))

# User bodies given by GM and osculating elements, or by an SPK kernel (core.physics.minor_bodies).
USER_GM_RANGE = (1e-12, 1.4e11)  # km^3/s^2
A_AU_RANGE = (0.1, 1e3)
EPOCH_JD_RANGE = (2.0e6, 2.8e6)  # about 800 BC .. AD 2950
BODY_NAME_PATTERN = r"^[a-z0-9][a-z0-9-]*$"


class BodyMass(BaseModel):
    """Name, GM and radius of a user body."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    name: str = Field(min_length=1, max_length=40, pattern=BODY_NAME_PATTERN, description="lower-case name")
    gm_km3_s2: float = Field(ge=USER_GM_RANGE[0], le=USER_GM_RANGE[1], description=f"GM, km^3/s^2, "
                             f"{USER_GM_RANGE[0]:g}..{USER_GM_RANGE[1]:g} (up to the Sun's)")
    radius_km: float = Field(0.0, ge=0, le=1e6, description="radius, km (sources behind its disc are occulted)")

    @model_validator(mode="after")
    def _not_a_named_body(self):
        if self.name in TRUNCATABLE or self.name.startswith("extra-"):
            raise_field_errors(type(self).__name__, [("name", f"{self.name!r} is taken by a built-in body, effect "
                                                              "or extra deflector; choose another")], self)
        return self


def parse_spec(spec: str, fields, what: str, text_keys=()) -> dict:
    """The values of a CLI spec 'key=value,key=value' whose keys are among `fields` (numbers, except the
    `text_keys`); ValueError naming `what` and the problem."""
    values = {}
    for item in str(spec).split(","):
        key, sep, text = (part.strip() for part in item.partition("="))
        if not sep or key not in fields:
            raise ValueError(f"{what}: {item.strip()!r} is not KEY=VALUE with KEY one of {', '.join(fields)}")
        if key in values:
            raise ValueError(f"{what}: {key} given twice")
        if key in text_keys:
            values[key] = text
            continue
        try:
            values[key] = float(text)
        except ValueError:
            raise ValueError(f"{what}: {key} must be a number, got {text!r}") from None
    return values


def validated_spec(model, values: dict, what: str):
    """`model(**values)`, its ValidationError as one ValueError naming `what` and the fields."""
    try:
        return model(**values)
    except ValidationError as exc:
        raise ValueError(f"{what}: {describe_errors(exc)}") from None


def parse_user_body(spec: str) -> "KeplerianBody | SpkBody":
    """Parse the CLI form 'name=tiny,gm_km3_s2=1e-6,a_au=2.5' (KeplerianBody) or
    'name=vesta,gm_km3_s2=17.29,spk_path=vesta.bsp,spk_target=2000004' (SpkBody); ValueError naming the
    problem."""
    values = parse_spec(spec, {**KeplerianBody.model_fields, **SpkBody.model_fields}, "body", ("name", "spk_path"))
    model = SpkBody if "spk_path" in values or "spk_target" in values else KeplerianBody
    return validated_spec(model, values, "body")  # spk_target: a whole number is taken as the int


class KeplerianBody(BodyMass):
    """A user body on a two-body orbit about the Sun: heliocentric osculating elements, ecliptic and equinox
    J2000 (core.physics.minor_bodies)."""

    epoch_jd: float = Field(2451545.0, ge=EPOCH_JD_RANGE[0], le=EPOCH_JD_RANGE[1],
                            description="epoch of the elements, TDB JD")
    a_au: float = Field(ge=A_AU_RANGE[0], le=A_AU_RANGE[1], description=f"semi-major axis, "
                        f"{A_AU_RANGE[0]:g}..{A_AU_RANGE[1]:g} au")
    e: float = Field(0.0, ge=0, le=0.99, description="eccentricity (elliptic)")
    i_deg: float = Field(0.0, ge=0, le=180, description="inclination, deg")
    node_deg: float = Field(0.0, ge=-360, le=360, description="longitude of the ascending node, deg")
    peri_deg: float = Field(0.0, ge=-360, le=360, description="argument of perihelion, deg")
    mean_anomaly_deg: float = Field(0.0, ge=-360, le=360, description="mean anomaly at the epoch, deg")

    def minor_body(self):
        """The core.physics.minor_bodies.MinorBody of these elements."""
        from core.physics.minor_bodies import MinorBody, elements_from

        values = self.model_dump(exclude={"name", "gm_km3_s2", "radius_km"})
        return MinorBody(self.name, self.gm_km3_s2, self.radius_km, elements_from(values), {"given": "by the user"})

    def deflector(self, eph):
        """Its Deflector: the ephemeris Sun plus the two-body heliocentric state."""
        return self.minor_body().deflector(eph)


class SpkBody(BodyMass):
    """A user body whose BCRS state comes from an SPK kernel (types 2, 3 or 9, read with jplephem), chained to
    the barycentre through the run's ephemeris where the kernel stops (usually at the Sun)."""

    spk_path: str = Field(min_length=1, description="path of the SPK kernel (.bsp)")
    spk_target: int = Field(ge=1, description="NAIF code of the body in the kernel (e.g. 2000004 for Vesta)")

    def deflector(self, eph):
        """Its Deflector; ValueError naming spk_path when the kernel is missing, unreadable or lacks the body."""
        from core.physics.minor_bodies import spk_deflector

        try:
            return spk_deflector(self.name, self.gm_km3_s2, self.radius_km, self.spk_path, self.spk_target, eph)
        except (OSError, ValueError) as exc:
            raise ValueError(f"spk_path: {exc}") from None


UserBody = KeplerianBody | SpkBody


class ObservingPeriod(BaseModel):
    """Start and end of the observations, ISO TDB calendar dates inside the DE421 span, end after start."""

    start: str = Field("2014-01-01T00:00", validate_default=True, description=f"start of the observations, ISO (TDB), "
                       f"within {PERIOD_START:%Y-%m-%d}..{PERIOD_END:%Y-%m-%d}")
    end: str = Field("2019-01-01T00:00", validate_default=True, description=f"end of the observations, ISO (TDB), "
                     f"after start, within {PERIOD_START:%Y-%m-%d}..{PERIOD_END:%Y-%m-%d}")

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


# Global parameters the solve can fit (core.solver.global_parameters, docs/solver.md).
GLOBAL_PARAMETERS = ("parallax_zero_point", "ppn_gamma")
OBSERVER_DESCRIPTION = ("the observer's orbit: 'lissajous-l2' (Gaia's Lissajous orbit about L2, the default) or "
                        "'sun-earth-line' (the point L2 itself, the Earth in front of the Sun; the shipped runs)")


class ScanningLawConstants(BaseModel):
    """The constants of the nominal scanning law (docs/scanning.md); the defaults are Gaia's."""

    xi_deg: float = Field(45.0, ge=1, le=89, strict=True, description="solar aspect angle, deg (1..89)")
    precession_rev_per_year: float = Field(5.8, ge=0.01, le=100, strict=True,
                                           description="precessions of the spin axis about the Sun per year "
                                           "(0.01..100)")
    spin_rate_arcsec_s: float = Field(60.0, ge=1, le=3600, strict=True, description="spin rate, arcsec/s (1..3600)")
    basic_angle_deg: float = Field(106.5, ge=1, le=179, strict=True,
                                   description="angle between the two fields of view, deg (1..179)")

    def law_constants(self) -> dict:
        """The keyword arguments of core.survey.scanning.ScanningLaw."""
        return {name: getattr(self, name) for name in ScanningLawConstants.model_fields}


def unique_effects(value: list[str]) -> list[str]:
    """The list itself; ValueError naming the effects given more than once."""
    duplicates = sorted({item for item in value if value.count(item) > 1})
    if duplicates:
        raise ValueError(f"each effect may be given once; repeated: {', '.join(duplicates)}")
    return value


class RunConfig(ScanningLawConstants, ObservingPeriod):
    """Everything needed to (re)run one catalogue-error experiment; defaults are the CLI's. The period start..end
    (ObservingPeriod) is bounded by the cost limits too."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    sources: int = Field(100_000, gt=0, strict=True, description="number of sources (the service and the CLI "
                         "enforce a maximum and the cost limits of core.experiment.cost)")
    catalog: str = Field("gaia-bright", min_length=1, description="'gaia-bright', 'uniform' or a file path")
    missing: list[Effect] = Field(
        default_factory=lambda: ["jupiter"],
        description="effects left out of the fitting model; [] (or 'none') means identical models; a shipped "
        f"minor body or star lens ({', '.join(ADDABLE_BODIES)}) named here is added to the generating model",
    )
    extra_deflectors: list[ExtraDeflector] = Field(default_factory=list)
    bodies: list[UserBody] = Field(default_factory=list, description="user bodies (GM and osculating elements, "
                                   "or an SPK kernel), present in the generating model only")
    mode: Literal["linear", "iterative"] = Field("linear", description="linear: one refit of the differences; "
                                                 "iterative: Gauss-Newton iterations of the fitting model")
    solver: Literal["pcg", "si"] = Field("pcg", description="deflated preconditioned conjugate gradients or "
                                         "simple iteration")
    fix_attitude: bool = Field(False, strict=True, description="fix the attitude to truth (sources only)")
    keep_parallax_zero_point: bool = Field(False, strict=True, description="compute the statistics without "
                                           "removing the global parallax zero-point")
    knot_seconds: float | None = Field(
        None, ge=KNOT_SECONDS_RANGE[0], le=KNOT_SECONDS_RANGE[1], strict=True,
        description=f"attitude knot interval, {KNOT_SECONDS_RANGE[0]:g}..{KNOT_SECONDS_RANGE[1]:g} s; null = "
        "automatic (~100 observations per interval, at least 3600 s)")
    sigma_ac_over_al: float = Field(
        5.0, ge=SIGMA_AC_OVER_AL_RANGE[0], le=SIGMA_AC_OVER_AL_RANGE[1], strict=True,
        description="sigma_AC / sigma_AL: the AC observations weigh (sigma_AL / sigma_AC)^2")
    primary_sources: int = Field(
        200_000, gt=0, strict=True, description="at most this many (random) primary sources determine the "
        "attitude; the others are solved afterwards with the attitude fixed, one 5x5 system each")
    max_iterations: int = Field(200, ge=1, le=MAX_ITERATIONS_CAP, strict=True,
                                description="solver iteration limit (services configure a lower cap)")
    tolerance_uas: float = Field(1e-4, ge=TOLERANCE_UAS_RANGE[0], le=TOLERANCE_UAS_RANGE[1], strict=True,
                                 description="convergence threshold of the solver, uas")
    seed: int = Field(0, ge=0, le=2**32 - 1, strict=True, description="seed of the catalogue subset and the "
                      "primary sources")
    observer: Literal[OBSERVERS] = Field(DEFAULT_OBSERVER, description=OBSERVER_DESCRIPTION)
    global_parameters: list[Literal[GLOBAL_PARAMETERS]] = Field(
        default_factory=lambda: ["parallax_zero_point"],
        description="global parameters fitted with the sources and the attitude (linear mode, attitude fitted): "
        "'parallax_zero_point' (anchored by the reference sources) and 'ppn_gamma'; [] or 'none': none, the "
        "zero-point estimated from the errors afterwards")
    reference_fraction: float = Field(
        0.01, ge=0, le=0.5, strict=True, description="fraction of the primary sources whose parallax is known "
        "(quasar-like references: parallax fixed to the truth); they anchor the parallax zero-point")
    sigma_al_uas: float = Field(100.0, gt=0, le=1e6, strict=True, description="along-scan accuracy of one "
                                "observation, uas: the scale of the formal uncertainties of the global parameters "
                                "(the data themselves are noise-free)")

    @field_validator("missing", "global_parameters", mode="before")
    @classmethod
    def _split_missing(cls, value):
        if isinstance(value, str):
            value = [item.strip() for item in value.split(",") if item.strip()]
        if isinstance(value, list | tuple) and list(value) == ["none"]:
            return []
        return value

    @field_validator("missing", "global_parameters")
    @classmethod
    def _unique_missing(cls, value: list[str]) -> list[str]:
        return unique_effects(value)

    @model_validator(mode="after")
    def _distinct_bodies(self):
        names = [body.name for body in self.bodies]
        repeated = sorted({name for name in names if names.count(name) > 1})
        if repeated:
            raise_field_errors(type(self).__name__, [("bodies", f"each user body needs its own name; repeated: "
                                                                f"{', '.join(repeated)}")], self)
        return self

    @model_validator(mode="after")
    def _within_limits(self, info: ValidationInfo):
        limits = (info.context or {}).get("limits") if isinstance(info.context, dict) else None
        if limits is not None:
            raise_field_errors(type(self).__name__, cost_problems(self, limits), self)
        return self


class StudyConfig(RunConfig):
    """One catalogue, one set of observations, one refit per truncation of the FULL model (`gaiarel study`).

    Each entry of `only` is a one-effect truncation; each entry of `combinations` leaves several effects out at
    once; each extra deflector adds a row whose generating model is FULL plus that body, fitted with FULL.
    The other fields are those of RunConfig (linear mode; `missing` is not used).
    """

    missing: list[Effect] = Field(default_factory=list, description="not used by a study (see only, combinations)")
    only: list[Effect] = Field(default_factory=lambda: list(EFFECTS),
                               description="the one-effect truncations to refit (default: every effect)")
    combinations: list[list[Effect]] = Field(
        default_factory=list, description="further truncations, each leaving several effects out at once")

    @field_validator("only", mode="before")
    @classmethod
    def _split_only(cls, value):
        return [item.strip() for item in value.split(",") if item.strip()] if isinstance(value, str) else value

    @field_validator("only")
    @classmethod
    def _unique_only(cls, value: list[str]) -> list[str]:
        return unique_effects(value)

    @field_validator("combinations")
    @classmethod
    def _valid_combinations(cls, value: list[list[str]]) -> list[list[str]]:
        for combination in value:
            if len(combination) < 2:
                raise ValueError(f"each combination leaves at least two effects out, got {combination}")
            unique_effects(combination)
            added = [name for name in combination if name in ADDABLE_BODIES]
            if added and len(added) < len(combination):
                raise ValueError(f"a combination either leaves effects of FULL out or adds bodies "
                                 f"({', '.join(ADDABLE_BODIES)}) to the generating model, not both: {combination} "
                                 "(solve it on its own with gaiarel solve --missing)")
        return value

    @model_validator(mode="after")
    def _a_study(self):
        if self.missing:
            raise_field_errors(type(self).__name__, [("missing", "a study refits every truncation in "
                                                            "'only' and 'combinations'; leave missing empty")], self)
        if self.mode != "linear":
            raise_field_errors(type(self).__name__, [("mode", "a study refits in linear mode only")], self)
        if not (self.only or self.combinations or self.extra_deflectors or self.bodies):
            raise_field_errors(type(self).__name__, [("only", "give at least one effect to leave out (or a "
                                                      "combination, an extra deflector or a user body)")], self)
        return self

    def truncations(self):
        """[Truncation] in table order: one-effect rows, combinations, extra deflectors, user bodies."""
        rows = [Truncation(effect, [effect]) for effect in self.only]
        rows += [Truncation("+".join(c), list(c)) for c in self.combinations]
        rows += [Truncation(f"extra-{i + 1}", extra_deflectors=[e]) for i, e in enumerate(self.extra_deflectors)]
        rows += [Truncation(body.name, bodies=[body]) for body in self.bodies]
        return rows

    def run_config(self, truncation: "Truncation | None" = None):
        """The RunConfig of one truncation (what a separate `gaiarel solve` of it would use); none: the study's
        common fields with nothing left out."""
        truncation = truncation or Truncation("")
        common = self.model_dump(exclude={"only", "combinations", "missing", "extra_deflectors", "bodies"})
        return RunConfig(**common, missing=list(truncation.missing), extra_deflectors=list(truncation.extra_deflectors),
                         bodies=list(truncation.bodies))


class Truncation(NamedTuple):
    """One row of a study: its label, the effects its fitting model leaves out, and the extra deflectors or user
    bodies its generating model adds (fitted with the study's generating model)."""

    label: str
    missing: tuple = ()
    extra_deflectors: tuple = ()
    bodies: tuple = ()


# The analytic model (core.experiment.analytic): the default sampling of its infinite-limit integrals (nodes
# per day of the uniform midpoint grid) and where its scan angles come from.
NODES_PER_DAY = 4.0
SCAN_ANGLE_SOURCES = ("law", "random")


class AnalyticConfig(ScanningLawConstants, ObservingPeriod):
    """Everything needed to (re)run one analytic-model experiment; defaults are the CLI's."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    model: Literal["analytic"] = "analytic"
    sources: int = Field(100_000, gt=0, description="number of sources")
    catalog: str = Field("gaia-bright", min_length=1, description="'gaia-bright', 'uniform' or a file path")
    missing: list[Literal[DEFAULT_BODIES + ADDABLE_BODIES]] = Field(
        default_factory=lambda: ["jupiter"], max_length=1,
        description="the one body left out of the fitting model (an ephemeris body, a shipped minor body or a "
        "star lens)")
    extra_deflectors: list[ExtraDeflector] = Field(default_factory=list, max_length=1,
                                                   description="or one extra body, present in truth only")
    bodies: list[UserBody] = Field(default_factory=list, max_length=1, description="or one user body (GM and "
                                   "elements, or an SPK kernel), present in truth only")
    scan_angles: Literal[SCAN_ANGLE_SOURCES] = Field("law", description="scan angles from the scanning law or "
                                                     "uniform random ones at the same times")
    infinite: bool = Field(False, description="the N -> infinity limit (parallax not fitted)")
    retarded_time: bool = Field(True, description="body positions at the retarded time (false: at the "
                                "observation time)")
    nodes_per_day: float = Field(NODES_PER_DAY, gt=0, le=1000, description="grid of the infinite limit")
    keep_parallax_zero_point: bool = Field(False, description="compute the statistics without removing the "
                                           "global parallax zero-point")
    seed: int = Field(0, ge=0, description="seed of the catalogue subset and of random scan angles")
    observer: Literal[OBSERVERS] = Field(DEFAULT_OBSERVER, description=OBSERVER_DESCRIPTION)

    @model_validator(mode="after")
    def _one_deflector(self):
        if len(self.missing) + len(self.extra_deflectors) + len(self.bodies) != 1:
            raise ValueError("missing: give exactly one deflector (one body, or one extra deflector or user body "
                             "with missing [])")
        return self

    def deflectors(self, eph):
        """The Deflectors of this run's body (one, or a multiple star's components)."""
        from core.physics.deflectors import named_deflectors
        from core.physics.grem import RelativityModel

        if self.missing:
            return named_deflectors(eph, self.missing[0])
        if self.bodies:
            return (self.bodies[0].deflector(eph),)
        return self.extra_deflectors[0].added_to(RelativityModel(), "extra-1").deflectors


# Options added after runs were shipped, with the values every run made before them used: a recorded config
# without the key meant these (the shipped runs of app/data/runs).
BEFORE_THE_OPTION = {"observer": "sun-earth-line", "global_parameters": []}


def recorded_config(stats: dict) -> dict:
    """The config a stats.json document's run was computed with, as data for RunConfig or AnalyticConfig: the
    options it predates (BEFORE_THE_OPTION) filled with the values it used, and an automatic knot interval
    replaced by the one it recorded (`knot_seconds`; the automatic rule has changed since: at least 3600 s)."""
    config = {**stats["config"]}
    analytic = config.get("model") == "analytic"
    for key, value in BEFORE_THE_OPTION.items():
        if key not in config and (not analytic or key == "observer"):
            config[key] = value
    if not analytic and config.get("knot_seconds") is None and stats.get("knot_seconds") is not None:
        config["knot_seconds"] = float(stats["knot_seconds"])
    return config


def validate_run_config(data: dict, limits: CostLimits) -> "RunConfig":
    """A RunConfig from plain data, checked against the cost limits too (ValidationError naming the field)."""
    return RunConfig.model_validate(data, context={"limits": limits})


def raise_field_errors(title: str, problems: list[tuple[str, str]], model: BaseModel) -> None:
    """Raise one ValidationError holding each (field, message) problem at that field's location; none: return."""
    if problems:
        raise ValidationError.from_exception_data(title, [
            InitErrorDetails(type=PydanticCustomError("value_error", message), loc=(field,),
                             input=getattr(model, field, None))
            for field, message in problems
        ])


def describe_errors(exc: ValidationError) -> str:
    """One line naming each invalid field and why, e.g. 'sources: Input should be greater than 0'."""
    parts = []
    for error in exc.errors():
        location = ".".join(str(part) for part in error["loc"]) or "config"
        parts.append(f"{location}: {error['msg'].removeprefix('Value error, ')}")
    return "; ".join(parts)
