"""The cross section of a deflector: 2 m_B / |x_oB(t)| over a mission, and the fraction of the sky and of a
catalogue whose deflection exceeds a level at least once (docs/selection.md, section Cross section).

The monopole deflection of a source at angle psi from the body is (2 m_B / d) cot(psi / 2), d = |x_oB|, so it
exceeds a level L exactly inside the cap

    psi <= psi_L(t) = 2 arctan(2 m_B / (L d(t)))

around the body's direction e_oB(t) (seen from the observer, retarded time). A direction l exceeds L at least
once when l . e_oB(t) >= cos psi_L(t) at some t. That test is evaluated exactly on a uniform time grid fine
enough that the cap moves by at most a quarter of its radius per step (the union of the grid's caps then
misses < 1 % of the band's width), at the catalogue's sources and at the centres of an equal-area HEALPix
grid whose pixels are at most half the smallest cap radius (healpy.query_disc finds the pixels of each cap).
Where that would need more than MAX_NODES nodes or nside MAX_NSIDE the result is flagged `resolved: false` and
the swept-band area

    A_band = int 2 sin(psi_L) |d e_oB / dt| dt  (+ the first cap)

serves as the estimate (an upper bound: it counts the overlaps of retrograde loops twice).
"""

import functools
import math
from dataclasses import replace
from typing import Literal

import healpy as hp
import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from core.experiment.scenarios import PRESET_NAMES, PRESETS
from core.experiment.config import UserBody
from core.experiment.selection import CANDIDATE_NAMES, SelectionConfig, candidate_deflectors
from core.physics import constants as const
from core.physics.ephemeris import default_ephemeris
from core.physics.grem import RelativityModel
from core.physics.microlensing import static_state
from core.physics.observer import GaiaLikeObserver
from core.physics.vectors import norm
from core.survey.catalog import load_catalog

MAX_NODES = 50_000
LEVEL_UAS_RANGE = (1e-6, 1e7)  # up to 10 arcsec
MAX_NSIDE = 2048
MIN_NSIDE = 16
COARSE_NODES_PER_DAY = 1.0
SERIES_POINTS = 500


def ever_inside_pixels(nside, centres, radius_rad):
    """Boolean map (npix,): pixel centres within radius_g of centre_g for some node g (healpy.query_disc)."""
    touched = np.zeros(hp.nside2npix(nside), dtype=bool)
    for centre, radius in zip(centres, radius_rad, strict=True):
        touched[hp.query_disc(nside, centre, radius)] = True
    return touched


def ever_inside(directions, nside, centres, radius_rad):
    """For each direction (n, 3): True if within radius_g of centre_g for some node g; the candidates of each node
    are the directions in the pixels its disc overlaps (query_disc inclusive), each tested exactly."""
    directions = np.asarray(directions, dtype=float)
    pixel = hp.vec2pix(nside, *directions.T)
    order = np.argsort(pixel, kind="stable")
    sorted_pixel = pixel[order]
    cos_radius = np.cos(radius_rad)
    out = np.zeros(len(directions), dtype=bool)
    for centre, radius, cos_r in zip(centres, radius_rad, cos_radius, strict=True):
        pixels = hp.query_disc(nside, centre, radius, inclusive=True)
        lo, hi = np.searchsorted(sorted_pixel, pixels), np.searchsorted(sorted_pixel, pixels, side="right")
        if not np.any(hi > lo):
            continue
        candidates = order[np.concatenate([np.arange(a, b) for a, b in zip(lo, hi, strict=True) if b > a])]
        out[candidates[directions[candidates] @ centre >= cos_r]] = True
    return out


def body_track(deflector, observer, t_jd):
    """(e_oB unit (T, 3), d km (T,)) of the body seen from the observer at the retarded time."""
    x_ob = RelativityModel(deflectors=(deflector,)).body_positions(t_jd, observer.state(t_jd)[0])[0]
    d = norm(x_ob)
    return x_ob / d[:, None], d


def cap_radius_rad(gm_km3_s2, d_km, level_uas):
    """psi_L = 2 arctan(2 m / (L d)) (rad): where the monopole deflection is >= level_uas."""
    two_m_over_d = 2 * gm_km3_s2 / const.C_KMS**2 / np.asarray(d_km)
    return 2 * np.arctan(two_m_over_d / (level_uas * const.UAS))


def _uniform_grid(t_start_jd, t_end_jd, n):
    return t_start_jd + (np.arange(n) + 0.5) * ((t_end_jd - t_start_jd) / n)


