"""The simplified analytic error model (docs/statistics.md, section Analytic error model): one deflector, no
attitude, source by source.

For each source the error left by a deflector B missing from the fitting model is the least-squares fit of
its AL deflection signal with the source's five-parameter model,

    S_j = sin theta_j e_a^k + cos theta_j e_d^k            (scan direction at k_j; AL only)
    B_ji = S_j . dk_j/dA_i,  O_j = S_j . (n_j - k_j),      Delta_A = (B^T B)^-1 B^T O,

with n_j - k_j the monopole of B alone (`single_deflector_model`), i.e. exactly Delta_phi_B,j d_B,j (the
monopole vector is perpendicular to k, of length Delta_phi_B and pointing along d_B). Observation times and
scan angles come from the scanning law (`find_transits`) or are drawn uniformly (seeded) at the same times.
The N -> infinity linear-regression limit (parallax not fitted) integrates the deflection over a uniform grid
of times: Delta_l = (2 m_B / T) I, Delta_mu = (24 m_B / T^3) J.

Errors are (N, 5) arrays in the column order of core.products.stats.PARAMETERS, uas and uas/yr. Without attitude
there is no frame to remove: `run_analytic` writes the run folder with remove_frame=False. Parallax is not
fitted in the infinite limit (its column is 0); the finite fits may leave it out too (`fit_parallax=False`).
Body positions are taken at the retarded time unless `retarded_time=False`; transits whose ray passes behind
the deflector's disc are dropped, as in the solve. The infinite limit averages over *all* times, including
those at which the scanning law never looks at a source (within 45 deg of the Sun): use the finite fits for
the Sun. Times are TDB JDs (TCB - TDB rate differences are irrelevant here).
"""

import time
from dataclasses import dataclass, replace

import numpy as np
from numba import njit, prange

from core.experiment.config import NODES_PER_DAY, AnalyticConfig
from core.experiment.pipeline import no_progress
from core.physics import constants as const
from core.physics.ephemeris import default_ephemeris
from core.physics.grem import (
    RelativityModel,
    coordinate_direction,
    normal_triad,
    tangent_vectors,
)
from core.physics.grem.source import time_since_epoch_yr
from core.physics.observer import ECLIPTIC_POLE_ICRS, gaia_observer
from core.physics.vectors import dot, norm
from core.products.runfolder import write_run
from core.solver import CONDITION_LIMIT
from core.survey.observations import occulted_transits
from core.survey.transits import find_transits
from core.survey.truth import survey
from core.vocabulary import CHUNK_ROWS

# The parameters the infinite limit fits (indices into PARAMETERS): all but the parallax.
FITTED_WITHOUT_PARALLAX = (0, 1, 3, 4)


def single_deflector_model(deflector, retarded_time=True, quadrupole=False):
    """GREM with `deflector` alone: its monopole, plus its J2 quadrupole if `quadrupole` (the documented model has
    none)."""
    return RelativityModel(deflectors=(deflector,), quadrupoles=quadrupole, retarded_time=retarded_time)


def random_scan_angles(n, seed=0):
    """n scan angles (rad) drawn uniformly in [-pi, pi) with a seeded generator."""
    return np.random.default_rng(seed).uniform(-np.pi, np.pi, n)


def scan_directions(k, theta_rad):
    """S = sin theta e_a^k + cos theta e_d^k (unit, (..., 3)), the AL scan direction at directions k."""
    e_alpha, e_delta = tangent_vectors(k)
    return np.sin(theta_rad)[..., None] * e_alpha + np.cos(theta_rad)[..., None] * e_delta


def along_scan_rows(params, source_index, t_jd, theta_rad, model, observer):
    """Design rows B (M, 5) and AL deflection signal O (uas, (M,)) of observations of `params` sources.

    B_ji = S_j . dk_j/dA_i (alpha* convention; per rad and per rad/yr, so B Delta_A in uas for Delta_A in uas
    and uas/yr); O_j = S_j . (n_j - k_j) with the model's deflection at the true k_j.
    """
    ra, dec, plx, pmra, pmdec = params.take(source_index)
    x_obs, _ = observer.state(t_jd)
    k = coordinate_direction(ra, dec, plx, pmra, pmdec, params.epoch_jd, t_jd, x_obs)
    e_alpha, e_delta, l = normal_triad(ra, dec)
    s = scan_directions(k, theta_rad)
    tau_yr = time_since_epoch_yr(l, t_jd, params.epoch_jd, x_obs)
    dn = sum(model.deflection_terms(k, t_jd, x_obs).values())
    return scan_projected_partials(s, e_alpha, e_delta, tau_yr, x_obs), dot(dn, s) / const.UAS


