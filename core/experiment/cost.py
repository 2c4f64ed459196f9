"""The cost model of one catalogue-error run: how many observations, attitude knots and bytes it will need.

`estimate_cost(config)` predicts, before anything starts, what `core.experiment.pipeline.run_pipeline` will allocate;
`cost_problems(config, limits)` lists each configured limit the run would exceed, or each reason it could not
be solved, as (field, message) pairs. `core.experiment.config.RunConfig` applies it when validated with
`context={"limits": CostLimits(...)}` (the CLI, the REST API and the dashboard form all do), so a refused run
is a validation error naming the field and the limit. Plain Python use (`RunConfig(...)`) applies the static
ranges of the model only.

The coefficients are measured (uniform catalogue, DE421, peak RSS of `run_pipeline`, 2026-12 pipeline):
20,000 sources over 1 year (353k observations) 0.36 GB, over 5 years (1.76M observations) 0.61 GB;
100,000 sources over 2 years (3.5M observations) 0.98 GB; 2,000 sources over 6 months with 10-s knots
(1.6M spline coefficients per axis) 1.61 GB. The model over-estimates each of these by 5-25 %. Studies
(core.experiment.study, 10,000 uniform sources over 1 year, 182k observations in the system) with 1, 21 and 61
truncations peaked at 0.41, 0.62 and 0.92 GB; the model gives 0.40, 0.64 and 1.12 GB (-2 %, +3 %, +22 %).
Pure Python, no numerical imports (the API process imports it).
"""

import math
import os
from dataclasses import dataclass
from datetime import datetime

# Transits (one AL + one AC observation each) per source and year of the nominal scanning law; measured
# 90.85 per source over 2014-2019 in the shipped runs (1.82e6 for 2e4 sources).
OBSERVATIONS_PER_SOURCE_YEAR = 18.2
# The spin rate of the law that figure was measured with (arcsec/s); other rates scale the transits with it.
CALIBRATION_SPIN_RATE_ARCSEC_S = 60.0
DAYS_PER_YEAR = 365.25
SECONDS_PER_DAY = 86_400.0

# The attitude: the automatic knot interval aims at this many observations per interval (the value
# automatic_knot_seconds uses), clipped to the knot range of core.experiment.config.
AUTOMATIC_OBSERVATIONS_PER_KNOT = 100.0
# Fewer observations per knot interval on average than this leave intervals without data, and the attitude
# normal matrix is singular (100 gaia-bright sources over a year: ~5 per interval, singular).
MIN_OBSERVATIONS_PER_KNOT = 10.0
# Shorter periods leave sources with too few transits for five parameters (the law revisits a source every
# ~2 months; over 6 months ~0.5 % of the sources are unsolvable and dropped from the statistics).
MIN_SPAN_DAYS = 180.0
# The frame rotation (orientation + spin, 6 unknowns) is fitted to the solved sources.
MIN_SOURCES = 10

# Memory: interpreter, numba, ephemeris and catalogue; per source (catalogue, 5x5 blocks, solution, errors);
# per observation of the linear system (partials, spline weights, field angles, PCG vectors); per stored
# transit of the sources solved afterwards; per attitude spline coefficient and axis (band + its Cholesky).
BASE_BYTES = 350e6
BYTES_PER_SOURCE = 1e3
BYTES_PER_SYSTEM_OBSERVATION = 170.0
BYTES_PER_STORED_OBSERVATION = 30.0
BYTES_PER_ATTITUDE_COEFFICIENT = 280.0  # per axis: (11 + 1) band rows x 8 bytes, twice, and vectors
# Each further truncation of a study: its residuals, signals and solver vectors (measured ~50-60 bytes per
# observation in the system and truncation, 2026-12) and its errors (5 x float64 per source).
BYTES_PER_TRUNCATION_OBSERVATION = 64.0
BYTES_PER_TRUNCATION_SOURCE = 40.0
# Sources observed and solved per batch once the attitude is known (core.experiment.pipeline.solve_secondaries).
SECONDARY_BATCH_SOURCES = 50_000


@dataclass(frozen=True)
class CostLimits:
    """The largest run a front end accepts; the service reads them from its settings."""

    max_sources: int = 200_000
    max_observations: float = 2e7
    max_memory_bytes: float = 8 * 2**30
    max_iterations: int = 1_000
    max_span_days: float = 20 * DAYS_PER_YEAR

    @classmethod
    def local(cls, max_sources: int = 5_000_000) -> "CostLimits":
        """Limits for the command line on this machine: its physical memory, generous counts."""
        try:
            memory = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
        except (AttributeError, ValueError, OSError):  # pragma: no cover - not POSIX
            memory = 64 * 2**30
        return cls(max_sources=max_sources, max_observations=1e9, max_memory_bytes=float(memory),
                   max_iterations=10_000, max_span_days=200 * DAYS_PER_YEAR)


