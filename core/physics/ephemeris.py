"""Solar-System ephemerides: BCRS positions (km) and velocities (km/s) at arrays of TDB Julian dates.

`default_ephemeris()` reads JPL DE421 from the SPK kernel shipped in the ``skyfield-data`` package with
``jplephem.spk.SPK``; any other SPK kernel (e.g. DE440) goes through the same `Ephemeris` class.

Speed: a direct SPK evaluation costs ~1.7 s per body for 1e6 times here. `Ephemeris.state` therefore
evaluates each body once on a uniform grid (step 0.25 d by default) and interpolates with cubic Hermite
polynomials on positions and velocities. Measured against direct SPK evaluation at 20,000 random times in
2014-2019 (tests/core/test_ephemeris.py, which asserts < 0.1 km and < 2e-5 km/s), the largest error per
component is 0.069 km in position and 1e-5 km/s in velocity, both for Mercury (the Moon: 0.019 km, 3e-6 km/s;
every other body below 1e-3 km and 1e-7 km/s); docs/physics.md, section Accuracy. Both models of an
experiment use the same interpolated states, so the error cancels in the catalogue errors.
`Ephemeris.state_exact` is the direct route.
"""

import functools
import os
from dataclasses import dataclass

import numba
import numpy as np
from jplephem.exceptions import OutOfRangeError
from jplephem.spk import SPK, BaseSegment

from core.physics.constants import JD_J2000, SECONDS_PER_DAY
from core.physics.hermite import hermite_coefficients, hermite_piece_nb, hermite_slope_nb, hermite_value_nb
from core.physics.time import jd_to_iso

# NAIF integer codes: planet centres where the kernel has them, barycentres for the giant planets
# (whose system GM is used, see core.physics.constants).
NAIF_CODE = {
    "sun": 10, "mercury": 199, "venus": 299, "earth": 399, "moon": 301, "mars": 499,
    "jupiter": 5, "saturn": 6, "uranus": 7, "neptune": 8,
}


class EphemerisRangeError(ValueError):
    """A requested time lies outside the span of the ephemeris kernel."""


class UnknownBodyError(ValueError):
    """A body name that the ephemeris does not provide."""


def default_kernel_path():
    """Path of the DE421 SPK kernel shipped in the skyfield-data package."""
    import skyfield_data

    return os.path.join(os.path.dirname(skyfield_data.__file__), "data", "de421.bsp")


@functools.cache
def default_ephemeris():
    """The embedded default ephemeris, JPL DE421 (shared, read once)."""
    return Ephemeris(default_kernel_path())


@dataclass
class HermiteGrid:
    """Cubic Hermite pieces on a uniform grid: coef[i] = (c0, c1, c2, c3) with x = c0 + c1 s + c2 s^2 + c3 s^3."""

    origin_jd: float
    step_days: float
    first: int  # index of the first node relative to origin
    coef_km: np.ndarray  # (M - 1, 4, 3)

    @classmethod
    def from_nodes(cls, origin_jd, step_days, first, pos_km, vel_km_day):
        return cls(origin_jd, step_days, first, hermite_coefficients(pos_km, vel_km_day, step_days))

    @classmethod
    def sampled(cls, state, origin_jd, step_days, t_start_jd, t_end_jd, margin_days=0.0):
        """The grid of any state function t_jd -> (km, km/s) on the nodes origin + i step covering the period."""
        first = int(np.floor((t_start_jd - margin_days - origin_jd) / step_days))
        last = int(np.ceil((t_end_jd + margin_days - origin_jd) / step_days))
        pos, vel = state(origin_jd + step_days * np.arange(first, last + 1))
        return cls.from_nodes(origin_jd, step_days, first, pos, vel * SECONDS_PER_DAY)

    @property
    def t0_jd(self):
        """Time of the first node."""
        return self.origin_jd + self.first * self.step_days

    @property
    def last(self):
        return self.first + len(self.coef_km)

    def evaluate(self, t_jd):
        """Position (km) and velocity (km/day) at times inside the grid, arrays (..., 3)."""
        t = np.ascontiguousarray(t_jd, dtype=float).reshape(-1)
        pos, vel = _evaluate_hermite(self.coef_km, self.t0_jd, self.step_days, t)
        return pos.reshape(np.shape(t_jd) + (3,)), vel.reshape(np.shape(t_jd) + (3,))