def scan_projected_partials(s, e_alpha, e_delta, tau_yr, x_obs_km):
    """S . dk/dA (M, 5) for scan directions S perpendicular to k: then S . dk/dA = S . dm/dA (|m| = 1, as in
    core.physics.grem.direction_partials), dm/dA = (e_alpha, e_delta, -x_o/AU, tau e_alpha, tau e_delta) at l."""
    along_alpha, along_delta = dot(s, e_alpha), dot(s, e_delta)
    return np.stack([along_alpha, along_delta, -dot(s, x_obs_km) / const.AU_KM, tau_yr * along_alpha,
                     tau_yr * along_delta], axis=-1)


@dataclass
class AnalyticSolution:
    """Per-source errors (N, 5) in uas, uas/yr (NaN where unsolvable), solvable mask and AL observation counts."""

    errors_uas: np.ndarray
    solvable: np.ndarray
    n_obs: np.ndarray


def solve_normal_equations(normal, rhs, n_obs, fit_parallax=True):
    """Batched (B^T B)^-1 B^T O of per-source blocks (N, 5, 5), (N, 5); parallax left out when not fitted."""
    fitted = np.arange(5) if fit_parallax else np.array(FITTED_WITHOUT_PARALLAX)
    a = normal[:, fitted[:, None], fitted]
    b = rhs[:, fitted]
    solvable = n_obs >= fitted.size
    if solvable.any():
        solvable[solvable] = np.linalg.cond(a[solvable]) < CONDITION_LIMIT
    a[~solvable] = np.eye(fitted.size)
    b[~solvable] = 0.0
    errors = np.zeros_like(rhs)
    errors[:, fitted] = np.linalg.solve(a, b[..., None])[..., 0]
    errors[~solvable] = np.nan
    return AnalyticSolution(errors, solvable, n_obs)


def analytic_errors(params, source_index, t_jd, theta_rad, deflector, observer, *, retarded_time=True,
                    fit_parallax=True, quadrupole=False, progress=None):
    """Least-squares errors of every source from its AL observations (source index, TDB JD, scan angle rad).

    `quadrupole` adds the deflector's J2 to O (a giant planet left out of the solve takes its J2 with it: ~1 %
    of the monopole a few radii off the limb). Observations are processed in blocks of CHUNK_ROWS in source
    order, and the per-source normal equations summed with np.add.reduceat; the solves are batched. Returns an
    AnalyticSolution.
    """
    model = single_deflector_model(deflector, retarded_time, quadrupole)
    n_sources = params.ra_rad.size
    order = np.argsort(source_index, kind="stable")
    normal = np.zeros((n_sources, 5, 5))
    rhs = np.zeros((n_sources, 5))
    m = order.size
    for lo in range(0, m, CHUNK_ROWS):
        rows = order[lo:lo + CHUNK_ROWS]
        src = source_index[rows]
        b, o = along_scan_rows(params, src, t_jd[rows], theta_rad[rows], model, observer)
        starts = np.flatnonzero(np.diff(src, prepend=-1))
        sources = src[starts]
        normal[sources] += np.add.reduceat(b[:, :, None] * b[:, None, :], starts)
        rhs[sources] += np.add.reduceat(b * o[:, None], starts)
        if progress:
            progress(min(lo + CHUNK_ROWS, m) / m)
    return solve_normal_equations(normal, rhs, np.bincount(source_index, minlength=n_sources), fit_parallax)


@dataclass(frozen=True)
class CircularOrbit:
    """A circular orbit about the barycentre in the ecliptic plane (J2000 obliquity), as a BCRS state.

    radius_km, period_days and the ecliptic longitude phase_rad at t0_jd; state() has the signature of an
    ephemeris body's (and of an observer's), so it serves as both.
    """

    radius_km: float
    period_days: float
    phase_rad: float
    t0_jd: float = const.JD_J2000

    def state(self, t_jd):
        """BCRS position (km) and velocity (km/s), arrays (..., 3)."""
        rate_rad_day = 2 * np.pi / self.period_days
        lon = (self.phase_rad + rate_rad_day * (np.asarray(t_jd, dtype=float) - self.t0_jd))[..., None]
        x_axis, y_axis = np.array([1.0, 0.0, 0.0]), np.cross(ECLIPTIC_POLE_ICRS, [1.0, 0.0, 0.0])
        x = self.radius_km * (np.cos(lon) * x_axis + np.sin(lon) * y_axis)
        v = self.radius_km * rate_rad_day / const.SECONDS_PER_DAY * (-np.sin(lon) * x_axis + np.cos(lon) * y_axis)
        return x, v


