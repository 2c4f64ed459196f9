"""Bodies read from SPK kernels: a type-2 kernel written with the NAIF layout (tests/core/physics/spk_file.py)
and read back by jplephem, chained to the barycentre through DE421 where the kernel stops."""

import numpy as np
import pytest

from core.physics.ephemeris import EphemerisRangeError, UnknownBodyError, default_ephemeris, default_kernel_path
from core.physics.minor_bodies import shipped_minor_bodies, spk_deflector
from tests.core.physics.spk_file import write_type2_kernel

CERES = shipped_minor_bodies()["ceres"]
START_JD, END_JD = 2456658.5, 2457023.5  # 2014


@pytest.fixture(scope="module")
def ceres_kernel(tmp_path_factory):
    path = tmp_path_factory.mktemp("spk") / "ceres.bsp"
    write_type2_kernel(path, lambda t: CERES.elements.heliocentric_state(t)[0], 2000001, 10, START_JD, END_JD)
    return path


def test_a_heliocentric_kernel_is_chained_through_the_ephemeris_sun(ceres_kernel):
    eph = default_ephemeris()
    deflector = spk_deflector("ceres-spk", CERES.gm_km3_s2, CERES.radius_km, ceres_kernel, 2000001, eph)
    t = np.random.default_rng(1).uniform(START_JD + 1, END_JD - 1, 2000)
    x, v = deflector.state(t)
    x_ref, v_ref = CERES.deflector(eph).state(t)
    assert np.max(np.abs(x - x_ref)) < 1e-3  # km: the Chebyshev fit and the Hermite grid
    assert np.max(np.abs(v - v_ref)) < 1e-6  # km/s (differentiated by jplephem)
    assert np.min(np.linalg.norm(x - eph.state("sun", t)[0], axis=1)) > 2e8  # heliocentric, not barycentric


def test_a_planetary_kernel_gives_the_body_as_the_ephemeris_does():
    eph = default_ephemeris()
    mars = spk_deflector("mars-again", 1.0, 0.0, default_kernel_path(), 499, eph)
    t = np.linspace(2456700.0, 2457000.0, 50)
    np.testing.assert_array_equal(mars.state(t)[0], eph.state("mars", t)[0])


def test_kernel_problems_are_named(ceres_kernel, tmp_path):
    eph = default_ephemeris()
    with pytest.raises(UnknownBodyError, match="no segment for NAIF code 2000004"):
        spk_deflector("vesta", 17.29, 0.0, ceres_kernel, 2000004, eph)
    unreadable = tmp_path / "type21.bsp"
    write_type2_kernel(unreadable, lambda t: CERES.elements.heliocentric_state(t)[0], 2000001, 10, START_JD,
                       START_JD + 40, data_type=21)
    with pytest.raises(UnknownBodyError, match="SPK type 21"):
        spk_deflector("ceres", 62.6, 0.0, unreadable, 2000001, eph)
    deflector = spk_deflector("ceres-spk", 62.6, 0.0, ceres_kernel, 2000001, eph)
    with pytest.raises(EphemerisRangeError, match="outside the span of ceres.bsp"):
        deflector.state(np.array([END_JD + 30]))
