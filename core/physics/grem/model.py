"""`RelativityModel`: which relativistic effects predict an observed direction, and the prediction itself.

The FULL model (`RelativityModel.full(eph)`) has the monopoles of the ten default bodies (with retarded
time), the J2 quadrupoles of the four giant planets and the special-relativistic aberration. Truncated models
come from `.without(effect, ...)` with effects named as in `EFFECTS`; extra (fictitious) bodies from
`.with_deflector(...)`. Models are immutable; two models of one experiment are independent objects.
"""

from dataclasses import dataclass, field, replace
from collections.abc import Callable

import numpy as np

from core.physics import constants as const
from core.physics.ephemeris import FictitiousBody, default_ephemeris
from core.physics.grem.aberration import classical_aberration, relativistic_aberration
from core.physics.grem.deflection import monopole_deflection, occulted, quadrupole_deflection
from core.physics.grem.source import normal_triad
from core.physics.vectors import norm
from core.vocabulary import CHUNK_ROWS, DEFAULT_BODIES, EFFECTS  # noqa: F401  (the effects a model can leave out)


@dataclass(frozen=True)
class Deflector:
    """A deflecting body: name, GM (km^3/s^2), radius (km), BCRS state function t_jd -> (x_km, v_kms), optional J2.

    `group` names the body a component belongs to (a binary star's 'alpha-cen' for 'alpha-cen-A'); '' for a body
    of its own. `RelativityModel.without(group)` removes every component."""

    name: str
    gm_km3_s2: float
    radius_km: float
    state: Callable = field(repr=False, compare=False)
    j2: float = 0.0
    j2_radius_km: float = 0.0
    pole: tuple = (0.0, 0.0, 1.0)
    group: str = ""

    @property
    def body(self):
        """The body this deflector stands for: its group, or its own name."""
        return self.group or self.name


def _pole_vector(body):
    ra_deg, dec_deg = const.POLE_RA_DEC_DEG[body]
    return tuple(normal_triad(np.radians(ra_deg), np.radians(dec_deg))[2])


def solar_system_deflector(eph, body):
    """The Deflector of an ephemeris body with the constants of core.physics.constants."""
    return Deflector(
        name=body,
        gm_km3_s2=const.GM_KM3_S2[body],
        radius_km=const.RADIUS_EQ_KM[body],
        state=lambda t_jd, _b=body: eph.state(_b, t_jd),
        j2=const.J2.get(body, 0.0),
        j2_radius_km=const.J2_REFERENCE_RADIUS_KM.get(body, 0.0),
        pole=_pole_vector(body) if body in const.J2 else (0.0, 0.0, 1.0),
    )


def retarded_position(deflector, t_jd, x_obs_km, iterations=2, linear_steps=3):
    """Body position (km, (..., 3)) at the retarded time t_r = t - |x_o(t) - x_B(t_r)|/c.

    `iterations` ephemeris evaluations (the first at t, giving the light time to start from), then
    `linear_steps` fixed-point steps on x_B(t_r0) + v_B(t_r0) (t_r - t_r0), each cheap and each shrinking the
    error of t_r by ~v/c; with the defaults the error in t_r is < 1e-9 s for every Solar-System body.
    """
    t = np.asarray(t_jd, dtype=float)
    x_b, v_b = deflector.state(t)
    t_eval = t
    for _ in range(iterations - 1):
        t_eval = t - norm(x_b - x_obs_km) / const.C_KMS / const.SECONDS_PER_DAY
        x_b, v_b = deflector.state(t_eval)
    x_r = x_b
    for _ in range(linear_steps):
        t_r = t - norm(x_r - x_obs_km) / const.C_KMS / const.SECONDS_PER_DAY
        x_r = x_b + v_b * ((t_r - t_eval) * const.SECONDS_PER_DAY)[..., None]
    return x_r