def fitted_circular_orbit(state, t_start_jd, t_end_jd, n_samples=2000):
    """The CircularOrbit closest to a BCRS state function over [t_start, t_end] (TDB JD).

    Radius: mean distance from the ecliptic pole axis; longitude: a straight-line fit of the unwrapped
    ecliptic longitude against time (phase at the middle of the span).
    """
    t = np.linspace(t_start_jd, t_end_jd, n_samples)
    x = state(t)[0]
    y_axis = np.cross(ECLIPTIC_POLE_ICRS, [1.0, 0.0, 0.0])
    ex, ey = x[:, 0], x @ y_axis
    t_mid = 0.5 * (t_start_jd + t_end_jd)
    rate, phase = np.polyfit(t - t_mid, np.unwrap(np.arctan2(ey, ex)), 1)
    return CircularOrbit(float(np.mean(np.hypot(ex, ey))), float(2 * np.pi / rate), float(np.mod(phase, 2 * np.pi)),
                         float(t_mid))


def on_orbit(deflector, orbit):
    """The deflector moved onto a circular orbit (same GM and radius)."""
    return replace(deflector, state=orbit.state)


@njit(cache=True, parallel=True)
def _regression_sums(l, e_ob, weights, sin2_disc):
    """sum_g weights[g, r] f_g for r = 0, 1 and each source l (n, 3), f_g = (c l - e_g) / (1 - c), c = l . e_g.

    Nodes with the ray behind the body's disc (c > 0, sin^2 psi < sin2_disc[g]) or psi = 0 are left out.
    """
    out = np.zeros((l.shape[0], 2, 3))
    for i in prange(l.shape[0]):
        lx, ly, lz = l[i, 0], l[i, 1], l[i, 2]
        along_l0 = along_l1 = bx0 = by0 = bz0 = bx1 = by1 = bz1 = 0.0
        for g in range(e_ob.shape[0]):
            ex, ey, ez = e_ob[g, 0], e_ob[g, 1], e_ob[g, 2]
            c = lx * ex + ly * ey + lz * ez
            one_minus_c = 1.0 - c
            if one_minus_c <= 0.0 or (c > 0.0 and one_minus_c * (1.0 + c) < sin2_disc[g]):
                continue
            w0, w1 = weights[g, 0] / one_minus_c, weights[g, 1] / one_minus_c
            along_l0 += w0 * c
            along_l1 += w1 * c
            bx0 += w0 * ex
            by0 += w0 * ey
            bz0 += w0 * ez
            bx1 += w1 * ex
            by1 += w1 * ey
            bz1 += w1 * ez
        out[i, 0, 0], out[i, 0, 1], out[i, 0, 2] = along_l0 * lx - bx0, along_l0 * ly - by0, along_l0 * lz - bz0
        out[i, 1, 0], out[i, 1, 1], out[i, 1, 2] = along_l1 * lx - bx1, along_l1 * ly - by1, along_l1 * lz - bz1
    return out


