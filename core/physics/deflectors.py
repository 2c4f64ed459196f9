"""Deflectors by name: the ten ephemeris bodies of the FULL model, the shipped minor bodies
(core.physics.minor_bodies) and the shipped star lenses (core.physics.microlensing, a source at infinity)."""

from core.physics.grem.model import solar_system_deflector
from core.physics.microlensing import shipped_star_lenses
from core.physics.minor_bodies import shipped_minor_bodies
from core.vocabulary import DEFAULT_BODIES, MINOR_BODY_NAMES, STAR_LENS_NAMES

NAMED_BODIES = DEFAULT_BODIES + MINOR_BODY_NAMES + STAR_LENS_NAMES


def named_deflectors(eph, name):
    """The Deflectors of body `name` (one, or a multiple star's components); ValueError for an unknown name."""
    if name in DEFAULT_BODIES:
        return (solar_system_deflector(eph, name),)
    if name in MINOR_BODY_NAMES:
        return (shipped_minor_bodies()[name].deflector(eph),)
    if name in STAR_LENS_NAMES:
        return shipped_star_lenses()[name].deflectors()
    raise ValueError(f"unknown body {name!r}; valid: {', '.join(NAMED_BODIES)}")
