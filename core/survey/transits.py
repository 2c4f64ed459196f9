"""Field-of-view transits of many sources under a scanning law.

Time is cut into chunks shorter than a spin period, so that each field crosses each source at most once
per chunk. In a chunk only sources near the scan great circle can transit: |z . u| < sin(band), band = AC
half-width + the spin axis' largest motion over half a chunk. A HEALPix (nested) index of the sources
finds them: pixels whose centre is within band + pixel radius of the great circle, then their sources.
For each candidate and field the crossing time follows from its SRS azimuth at the chunk start and end;
a quadratic prediction of z . u at that time rejects most candidates; the rest are refined by Newton's
method on eta with the exact attitude (on elapsed seconds, to their float64 resolution: |eta| < 1e-11 rad
after 5 years) and kept if the crossing lies in the chunk and |zeta| < AC_HALF_WIDTH_RAD. Chunks run in
parallel (numba); each chunk's transits are sorted by time, so the result is sorted.

Returned times are float64 TDB JDs, whose resolution (2^-31 day ~ 40 us) is ~2.4 mas of spin phase: at the
returned t_jd itself |eta| can be up to ~6e-9 rad; the exact crossing lies within half a JD ulp of it.
"""

import math
from dataclasses import dataclass

import healpy as hp
import numpy as np
from numba import njit, prange

from core.physics.constants import SECONDS_PER_DAY
from core.survey.scanning import AC_HALF_WIDTH_RAD, SUN_RATE_MAX_RAD_DAY, law_angles_nb, srs_axes_nb

_CHUNK_SPIN_FRACTION = 0.8  # chunk length / spin period (a source's azimuth period is 2 pi / omega_z to ~1e-5)
_PHASE_MARGIN_RAD = 5e-3  # tolerance of the linear crossing prediction (its error is < 2e-5 rad)
_AC_PREDICTION_MARGIN = 2e-4  # tolerance of the quadratic z . u prediction (its error is < 2e-5)
_BAND_MARGIN_RAD = 1e-3
_NEWTON_TOL_S = 1e-6  # last Newton step; the error left is ~1e-5 of it
_NEWTON_MAX_ITER = 10
_TWO_PI = 2 * math.pi


@dataclass
class Transits:
    """Field-of-view transits, sorted by time: source index, TDB JD, field (0 = preceding, 1 = following),
    across-scan field angle zeta (rad) and scan angle theta (rad) at the transit."""

    source_index: np.ndarray  # int32 (M,)
    t_jd: np.ndarray  # float64 (M,)
    fov: np.ndarray  # int8 (M,)
    zeta_rad: np.ndarray  # float64 (M,)
    theta_rad: np.ndarray  # float64 (M,)

    def __len__(self):
        return self.t_jd.shape[0]


@dataclass
class _SkyIndex:
    """Sources sorted by nested HEALPix pixel: unit vectors, original indices, pixel offsets and centres."""

    u: np.ndarray  # float64 (N, 3), sorted by pixel
    order: np.ndarray  # int32 (N,), original index of each sorted source
    pix_start: np.ndarray  # int64 (npix + 1,)
    pix_center: np.ndarray  # float64 (npix, 3)
    pix_radius_rad: float


def _sky_index(u, band_rad):
    """HEALPix index of unit vectors u (N, 3) with the nside that minimises pixel + source tests per chunk."""
    n = u.shape[0]
    cost = {nside: 12 * nside**2 + n * math.sin(min(band_rad + hp.max_pixrad(nside), math.pi / 2))
            for nside in (1, 2, 4, 8, 16, 32, 64, 128, 256)}
    nside = min(cost, key=cost.get)
    pix = hp.vec2pix(nside, u[:, 0], u[:, 1], u[:, 2], nest=True)
    order = np.argsort(pix, kind="stable").astype(np.int32)
    pix_start = np.searchsorted(pix[order], np.arange(12 * nside**2 + 1)).astype(np.int64)
    center = np.stack(hp.pix2vec(nside, np.arange(12 * nside**2), nest=True), axis=-1)
    return _SkyIndex(np.ascontiguousarray(u[order]), order, pix_start, center, hp.max_pixrad(nside))