def infinite_limit_errors(ra_rad, dec_rad, deflector, observer, t_start_jd, t_end_jd, *, nodes_per_day=NODES_PER_DAY,
                          retarded_time=True):
    """N -> infinity errors (N, 5) in uas, uas/yr, parallax not fitted (column 0), epoch mid-span.

        I = int [(x_oB x l) x l] / |x_oB x l|^2 [1 + x_oB . l / |x_oB|] dt = int (c l - e_oB) / (d (1 - c)) dt,
        e_oB = x_oB / d, d = |x_oB|, c = e_oB . l;  Delta_l = (2 m_B / T) I,  Delta_mu = (24 m_B / T^3) J

    (J: I with the extra factor t - t_ep), on a uniform midpoint grid of `nodes_per_day` over [t_start, t_end]:
    Delta_l = 2 m_B <f>, Delta_mu = 2 m_B <tau f> / <tau^2>, the least-squares line through the grid. The
    integrand peaks for a source near the body's path, over psi_min / (the body's apparent rate); 4 nodes a day
    resolve Jupiter passes beyond ~0.05 deg. Nodes where the ray is behind the body's disc are left out.
    `observer` is any object with state(t_jd) -> (x_km, v_kms), e.g. a GaiaLikeObserver or a CircularOrbit,
    and so is the deflector's own state (see `on_orbit`).
    """
    span_days = t_end_jd - t_start_jd
    n_nodes = max(int(np.ceil(span_days * nodes_per_day)), 2)
    t = t_start_jd + (np.arange(n_nodes) + 0.5) * (span_days / n_nodes)
    x_ob = single_deflector_model(deflector, retarded_time).body_positions(t, observer.state(t)[0])[0]
    d = norm(x_ob)
    tau_yr = (t - 0.5 * (t_start_jd + t_end_jd)) / const.DAYS_PER_JULIAN_YEAR
    m_km = deflector.gm_km3_s2 / const.C_KMS**2
    weights = np.stack([np.ones(n_nodes), tau_yr / np.mean(tau_yr**2)], axis=-1) * (2 * m_km / n_nodes / d[:, None])
    e_alpha, e_delta, l = normal_triad(np.asarray(ra_rad, dtype=float), np.asarray(dec_rad, dtype=float))
    delta = _regression_sums(np.ascontiguousarray(l), x_ob / d[:, None], weights, (deflector.radius_km / d) ** 2)
    errors = np.zeros(l.shape[:-1] + (5,))
    for column, (row, e) in zip((0, 1, 3, 4), ((0, e_alpha), (0, e_delta), (1, e_alpha), (1, e_delta)), strict=True):
        errors[:, column] = dot(delta[:, row], e) / const.UAS
    return errors


def run_analytic(config: AnalyticConfig, run_dir, progress=None):
    """Run the analytic model on a catalogue and write the run folder (as `solve` does); returns stats.json."""
    progress = progress or no_progress
    start = time.perf_counter()
    timings = {}
    eph = default_ephemeris()
    progress("catalogue", 0.0)
    setup = survey(config)
    start_jd, end_jd, catalog, truth = setup.start_jd, setup.end_jd, setup.catalog, setup.truth
    # A multiple star's components: the fit is linear in the signal, so their errors add.
    deflectors, observer = config.deflectors(eph), gaia_observer(eph, config.observer)
    timings["catalogue"] = time.perf_counter() - start
    tick = time.perf_counter()
    if config.infinite:
        errors = sum(infinite_limit_errors(truth.ra_rad, truth.dec_rad, deflector, observer, start_jd, end_jd,
                                           nodes_per_day=config.nodes_per_day, retarded_time=config.retarded_time)
                     for deflector in deflectors)
        solution = AnalyticSolution(errors, np.ones(len(catalog), bool), np.zeros(len(catalog), np.int64))
        n_observations = 0
    else:
        progress("transits", 0.0)
        transits = find_transits(setup.law, catalog.unit_vectors(), start_jd, end_jd,
                                 progress=lambda f: progress("transits", f))
        seen = ~occulted_transits(truth, transits, RelativityModel(deflectors=deflectors), observer)
        src, t_jd = transits.source_index[seen], transits.t_jd[seen]
        theta = transits.theta_rad[seen] if config.scan_angles == "law" else random_scan_angles(src.size, config.seed)
        timings["transits"] = time.perf_counter() - tick
        tick = time.perf_counter()
        parts = [analytic_errors(truth, src, t_jd, theta, deflector, observer, retarded_time=config.retarded_time,
                                 progress=lambda f, i=i: progress("solve", (i + f) / len(deflectors)))
                 for i, deflector in enumerate(deflectors)]
        solution = replace(parts[0], errors_uas=sum(part.errors_uas for part in parts))
        n_observations = int(src.size)
    timings["solve"] = time.perf_counter() - tick
    timings["total"] = time.perf_counter() - start
    progress("write", 0.0)
    extra = {"config": config.model_dump(mode="json"), "n_observations": n_observations, "convergence": [],
             "deflector": {"name": deflectors[0].body, "gm_km3_s2": sum(d.gm_km3_s2 for d in deflectors)},
             "timings_s": {k: round(v, 3) for k, v in timings.items()}}
    solvable = solution.solvable
    document = write_run(run_dir, catalog, solution.errors_uas, solvable, solution.n_obs, remove_frame=False,
                         keep_parallax_zero_point=config.keep_parallax_zero_point, extra=extra)
    progress("done", 1.0)
    return document

