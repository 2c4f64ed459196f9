"""HEALPix sky maps of per-source catalogue errors and the Hammer-Aitoff projection they are drawn in.

Maps: the mean error per pixel, one map per parameter of `core.products.stats.PARAMETERS`, HEALPix level 6
(nside 64, ~0.84 deg^2 per pixel), RING ordering, equatorial (ICRS) coordinates; empty pixels hold
`healpy.UNSEEN`. With the number of sources per pixel, `degrade` gives the means at any coarser nside and
`default_nside` the finest with enough sources per pixel. Drawing: Hammer-Aitoff projection with
alpha = delta = 0 at the centre and alpha increasing to the left; x in [-2 sqrt 2, 2 sqrt 2], y in [-sqrt 2, sqrt 2]
(the ellipse x^2 / 8 + y^2 / 2 <= 1).
"""

from pathlib import Path

import healpy as hp
import numpy as np

from core.products.stats import PARAMETERS, as_error_array

NSIDE = 64
UNITS = {name: "uas/yr" if name.endswith("_uas_yr") else "uas" for name in PARAMETERS}


def _check_npix(values, nside):
    if values.shape[-1] != hp.nside2npix(nside):
        raise ValueError(f"a map of nside {nside} has {hp.nside2npix(nside)} pixels, got {values.shape[-1]}")


def pixel_counts(ra_rad, dec_rad, nside=NSIDE):
    """Number of sources per RING pixel, (npix,) int64, for ICRS (ra, dec) in rad."""
    pixels = hp.ang2pix(nside, 0.5 * np.pi - np.asarray(dec_rad, dtype=np.float64), np.asarray(ra_rad, np.float64))
    return np.bincount(pixels, minlength=hp.nside2npix(nside)).astype(np.int64)


def mean_maps(ra_rad, dec_rad, errors, nside=NSIDE):
    """Mean error per RING pixel, (5, npix) float64 with `healpy.UNSEEN` in pixels without sources.

    `ra_rad`, `dec_rad` (n,) ICRS; `errors` (n, 5) in uas and uas/yr.
    """
    errors = as_error_array(errors)
    ra_rad = np.asarray(ra_rad, dtype=np.float64)
    dec_rad = np.asarray(dec_rad, dtype=np.float64)
    if ra_rad.shape != (errors.shape[0],) or dec_rad.shape != (errors.shape[0],):
        raise ValueError("ra_rad and dec_rad must have shape (n,) matching errors (n, 5)")
    pixels = hp.ang2pix(nside, 0.5 * np.pi - dec_rad, ra_rad)
    npix = hp.nside2npix(nside)
    counts = np.bincount(pixels, minlength=npix)
    sums = np.stack([np.bincount(pixels, weights=column, minlength=npix) for column in errors.T])
    return np.where(counts > 0, sums / np.maximum(counts, 1), hp.UNSEEN)


def degrade(values, counts, nside_out):
    """(values, counts) of RING maps at a coarser nside: each coarse pixel's count is the sum of its fine
    pixels' counts, its value their count-weighted mean (so a map of per-pixel means stays one); pixels without
    a finite value (UNSEEN) count as empty for the mean. values (..., npix) float64, counts (npix,) int."""
    values = np.asarray(values, dtype=np.float64)
    counts = np.asarray(counts, dtype=np.int64)
    nside_in = hp.npix2nside(counts.size)
    _check_npix(values, nside_in)
    if not (isinstance(nside_out, int | np.integer) and 1 <= nside_out <= nside_in and not nside_out & (nside_out - 1)):
        raise ValueError(f"nside must be a power of two from 1 to {nside_in}, got {nside_out!r}")
    group = (nside_in // nside_out) ** 2
    nest = hp.ring2nest(nside_in, np.arange(counts.size))  # RING pixel i is NEST pixel nest[i]
    fine = np.empty_like(values)
    fine[..., nest] = values
    fine_counts = np.empty_like(counts)
    fine_counts[nest] = counts
    present = np.isfinite(fine) & (fine != hp.UNSEEN)
    weights = np.where(present, fine_counts, 0)
    sums = np.sum((np.where(present, fine, 0.0) * weights).reshape(values.shape[:-1] + (-1, group)), axis=-1)
    weight = weights.reshape(values.shape[:-1] + (-1, group)).sum(axis=-1)
    coarse = np.where(weight > 0, sums / np.maximum(weight, 1), hp.UNSEEN)
    coarse_counts = fine_counts.reshape(-1, group).sum(axis=-1)
    ring = hp.nest2ring(nside_out, np.arange(coarse_counts.size))  # NEST pixel j is RING pixel ring[j]
    out, out_counts = np.empty_like(coarse), np.empty_like(coarse_counts)
    out[..., ring] = coarse
    out_counts[ring] = coarse_counts
    return out, out_counts


# The default map resolution: the finest with at least this many sources per non-empty pixel on average.
MIN_SOURCES_PER_PIXEL = 10


def default_nside(counts, min_per_pixel=MIN_SOURCES_PER_PIXEL):
    """The largest nside (a power of two up to that of `counts`, RING (npix,)) whose non-empty pixels hold at
    least `min_per_pixel` sources on average; 1 when none does."""
    counts = np.asarray(counts, dtype=np.int64)
    nside = hp.npix2nside(counts.size)
    while nside > 1:
        coarse = degrade(np.zeros(counts.size), counts, nside)[1]
        if counts.sum() >= min_per_pixel * np.count_nonzero(coarse):
            return nside
        nside //= 2
    return 1


def write_maps(folder, maps, nside=NSIDE):
    """Write folder/<parameter>.fits (standard HEALPix FITS, RING, coord 'C', float64) per parameter.

    Returns the list of paths in the order of `PARAMETERS`; existing files are overwritten.
    """
    maps = np.asarray(maps, dtype=np.float64)
    if maps.shape[0] != len(PARAMETERS):
        raise ValueError(f"maps must have shape ({len(PARAMETERS)}, npix), got {maps.shape}")
    _check_npix(maps, nside)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, values in zip(PARAMETERS, maps, strict=True):
        path = folder / f"{name}.fits"
        hp.write_map(path, values, nest=False, dtype=np.float64, coord="C", column_names=[name],
                     column_units=[UNITS[name]], overwrite=True)
        paths.append(path)
    return paths


def read_map(path):
    """Values (npix,) float64 in RING ordering of a HEALPix FITS map written by `write_maps`."""
    return hp.read_map(path, dtype=np.float64, nest=False)


def _wrap_rad(ra_rad):
    """Longitude wrapped to (-pi, pi]."""
    return np.pi - np.mod(np.pi - np.asarray(ra_rad, dtype=np.float64), 2.0 * np.pi)


def _project(lon_rad, lat_rad):
    """Hammer-Aitoff (x, y) of a longitude already in [-pi, pi], with x = -... (longitude to the left)."""
    cos_lat = np.cos(lat_rad)
    half = 0.5 * lon_rad
    denominator = np.sqrt(1.0 + cos_lat * np.cos(half))
    return (-2.0 * np.sqrt(2.0) * cos_lat * np.sin(half) / denominator,
            np.sqrt(2.0) * np.sin(lat_rad) / denominator)


def hammer_aitoff(ra_rad, dec_rad):
    """Hammer-Aitoff (x, y) of ICRS (ra, dec) in rad: (0, 0) at ra = dec = 0, ra increasing to the left.

    ra is wrapped to (-pi, pi], so ra = pi lies on the left edge and ra just above pi on the right edge.
    """
    return _project(_wrap_rad(ra_rad), np.asarray(dec_rad, dtype=np.float64))
