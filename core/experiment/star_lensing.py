"""Star microlensing of one background source (`gaiarel lens`, POST /api/star-lensing; docs/selection.md).

A nearby star or binary (a shipped lens, core.physics.microlensing, or a user star) deflects a source at a
given offset and position angle from it (from the lens's mass-weighted centre) and at a given distance. Over
the mission the lens is static at its ICRS position (barycentric) and GREM's monopole, with the lens's GM scaled
by (1 - D_L / D_S), is evaluated from the Gaia-like observer, whose motion makes the lensing vary. The document
holds

* the deflection over the mission (east and north components and size, uas, on a uniform time grid) beside
  the point-lens shift theta_E^2 / theta at the mean offset;
* the errors of the five parameters the deflection causes when the fitting model leaves the lens out, from the
  analytic model (AL only, core.experiment.analytic) and from the solve with the attitude fixed (AL and AC,
  one 5x5 system, core.experiment.pipeline), on the scanning law's transits of the source (None where too
  few transits leave the five parameters undetermined).

The weak-field deflection (GREM) is valid for offsets much larger than the Einstein radius theta_E; within
WEAK_FIELD_FACTOR theta_E the document says so (the exact major-image shift is given beside it).
"""

import time
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from core.errors import FieldError
from core.experiment.analytic import analytic_errors
from core.experiment.config import ObservingPeriod, RunConfig, ScanningLawConstants, raise_field_errors
from core.experiment.pipeline import Setup, no_progress, refit_linear
from core.physics import constants as const
from core.physics.ephemeris import default_ephemeris
from core.physics.grem import RelativityModel, coordinate_direction, normal_triad, ra_dec, tangent_vectors
from core.physics.microlensing import (
    PARSEC_KM,
    StarLens,
    einstein_radius_rad,
    major_image_shift_rad,
    shipped_star_lenses,
)
from core.physics.observer import GaiaLikeObserver
from core.physics.vectors import dot, unit
from core.survey.catalog import Catalog
from core.survey.scanning import ScanningLaw
from core.survey.synthesis import ModelSet, state_grid
from core.survey.transits import find_transits
from core.survey.truth import observing_period
from core.vocabulary import PARAMETERS, STAR_LENS_NAMES

# Below this many Einstein radii the weak-field deflection is flagged (it exceeds the major-image shift by
# theta_E^2 / theta^2 relative, 11 % at 3 theta_E).
WEAK_FIELD_FACTOR = 3.0
MAX_OFFSET_DEG = 45.0
# A source closer than this to a component (from the barycentre, at the reference epoch) is refused: the
# point-mass deflection diverges there.
MIN_SEPARATION_ARCSEC = 1e-3


class UserStar(BaseModel):
    """A star as a static point lens: ICRS direction (deg), mass (solar masses) and distance (pc)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    name: str = Field("star", min_length=1, max_length=40, pattern=r"^[a-z0-9][a-z0-9-]*$")
    ra_deg: float = Field(ge=0, lt=360, description="ICRS right ascension, deg")
    dec_deg: float = Field(ge=-90, le=90, description="ICRS declination, deg")
    mass_msun: float = Field(gt=0, le=150, description="mass, solar masses")
    distance_pc: float = Field(gt=0.01, le=1e5, description="distance, pc")

    def lens(self) -> StarLens:
        return StarLens(self.name, (("", self.ra_deg, self.dec_deg, self.mass_msun),), self.distance_pc,
                        {"given": "by the user"})


class StarLensingConfig(ScanningLawConstants, ObservingPeriod):
    """One lens and one background source; defaults are the CLI's."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    lens: Literal[STAR_LENS_NAMES] = Field("alpha-cen", description="a shipped lens (ignored when star is given)")
    star: UserStar | None = Field(None, description="a user star instead of the shipped lens")
    offset_arcsec: float = Field(10.0, gt=0, le=MAX_OFFSET_DEG * 3600, description="angular distance of the "
                                 "source from the lens's mass-weighted centre at the reference epoch, arcsec "
                                 f"(<= {MAX_OFFSET_DEG:g} deg)")
    position_angle_deg: float = Field(0.0, ge=-360, le=360, description="position angle of the source from the "
                                      "lens, deg (north through east)")
    source_distance_pc: float | None = Field(None, gt=0, description="distance of the source, pc (null: infinity); "
                                             "its parallax is 1000 / distance mas")
    pmra_mas_yr: float = Field(0.0, ge=-1e4, le=1e4, description="the source's proper motion mu_alpha*, mas/yr")
    pmdec_mas_yr: float = Field(0.0, ge=-1e4, le=1e4, description="the source's proper motion mu_delta, mas/yr")
    sigma_ac_over_al: float = Field(5.0, ge=0.1, le=1000, description="sigma_AC / sigma_AL of the solve")
    step_days: float = Field(1.0, ge=0.01, le=100, description="step of the deflection series, days")

    @model_validator(mode="after")
    def _behind_the_lens(self):
        distance = self.lens_model().distance_pc
        if self.source_distance_pc is not None and self.source_distance_pc <= distance:
            reason = f"the source must lie behind the lens ({distance:.6g} pc), got {self.source_distance_pc:g} pc"
            raise_field_errors(type(self).__name__, [("source_distance_pc", reason)], self)
        return self

    def lens_model(self) -> StarLens:
        return self.star.lens() if self.star is not None else shipped_star_lenses()[self.lens]

    @property
    def source_distance(self):
        return np.inf if self.source_distance_pc is None else self.source_distance_pc


