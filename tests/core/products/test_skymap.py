import warnings

import healpy as hp
import numpy as np
import pytest
from astropy.io import fits
from astropy.wcs import WCS
from hypothesis import given, settings
from hypothesis import strategies as st

from core.physics.constants import DEG
from core.products.skymap import (
    NSIDE,
    default_nside,
    degrade,
    hammer_aitoff,
    mean_maps,
    pixel_counts,
    read_map,
    write_maps,
)
from core.products.stats import PARAMETERS

X_MAX, Y_MAX = 2.0 * np.sqrt(2.0), np.sqrt(2.0)


def inside_ellipse(x, y, tol=1e-12):
    return x**2 / X_MAX**2 + y**2 / Y_MAX**2 <= 1.0 + tol


def sources_at_pixel_centres(pixels, seed, nside=NSIDE):
    theta, phi = hp.pix2ang(nside, pixels)
    errors = np.random.default_rng(seed).normal(size=(pixels.size, 5))
    return phi, 0.5 * np.pi - theta, errors


@settings(max_examples=30, deadline=None)
@given(st.lists(st.integers(0, 12 * NSIDE**2 - 1), min_size=1, max_size=12, unique=True),
       st.lists(st.integers(1, 6), min_size=12, max_size=12), st.integers(0, 2**32 - 1))
def test_mean_per_pixel_equals_numpy_mean(occupied, repeats, seed):
    pixels = np.repeat(occupied, repeats[:len(occupied)])
    pixels = np.random.default_rng(seed).permutation(pixels)
    ra, dec, errors = sources_at_pixel_centres(pixels, seed)
    maps = mean_maps(ra, dec, errors)
    assert maps.shape == (5, hp.nside2npix(NSIDE)) and maps.dtype == np.float64
    for pixel in occupied:
        np.testing.assert_allclose(maps[:, pixel], np.mean(errors[pixels == pixel], axis=0), rtol=1e-12, atol=1e-15)
    empty = np.ones(maps.shape[1], dtype=bool)
    empty[occupied] = False
    assert np.all(maps[:, empty] == hp.UNSEEN)
    assert pixel_counts(ra, dec)[occupied].tolist() == [np.count_nonzero(pixels == p) for p in occupied]


def test_mean_maps_bin_in_equatorial_ring_pixels():
    # A source at ra = 0, dec = +89.9 deg lies in one of the four northern polar RING pixels 0..3.
    maps = mean_maps([0.1], [89.9 * DEG], np.ones((1, 5)))
    assert np.flatnonzero(maps[0] != hp.UNSEEN).tolist() == [hp.ang2pix(NSIDE, 0.1 * DEG, 0.1)]
    assert hp.ang2pix(NSIDE, 0.1 * DEG, 0.1) < 4


def test_mean_maps_reject_bad_input():
    with pytest.raises(ValueError, match="finite"):
        mean_maps([0.0], [0.0], [[np.nan, 0, 0, 0, 0]])
    with pytest.raises(ValueError, match="shape"):
        mean_maps([0.0, 1.0], [0.0], np.zeros((2, 5)))


