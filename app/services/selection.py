"""The deflector selection, the cross section and star lensing over REST (core.experiment.selection,
.cross_section, .star_lensing).

All are computed in the request (no job queue): the sizes are capped (MAX_SELECTION_SOURCES analytic sources,
MAX_CONFIRM_SOURCES for the global-solve confirmation, MAX_CROSS_SECTION_SOURCES catalogue sources, each also
by the service's max_sources; a 422 names the field and the limit above them, and any other input the core
refuses) and at most COMPUTE_SLOTS of them run at once (further requests
wait), so a few requests cannot grow the server unboundedly. Larger selections: `gaiarel select`.
"""

import threading

from app.services.errors import InvalidInput
from core.errors import FieldError
from core.experiment.cost import span_days
from core.experiment.cross_section import CrossSectionConfig, run_cross_section
from core.experiment.selection import SelectionConfig, run_selection
from core.experiment.star_lensing import StarLensingConfig, run_star_lensing

MAX_SELECTION_SOURCES = 20_000
MAX_CONFIRM_SOURCES = 5_000
MAX_CROSS_SECTION_SOURCES = 200_000
COMPUTE_SLOTS = 1
_slots = threading.BoundedSemaphore(COMPUTE_SLOTS)


def _check(value: int, limit: int, field: str):
    """InvalidInput at `field` when value exceeds the API's limit."""
    if value > limit:
        raise InvalidInput(f"{field}: at most {limit} over the API (gaiarel on the command line has no such limit), "
                           f"got {value}", ("body", field))


def _computed(run, config):
    try:
        with _slots:
            return run(config)
    except FieldError as exc:
        raise InvalidInput(str(exc), ("body", exc.field)) from None
    except ValueError as exc:
        raise InvalidInput(str(exc), ("body",)) from None


def selection(config: SelectionConfig, max_sources: int) -> dict:
    """The selection document of `config` (as `gaiarel select --json`)."""
    _check(config.sources, min(MAX_SELECTION_SOURCES, max_sources), "sources")
    _check(config.confirm_sources, min(MAX_CONFIRM_SOURCES, max_sources), "confirm_sources")
    return _computed(run_selection, config)


def cross_section(config: CrossSectionConfig, max_sources: int) -> dict:
    """The cross-section document of `config` (as `gaiarel cross-section --json`)."""
    _check(config.sources, min(MAX_CROSS_SECTION_SOURCES, max_sources), "sources")
    return _computed(run_cross_section, config)


def star_lensing(config: StarLensingConfig, max_samples: int, max_span_days: float) -> dict:
    """The star-lensing document of `config` (as `gaiarel lens --json`): one source, about a second for the
    nominal mission; its period is at most `max_span_days` (the runs' cost limit) and its series holds at most
    `max_samples` times (max_track_samples, as /api/track)."""
    days = span_days(config.start, config.end)
    if days > max_span_days:
        raise InvalidInput(f"end: the period start..end is {days:.0f} days; at most {max_span_days:.0f} days over "
                           "the API (limit max_span_days)", ("body", "end"))
    _check(int(days / config.step_days) + 1, max_samples, "step_days")
    return _computed(run_star_lensing, config)
