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
from core.experiment.cross_section import CrossSectionConfig, run_cross_section
from core.experiment.selection import SelectionConfig, run_selection
from core.experiment.star_lensing import StarLensingConfig, run_star_lensing

MAX_SELECTION_SOURCES = 20_000
MAX_CONFIRM_SOURCES = 5_000
MAX_CROSS_SECTION_SOURCES = 200_000
COMPUTE_SLOTS = 1
_slots = threading.BoundedSemaphore(COMPUTE_SLOTS)


def _check(value: int, limit: int, field: str):
    if value > limit:
        raise InvalidInput(f"{field}: at most {limit} over the API (gaiarel on the command line has no such limit), "
                           f"got {value}", ("body", field))


def _computed(run, config):
    try:
        with _slots:
            return run(config)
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


def star_lensing(config: StarLensingConfig) -> dict:
    """The star-lensing document of `config` (as `gaiarel lens --json`): one source, about a second."""
    return _computed(run_star_lensing, config)