@pytest.mark.parametrize("nside", [1, 4, 32, 64])
def test_degraded_means_equal_the_means_binned_at_the_coarse_nside(nside):
    rng = np.random.default_rng(nside)
    n = 3000
    ra, dec = rng.uniform(0, 2 * np.pi, n), np.arcsin(rng.uniform(-0.3, 1.0, n))  # the south left partly empty
    errors = rng.normal(size=(n, 5))
    values, counts = degrade(mean_maps(ra, dec, errors), pixel_counts(ra, dec), nside)
    direct = mean_maps(ra, dec, errors, nside)
    np.testing.assert_allclose(values, direct, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(counts, pixel_counts(ra, dec, nside))
    assert counts.sum() == n and np.all((counts == 0) == (values[0] == hp.UNSEEN))


def test_degrade_refuses_an_nside_that_is_no_coarser_power_of_two():
    for nside in (0, 3, 128):
        with pytest.raises(ValueError, match="power of two"):
            degrade(np.zeros(hp.nside2npix(64)), np.zeros(hp.nside2npix(64), int), nside)


@pytest.mark.parametrize("n, expected", [(5, 1), (1000, 2), (2000, 4), (20_000, 8), (1_000_000, 64)])
def test_default_nside_keeps_ten_sources_per_non_empty_pixel(n, expected):
    rng = np.random.default_rng(0)
    counts = pixel_counts(rng.uniform(0, 2 * np.pi, n), np.arcsin(rng.uniform(-1, 1, n)))
    nside = default_nside(counts)
    assert nside == expected
    finer = degrade(np.zeros(counts.size), counts, min(2 * nside, NSIDE))[1]
    per_pixel = n / np.count_nonzero(degrade(np.zeros(counts.size), counts, nside)[1])
    assert per_pixel >= 10 or nside == 1  # the coarsest map is the fallback
    assert nside == NSIDE or n / np.count_nonzero(finer) < 10


def test_written_maps_are_standard_healpix_fits(tmp_path):
    pixels = np.arange(0, hp.nside2npix(NSIDE), 7)
    maps = mean_maps(*sources_at_pixel_centres(pixels, 1))
    paths = write_maps(tmp_path / "maps", maps, NSIDE)
    assert [p.name for p in paths] == [f"{name}.fits" for name in PARAMETERS]
    for name, path, expected in zip(PARAMETERS, paths, maps, strict=True):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            values, header = hp.read_map(path, h=True, dtype=np.float64)
        header = dict(header)
        assert hp.get_nside(values) == NSIDE
        assert header["ORDERING"] == "RING" and header["NSIDE"] == NSIDE and header["COORDSYS"] == "C"
        assert header["PIXTYPE"] == "HEALPIX" and header["TTYPE1"] == name
        np.testing.assert_array_equal(values, expected)
        np.testing.assert_array_equal(read_map(path), expected)
        assert fits.getheader(path, 1)["TUNIT1"] == ("uas/yr" if name.endswith("_yr") else "uas")
    write_maps(tmp_path / "maps", maps, NSIDE)  # overwrites


def test_write_maps_checks_nside(tmp_path):
    with pytest.raises(ValueError, match="nside"):
        write_maps(tmp_path, np.zeros((5, hp.nside2npix(32))), NSIDE)


def test_projection_landmarks():
    x, y = hammer_aitoff(np.array([0.0, 90.0, -90.0, 0.0, 123.0]) * DEG, np.array([0.0, 0.0, 0.0, 90.0, -90.0]) * DEG)
    np.testing.assert_allclose([x[0], y[0]], [0.0, 0.0], atol=1e-15)
    assert x[1] < 0.0 < x[2] and x[1] == -x[2]   # alpha increases to the left
    np.testing.assert_allclose(y[3:], [Y_MAX, -Y_MAX], rtol=1e-15)
    np.testing.assert_allclose(x[3:], 0.0, atol=1e-15)
    x_seam, _ = hammer_aitoff(np.array([180.0, 180.0 + 1e-9, -180.0, 540.0]) * DEG, 0.0)
    np.testing.assert_allclose(x_seam, [-X_MAX, X_MAX, -X_MAX, -X_MAX], rtol=1e-9)


def test_projection_matches_fits_wcs_ait():
    wcs = WCS(naxis=2)
    wcs.wcs.ctype = ["RA---AIT", "DEC--AIT"]
    wcs.wcs.crval, wcs.wcs.crpix, wcs.wcs.cdelt = [0.0, 0.0], [1.0, 1.0], [-1.0, 1.0]  # RA to the left, degrees
    rng = np.random.default_rng(2)
    ra_deg, dec_deg = rng.uniform(-179.0, 179.0, 500), rng.uniform(-89.0, 89.0, 500)
    p_x, p_y = wcs.wcs_world2pix(ra_deg, dec_deg, 0)
    x, y = hammer_aitoff(ra_deg * DEG, dec_deg * DEG)
    np.testing.assert_allclose(x, p_x * DEG, atol=1e-12)
    np.testing.assert_allclose(y, p_y * DEG, atol=1e-12)


@settings(max_examples=50, deadline=None)
@given(st.floats(-1e3, 1e3), st.floats(-np.pi / 2, np.pi / 2))
def test_projection_is_inside_the_ellipse_and_periodic(ra, dec):
    x, y = hammer_aitoff(ra, dec)
    assert inside_ellipse(x, y)
    x2, y2 = hammer_aitoff(ra + 2.0 * np.pi, dec)
    assert abs(x2 - x) < 1e-9 or abs(abs(x) - X_MAX * np.cos(dec)) < 1e-6  # equal unless on the seam
    assert y2 == pytest.approx(y, abs=1e-12)
