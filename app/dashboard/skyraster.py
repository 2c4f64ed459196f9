"""Sky maps as images: a HEALPix map (RING, equatorial) rasterised onto the Hammer-Aitoff plane.

Plane: x in [-2 sqrt 2, 2 sqrt 2], y in [-sqrt 2, sqrt 2], longitude 0 at the centre and increasing to the left
(East to the left, as the sky is seen), the projection of `core.products.skymap`. The display frame is
"equatorial" (longitude = alpha, latitude = delta, ICRS) or "ecliptic" (lambda, beta of the J2000 ecliptic).
Each image cell holds the HEALPix pixel that contains the cell's centre; cells outside the ellipse hold -1.
"""

from functools import lru_cache

import healpy as hp
import numpy as np

from core.physics.constants import OBLIQUITY_J2000_RAD
from core.products.skymap import hammer_aitoff

FRAMES = ("equatorial", "ecliptic")
HALF_WIDTH = 2.0 * np.sqrt(2.0)
HALF_HEIGHT = np.sqrt(2.0)
# Image cells of a rasterised map (2:1, the ellipse's aspect): ~0.56 deg per cell at the centre.
RASTER_WIDTH, RASTER_HEIGHT = 640, 320
# Graticule step (deg) and the longitudes / latitudes that carry a label.
GRATICULE_STEP_DEG = 30
LON_LABELS_DEG = (0, 60, 120, 240, 300)
LAT_LABELS_DEG = (-60, -30, 30, 60)
# Consecutive projected points farther apart than this (plane units) straddle the lon = 180 deg seam.
_SEAM_JUMP = 1.0


def inverse_hammer_aitoff(x, y):
    """(lon, lat) rad of plane points, lon in (-pi, pi] increasing to the left; NaN outside the ellipse."""
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    inside = x * x / 8.0 + y * y / 2.0 <= 1.0
    z = np.sqrt(np.clip(1.0 - (x / 4.0) ** 2 - (y / 2.0) ** 2, 0.0, None))
    lon = 2.0 * np.arctan2(-z * x, 2.0 * (2.0 * z * z - 1.0))
    lat = np.arcsin(np.clip(z * y, -1.0, 1.0))
    return np.where(inside, lon, np.nan), np.where(inside, lat, np.nan)


def _unit(lon, lat):
    return np.stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)])


def _angles(vectors):
    return np.mod(np.arctan2(vectors[1], vectors[0]), 2.0 * np.pi), np.arcsin(np.clip(vectors[2], -1.0, 1.0))


def _ecliptic_to_equatorial_matrix():
    c, s = np.cos(OBLIQUITY_J2000_RAD), np.sin(OBLIQUITY_J2000_RAD)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def to_equatorial(lon, lat, frame):
    """(ra, dec) rad of display-frame (lon, lat) rad; ra in [0, 2 pi)."""
    if frame == "equatorial":
        return np.mod(np.asarray(lon, dtype=np.float64), 2.0 * np.pi), np.asarray(lat, dtype=np.float64)
    return _angles(np.tensordot(_ecliptic_to_equatorial_matrix(), _unit(lon, lat), axes=1))


def from_equatorial(ra, dec, frame):
    """Display-frame (lon, lat) rad of ICRS (ra, dec) rad; lon in [0, 2 pi)."""
    if frame == "equatorial":
        return np.mod(np.asarray(ra, dtype=np.float64), 2.0 * np.pi), np.asarray(dec, dtype=np.float64)
    return _angles(np.tensordot(_ecliptic_to_equatorial_matrix().T, _unit(ra, dec), axes=1))


def cell_centres(width=RASTER_WIDTH, height=RASTER_HEIGHT):
    """Plane coordinates (x, y), each (height, width), of the image cells; row 0 at the bottom (y = -sqrt 2)."""
    x = HALF_WIDTH * ((np.arange(width) + 0.5) / width * 2.0 - 1.0)
    y = HALF_HEIGHT * ((np.arange(height) + 0.5) / height * 2.0 - 1.0)
    return np.meshgrid(x, y)


@lru_cache(maxsize=32)
def pixel_image(nside: int, frame: str, width=RASTER_WIDTH, height=RASTER_HEIGHT) -> np.ndarray:
    """(height, width) int32: the RING pixel (equatorial map of `nside`) under each cell, -1 outside the sky."""
    lon, lat = inverse_hammer_aitoff(*cell_centres(width, height))
    inside = np.isfinite(lon)
    ra, dec = to_equatorial(lon[inside], lat[inside], frame)
    image = np.full(lon.shape, -1, dtype=np.int32)
    image[inside] = hp.ang2pix(nside, 0.5 * np.pi - dec, ra)
    image.setflags(write=False)
    return image


def rasterise(values, counts, nside: int, frame: str) -> dict:
    """Map images {"value" float32 (NaN: no source or outside), "count" int32, "pixel" int32} per cell."""
    pixels = pixel_image(nside, frame)
    inside = pixels >= 0
    lookup = np.where(inside, pixels, 0)
    value = np.where(inside, np.asarray(values, dtype=np.float64)[lookup], np.nan).astype(np.float32)
    count = np.where(inside, np.asarray(counts)[lookup], 0).astype(np.int32)
    return {"value": value, "count": count, "pixel": pixels}


