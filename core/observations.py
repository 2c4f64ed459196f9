"""Ideal AL/AC observations of the transits, computed with a given relativity model and attitude, and the
design-matrix partials of the AGIS-lite solver from the same code path (agis.md, scanning.md).

Angles: field angles eta (AL) and zeta (AC) in rad; source unknowns (alpha*, delta, varpi, mu_alpha*,
mu_delta) and attitude unknowns in uas (uas/yr), so the partials are dimensionless. Work is done in chunks
of CHUNK_SIZE transits so that 1e8 transits never need more than a few GB of temporaries.
"""

from dataclasses import dataclass

import numpy as np

from core.constants import C_KMS, UAS
from core.vectors import norm
from core.grem import coordinate_direction, direction_partials, normal_triad
from core.grem.source import time_since_epoch_yr
from core.scanning import field_angles, srs_components

CHUNK_SIZE = 1 << 18


@dataclass
class SourceParameters:
    """Astrometric parameters of N sources at `epoch_jd`: ra, dec (rad), parallax (mas), mu_alpha*, mu_delta (mas/yr)."""

    ra_rad: np.ndarray
    dec_rad: np.ndarray
    parallax_mas: np.ndarray
    pmra_mas_yr: np.ndarray
    pmdec_mas_yr: np.ndarray
    epoch_jd: float

    def corrected(self, delta_uas):
        """New parameters with corrections (N, 5) in uas / uas/yr (alpha* correction = d alpha cos delta)."""
        d = np.asarray(delta_uas, dtype=float)
        return SourceParameters(
            self.ra_rad + d[:, 0] * UAS / np.cos(self.dec_rad), self.dec_rad + d[:, 1] * UAS,
            self.parallax_mas + d[:, 2] * 1e-3, self.pmra_mas_yr + d[:, 3] * 1e-3,
            self.pmdec_mas_yr + d[:, 4] * 1e-3, self.epoch_jd)

    def take(self, index):
        return (self.ra_rad[index], self.dec_rad[index], self.parallax_mas[index], self.pmra_mas_yr[index],
                self.pmdec_mas_yr[index])


def rotation_matrix(theta_rad):
    """Rotation matrices (..., 3, 3) for rotation vectors theta (..., 3) (Rodrigues)."""
    angle = np.linalg.norm(theta_rad, axis=-1)[..., None, None]
    small = angle < 1e-30
    safe = np.where(small, 1.0, angle)
    kx = np.zeros(theta_rad.shape[:-1] + (3, 3))
    kx[..., 0, 1], kx[..., 0, 2], kx[..., 1, 2] = -theta_rad[..., 2], theta_rad[..., 1], -theta_rad[..., 0]
    kx = kx - np.swapaxes(kx, -1, -2)
    eye = np.broadcast_to(np.eye(3), kx.shape)
    return eye + np.where(small, 1.0, np.sin(safe) / safe) * kx + np.where(small, 0.5, (1 - np.cos(safe)) / safe**2) * kx @ kx


def _chunks(n):
    for lo in range(0, n, CHUNK_SIZE):
        yield slice(lo, min(lo + CHUNK_SIZE, n))


def field_angles_of(params, transits, models, law, observer, attitude_correction=None, progress=None):
    """Field angles [(eta, zeta) per model] in rad of every transit; attitude A = A_nominal R(theta(t)).

    All models share one pass over the transits (ephemeris, attitude and k are computed once per chunk).
    `attitude_correction`, if given, maps t_jd -> small SRS rotation vectors theta (rad, (M, 3)).
    """
    m = len(transits)
    out = [(np.empty(m), np.empty(m)) for _ in models]
    for sl in _chunks(m):
        t = transits.t_jd[sl]
        x_obs, v_obs = observer.state(t)
        k = coordinate_direction(*params.take(transits.source_index[sl]), params.epoch_jd, t, x_obs)
        attitude = law.attitude_matrix(t)
        if attitude_correction is not None:
            attitude = attitude @ rotation_matrix(attitude_correction(t))
        for model, (eta, zeta) in zip(models, out):
            s = model.observed_direction(k, t, x_obs, v_obs)
            eta[sl], zeta[sl], _ = field_angles(attitude, s, transits.fov[sl], basic_angle_rad=law.basic_angle_rad)
        if progress:
            progress(sl.stop / m)
    return out