def cross_section(deflector, observer, t_start_jd, t_end_jd, level_uas, directions=None):
    """The cross-section document of one deflector over [t_start, t_end] (TDB JD) at `level_uas`.

    `directions` (N, 3), e.g. a catalogue's unit vectors, give `catalog_fraction`; the sky fraction uses the
    HEALPix centres. Series (2 m / d in uas, psi_L in deg) are returned at SERIES_POINTS times for plots.
    """
    span_days = t_end_jd - t_start_jd
    coarse_t = _uniform_grid(t_start_jd, t_end_jd, max(int(span_days * COARSE_NODES_PER_DAY), 8))
    e_coarse, d_coarse = body_track(deflector, observer, coarse_t)
    psi_coarse = cap_radius_rad(deflector.gm_km3_s2, d_coarse, level_uas)
    rate_rad_day = np.arccos(np.clip(np.sum(e_coarse[1:] * e_coarse[:-1], axis=-1), -1, 1)) / np.diff(coarse_t)
    step_days = np.min(0.25 * psi_coarse[1:] / np.maximum(rate_rad_day, 1e-300))
    n_nodes = max(math.ceil(span_days / step_days), len(coarse_t))
    psi_min = float(np.min(psi_coarse))
    nside = MIN_NSIDE
    while hp.nside2resol(nside) > 0.5 * psi_min and nside < MAX_NSIDE:
        nside *= 2
    resolved = n_nodes <= MAX_NODES and hp.nside2resol(nside) <= 0.5 * psi_min
    t = _uniform_grid(t_start_jd, t_end_jd, min(n_nodes, MAX_NODES))
    e, d = body_track(deflector, observer, t)
    psi = cap_radius_rad(deflector.gm_km3_s2, d, level_uas)
    sky = float(np.mean(ever_inside_pixels(nside, e, psi)))
    band = (1 - math.cos(psi_coarse[0])) / 2 + float(np.sum(
        2 * np.sin(psi_coarse[1:]) * rate_rad_day * np.diff(coarse_t))) / (4 * np.pi)
    document = {
        "body": deflector.name, "gm_km3_s2": deflector.gm_km3_s2, "level_uas": level_uas,
        "t_start_jd": t_start_jd, "t_end_jd": t_end_jd, "n_nodes": int(t.size), "nside": nside,
        "resolved": bool(resolved), "sky_fraction": sky, "band_estimate_fraction": min(band, 1.0),
        "cap_radius_deg": {"min": math.degrees(psi_min), "max": math.degrees(float(np.max(psi_coarse)))},
    }
    two_m_over_d_uas = 2 * deflector.gm_km3_s2 / const.C_KMS**2 / d_coarse / const.UAS
    document["two_m_over_d_uas"] = {"min": float(two_m_over_d_uas.min()), "max": float(two_m_over_d_uas.max())}
    every = max(1, len(coarse_t) // SERIES_POINTS)
    document["series"] = {"t_jd": coarse_t[::every].tolist(), "two_m_over_d_uas": two_m_over_d_uas[::every].tolist(),
                          "cap_radius_deg": np.degrees(psi_coarse[::every]).tolist()}
    if directions is not None:
        inside = ever_inside(directions, nside, e, psi)
        document["catalog_fraction"] = float(np.mean(inside))
        document["n_catalog_sources"] = int(inside.size)
    return document


class CrossSectionConfig(BaseModel):
    """One body's cross section over a mission; defaults are the CLI's."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    body: Literal[CANDIDATE_NAMES] | None = Field("jupiter", description="the body (or give a user body)")
    user_body: UserBody | None = Field(None, description="a body given by GM and elements instead")
    level_uas: float = Field(ge=LEVEL_UAS_RANGE[0], le=LEVEL_UAS_RANGE[1], description=f"deflection level L, uas, "
                             f"{LEVEL_UAS_RANGE[0]:g}..{LEVEL_UAS_RANGE[1]:g}")
    scenario: Literal[PRESET_NAMES] = Field("nominal", description="mission scenario (core.experiment.scenarios)")
    sources: int = Field(20_000, gt=0, le=2_000_000, description="sources of the catalogue fraction")
    catalog: str = Field("gaia-bright", min_length=1, description="'gaia-bright', 'uniform' or a file path")
    seed: int = Field(0, ge=0, description="seed of the catalogue subset")

    @model_validator(mode="after")
    def _one_body(self):
        if self.user_body is not None:
            self.body = None
        if self.body is None and self.user_body is None:
            raise ValueError("body: give a body or a user body")
        return self


def combined_deflector(group):
    """One Deflector for a body's components: itself, or (a multiple star) the total GM, static at the
    GM-weighted mean position (valid for sources much farther from it than the components' separation)."""
    if len(group) == 1:
        return group[0]
    gm = sum(d.gm_km3_s2 for d in group)
    position = sum(d.gm_km3_s2 * d.state(0.0)[0] for d in group) / gm
    name = group[0].name.rsplit("-", 1)[0]
    return replace(group[0], name=name, gm_km3_s2=gm, state=functools.partial(static_state, position))


def run_cross_section(config: CrossSectionConfig):
    """The cross-section document of config's body over its scenario, with the catalogue fraction."""
    eph = default_ephemeris()
    names = {"candidates": [config.body] if config.user_body is None else [],
             "bodies": [config.user_body] if config.user_body is not None else []}
    selection = SelectionConfig(accuracy_uas=1.0, fraction=1.0, **names)
    (group,) = candidate_deflectors(selection, eph).values()
    start_jd, end_jd = PRESETS[config.scenario].period_jd
    eph.check_span([start_jd, end_jd])
    catalog = load_catalog(config.catalog, n=config.sources, seed=config.seed)
    document = cross_section(combined_deflector(group), GaiaLikeObserver(eph), start_jd, end_jd, config.level_uas,
                             catalog.unit_vectors())
    return {"config": config.model_dump(mode="json"), **document}
