"""Star microlensing: a nearby star or binary as static point-mass deflectors far outside the Solar System.

A lens of mass M at distance D_L deflects a source at distance D_S (> D_L) seen at angle theta from it; in the
weak field (theta >> theta_E) the source's (major) image moves away from the lens by

    delta = theta_E^2 / theta,   theta_E^2 = (4 G M / c^2) (D_S - D_L) / (D_L D_S)

(Paczynski 1986, ApJ 304, 1; Dominik & Sahu 2000, ApJ 534, 213; the exact major image is at
theta_+ = (theta + sqrt(theta^2 + 4 theta_E^2)) / 2). GREM's monopole of a body at distance d, for a source at
infinity, is (2 m / d) cot(psi / 2) ~ 4 m / (d psi): the same law with D_S = infinity. A finite source distance
is the factor (1 - D_L / D_S) on the lens's GM, which is how `StarLens.deflectors` builds it. Each component
is static at its ICRS position (barycentric: the observer's parallactic motion is what makes the lensing vary
over the mission); its radius is set to 0 (a star's disc hides no source at the offsets studied).
"""

import functools
import json
from dataclasses import dataclass, field
from importlib import resources

import numpy as np

from core.physics import constants as const
from core.physics.grem.model import Deflector
from core.physics.grem.source import normal_triad
from core.vocabulary import STAR_LENS_NAMES  # noqa: F401  (re-exported: the names of the shipped lenses)

PARSEC_KM = const.AU_KM * 648_000.0 / np.pi  # IAU 2015 Resolution B2


def einstein_radius_rad(gm_km3_s2, lens_distance_km, source_distance_km=np.inf):
    """theta_E (rad) of a point lens of GM (km^3/s^2) at D_L for a source at D_S (km; infinity allowed)."""
    ratio = 0.0 if np.isinf(source_distance_km) else lens_distance_km / source_distance_km
    return np.sqrt(4 * gm_km3_s2 / const.C_KMS**2 * (1.0 - ratio) / lens_distance_km)


def major_image_shift_rad(theta_rad, theta_e_rad):
    """Shift (rad) of the major image of a point lens away from the lens, theta_+ - theta (exact)."""
    theta = np.asarray(theta_rad, dtype=float)
    return 0.5 * (np.sqrt(theta**2 + 4 * theta_e_rad**2) - theta)


def _sexagesimal(text):
    sign = -1.0 if text.strip().startswith("-") else 1.0
    a, b, c = (abs(float(v)) for v in text.split())
    return sign * (a + b / 60 + c / 3600)


@dataclass(frozen=True)
class StarLens:
    """A star or multiple star: components (name, ra_deg, dec_deg, mass_msun) at one distance (pc)."""

    name: str
    components: tuple  # ((label, ra_deg, dec_deg, mass_msun), ...)
    distance_pc: float
    source: dict = field(default_factory=dict, compare=False)

    @property
    def mass_msun(self):
        return float(sum(c[3] for c in self.components))

    def deflectors(self, source_distance_pc=np.inf):
        """One static Deflector per component, GM scaled by (1 - D_L / D_S) for a source at D_S (pc)."""
        if not source_distance_pc > self.distance_pc:
            raise ValueError(f"the source ({source_distance_pc} pc) must lie behind the lens ({self.distance_pc} pc)")
        factor = 1.0 - self.distance_pc / source_distance_pc
        out = []
        for label, ra_deg, dec_deg, mass_msun in self.components:
            position = normal_triad(np.radians(ra_deg), np.radians(dec_deg))[2] * self.distance_pc * PARSEC_KM
            several = len(self.components) > 1
            out.append(Deflector(name=f"{self.name}-{label}" if several else self.name,
                                 gm_km3_s2=const.GM_KM3_S2["sun"] * mass_msun * factor, radius_km=0.0,
                                 state=functools.partial(static_state, position), group=self.name if several else ""))
        return tuple(out)


def static_state(position_km, t_jd):
    """A body at rest at `position_km` (BCRS): (x_km, v_kms) arrays (..., 3) at TDB JDs."""
    shape = np.shape(t_jd) + (3,)
    return np.broadcast_to(position_km, shape).copy(), np.zeros(shape)


@functools.cache
def shipped_star_lenses():
    """The shipped lenses (core/physics/data/star_lenses.json), dict name -> StarLens."""
    data = json.loads(resources.files("core.physics").joinpath("data/star_lenses.json").read_text())
    return {name: StarLens(name, tuple((label, 15 * _sexagesimal(c["ra_hms"]), _sexagesimal(c["dec_dms"]),
                                        float(c["mass_msun"])) for label, c in lens["components"].items()),
                           1000.0 / float(lens["parallax_mas"]), lens["source"])
            for name, lens in data["lenses"].items()}

