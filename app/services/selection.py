"""The deflector selection, the cross section and star lensing over REST (core.experiment.selection,
.cross_section, .star_lensing), computed in the request within a budget.

Each request is priced first by the cost model (core.experiment.cost: selection_seconds, cross_section_seconds,
star_lensing_seconds, upper bounds in seconds); beyond `budget_s` (GAIAREL_REQUEST_BUDGET_S) it is refused with
a 422 naming the field that drives the price (a selection: `sources`, `bodies` or `confirm_sources`; POST
/api/selections runs any selection up to max_sources as a job). The computation then runs on a slot of the
app's compute pool (app.services.compute), never on the request thread pool. Larger work: `gaiarel select`,
`gaiarel cross-section`.
"""

from app.services.errors import InvalidInput
from core.errors import FieldError
from core.experiment.cost import (DAYS_PER_YEAR, cross_section_seconds, selection_seconds, span_days,
                                  star_lensing_seconds)
from core.experiment.cross_section import CrossSectionConfig, run_cross_section
from core.experiment.scenarios import PRESETS
from core.experiment.selection import SelectionConfig, run_selection
from core.experiment.star_lensing import StarLensingConfig, run_star_lensing

JOB_HINT = {"selection": " or POST /api/selections (a job, with progress)", "cross-section": "", "star-lensing": ""}


def check_at_most(value: int, limit: int, field: str):
    """InvalidInput at `field` when value exceeds the API's limit."""
    if value > limit:
        raise InvalidInput(f"{field}: Input should be less than or equal to {limit} (limit max_sources), got {value}",
                           ("body", field))


def _check_budget(what: str, prices: dict[str, float], budget_s: float) -> None:
    """InvalidInput at the field with the largest price when the prices add up to more than budget_s."""
    total = sum(prices.values())
    if total > budget_s:
        field = max(prices, key=prices.get)
        raise InvalidInput(f"{field}: this {what} is priced at ~{total:.3g} s of computing; at most {budget_s:g} s "
                           f"inside a request (limit request_budget_s): use a smaller {field}{JOB_HINT[what]}, or "
                           f"gaiarel {what if what != 'star-lensing' else 'lens'} on the command line",
                           ("body", field))


def _years(scenario: str) -> float:
    start_jd, end_jd = PRESETS[scenario].period_jd
    return (end_jd - start_jd) / DAYS_PER_YEAR


def computed(run, config):
    """run(config), core's FieldError and ValueError as 422 problems (at the field, or at the body)."""
    try:
        return run(config)
    except FieldError as exc:
        raise InvalidInput(str(exc), ("body", exc.field)) from None
    except ValueError as exc:
        raise InvalidInput(str(exc), ("body",)) from None


def check_selection(config: SelectionConfig, max_sources: int, budget_s: float) -> None:
    """422 at the field beyond max_sources or the request budget."""
    check_at_most(config.sources, max_sources, "sources")
    check_at_most(config.confirm_sources, max_sources, "confirm_sources")
    prices = selection_seconds(config.sources, len(config.candidates), len(config.bodies), config.confirm_sources,
                               _years(config.scenario))
    _check_budget("selection", prices, budget_s)


def selection(config: SelectionConfig) -> dict:
    """The selection document of `config` (as `gaiarel select --json`)."""
    return computed(run_selection, config)


def check_cross_section(config: CrossSectionConfig, max_sources: int, budget_s: float) -> None:
    """422 at sources beyond max_sources or the request budget."""
    check_at_most(config.sources, max_sources, "sources")
    _check_budget("cross-section", {"sources": cross_section_seconds(config.sources, _years(config.scenario))},
                  budget_s)


def cross_section(config: CrossSectionConfig) -> dict:
    """The cross-section document of `config` (as `gaiarel cross-section --json`)."""
    return computed(run_cross_section, config)


def check_star_lensing(config: StarLensingConfig, max_samples: int, max_span_days: float, budget_s: float) -> None:
    """422 at end beyond max_span_days or the request budget, at step_days beyond max_samples (max_track_samples,
    as /api/track) time samples."""
    days = span_days(config.start, config.end)
    if days > max_span_days:
        raise InvalidInput(f"end: the period start..end is {days:.0f} days; at most {max_span_days:.0f} days over "
                           "the API (limit max_span_days)", ("body", "end"))
    samples = int(days / config.step_days) + 1
    if samples > max_samples:
        raise InvalidInput(f"step_days: Input should give at most {max_samples} time samples (limit "
                           f"max_track_samples), got {samples}", ("body", "step_days"))
    _check_budget("star-lensing", {"end": star_lensing_seconds(days / DAYS_PER_YEAR)}, budget_s)


def star_lensing(config: StarLensingConfig) -> dict:
    """The star-lensing document of `config` (as `gaiarel lens --json`)."""
    return computed(run_star_lensing, config)