@dataclass(frozen=True)
class RelativityModel:
    """A configuration of GREM: deflecting bodies, quadrupoles and aberration switches."""

    deflectors: tuple = ()
    quadrupoles: bool = True
    relativistic_aberration: bool = True
    retarded_time: bool = True

    @classmethod
    def full(cls, eph=None):
        """The FULL model: ten monopoles, giant-planet quadrupoles, relativistic aberration."""
        eph = eph or default_ephemeris()
        return cls(deflectors=tuple(solar_system_deflector(eph, b) for b in DEFAULT_BODIES))

    @property
    def body_names(self):
        return tuple(d.name for d in self.deflectors)

    @property
    def effects(self):
        """The effects this model contains, named as in EFFECTS (extra bodies by their names, a multiple star by
        its group)."""
        bodies = tuple(dict.fromkeys(d.body for d in self.deflectors))
        return bodies + (("quadrupoles",) if self.quadrupoles else ()) + (
            ("relativistic-aberration",) if self.relativistic_aberration else ())

    def without(self, *effects):
        """A copy with the named effects removed; unknown or absent names raise ValueError."""
        model = self
        for effect in effects:
            if effect == "quadrupoles":
                model = replace(model, quadrupoles=False)
            elif effect == "relativistic-aberration":
                model = replace(model, relativistic_aberration=False)
            elif effect in model.body_names or effect in (d.group for d in model.deflectors):
                model = replace(model, deflectors=tuple(d for d in model.deflectors if effect not in (d.name, d.group)))
            else:
                raise ValueError(f"unknown effect {effect!r}; valid: {', '.join(self.effects)}")
        return model

    def with_deflectors(self, *deflectors):
        """A copy with these Deflectors appended; a name already in the model raises ValueError."""
        for deflector in deflectors:
            if deflector.name in self.body_names:
                raise ValueError(f"a deflector named {deflector.name!r} is already in the model")
        return replace(self, deflectors=self.deflectors + tuple(deflectors))

    def with_deflector(self, name, gm_km3_s2, position_km, velocity_kms=(0.0, 0.0, 0.0),
                       t_ref_jd=const.JD_J2000, radius_km=0.0):
        """A copy with an extra fictitious body at a BCRS position (km) at t_ref, moving uniformly (km/s)."""
        if not gm_km3_s2 > 0:
            raise ValueError(f"GM of {name!r} must be positive, got {gm_km3_s2}")
        body = FictitiousBody(name, float(gm_km3_s2), tuple(position_km), tuple(velocity_kms), float(t_ref_jd))
        return self.with_deflectors(Deflector(name=name, gm_km3_s2=float(gm_km3_s2), radius_km=float(radius_km),
                                              state=body.state))

    def body_positions(self, t_jd, x_obs_km):
        """Observer -> body vectors x_B(t_r) - x_o (km) for every deflector, list of (..., 3)."""
        iterations = 2 if self.retarded_time else 1
        out = []
        for d in self.deflectors:
            if self.retarded_time:
                x_b = retarded_position(d, t_jd, x_obs_km, iterations)
            else:
                x_b = d.state(t_jd)[0]
            out.append(x_b - x_obs_km)
        return out

    def deflection_terms(self, k, t_jd, x_obs_km):
        """Per-body deflection vectors (rad), dict name -> (..., 3), monopole plus quadrupole when on."""
        terms = {}
        for d, x_ob in zip(self.deflectors, self.body_positions(t_jd, x_obs_km), strict=True):
            dn = monopole_deflection(k, x_ob, d.gm_km3_s2)
            if self.quadrupoles and d.j2:
                dn = dn + quadrupole_deflection(k, x_ob, d.gm_km3_s2, d.j2, d.j2_radius_km, d.pole)
            terms[d.name] = dn
        return terms

    def _light_direction_block(self, k, t_jd, x_obs_km):
        n = k.copy()
        for dn in self.deflection_terms(k, t_jd, x_obs_km).values():
            n += dn
        return n / norm(n)[..., None]

    def _observed_direction_block(self, k, t_jd, x_obs_km, v_obs_kms):
        n = self._light_direction_block(k, t_jd, x_obs_km)
        aberrate = relativistic_aberration if self.relativistic_aberration else classical_aberration
        return aberrate(n, v_obs_kms)

    def light_direction(self, k, t_jd, x_obs_km):
        """Light-ray direction n at the observer (unit, (N, 3)): k plus the deflection of every body."""
        return _chunked(self._light_direction_block, k, t_jd, x_obs_km)

    def observed_direction(self, k, t_jd, x_obs_km, v_obs_kms):
        """Observed (proper) direction s (unit, (N, 3)): n aberrated with the observer's BCRS velocity."""
        return _chunked(self._observed_direction_block, k, t_jd, x_obs_km, v_obs_kms)

    def occulted(self, k, t_jd, x_obs_km):
        """True where a ray passes behind the disc of any deflector of the model (such data are unobservable)."""
        mask = np.zeros(np.broadcast_shapes(np.shape(k)[:-1], np.shape(t_jd)), dtype=bool)
        for d, x_ob in zip(self.deflectors, self.body_positions(t_jd, x_obs_km), strict=True):
            if d.radius_km > 0:
                mask |= occulted(k, x_ob, d.radius_km)
        return mask


def _chunked(block, k, t_jd, *vectors):
    """Apply `block` to broadcast inputs in blocks of CHUNK_ROWS rows, so memory stays bounded."""
    t = np.asarray(t_jd, dtype=float)
    shape = np.broadcast_shapes(np.shape(k)[:-1], t.shape, *(np.shape(v)[:-1] for v in vectors))
    k = np.broadcast_to(k, shape + (3,)).reshape(-1, 3)
    t = np.broadcast_to(t, shape).reshape(-1)
    vectors = [np.broadcast_to(v, shape + (3,)).reshape(-1, 3) for v in vectors]
    out = np.empty((t.size, 3))
    for lo in range(0, t.size, CHUNK_ROWS):
        hi = lo + CHUNK_ROWS
        out[lo:hi] = block(k[lo:hi], t[lo:hi], *(v[lo:hi] for v in vectors))
    return out.reshape(shape + (3,))