@njit(cache=True)
def _band_members(z, u, pix_start, pix_center, sin_band_pix, sin_band, out):
    """Count (and write to `out`, when it has room) the sorted indices k with |z . u_k| < sin_band."""
    n = 0
    for p in range(pix_center.shape[0]):
        if abs(z[0] * pix_center[p, 0] + z[1] * pix_center[p, 1] + z[2] * pix_center[p, 2]) >= sin_band_pix:
            continue
        for k in range(pix_start[p], pix_start[p + 1]):
            if abs(z[0] * u[k, 0] + z[1] * u[k, 1] + z[2] * u[k, 2]) < sin_band:
                if n < out.shape[0]:
                    out[n] = k
                n += 1
    return n


@njit(cache=True)
def _spin_axis_nb(elapsed_s, prm, table):
    lam, nu, big, small = law_angles_nb(elapsed_s, prm, table)
    ax = srs_axes_nb(lam, nu, big, small, prm)
    return np.array([ax[6], ax[7], ax[8]])


@njit(cache=True, parallel=True)
def _count_candidates(chunk_edges_s, prm, table, u, pix_start, pix_center, sin_band_pix, sin_band):
    n_chunks = chunk_edges_s.shape[0] - 1
    counts = np.empty(n_chunks, np.int64)
    none = np.empty(0, np.int64)
    for c in prange(n_chunks):
        z_mid = _spin_axis_nb(0.5 * (chunk_edges_s[c] + chunk_edges_s[c + 1]), prm, table)
        counts[c] = _band_members(z_mid, u, pix_start, pix_center, sin_band_pix, sin_band, none)
    return counts


@njit(cache=True)
def _refine_crossing(elapsed_s, ux, uy, uz, phi_field_rad, spin_rate_rad_s, prm, table):
    """Newton on eta = phi - phi_field from `elapsed_s`: crossing time (s), zeta and scan angle theta (rad).

    d phi / dt = -omega_z + u_z (omega_x u_x + omega_y u_y) / (u_x^2 + u_y^2) for the inertial angular
    velocity omega (SRS); with -omega_z as the derivative each step shrinks the error by |tan zeta| |omega_xy|
    / omega_z < 2e-5.
    """
    tau = elapsed_s
    for _ in range(_NEWTON_MAX_ITER):
        lam, nu, big, small = law_angles_nb(tau, prm, table)
        ax = srs_axes_nb(lam, nu, big, small, prm)
        sx = ax[0] * ux + ax[1] * uy + ax[2] * uz
        sy = ax[3] * ux + ax[4] * uy + ax[5] * uz
        sz = ax[6] * ux + ax[7] * uy + ax[8] * uz
        phi = math.atan2(sy, sx)
        eta = phi - phi_field_rad
        eta -= _TWO_PI * math.floor((eta + math.pi) / _TWO_PI)
        step = eta / spin_rate_rad_s
        tau += step
        if abs(step) < _NEWTON_TOL_S:
            break
    zeta = math.atan2(sz, math.hypot(sx, sy))
    # Scan direction A m, m = (-sin phi, cos phi, 0); theta from north towards east.
    sp, cp = math.sin(phi), math.cos(phi)
    mx, my, mz = -sp * ax[0] + cp * ax[3], -sp * ax[1] + cp * ax[4], -sp * ax[2] + cp * ax[5]
    east = my * ux - mx * uy
    north = mz * (ux * ux + uy * uy) - uz * (mx * ux + my * uy)
    return tau, zeta, math.atan2(east, north)


