"""The Gaia-like observer: a BCRS orbit near the Sun-Earth L2 point (docs/physics.md, section Observer).

The L2 point is x_L2 = x_E + 1.5e6 km * <x_E - x_Sun>. Two observers (`OBSERVERS`):

* "lissajous-l2" (the default, `DEFAULT_OBSERVER`): x_L2 plus a Lissajous-type libration with Gaia's published
  size, in the frame (u = <x_E - x_Sun>, s = pole x u, pole = the ecliptic pole):

      x_o = x_L2 - A_x cos(phi) u + A_y sin(phi) s + A_z cos(phi) pole,   phi = 2 pi (t - t0) / P,

  A_y = 340 000 km in the ecliptic and A_z = 90 000 km out of it, P = 180 d (Gaia Collaboration, Prusti et al.
  2016, A&A 595, A1: a Lissajous-type orbit around L2 of typically 340 000 km x 90 000 km, period about 180 d),
  A_x = A_y / 3.187 along the Sun-Earth line (the in-plane ellipse of the linearised restricted three-body
  problem at the Sun-Earth L2, Richardson 1980, Celest. Mech. 22, 241), t0 = 2014-01-14 (Gaia entered its
  operational orbit). The in-plane and out-of-plane oscillations are a quarter period apart, so the observer
  is never on the Sun-Earth line: the Earth is seen 3.2-12.8 deg from the Sun.
* "sun-earth-line": the point x_L2 itself (the Earth seen in front of the Sun; the runs shipped before the
  Lissajous default were computed with it).

The velocity is the exact time derivative of each expression (|v| ~ 29.5-31.5 km/s).
"""

import numpy as np

from core.physics.constants import JD_J2000, L2_DISTANCE_KM, OBLIQUITY_J2000_RAD, SECONDS_PER_DAY

# ICRS unit vector of the ecliptic north pole (J2000 obliquity).
ECLIPTIC_POLE_ICRS = np.array([0.0, -np.sin(OBLIQUITY_J2000_RAD), np.cos(OBLIQUITY_J2000_RAD)])

OBSERVERS = ("lissajous-l2", "sun-earth-line")
DEFAULT_OBSERVER = "lissajous-l2"
# Gaia's orbit about L2 (see the module docstring for the sources).
GAIA_AMPLITUDE_INPLANE_KM = 340_000.0
GAIA_AMPLITUDE_POLE_KM = 90_000.0
L2_INPLANE_AXIS_RATIO = 3.187  # A_y / A_x of the linearised in-plane libration at the Sun-Earth L2
GAIA_LISSAJOUS_PERIOD_DAYS = 180.0
GAIA_LISSAJOUS_T0_JD = 2456671.5  # 2014-01-14 0h TDB


class GaiaLikeObserver:
    """Observer at `distance_km` beyond the Earth on the Sun-Earth line, plus an optional Lissajous term:
    amplitudes (in the ecliptic perpendicular to the Sun-Earth line, along the ecliptic pole) and
    `radial_amplitude_km` along the line, km; one period (days) and epoch of zero phase (TDB JD).
    With no amplitudes it is the "sun-earth-line" observer; `gaia_observer` builds the named ones."""

    def __init__(self, eph, distance_km=L2_DISTANCE_KM, lissajous_amplitude_km=(0.0, 0.0),
                 lissajous_period_days=180.0, lissajous_t0_jd=JD_J2000, radial_amplitude_km=0.0):
        self.eph = eph
        self.distance_km = float(distance_km)
        self.lissajous_amplitude_km = tuple(float(a) for a in lissajous_amplitude_km)
        self.radial_amplitude_km = float(radial_amplitude_km)
        self.lissajous_period_days = float(lissajous_period_days)
        self.lissajous_t0_jd = float(lissajous_t0_jd)

    def state(self, t_jd):
        """BCRS position (km) and velocity (km/s) at TDB Julian dates, arrays (..., 3)."""
        x_e, v_e = self.eph.state("earth", t_jd)
        x_s, v_s = self.eph.state("sun", t_jd)
        r = x_e - x_s
        v_r = v_e - v_s
        r_norm = np.linalg.norm(r, axis=-1, keepdims=True)
        u = r / r_norm
        du = (v_r - np.sum(u * v_r, axis=-1, keepdims=True) * u) / r_norm
        x = x_e + self.distance_km * u
        v = v_e + self.distance_km * du
        if any(self.lissajous_amplitude_km) or self.radial_amplitude_km:
            x_l, v_l = self._lissajous(np.asarray(t_jd, dtype=float), u, du)
            x, v = x + x_l, v + v_l
        return x, v

    def offset_from_l2(self, t_jd):
        """The libration (x_o - x_L2) in the rotating frame: (along u, along s, along the pole), km, (..., 3)."""
        x_e, _ = self.eph.state("earth", t_jd)
        x_s, _ = self.eph.state("sun", t_jd)
        u = (x_e - x_s) / np.linalg.norm(x_e - x_s, axis=-1, keepdims=True)
        d = self.state(t_jd)[0] - (x_e + self.distance_km * u)
        side = np.cross(ECLIPTIC_POLE_ICRS, u)
        return np.stack([np.sum(d * u, axis=-1), np.sum(d * side, axis=-1), d @ ECLIPTIC_POLE_ICRS], axis=-1)

    def _lissajous(self, t_jd, u, du):
        a_inplane, a_pole = self.lissajous_amplitude_km
        a_radial = self.radial_amplitude_km
        omega = 2 * np.pi / (self.lissajous_period_days * SECONDS_PER_DAY)  # rad/s
        phase = (omega * (t_jd - self.lissajous_t0_jd) * SECONDS_PER_DAY)[..., None]
        side = np.cross(ECLIPTIC_POLE_ICRS, u)  # in the ecliptic, perpendicular to the Sun-Earth line
        d_side = np.cross(ECLIPTIC_POLE_ICRS, du)
        sin, cos = np.sin(phase), np.cos(phase)
        x = -a_radial * cos * u + a_inplane * sin * side + a_pole * cos * ECLIPTIC_POLE_ICRS
        v = (a_radial * (omega * sin * u - cos * du) + a_inplane * (omega * cos * side + sin * d_side)
             - a_pole * omega * sin * ECLIPTIC_POLE_ICRS)
        return x, v


def gaia_observer(eph, name=DEFAULT_OBSERVER):
    """The named observer of `OBSERVERS` ("lissajous-l2": Gaia's orbit; "sun-earth-line": the point L2)."""
    if name == "sun-earth-line":
        return GaiaLikeObserver(eph)
    if name == "lissajous-l2":
        return GaiaLikeObserver(eph, lissajous_amplitude_km=(GAIA_AMPLITUDE_INPLANE_KM, GAIA_AMPLITUDE_POLE_KM),
                                lissajous_period_days=GAIA_LISSAJOUS_PERIOD_DAYS,
                                lissajous_t0_jd=GAIA_LISSAJOUS_T0_JD,
                                radial_amplitude_km=GAIA_AMPLITUDE_INPLANE_KM / L2_INPLANE_AXIS_RATIO)
    raise ValueError(f"observer must be one of {', '.join(OBSERVERS)}, got {name!r}")
