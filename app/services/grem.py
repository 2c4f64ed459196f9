"""GREM tools: one source's track, a constructed close encounter, the limb-deflection table (core.encounter)."""

import numpy as np

from app.schemas import EncounterQuery, TrackQuery
from app.services.errors import InvalidInput
from core.constants import DAYS_PER_JULIAN_YEAR

MAX_TRACK_POINTS = 50_000


def _plain(value):
    """numpy arrays and scalars (nested in dicts, lists, tuples) -> plain Python for the response models."""
    if isinstance(value, dict):
        return {key: _plain(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(item) for item in value]
    if isinstance(value, np.ndarray | np.generic):
        return value.tolist()
    return value


def _check_period(start: float, end: float, step_days: float | None) -> None:
    if end <= start:
        raise InvalidInput(f"end: must be after start ({start}), got {end}", ("query", "end"))
    if step_days is not None and (end - start) * DAYS_PER_JULIAN_YEAR / step_days > MAX_TRACK_POINTS:
        raise InvalidInput(
            f"step_days: the period would need more than {MAX_TRACK_POINTS} steps; use a larger step",
            ("query", "step_days"),
        )


def limb() -> list[dict]:
    """The limb-deflection table."""
    from core.encounter import limb_table

    return _plain(limb_table())


def track(query: TrackQuery) -> dict:
    """One source's path for k and n; core's ValueError becomes a 422 problem."""
    from core.encounter import track as core_track

    _check_period(query.start, query.end, query.step_days)
    try:
        return _plain(core_track(
            query.ra, query.dec, query.parallax, query.pmra, query.pmdec, query.epoch, query.start, query.end,
            step_days=query.step_days, bodies=tuple(query.bodies.split(",")),
        ))
    except ValueError as exc:
        raise InvalidInput(str(exc), ("query",)) from None


def encounter(query: EncounterQuery) -> dict:
    """A close-encounter source and its track; core's ValueError becomes a 422 problem."""
    from core.encounter import encounter as core_encounter

    _check_period(query.start, query.end, query.step_days)
    try:
        return _plain(core_encounter(
            query.body, query.tc, query.eps_ra, query.eps_dec, query.parallax, query.pmra, query.pmdec,
            query.epoch, query.start, query.end, step_days=query.step_days,
        ))
    except ValueError as exc:
        raise InvalidInput(str(exc), ("query",)) from None