@dataclass(frozen=True)
class RunCost:
    """What a run is expected to need."""

    span_days: float
    observations: float
    observations_per_source: float
    system_observations: float
    knot_seconds: float | None
    attitude_coefficients: int
    observations_per_knot: float | None
    memory_bytes: float


def span_days(start: str, end: str) -> float:
    """Days between two ISO dates (as RunConfig normalises them)."""
    return (datetime.fromisoformat(end) - datetime.fromisoformat(start)).total_seconds() / SECONDS_PER_DAY


def automatic_knot_seconds(n_transits, duration_s):
    """Knot interval giving ~AUTOMATIC_OBSERVATIONS_PER_KNOT AL observations per interval, clipped to the knot
    range of core.experiment.config."""
    from core.experiment.config import KNOT_SECONDS_RANGE

    rate = n_transits / duration_s
    return float(min(max(AUTOMATIC_OBSERVATIONS_PER_KNOT / max(rate, 1e-12), KNOT_SECONDS_RANGE[0]),
                     KNOT_SECONDS_RANGE[1]))


def estimate_cost(config) -> RunCost:
    """The expected observations, attitude size and peak memory of a RunConfig-like object."""
    days = span_days(config.start, config.end)
    # Transits per source grow with the number of scans, i.e. with the spin rate.
    per_source = (OBSERVATIONS_PER_SOURCE_YEAR * days / DAYS_PER_YEAR
                  * config.spin_rate_arcsec_s / CALIBRATION_SPIN_RATE_ARCSEC_S)
    observations = per_source * config.sources
    split = config.mode == "linear" and not config.fix_attitude and config.sources > config.primary_sources
    primaries = config.primary_sources if split else config.sources
    in_system = per_source * (primaries + (min(config.sources - primaries, SECONDARY_BATCH_SOURCES) if split else 0))
    knot_seconds, coefficients, per_knot = None, 0, None
    if not config.fix_attitude:
        rate = per_source * primaries / (days * SECONDS_PER_DAY)
        knot_seconds = config.knot_seconds or automatic_knot_seconds(per_source * primaries, days * SECONDS_PER_DAY)
        coefficients = max(math.ceil(days * SECONDS_PER_DAY / knot_seconds), 1) + 3
        per_knot = rate * knot_seconds
    # A study refits k truncations on the same observations: k residual vectors (AL, AC) per system
    # observation and k error tables instead of one (core.experiment.study; a plain run has k = 1).
    extra = len(config.truncations()) - 1 if hasattr(config, "truncations") else 0
    memory = (BASE_BYTES + BYTES_PER_SOURCE * config.sources + BYTES_PER_SYSTEM_OBSERVATION * in_system
              + BYTES_PER_STORED_OBSERVATION * observations + BYTES_PER_ATTITUDE_COEFFICIENT * 3 * coefficients
              + extra * (BYTES_PER_TRUNCATION_OBSERVATION * in_system + BYTES_PER_TRUNCATION_SOURCE * config.sources))
    return RunCost(days, observations, per_source, in_system, knot_seconds, coefficients, per_knot, memory)


def _gib(value: float) -> str:
    return f"{value / 2**30:.1f} GiB"


