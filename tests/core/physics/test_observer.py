import numpy as np
import pytest

from core.physics.grem import ra_dec, retarded_position, solar_system_deflector
from core.physics.observer import ECLIPTIC_POLE_ICRS, GaiaLikeObserver, gaia_observer
from core.physics.time import julian_epoch_to_jd


def test_observer_is_1p5e6_km_beyond_the_earth(eph, observer):
    t = np.linspace(2456658.5, 2458484.5, 50)
    x, v = observer.state(t)
    x_e, _ = eph.state("earth", t)
    x_s, _ = eph.state("sun", t)
    np.testing.assert_allclose(np.linalg.norm(x - x_e, axis=-1), 1.5e6, rtol=1e-12)
    away = (np.sum((x - x_e) * (x_e - x_s), axis=-1)
            / np.linalg.norm(x - x_e, axis=-1) / np.linalg.norm(x_e - x_s, axis=-1))
    np.testing.assert_allclose(away, 1.0, atol=1e-12)
    speed = np.linalg.norm(v, axis=-1)
    assert 29.5 < speed.min() and speed.max() < 31.5


def test_velocity_is_the_time_derivative(eph):
    obs = GaiaLikeObserver(eph, lissajous_amplitude_km=(3e5, 1e5))
    t = np.array([2456700.0, 2457800.0])
    h = 1e-3
    numerical = (obs.state(t + h)[0] - obs.state(t - h)[0]) / (2 * h * 86400.0)
    np.testing.assert_allclose(obs.state(t)[1], numerical, atol=2e-5)
    amplitude = np.linalg.norm(obs.state(t)[0] - GaiaLikeObserver(eph).state(t)[0], axis=-1)
    assert np.all(amplitude <= np.hypot(3e5, 1e5) + 1)


def test_jupiter_seen_from_the_observer_at_j2014(eph, observer):
    t = np.array([julian_epoch_to_jd(2014.0)])
    x, _ = observer.state(t)
    ra, dec = ra_dec(retarded_position(solar_system_deflector(eph, "jupiter"), t, x) - x)
    assert abs(np.degrees(ra[0]) - 107.3) < 0.05
    assert abs(np.degrees(dec[0]) - 22.6) < 0.05


MISSION = np.arange(2456658.5, 2458484.5, 0.5)  # 2014-01-01 .. 2019-01-01, every 12 h


def _sun_earth_angle_deg(eph, observer, t):
    x, _ = observer.state(t)
    to_earth, to_sun = eph.state("earth", t)[0] - x, eph.state("sun", t)[0] - x
    cos = np.sum(to_earth * to_sun, axis=-1) / np.linalg.norm(to_earth, axis=-1) / np.linalg.norm(to_sun, axis=-1)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def test_lissajous_observer_has_the_documented_orbit(eph):
    """Gaia's orbit (docs/physics.md): 340 000 km in the ecliptic, 90 000 km out of it, A_y / 3.187 along the
    Sun-Earth line, period 180 d, measured against the point L2 of the line observer."""
    lissajous = gaia_observer(eph, "lissajous-l2")
    offset = lissajous.state(MISSION)[0] - gaia_observer(eph, "sun-earth-line").state(MISSION)[0]
    x_e, x_s = eph.state("earth", MISSION)[0], eph.state("sun", MISSION)[0]
    u = (x_e - x_s) / np.linalg.norm(x_e - x_s, axis=-1, keepdims=True)
    side = np.cross(ECLIPTIC_POLE_ICRS, u)
    radial, inplane, pole = np.sum(offset * u, axis=-1), np.sum(offset * side, axis=-1), offset @ ECLIPTIC_POLE_ICRS
    assert np.abs(inplane).max() == pytest.approx(340_000.0, rel=1e-3)
    assert np.abs(pole).max() == pytest.approx(90_000.0, rel=1e-3)
    assert np.abs(radial).max() == pytest.approx(340_000.0 / 3.187, rel=1e-3)
    distance = np.linalg.norm(offset, axis=-1)
    assert 89_000.0 < distance.min() and distance.max() < 360_000.0
    crossings = MISSION[1:][np.diff(np.sign(inplane)) != 0]  # a zero every half period
    np.testing.assert_allclose(np.diff(crossings), 90.0, atol=0.6)
    np.testing.assert_allclose(lissajous.offset_from_l2(MISSION), np.stack([radial, inplane, pole], -1), atol=1e-6)


def test_the_earth_is_never_seen_in_front_of_the_sun_from_the_lissajous_orbit(eph):
    """Sun-Earth angle seen by the observer over the mission: 3.2-12.8 deg on the Lissajous orbit (90 000 km at
    1.6e6 km, 340 000 km at 1.5e6 km), below 0.01 deg on the Sun-Earth line (the Earth's signal a copy of the Sun's)."""
    lissajous = _sun_earth_angle_deg(eph, gaia_observer(eph, "lissajous-l2"), MISSION)
    line = _sun_earth_angle_deg(eph, gaia_observer(eph, "sun-earth-line"), MISSION)
    assert 3.0 < lissajous.min() < 3.4 and 12.0 < lissajous.max() < 13.5
    assert line.max() < 0.01


def test_lissajous_velocity_is_the_time_derivative(eph):
    obs = gaia_observer(eph)
    t = np.array([2456700.0, 2457100.3, 2457800.0])
    h = 1e-3
    numerical = (obs.state(t + h)[0] - obs.state(t - h)[0]) / (2 * h * 86400.0)
    np.testing.assert_allclose(obs.state(t)[1], numerical, atol=2e-5)
    speed = np.linalg.norm(obs.state(MISSION)[1], axis=-1)
    assert 29.0 < speed.min() and speed.max() < 32.0


def test_an_unknown_observer_is_refused(eph):
    with pytest.raises(ValueError, match="observer"):
        gaia_observer(eph, "halo")