def occulted_transits(params, transits, model, observer):
    """True for transits whose ray passes behind the disc of a body of `model` (unobservable)."""
    mask = np.zeros(len(transits), dtype=bool)
    for sl in _chunks(len(transits)):
        t = transits.t_jd[sl]
        x_obs, _ = observer.state(t)
        k = coordinate_direction(*params.take(transits.source_index[sl]), params.epoch_jd, t, x_obs)
        mask[sl] = model.occulted(k, t, x_obs)
    return mask


@dataclass
class Partials:
    """Design-matrix rows per transit: rows 0 = AL (eta), 1 = AC (zeta).

    source (M, 2, 5): d(angle)/d(source unknowns), dimensionless (uas per uas); attitude_axes (M, 2, 3): the
    derivative of each angle with respect to a small SRS rotation vector (multiply by the spline weights).
    """

    source: np.ndarray
    attitude_axes: np.ndarray


def design_partials(params, transits, law, observer, dtype=np.float64):
    """Partials of eta and zeta with respect to source and attitude unknowns at the given parameters.

    d eta/d s = sec(zeta) m^T A^T du/ds, d zeta/d s = n^T A^T du/ds (m, n the local SRS triad);
    d eta/d theta = (tan zeta cos phi, tan zeta sin phi, -1), d zeta/d theta = (-sin phi, cos phi, 0).
    u is the aberrated direction <k + v/c> and du/ds = (I - u u^T) dk/ds / |k + v/c|, which keeps the partials
    exact to ~1e-8 relative (light deflection changes them by < 1e-6 except within arcminutes of a planet).
    """
    m = len(transits)
    source = np.empty((m, 2, 5), dtype=dtype)
    axes = np.empty((m, 2, 3), dtype=dtype)
    for sl in _chunks(m):
        t = transits.t_jd[sl]
        src = transits.source_index[sl]
        ra, dec, plx, pmra, pmdec = params.take(src)
        x_obs, v_obs = observer.state(t)
        k = coordinate_direction(ra, dec, plx, pmra, pmdec, params.epoch_jd, t, x_obs)
        _, _, l = normal_triad(ra, dec)
        tau = time_since_epoch_yr(l, t, params.epoch_jd, x_obs)
        dk = direction_partials(k, ra, dec, tau, x_obs)  # (M, 5, 3), per rad (rad/yr)
        k_beta = k + v_obs / C_KMS
        scale = norm(k_beta)[:, None, None]
        u = k_beta / scale[:, :, 0]
        dk = (dk - np.einsum("mki,mi->mk", dk, u)[..., None] * u[:, None, :]) / scale
        attitude = law.attitude_matrix(t)
        us = srs_components(attitude, u)
        phi = np.arctan2(us[:, 1], us[:, 0])
        zeta = np.arctan2(us[:, 2], np.hypot(us[:, 0], us[:, 1]))
        cp, sp, cz, sz = np.cos(phi), np.sin(phi), np.cos(zeta), np.sin(zeta)
        along = np.stack([-sp, cp, np.zeros_like(cp)], axis=-1)
        across = np.stack([-sz * cp, -sz * sp, cz], axis=-1)
        dk_srs = np.einsum("mji,mkj->mki", attitude, dk)  # A^T dk, (M, 5, 3)
        source[sl, 0] = np.einsum("mki,mi->mk", dk_srs, along) / cz[:, None]
        source[sl, 1] = np.einsum("mki,mi->mk", dk_srs, across)
        axes[sl, 0] = np.stack([sz / cz * cp, sz / cz * sp, -np.ones_like(cp)], axis=-1)
        axes[sl, 1] = np.stack([-sp, cp, np.zeros_like(cp)], axis=-1)
    return Partials(source, axes)


def wrap_difference(a_rad, b_rad):
    """a - b wrapped to (-pi, pi] (AL angles near the +-pi wrap of distant fields never occur here)."""
    return np.pi - np.remainder(np.pi - (a_rad - b_rad), 2 * np.pi)