def pixel_at(x, y, nside: int, frame: str) -> int | None:
    """The RING pixel under plane point (x, y), None outside the sky."""
    lon, lat = inverse_hammer_aitoff(x, y)
    if not np.isfinite(lon):
        return None
    ra, dec = to_equatorial(lon, lat, frame)
    return int(hp.ang2pix(nside, 0.5 * np.pi - dec, ra))


def pixels_in_box(x0, x1, y0, y1, nside: int, frame: str) -> np.ndarray:
    """Sorted unique RING pixels whose raster cells have centres inside the plane box [x0, x1] x [y0, y1]."""
    x, y = cell_centres()
    pixels = pixel_image(nside, frame)
    selected = ((x >= min(x0, x1)) & (x <= max(x0, x1)) & (y >= min(y0, y1)) & (y <= max(y0, y1))
                & (pixels >= 0))
    return np.unique(pixels[selected])


def projected_line(lon, lat):
    """Plane (x, y) of a display-frame line (rad), NaN-separated where it crosses the lon = 180 deg seam."""
    x, y = hammer_aitoff(lon, lat)
    jumps = np.flatnonzero(np.abs(np.diff(x)) > _SEAM_JUMP) + 1
    return np.insert(x, jumps, np.nan), np.insert(y, jumps, np.nan)


def graticule_lines(step_deg=GRATICULE_STEP_DEG, n=181) -> dict:
    """Parallels and meridians every `step_deg` and the outline, as NaN-separated {"xs", "ys"} lists."""
    xs, ys = [], []
    eps = 1e-9
    for lat in range(-90 + step_deg, 90, step_deg):
        x, y = projected_line(np.linspace(-np.pi + eps, np.pi - eps, n), np.full(n, np.radians(lat)))
        xs.append(x)
        ys.append(y)
    for lon in range(-180 + step_deg, 180, step_deg):
        x, y = hammer_aitoff(np.full(n, np.radians(lon)), np.linspace(-np.pi / 2, np.pi / 2, n))
        xs.append(x)
        ys.append(y)
    angle = np.linspace(0.0, 2.0 * np.pi, 4 * n)
    xs.append(HALF_WIDTH * np.cos(angle))
    ys.append(HALF_HEIGHT * np.sin(angle))
    return {"xs": xs, "ys": ys}


def graticule_labels(frame: str) -> dict:
    """Label positions and texts {"x", "y", "text", "align"}: longitudes along the equator, latitudes at the
    left edge (outside the ellipse, right-aligned)."""
    lon_name = "α" if frame == "equatorial" else "λ"
    lat_name = "δ" if frame == "equatorial" else "β"
    x, y = hammer_aitoff(np.radians(np.asarray(LON_LABELS_DEG, dtype=np.float64) + 1e-9), np.zeros(len(LON_LABELS_DEG)))
    lx, ly = hammer_aitoff(np.full(len(LAT_LABELS_DEG), np.pi - 1e-9), np.radians(LAT_LABELS_DEG))
    texts = [f"{lon_name} {lon}°" if lon == 0 else f"{lon}°" for lon in LON_LABELS_DEG]
    texts += [f"{lat_name} {lat:+d}°" for lat in LAT_LABELS_DEG]
    return {"x": np.r_[x, lx - 0.05], "y": np.r_[y, ly], "text": texts,
            "align": ["left"] * len(LON_LABELS_DEG) + ["right"] * len(LAT_LABELS_DEG)}


def reference_line(frame: str, n=721) -> tuple[str, np.ndarray, np.ndarray]:
    """The other frame's great circle in the display frame: ("ecliptic", x, y) on equatorial maps and
    ("celestial equator", x, y) on ecliptic maps."""
    circle = np.linspace(0.0, 2.0 * np.pi, n)
    if frame == "equatorial":
        ra, dec = to_equatorial(circle, np.zeros(n), "ecliptic")
        return ("ecliptic", *projected_line(ra, dec))
    lon, lat = from_equatorial(circle, np.zeros(n), "ecliptic")
    return ("celestial equator", *projected_line(lon, lat))


# The Galactic north pole and centre in ICRS (deg; Hipparcos definition of the Galactic frame, ESA 1997, vol. 1,
# section 1.5.3).
GALACTIC_POLE_RADEC_DEG = (192.85948, 27.12825)
GALACTIC_CENTRE_RADEC_DEG = (266.40499, -28.93617)


def galactic_plane(frame: str, n=721) -> tuple[np.ndarray, np.ndarray]:
    """Plane (x, y) of the Galactic equator (b = 0) in the display frame, NaN-separated at the seam."""
    pole = _unit(*np.radians(GALACTIC_POLE_RADEC_DEG))
    centre = _unit(*np.radians(GALACTIC_CENTRE_RADEC_DEG))
    centre = centre - pole * (pole @ centre)  # orthogonal to the pole to the precision of the constants
    centre /= np.linalg.norm(centre)
    longitude = np.linspace(0.0, 2.0 * np.pi, n)
    points = np.outer(centre, np.cos(longitude)) + np.outer(np.cross(pole, centre), np.sin(longitude))
    ra, dec = _angles(points)
    return projected_line(*from_equatorial(ra, dec, frame))

