import numpy as np

from core.physics.grem import ra_dec, retarded_position, solar_system_deflector
from core.physics.observer import GaiaLikeObserver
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
