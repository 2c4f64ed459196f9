"""Minor bodies as deflectors: two-body (Keplerian) orbits about the Sun from heliocentric osculating elements.

The shipped bodies (`core/physics/data/minor_bodies.json`: Ceres, Pallas, Hygiea, each number with its JPL
Horizons / SBDB source) and any user body given by GM and elements become `Deflector`s whose BCRS state is the
Sun's (from the ephemeris) plus the Keplerian heliocentric state

    E - e sin E = M = M0 + n (t - t0),  n = sqrt(mu / a^3),
    r_pf = a (cos E - e, sqrt(1 - e^2) sin E, 0),  v_pf = a n / (1 - e cos E) (-sin E, sqrt(1 - e^2) cos E, 0),
    r_ecl = R3(-Omega) R1(-i) R3(-omega) r_pf,  r_ICRS = R1(-eps) r_ecl,

with mu the Sun's GM and eps the obliquity the elements were published with (Horizons: IAU76 84381.448").
Accuracy of the two-body choice (docs/selection.md, measured in tests/core/physics/test_minor_bodies.py against
Horizons positions of the full integration): the planets' perturbations grow the position error roughly
quadratically with |t - t0|, ~1e-4 au after 1 yr and ~1e-2 au after 5-10 yr for main-belt bodies. That is far
below what moves an asteroid's deflection statistics (a cap of 0.1 uas around Ceres is ~5" wide), though it
decides *which* sources are hit. Times are TDB JDs.
"""

import functools
import json
from dataclasses import dataclass, field
from importlib import resources

import numpy as np

from core.physics import constants as const
from core.physics.ephemeris import Ephemeris, UnknownBodyError
from core.physics.grem.model import Deflector
from core.vocabulary import MINOR_BODY_NAMES  # noqa: F401  (re-exported: the names of the shipped bodies)

# Newton iterations of Kepler's equation from E0 = M + e sin M: quadratic convergence, < 1e-15 rad for e < 0.9.
KEPLER_ITERATIONS = 12


@dataclass(frozen=True)
class OsculatingElements:
    """Heliocentric osculating elements in the ecliptic and equinox of J2000 (au, deg, TDB JD; elliptic only).

    `mu_au3_d2` is the Sun's GM the elements are osculating with, `obliquity_arcsec` the obliquity of their
    ecliptic with respect to the ICRF x-y plane.
    """

    epoch_jd: float
    a_au: float
    e: float
    i_deg: float
    node_deg: float
    peri_deg: float
    mean_anomaly_deg: float
    mu_au3_d2: float
    obliquity_arcsec: float

    def __post_init__(self):
        if not (self.a_au > 0 and 0 <= self.e < 1):
            raise ValueError(f"elliptic orbits only: need a_au > 0 and 0 <= e < 1, got a={self.a_au}, e={self.e}")

    @property
    def mean_motion_rad_day(self):
        return float(np.sqrt(self.mu_au3_d2 / self.a_au**3))

    def heliocentric_state(self, t_jd):
        """Heliocentric ICRS position (km) and velocity (km/s), arrays (..., 3), of the two-body orbit."""
        t = np.asarray(t_jd, dtype=float)
        n = self.mean_motion_rad_day
        m = np.radians(self.mean_anomaly_deg) + n * (t - self.epoch_jd)
        e = self.e
        ecc = m + e * np.sin(m)
        for _ in range(KEPLER_ITERATIONS):
            ecc = ecc - (ecc - e * np.sin(ecc) - m) / (1.0 - e * np.cos(ecc))
        cos_e, sin_e, root = np.cos(ecc), np.sin(ecc), np.sqrt(1.0 - e * e)
        rate = n / (1.0 - e * cos_e)  # dE/dt, rad/day
        zero = np.zeros_like(cos_e)
        r_pf = self.a_au * np.stack([cos_e - e, root * sin_e, zero], axis=-1)
        v_pf = self.a_au * rate[..., None] * np.stack([-sin_e, root * cos_e, zero], axis=-1)
        rotation = self.perifocal_to_icrs()
        return r_pf @ rotation.T * const.AU_KM, v_pf @ rotation.T * (const.AU_KM / const.SECONDS_PER_DAY)

    def perifocal_to_icrs(self):
        """The 3x3 rotation R1(-eps) R3(-Omega) R1(-i) R3(-omega) from the perifocal frame to the ICRS."""
        node, inc, peri = np.radians([self.node_deg, self.i_deg, self.peri_deg])
        eps = self.obliquity_arcsec * const.ARCSEC
        return _rot_x(-eps) @ _rot_z(-node) @ _rot_x(-inc) @ _rot_z(-peri)


def _rot_x(angle_rad):
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]])


def _rot_z(angle_rad):
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class MinorBody:
    """A minor body: name, GM (km^3/s^2), radius (km), osculating elements and where each number comes from."""

    name: str
    gm_km3_s2: float
    radius_km: float
    elements: OsculatingElements
    source: dict = field(default_factory=dict, compare=False)

    def deflector(self, eph):
        """The Deflector: BCRS state = the ephemeris Sun + the two-body heliocentric state."""
        def state(t_jd):
            x_sun, v_sun = eph.state("sun", t_jd)
            x_h, v_h = self.elements.heliocentric_state(t_jd)
            return x_sun + x_h, v_sun + v_h

        return Deflector(name=self.name, gm_km3_s2=self.gm_km3_s2, radius_km=self.radius_km, state=state)


def _read_data():
    return json.loads(resources.files("core.physics").joinpath("data/minor_bodies.json").read_text())


@functools.cache
def shipped_frame():
    """(sun_gm_au3_d2, obliquity_arcsec) of the shipped elements."""
    frame = _read_data()["frame"]
    return float(frame["sun_gm_au3_d2"]), float(frame["obliquity_arcsec"])


def elements_from(values: dict):
    """OsculatingElements from a dict of epoch_jd, a_au, e, i_deg, node_deg, peri_deg, mean_anomaly_deg (the
    Sun's GM and the obliquity default to those of the shipped Horizons elements)."""
    mu, obliquity = shipped_frame()
    return OsculatingElements(**{"mu_au3_d2": mu, "obliquity_arcsec": obliquity, **values})


@functools.cache
def shipped_minor_bodies():
    """The shipped minor bodies, dict name -> MinorBody, in the order of the data file."""
    data = _read_data()
    return {name: MinorBody(name, float(body["gm_km3_s2"]), float(body["radius_km"]), elements_from(body["elements"]),
                            {**body["source"], "designation": body["designation"]})
            for name, body in data["bodies"].items()}


def spk_deflector(name, gm_km3_s2, radius_km, kernel_path, target, eph):
    """The Deflector of NAIF body `target` read from the SPK kernel at `kernel_path` (types 2, 3, 9), chained to
    the SSB through `eph` where the kernel stops (a small-body kernel usually gives the body relative to the
    Sun, 10). Raises UnknownBodyError naming what is missing."""
    kernel = Ephemeris(kernel_path)
    kernel.check_readable(target)
    _, center = kernel.links(target)
    if center != 0:
        eph.check_readable(center)
        if eph.links(center)[1] != 0:
            raise UnknownBodyError(f"{kernel.name} gives NAIF {target} relative to {center}, which {eph.name} does "
                                   "not chain to the solar-system barycentre")

    def state(t_jd):
        x, v = kernel.state(target, t_jd)
        if center == 0:
            return x, v
        x_center, v_center = eph.state(center, t_jd)
        return x + x_center, v + v_center

    return Deflector(name=name, gm_km3_s2=float(gm_km3_s2), radius_km=float(radius_km), state=state)
