"""/api/track and /api/encounter take the observer's orbit (observer=lissajous-l2|sun-earth-line) and say which
one they used; the observer positions are those of core.physics.observer."""

import numpy as np

from core.physics.ephemeris import default_ephemeris
from core.physics.observer import DEFAULT_OBSERVER, gaia_observer
from tests.app.conftest import assert_problem, error_fields
from tests.app.test_grem_api import ENCOUNTER, TRACK


def test_track_is_computed_for_the_observer_it_names(client):
    eph = default_ephemeris()
    default = client.get("/api/track", params=TRACK).json()
    line = client.get("/api/track", params={**TRACK, "observer": "sun-earth-line"}).json()
    assert default["observer"] == DEFAULT_OBSERVER == "lissajous-l2" and line["observer"] == "sun-earth-line"
    for doc in (default, line):
        expected = gaia_observer(eph, doc["observer"]).state(np.asarray(doc["t_jd"]))[0]
        np.testing.assert_allclose(doc["observer_km"], expected, rtol=0, atol=1e-3)  # km
    offset_km = np.linalg.norm(np.subtract(default["observer_km"], line["observer_km"]), axis=-1)
    assert 1e5 < offset_km.max() < 4e5  # the Lissajous libration: 340 000 x 90 000 km about L2


def test_encounter_names_its_observer(client):
    doc = client.get("/api/encounter", params={**ENCOUNTER, "observer": "sun-earth-line"}).json()
    assert doc["observer"] == "sun-earth-line"


def test_an_unknown_observer_is_a_422_at_the_field(client):
    response = client.get("/api/track", params={**TRACK, "observer": "halo"})
    assert error_fields(assert_problem(response, 422)) == ["observer"]
