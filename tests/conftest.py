"""Shared fixtures: the embedded ephemeris and the Gaia-like observer (built once per session)."""

import pytest

from core.ephemeris import default_ephemeris
from core.observer import GaiaLikeObserver


@pytest.fixture(scope="session")
def eph():
    return default_ephemeris()


@pytest.fixture(scope="session")
def observer(eph):
    return GaiaLikeObserver(eph)