@njit(cache=True, parallel=True)
def _transit_kernel(chunk_edges_s, prm, table, u, order, pix_start, pix_center, sin_band_pix, sin_band,
                    half_gamma_rad, spin_rate_rad_s, offsets, out_src, out_tau, out_fov, out_zeta, out_theta, found):
    """Transits of every chunk c into slots offsets[c] .. offsets[c + 1] (sorted by time); found[c] = count."""
    sin_w = math.sin(AC_HALF_WIDTH_RAD)
    for c in prange(chunk_edges_s.shape[0] - 1):
        ts, te = chunk_edges_s[c], chunk_edges_s[c + 1]
        length = te - ts
        lam, nu, big, small = law_angles_nb(ts, prm, table)
        a = srs_axes_nb(lam, nu, big, small, prm)
        z_mid = _spin_axis_nb(0.5 * (ts + te), prm, table)
        lam, nu, big, small = law_angles_nb(te, prm, table)
        e = srs_axes_nb(lam, nu, big, small, prm)
        cand = np.empty((offsets[c + 1] - offsets[c]) // 2, np.int64)
        _band_members(z_mid, u, pix_start, pix_center, sin_band_pix, sin_band, cand)
        base = offsets[c]
        n = 0
        for k in cand:
            ux, uy, uz = u[k, 0], u[k, 1], u[k, 2]
            phi0 = math.atan2(a[3] * ux + a[4] * uy + a[5] * uz, a[0] * ux + a[1] * uy + a[2] * uz)
            phi1 = math.atan2(e[3] * ux + e[4] * uy + e[5] * uz, e[0] * ux + e[1] * uy + e[2] * uz)
            # This source's mean azimuth rate over the chunk (phi decreases by ~omega_z * length).
            drop = phi0 - phi1 - spin_rate_rad_s * length
            drop -= _TWO_PI * math.floor((drop + math.pi) / _TWO_PI)
            phi_rate = spin_rate_rad_s + drop / length
            p0 = a[6] * ux + a[7] * uy + a[8] * uz
            pm = z_mid[0] * ux + z_mid[1] * uy + z_mid[2] * uz
            p1 = e[6] * ux + e[7] * uy + e[8] * uz
            for fov in range(2):
                phi_field = half_gamma_rad * (1 - 2 * fov)
                dphi = phi0 - phi_field + _PHASE_MARGIN_RAD
                dphi -= _TWO_PI * math.floor(dphi / _TWO_PI) + _PHASE_MARGIN_RAD
                dt = dphi / phi_rate
                if dt > length + _PHASE_MARGIN_RAD / phi_rate:
                    continue
                x = dt / length
                z_dot_u = p0 * (1 - x) * (1 - 2 * x) + pm * 4 * x * (1 - x) + p1 * x * (2 * x - 1)
                if abs(z_dot_u) > sin_w + _AC_PREDICTION_MARGIN:
                    continue
                tau, zeta, theta = _refine_crossing(ts + dt, ux, uy, uz, phi_field, spin_rate_rad_s, prm, table)
                if ts <= tau < te and abs(zeta) < AC_HALF_WIDTH_RAD:
                    out_src[base + n] = order[k]
                    out_tau[base + n] = tau
                    out_fov[base + n] = fov
                    out_zeta[base + n] = zeta
                    out_theta[base + n] = theta
                    n += 1
        found[c] = n
        perm = np.argsort(out_tau[base:base + n]) + base
        out_src[base:base + n] = out_src[perm]
        out_tau[base:base + n] = out_tau[perm]
        out_fov[base:base + n] = out_fov[perm]
        out_zeta[base:base + n] = out_zeta[perm]
        out_theta[base:base + n] = out_theta[perm]


@njit(cache=True, parallel=True)
def _gather(offsets, found, t_start_jd, slots, store, start):
    """Copy the found[c] leading slots of every chunk c to `store` from index `start`; elapsed s -> TDB JD."""
    dest = np.zeros(found.shape[0] + 1, np.int64)
    dest[1:] = np.cumsum(found)
    for c in prange(found.shape[0]):
        for i in range(found[c]):
            j, k = start + dest[c] + i, offsets[c] + i
            store[0][j], store[1][j], store[2][j] = slots[0][k], t_start_jd + slots[1][k] / SECONDS_PER_DAY, slots[2][k]
            store[3][j], store[4][j] = slots[3][k], slots[4][k]


def _columns(n):
    """Empty columns of a Transits: source index, time, field, zeta, theta."""
    return np.empty(n, np.int32), np.empty(n), np.empty(n, np.int8), np.empty(n), np.empty(n)


def _grown(store, filled, capacity):
    """Columns of `capacity` rows holding the first `filled` rows of `store` (None: nothing yet)."""
    new = _columns(capacity)
    if store is not None:
        for a, b in zip(new, store, strict=True):
            a[:filled] = b[:filled]
    return new


def _batches(slots_per_chunk, max_slots):
    """Split chunk indices into consecutive batches of at most max_slots slots (at least one chunk each)."""
    cum = np.cumsum(slots_per_chunk)
    bounds = [0]
    while bounds[-1] < len(cum):
        done = cum[bounds[-1] - 1] if bounds[-1] else 0
        bounds.append(max(int(np.searchsorted(cum, done + max_slots, side="right")), bounds[-1] + 1))
    return list(zip(bounds[:-1], bounds[1:], strict=True))


def find_transits(law, directions, t_start_jd, t_end_jd, *, progress=None, max_batch_slots=1 << 23):
    """Every field-of-view transit of N sources (ICRS unit vectors (N, 3)) in [t_start_jd, t_end_jd) (TDB JD).

    `progress`, if given, is called with the fraction done (0..1) after each batch of chunks;
    `max_batch_slots` bounds the working buffers (29 bytes per slot).
    """
    u = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
    u = u / np.linalg.norm(u, axis=-1, keepdims=True)
    if u.shape[0] >= 2**31:
        raise ValueError("at most 2^31 - 1 sources")
    if not law.t_start_jd <= t_start_jd < t_end_jd <= law.t_end_jd:
        raise ValueError(f"transit period [{t_start_jd}, {t_end_jd}] not inside the scanning law's span "
                         f"[{law.t_start_jd}, {law.t_end_jd}]")
    tau0 = (t_start_jd - law.t_start_jd) * SECONDS_PER_DAY
    tau1 = (t_end_jd - law.t_start_jd) * SECONDS_PER_DAY
    chunk_s = _CHUNK_SPIN_FRACTION * law.spin_period_s
    n_chunks = max(int(math.ceil((tau1 - tau0) / chunk_s)), 1)
    edges = np.append(tau0 + chunk_s * np.arange(n_chunks), tau1)
    axis_rate_rad_s = law.precession_speed * SUN_RATE_MAX_RAD_DAY / SECONDS_PER_DAY
    band = AC_HALF_WIDTH_RAD + 0.5 * chunk_s * axis_rate_rad_s + _BAND_MARGIN_RAD
    index = _sky_index(u, band)
    band_pix = band + index.pix_radius_rad
    sin_band_pix = math.sin(band_pix) if band_pix < math.pi / 2 else 2.0
    common = (law.params, law.table, index.u)
    counts = _count_candidates(edges, *common, index.pix_start, index.pix_center, sin_band_pix, math.sin(band))
    store, filled, slots_done = None, 0, 0
    total_slots = 2 * int(counts.sum())
    for first, last in _batches(2 * counts, max_batch_slots):
        slots = 2 * counts[first:last]
        offsets = np.concatenate([[0], np.cumsum(slots)])
        work = _columns(offsets[-1])
        found = np.zeros(last - first, np.int64)
        _transit_kernel(edges[first:last + 1], *common, index.order, index.pix_start, index.pix_center,
                        sin_band_pix, math.sin(band), 0.5 * law.basic_angle_rad, law.spin_rate_rad_s, offsets, *work,
                        found)
        n_new, slots_done = int(found.sum()), slots_done + int(offsets[-1])
        if store is None or filled + n_new > len(store[0]):  # size the result from the yield so far
            expected = (filled + n_new) * total_slots / max(slots_done, 1)
            store = _grown(store, filled, int(1.02 * expected) + 1024)
        _gather(offsets, found, law.t_start_jd, work, store, filled)
        filled += n_new
        del work
        if progress is not None:
            progress(last / n_chunks)
    if store is None:
        store = _columns(0)
    return Transits(*(a[:filled] for a in store))
