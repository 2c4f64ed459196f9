"""The astrometric noise limit of the asteroid belt: the summed catalogue errors of a population of bodies too
small to model one by one, as E%(kappa), and the accuracy floor it sets (docs/noise.md, section The asteroid belt).

Assumptions (each stated in docs/noise.md):

1. Masses: a rank-mass power law GM_k = GM_1 k^-beta, fitted (least squares in log GM against log k) to the
   published GM of the largest bodies (Ceres, Vesta, Pallas, Hygiea: SOURCED_GM_KM3_S2) and extrapolated to
   `n_bodies` ranks.
2. Orbits: each body of the population moves on one of the reference orbits (the shipped bodies'), with equal
   weight; its per-source errors are those of the reference body scaled by GM_k / GM_ref, which is exact in
   the analytic model (the fit is linear in the deflection, and the deflection in GM).
3. Independence: bodies are on independent paths, so the fraction of sources untouched by all is the product
   of each one's, E%(kappa) = 100 [1 - prod_k (1 - f_k(kappa))].
4. Band tail: below what a catalogue of N sources resolves (fewer than MIN_RESOLVED_SOURCES sources above the
   level), a body's fraction follows f(level) ~ 1/level: the sources with an error >= level lie in a band
   along the path whose width scales as GM / level (tested on the resolved part of the curves).
"""

import numpy as np

from core.products.stats import KAPPA

# Published GM (km^3/s^2) of the four most massive main-belt bodies, by rank: Ceres, Pallas, Hygiea from the
# Horizons/SBDB records of core/physics/data/minor_bodies.json; Vesta 17.2882 (VESTA20H, Konopliv et al.
# 2014, Icarus 240, 103, as the GM 317288244969.3 m^3/s^2 of pyshtools' constants.Vesta).
SOURCED_GM_KM3_S2 = {"ceres": 62.6284, "vesta": 17.2882, "pallas": 13.63, "hygiea": 5.833}
SOURCED_GM_BY_RANK_KM3_S2 = tuple(SOURCED_GM_KM3_S2.values())
MIN_RESOLVED_SOURCES = 20


def rank_mass_law(gm_by_rank=SOURCED_GM_BY_RANK_KM3_S2):
    """(GM_1 km^3/s^2, beta) of GM_k = GM_1 k^-beta fitted in log-log to GMs sorted by rank (1, 2, ...)."""
    gm = np.sort(np.asarray(gm_by_rank, dtype=float))[::-1]
    slope, intercept = np.polyfit(np.log(np.arange(1, gm.size + 1)), np.log(gm), 1)
    return float(np.exp(intercept)), float(-slope)


def population_gm(first_rank, n_bodies, gm_1, beta):
    """GM (km^3/s^2) of ranks first_rank .. n_bodies of the rank-mass law."""
    return gm_1 * np.arange(first_rank, n_bodies + 1, dtype=float) ** -beta


def body_fraction(worst_sorted_uas, level_uas):
    """Fraction of sources whose worst error (sorted ascending, uas) is >= each level, with the 1/level band
    tail below MIN_RESOLVED_SOURCES sources (assumption 4)."""
    worst = np.asarray(worst_sorted_uas, dtype=float)
    n = worst.size
    level = np.asarray(level_uas, dtype=float)
    counted = (n - np.searchsorted(worst, level, side="left")) / n
    resolved_level = worst[n - MIN_RESOLVED_SOURCES] if n >= MIN_RESOLVED_SOURCES else np.inf
    tail = (MIN_RESOLVED_SOURCES / n) * resolved_level / np.maximum(level, 1e-300)
    return np.where(level > resolved_level, np.minimum(tail, counted.max(initial=0.0) + tail), counted)


def population_e_percent(reference_errors, reference_gm, population, kappa_uas=KAPPA):
    """E%(kappa) of a population (GM array, km^3/s^2) on the reference orbits.

    `reference_errors`: dict name -> (N, 5) errors (uas) of a reference body of GM reference_gm[name].
    """
    kappa = np.asarray(kappa_uas, dtype=float)
    log_untouched = np.zeros_like(kappa)
    worst = {name: np.sort(np.max(np.abs(e), axis=1)) for name, e in reference_errors.items()}
    for gm in np.asarray(population, dtype=float):
        f = np.mean([body_fraction(worst[name], kappa * reference_gm[name] / gm) for name in worst], axis=0)
        log_untouched += np.log1p(-np.minimum(f, 1.0 - 1e-15))
    return 100.0 * -np.expm1(log_untouched)


def noise_floor_uas(kappa_uas, e_percent_values, fraction):
    """The smallest accuracy E (uas) with E%(E) <= 100 fraction, by log-log interpolation on the kappa grid."""
    kappa = np.asarray(kappa_uas, dtype=float)
    values = np.maximum(np.asarray(e_percent_values, dtype=float), 1e-300)
    target = 100.0 * fraction
    if values[0] <= target:
        return float(kappa[0])
    above = np.flatnonzero(values > target)[-1]
    if above == kappa.size - 1:
        return float("inf")
    x0, x1 = np.log(kappa[above]), np.log(kappa[above + 1])
    y0, y1 = np.log(values[above]), np.log(values[above + 1])
    return float(np.exp(x0 + (np.log(target) - y0) * (x1 - x0) / (y1 - y0)))