@numba.njit(cache=True, inline="always")
def hermite_state_nb(coef, t0_jd, step_days, t_jd, pos, vel):
    """Cubic Hermite grid coef (pieces, 4, 3) starting at t0_jd: position (km) and velocity (km/day) at t_jd
    into pos, vel (3,); times outside the grid use its first or last piece."""
    i, s = hermite_piece_nb(t0_jd, step_days, coef.shape[0], t_jd)
    for a in range(3):
        pos[a] = hermite_value_nb(coef, i, s, a)
        vel[a] = hermite_slope_nb(coef, i, s, a) / step_days


@numba.njit(cache=True, nogil=True)
def _evaluate_hermite(coef, t0_jd, step_days, t_jd):
    n = t_jd.size
    pos = np.empty((n, 3))
    vel = np.empty((n, 3))
    for j in range(n):
        hermite_state_nb(coef, t0_jd, step_days, t_jd[j], pos[j], vel[j])
    return pos, vel


class Ephemeris:
    """An SPK kernel giving BCRS states of the bodies in `NAIF_CODE` by name, and of any NAIF code (int) relative
    to the code its segments chain it to (`links`: 0, the SSB, for a planetary kernel; usually 10, the Sun, for
    a small-body kernel)."""

    def __init__(self, spk_path, grid_step_days=0.25):
        self.path = str(spk_path)
        self.name = os.path.basename(self.path)
        self._kernel = SPK.open(self.path)
        self._segments = {(s.center, s.target): s for s in self._kernel.segments}
        self.start_jd = max(s.start_jd for s in self._kernel.segments)
        self.end_jd = min(s.end_jd for s in self._kernel.segments)
        self.grid_step_days = float(grid_step_days)
        self._grids = {}
        self.bodies = tuple(b for b in NAIF_CODE if self._chain_or_none(NAIF_CODE[b]) is not None)

    def __repr__(self):
        return f"Ephemeris({self.name!r}, {jd_to_iso(self.start_jd)[:10]}..{jd_to_iso(self.end_jd)[:10]})"

    def links(self, code):
        """(segments from NAIF `code` towards the SSB as far as this kernel goes, the NAIF code where they end:
        0 for the SSB); no segment for `code` gives ([], code)."""
        chain = []
        while code != 0:
            segment = next((s for (c, t), s in self._segments.items() if t == code), None)
            if segment is None:
                break
            chain.append(segment)
            code = segment.center
        return chain, code

    def _chain_or_none(self, code):
        chain, end = self.links(code)
        return chain if end == 0 else None

    def check_readable(self, code):
        """Raise UnknownBodyError unless this kernel has readable segments for NAIF `code`."""
        self._chain(int(code))

    def _chain(self, body):
        """The segments of a body name (to the SSB) or of an integer NAIF code (to where this kernel ends)."""
        if isinstance(body, int | np.integer):
            chain, _ = self.links(int(body))
            if not chain:
                raise UnknownBodyError(f"{self.name} has no segment for NAIF code {body}")
            unreadable = [s for s in chain if type(s) is BaseSegment]  # jplephem's class for unsupported types
            if unreadable:
                segment = unreadable[0]
                raise UnknownBodyError(f"{self.name}: segment {segment.target} (SPK type {segment.data_type}) cannot "
                                       "be read; jplephem reads SPK types 2, 3 and 9")
            return chain
        if body not in self.bodies:
            raise UnknownBodyError(f"unknown body {body!r}; {self.name} provides: {', '.join(self.bodies)}")
        return self._chain_or_none(NAIF_CODE[body])

    def check_span(self, t_jd):
        """Raise EphemerisRangeError unless every time lies inside the kernel span."""
        t = np.asarray(t_jd, dtype=float)
        if t.size and (t.min() < self.start_jd or t.max() > self.end_jd):
            bad = t.min() if t.min() < self.start_jd else t.max()
            raise EphemerisRangeError(
                f"time {jd_to_iso(bad)[:16]} (JD {bad:.1f}) is outside the span of {self.name}: "
                f"{jd_to_iso(self.start_jd)[:10]} to {jd_to_iso(self.end_jd)[:10]}"
            )

    def state_exact(self, body, t_jd):
        """BCRS position (km) and velocity (km/s), arrays (N, 3), straight from the SPK polynomials."""
        chain = self._chain(body)
        t = np.atleast_1d(np.asarray(t_jd, dtype=float))
        self.check_span(t)
        pos = np.zeros((3, t.size))
        vel = np.zeros((3, t.size))
        try:
            for segment in chain:
                p, v = segment.compute_and_differentiate(t.ravel())
                pos += p.reshape(3, -1)
                vel += v.reshape(3, -1)
        except OutOfRangeError as exc:  # pragma: no cover - check_span catches it first
            raise EphemerisRangeError(str(exc)) from None
        shape = np.shape(t_jd) + (3,)
        return pos.T.reshape(shape), (vel.T / SECONDS_PER_DAY).reshape(shape)

    def _grid(self, body, lo_jd, hi_jd):
        h = self.grid_step_days
        first = int(np.floor((lo_jd - self.start_jd) / h)) - 1
        last = int(np.ceil((hi_jd - self.start_jd) / h)) + 1
        first = max(first, 0)
        last = min(last, int(np.floor((self.end_jd - self.start_jd) / h)))
        grid = self._grids.get(body)
        if grid is not None and grid.first <= first and grid.last >= last:
            return grid
        if grid is not None:  # grow the cached span, never shrink it
            first, last = min(first, grid.first), max(last, grid.last)
        first = max(first - 120, 0)  # pad by ~30 days so neighbouring requests hit the cache
        last = min(last + 120, int(np.floor((self.end_jd - self.start_jd) / h)))
        nodes = self.start_jd + h * np.arange(first, last + 1)
        pos, vel = self.state_exact(body, nodes)
        grid = HermiteGrid.from_nodes(self.start_jd, h, first, pos, vel * SECONDS_PER_DAY)
        self._grids[body] = grid
        return grid

    def state(self, body, t_jd):
        """BCRS position (km) and velocity (km/s), arrays (..., 3) for times (...), by Hermite interpolation."""
        t = np.asarray(t_jd, dtype=float)
        self._chain(body)
        self.check_span(t)
        if t.size == 0:
            return np.zeros(t.shape + (3,)), np.zeros(t.shape + (3,))
        grid = self._grid(body, float(t.min()), float(t.max()))
        pos, vel_km_day = grid.evaluate(t)
        # The last partial grid interval (< one step before the kernel end) is evaluated exactly.
        tail = t > grid.origin_jd + grid.step_days * grid.last
        if np.any(tail):
            pos[tail], vel_tail = self.state_exact(body, t[tail])
            vel_km_day[tail] = vel_tail * SECONDS_PER_DAY
        return pos, vel_km_day / SECONDS_PER_DAY

    def position(self, body, t_jd):
        """BCRS position in km, array (..., 3)."""
        return self.state(body, t_jd)[0]


@dataclass(frozen=True)
class FictitiousBody:
    """A deflector not in the kernel: BCRS position (km) at `t_ref_jd`, moving uniformly with `velocity_kms`."""

    name: str
    gm_km3_s2: float
    position_km: tuple
    velocity_kms: tuple = (0.0, 0.0, 0.0)
    t_ref_jd: float = JD_J2000

    def state(self, t_jd):
        """BCRS position (km) and velocity (km/s), arrays (..., 3)."""
        t = np.asarray(t_jd, dtype=float)[..., None]
        v = np.asarray(self.velocity_kms, dtype=float)
        x = np.asarray(self.position_km, dtype=float) + v * (t - self.t_ref_jd) * SECONDS_PER_DAY
        return x, np.broadcast_to(v, x.shape).copy()