def lens_centre(lens: StarLens):
    """The mass-weighted mean direction of the components (unit, ICRS)."""
    return unit(sum(m * normal_triad(np.radians(ra), np.radians(dec))[2] for _, ra, dec, m in lens.components))


def source_direction(centre, offset_rad, position_angle_rad):
    """The direction offset_rad from `centre` at a position angle (north through east), unit ICRS."""
    e_alpha, e_delta, _ = normal_triad(*_ra_dec(centre))
    towards = np.cos(position_angle_rad) * e_delta + np.sin(position_angle_rad) * e_alpha
    return np.cos(offset_rad) * centre + np.sin(offset_rad) * towards


def _ra_dec(u):
    """(ra, dec) rad of one unit vector, as floats."""
    return tuple(map(float, ra_dec(u)))


def point_lens_shift_uas(lens: StarLens, direction, source_distance_pc):
    """(east, north) uas: the summed major-image shifts of the components (theta_+ - theta, away from each) of a
    source in `direction` seen from the barycentre, and the smallest separation over Einstein radius.
    FieldError at offset_arcsec when the source is within MIN_SEPARATION_ARCSEC of a component."""
    e_alpha, e_delta, _ = normal_triad(*_ra_dec(direction))
    shift, closest = np.zeros(3), np.inf
    for label, ra_deg, dec_deg, mass_msun in lens.components:
        towards = normal_triad(np.radians(ra_deg), np.radians(dec_deg))[2]
        away = towards - direction * dot(towards, direction)
        theta = float(np.arctan2(np.linalg.norm(away), dot(towards, direction)))
        if theta < MIN_SEPARATION_ARCSEC * const.ARCSEC:
            component = f"{lens.name} {label}".strip()
            raise FieldError("offset_arcsec", f"the source lies {theta / const.ARCSEC:.3g}\" from {component}; it "
                             f"must be at least {MIN_SEPARATION_ARCSEC:g}\" from every component")
        theta_e = einstein_radius_rad(const.GM_KM3_S2["sun"] * mass_msun, lens.distance_pc * PARSEC_KM,
                                      source_distance_pc * PARSEC_KM)
        shift -= major_image_shift_rad(theta, theta_e) * away / np.linalg.norm(away)
        closest = min(closest, theta / theta_e)
    return float(dot(shift, e_alpha) / const.UAS), float(dot(shift, e_delta) / const.UAS), closest


def deflection_series(lensing: RelativityModel, catalog: Catalog, epoch_jd, t_jd, observer):
    """(east, north): the lens's deflection n - k (uas) of the one source of `catalog`, seen from the observer at
    t_jd, on the e_alpha, e_delta of its direction."""
    x_obs, _ = observer.state(t_jd)
    k = coordinate_direction(catalog.ra_rad[0], catalog.dec_rad[0], catalog.parallax_mas[0], catalog.pmra_mas_yr[0],
                             catalog.pmdec_mas_yr[0], epoch_jd, t_jd, x_obs)
    dn = sum(lensing.deflection_terms(k, t_jd, x_obs).values())
    e_alpha, e_delta = tangent_vectors(k)
    return dot(dn, e_alpha) / const.UAS, dot(dn, e_delta) / const.UAS


