"""GREM tools: one source's track, a constructed close encounter, the limb-deflection table (core.physics.encounter).

A response holds (time samples x bodies) values; above `max_samples` (GAIAREL_MAX_TRACK_SAMPLES) the query
is refused with a 422 naming step_days or the period and the limit (checked before the request takes one of
the app's track slots, app.services.compute), so concurrent large requests cannot grow the server unboundedly.
"""

import numpy as np

from app.schemas import EncounterQuery, TrackQuery
from app.services.errors import InvalidInput
from core.errors import FieldError
from core.physics.constants import DAYS_PER_JULIAN_YEAR

def _plain(value):
    """numpy arrays and scalars (nested in dicts, lists, tuples) -> plain Python for the response models."""
    if isinstance(value, dict):
        return {key: _plain(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(item) for item in value]
    if isinstance(value, np.ndarray | np.generic):
        return value.tolist()
    return value


def _check_size(start: float, end: float, step_days: float, bodies: int, extra_points: int, max_samples: int):
    if end <= start:
        raise InvalidInput(f"end: must be after start ({start}), got {end}", ("query", "end"))
    points = np.floor((end - start) * DAYS_PER_JULIAN_YEAR / step_days) + 1 + extra_points  # float: never overflows
    if points * bodies > max_samples:
        raise InvalidInput(
            f"step_days: {points:.6g} time samples x {bodies} bodies = {points * bodies:.6g} values; at most "
            f"{max_samples} (limit max_track_samples): use a larger step_days, a shorter period or fewer bodies",
            ("query", "step_days"),
        )


def limb() -> list[dict]:
    """The limb-deflection table."""
    from core.physics.encounter import limb_table

    return _plain(limb_table())


def check_track(query: TrackQuery, max_samples: int) -> None:
    """422 at end or step_days when the track would hold more than max_samples values."""
    _check_size(query.start, query.end, query.step_days, len(query.bodies.split(",")), 0, max_samples)


def track(query: TrackQuery) -> dict:
    """One source's path for k and n; core's FieldError becomes a 422 problem at that field."""
    from core.physics.encounter import track as core_track

    try:
        return _plain(core_track(
            query.ra, query.dec, query.parallax, query.pmra, query.pmdec, query.epoch, query.start, query.end,
            step_days=query.step_days, bodies=tuple(query.bodies.split(",")), observer=query.observer,
        ))
    except FieldError as exc:
        raise InvalidInput(str(exc), ("query", exc.field)) from None


def check_encounter(query: EncounterQuery, max_samples: int) -> None:
    """422 at end or step_days when the encounter's track would hold more than max_samples values."""
    from core.physics.encounter import ENCOUNTER_FINE_STEP_DAYS, ENCOUNTER_HALF_WINDOW_DAYS

    fine = int(2 * ENCOUNTER_HALF_WINDOW_DAYS / ENCOUNTER_FINE_STEP_DAYS) + 1  # the resolved window around t_c
    _check_size(query.start, query.end, query.step_days or 1.0, 1, fine, max_samples)


def encounter(query: EncounterQuery) -> dict:
    """A close-encounter source and its track; core's FieldError becomes a 422 problem at that field."""
    from core.physics.encounter import encounter as core_encounter

    try:
        return _plain(core_encounter(
            query.body, query.tc, query.eps_ra, query.eps_dec, query.parallax, query.pmra, query.pmdec,
            query.epoch, query.start, query.end, step_days=query.step_days, observer=query.observer,
        ))
    except FieldError as exc:
        raise InvalidInput(str(exc), ("query", exc.field)) from None