def cost_problems(config, limits: CostLimits) -> list[tuple[str, str]]:
    """(field, message) for every limit the run exceeds and every reason it could not be solved; [] if fine."""
    problems = []
    if config.sources > limits.max_sources:
        problems.append(("sources", f"Input should be less than or equal to {limits.max_sources} "
                                    f"(limit max_sources), got {config.sources}"))
    if config.sources < MIN_SOURCES:
        problems.append(("sources", f"at least {MIN_SOURCES} sources are needed to fit the frame rotation, "
                                    f"got {config.sources}"))
    if config.max_iterations > limits.max_iterations:
        problems.append(("max_iterations", f"Input should be less than or equal to {limits.max_iterations} "
                                           f"(limit max_iterations), got {config.max_iterations}"))
    if config.sources > limits.max_sources:
        return problems  # no estimate of a run refused for its size (an integer past 1e308 has no float)
    cost = estimate_cost(config)
    if cost.span_days > limits.max_span_days:
        problems.append(("end", f"the period start..end is {cost.span_days:.0f} days; at most "
                                f"{limits.max_span_days:.0f} days (limit max_span_days)"))
    if cost.span_days < MIN_SPAN_DAYS:
        problems.append(("end", f"the period start..end is {cost.span_days:.3g} days; at least {MIN_SPAN_DAYS:.0f} "
                                "days are needed for every source to have enough transits"))
    if cost.observations_per_knot is not None and cost.observations_per_knot < MIN_OBSERVATIONS_PER_KNOT:
        field = "knot_seconds" if config.knot_seconds else "sources"
        problems.append((field, f"~{cost.observations_per_knot:.3g} observations per attitude knot interval of "
                                f"{cost.knot_seconds:.6g} s; at least {MIN_OBSERVATIONS_PER_KNOT:.0f} are needed to "
                                "fit the attitude: use more sources, a longer knot_seconds, or fix_attitude"))
    if cost.observations > limits.max_observations:
        problems.append(("sources", f"~{cost.observations:.3g} observations estimated "
                                    f"({cost.observations_per_source:.0f} per source over {cost.span_days:.0f} days); "
                                    f"at most {limits.max_observations:.3g} (limit max_observations)"))
    if cost.memory_bytes > limits.max_memory_bytes:
        attitude = BYTES_PER_ATTITUDE_COEFFICIENT * 3 * cost.attitude_coefficients
        field = "knot_seconds" if config.knot_seconds and attitude > cost.memory_bytes / 2 else "sources"
        problems.append((field, f"~{_gib(cost.memory_bytes)} of memory estimated "
                                f"({cost.attitude_coefficients} attitude knots); at most "
                                f"{_gib(limits.max_memory_bytes)} (limit max_memory)"))
    return problems


# --- work computed inside a request (the service's synchronous selection, cross section and star lensing) ---
# Measured 2026-12 on the 2-core development machine at load 2-7 (so generous): a selection's transits and
# catalogue ~2e-4 s per source, each named candidate ~2e-4 s per source (14 candidates at 2,000 sources: 6.5 s),
# each user body (Keplerian orbit per transit) ~9e-4 s per source; a cross section's worst case (a cap covering
# nearly the whole sky: jupiter at 0.01 uas) 15.7 s for 20,000 sources over 5 years; star lensing of one source
# ~0.3 s per year; the pipeline ~4e-5 s per observation at a few thousand sources. Each coefficient below is
# that measurement times SAFETY, so the prices are upper bounds on such a machine.
SAFETY = 1.5
SELECTION_SECONDS_PER_SOURCE = 2e-4 * SAFETY
SELECTION_SECONDS_PER_CANDIDATE_SOURCE = 2e-4 * SAFETY
SELECTION_SECONDS_PER_BODY_SOURCE = 9e-4 * SAFETY
CROSS_SECTION_SECONDS_PER_SOURCE_YEAR = 15.7 / (20_000 * 5.0) * SAFETY
STAR_LENSING_SECONDS_PER_YEAR = 0.3 * SAFETY
PIPELINE_SECONDS_PER_OBSERVATION = 4e-5 * SAFETY


def selection_seconds(sources: int, candidates: int, bodies: int, confirm_sources: int, years: float) -> dict:
    """The price in seconds of a deflector selection, per field that drives it: `sources` (catalogue, transits
    and the named candidates), `bodies` (the user bodies' orbits) and `confirm_sources` (the borderline
    confirmation, priced as if every candidate were borderline: one pipeline solve each over the scenario)."""
    per_solve = PIPELINE_SECONDS_PER_OBSERVATION * OBSERVATIONS_PER_SOURCE_YEAR * years * confirm_sources
    return {"sources": float(sources) * (SELECTION_SECONDS_PER_SOURCE + SELECTION_SECONDS_PER_CANDIDATE_SOURCE
                                         * candidates),
            "bodies": float(sources) * SELECTION_SECONDS_PER_BODY_SOURCE * bodies,
            "confirm_sources": per_solve * (candidates + bodies)}


def cross_section_seconds(sources: int, years: float) -> float:
    """The price in seconds of a cross section of `sources` catalogue sources over `years`, at its worst case."""
    return float(sources) * years * CROSS_SECTION_SECONDS_PER_SOURCE_YEAR


def star_lensing_seconds(years: float) -> float:
    """The price in seconds of the star lensing of one source over `years`."""
    return years * STAR_LENSING_SECONDS_PER_YEAR