def run_star_lensing(config: StarLensingConfig, progress=None) -> dict:
    """The deflection over the mission and the errors of the analytic model and the solve (see the module)."""
    progress = progress or no_progress
    started = time.perf_counter()
    eph = default_ephemeris()
    start_jd, end_jd = observing_period(config)
    epoch_jd = 0.5 * (start_jd + end_jd)
    lens, source_distance = config.lens_model(), config.source_distance
    lensing = RelativityModel(deflectors=lens.deflectors(source_distance), quadrupoles=False)
    centre = lens_centre(lens)
    direction = source_direction(centre, config.offset_arcsec * const.ARCSEC, np.radians(config.position_angle_deg))
    point_east, point_north, closest = point_lens_shift_uas(lens, direction, source_distance)  # refuses theta ~ 0
    ra, dec = _ra_dec(direction)
    parallax_mas = 0.0 if np.isinf(source_distance) else 1000.0 / source_distance
    catalog = Catalog("lensed source", [1], [ra], [dec], [parallax_mas], [config.pmra_mas_yr], [config.pmdec_mas_yr])
    observer = GaiaLikeObserver(eph)

    progress("deflection", 0.0)
    t_grid = np.arange(start_jd, end_jd + 0.5 * config.step_days, config.step_days)
    east, north = deflection_series(lensing, catalog, epoch_jd, t_grid, observer)
    theta_e = einstein_radius_rad(const.GM_KM3_S2["sun"] * lens.mass_msun, lens.distance_pc * PARSEC_KM,
                                  source_distance * PARSEC_KM)

    progress("transits", 0.0)
    law = ScanningLaw(start_jd, end_jd, **config.law_constants())
    transits = find_transits(law, catalog.unit_vectors(), start_jd, end_jd)
    truth = catalog.parameters_at(epoch_jd)
    progress("analytic", 0.0)
    parts = [analytic_errors(truth, transits.source_index, transits.t_jd, transits.theta_rad, d, observer)
             for d in lensing.deflectors]
    analytic = sum(part.errors_uas for part in parts)[0] if bool(parts[0].solvable[0]) else None
    progress("solve", 0.0)
    solve = fixed_attitude_errors(config, catalog, truth, law, lensing, start_jd, end_jd, eph)
    progress("done", 1.0)
    size = np.hypot(east, north)
    return {
        "config": config.model_dump(mode="json"),
        "lens": {"name": lens.name, "distance_pc": lens.distance_pc, "mass_msun": lens.mass_msun,
                 "components": [{"label": label, "ra_deg": r, "dec_deg": d, "mass_msun": m}
                                for label, r, d, m in lens.components],
                 "einstein_radius_arcsec": float(theta_e / const.ARCSEC),
                 "centre_ra_deg": float(np.degrees(_ra_dec(centre)[0])),
                 "centre_dec_deg": float(np.degrees(_ra_dec(centre)[1]))},
        "source": {"ra_deg": float(np.degrees(ra)), "dec_deg": float(np.degrees(dec)), "parallax_mas": parallax_mas,
                   "distance_pc": None if np.isinf(source_distance) else source_distance,
                   "offset_arcsec": config.offset_arcsec, "n_transits": int(transits.t_jd.size)},
        "point_lens_shift_uas": {"east": point_east, "north": point_north},
        "weak_field": bool(closest >= WEAK_FIELD_FACTOR),
        "closest_component_einstein_radii": closest,
        "deflection": {"min_uas": float(size.min()), "max_uas": float(size.max()),
                       "mean_east_uas": float(east.mean()), "mean_north_uas": float(north.mean()),
                       "variation_uas": float(np.hypot(np.ptp(east), np.ptp(north)))},
        "series": {"t_jd": t_grid.tolist(), "east_uas": east.tolist(), "north_uas": north.tolist()},
        "errors": {"analytic": _named(analytic), "solve": _named(solve)},
        "timings_s": {"total": round(time.perf_counter() - started, 3)},
    }


def _named(errors):
    """{parameter: error} (uas, uas/yr), or None for a source too poorly observed to be solved."""
    return None if errors is None else dict(zip(PARAMETERS, map(float, errors), strict=True))


def fixed_attitude_errors(config, catalog, truth, law, lensing, start_jd, end_jd, eph):
    """The source's five errors (uas, uas/yr) from the solve with the attitude fixed: observations of FULL plus
    the lens fitted with FULL (AL and AC weighted as in the solve); None when the source cannot be solved."""
    full = RelativityModel.full(eph)
    models = ModelSet.of([full.with_deflectors(*lensing.deflectors), full], start_jd, end_jd, eph)
    run = RunConfig(start=config.start, end=config.end, **config.law_constants(), sources=1, missing=[],
                    fix_attitude=True, sigma_ac_over_al=config.sigma_ac_over_al, observer="sun-earth-line")
    setup = Setup(run, start_jd, end_jd, catalog, truth, law, state_grid(GaiaLikeObserver(eph).state, start_jd,
                                                                          end_jd, eph),
                  models, np.zeros(0, dtype=np.int64), np.zeros(1, dtype=np.int64))
    refits = refit_linear(setup, [1.0])
    return refits.errors_uas[0, 0] if bool(refits.solvable[0]) else None
