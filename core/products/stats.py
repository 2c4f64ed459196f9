"""Catalogue-error statistics: E%(kappa), per-parameter summaries, histograms and the parallax zero-point.

Errors are `fitted - true` per source, an array (n, 5) in the order of `PARAMETERS`: positions and parallax
in uas, proper motions in uas/yr (docs/statistics.md, section Errors). Every function returns plain Python floats and
lists so that the results go straight into stats.json.
"""

import numpy as np

from core.vocabulary import PARAMETERS

PARALLAX_COLUMN = PARAMETERS.index("parallax_uas")

# Thresholds of E%(kappa): uas for positions and parallax, uas/yr for proper motions.
KAPPA = (0.1, 1.0, 3.0, 10.0, 25.0, 50.0)

# Histogram grid: bins of equal width in log10 |error| (HISTOGRAM_BINS_PER_DECADE per decade) above
# HISTOGRAM_FLOOR (uas or uas/yr), mirrored to negative errors, with one linear bin [-floor, floor] at zero.
HISTOGRAM_BINS_PER_DECADE = 5
HISTOGRAM_FLOOR = 1e-3

# Tukey biweight tuning constant in units of the raw median absolute deviation (Beers et al. 1990, AJ 100, 32:
# c = 6 MAD ~ 4 sigma for Gaussian errors).
BIWEIGHT_C_MAD = 6.0


def as_error_array(errors):
    """Return `errors` as a float64 array (n, 5), n > 0, all finite; raise ValueError otherwise."""
    errors = np.asarray(errors, dtype=np.float64)
    if errors.ndim != 2 or errors.shape[1] != len(PARAMETERS):
        raise ValueError(f"errors must have shape (n, {len(PARAMETERS)}), got {errors.shape}")
    if errors.shape[0] == 0:
        raise ValueError("errors must hold at least one source (n = 0)")
    if not np.all(np.isfinite(errors)):
        raise ValueError("errors must be finite (found NaN or infinity)")
    return errors


def _as_values(values):
    values = np.asarray(values, dtype=np.float64)
    if values.ndim != 1 or values.size == 0:
        raise ValueError(f"values must be a non-empty 1-d array, got shape {values.shape}")
    if not np.all(np.isfinite(values)):
        raise ValueError("values must be finite (found NaN or infinity)")
    return values


def e_percent(errors, kappa=KAPPA):
    """E%(kappa) = 100 n_kappa / n, n_kappa = sources with |error| >= kappa in at least one parameter.

    `errors` (n, 5) in uas and uas/yr; `kappa` a sequence of thresholds (uas or uas/yr). Returns (len(kappa),).
    """
    errors = as_error_array(errors)
    worst = np.sort(np.max(np.abs(errors), axis=1))
    n_below = np.searchsorted(worst, np.asarray(kappa, dtype=np.float64), side="left")
    return 100.0 * (worst.size - n_below) / worst.size


# Two-sided 95 % normal quantile of the Wilson score interval.
Z95 = 1.959963984540054


def wilson_interval(k, n, z=Z95):
    """Wilson score interval (lo, hi) of a binomial proportion k / n (Wilson 1927, JASA 22, 209), arrays or scalars.

        centre = (p + z^2 / 2n) / (1 + z^2 / n),  half = z sqrt(p (1 - p) / n + z^2 / 4n^2) / (1 + z^2 / n)

    with p = k / n; it stays inside [0, 1] and is not empty at k = 0 or k = n (unlike the normal interval).
    """
    k = np.asarray(k, dtype=np.float64)
    n = np.asarray(n, dtype=np.float64)
    if np.any(n <= 0) or np.any(k < 0) or np.any(k > n):
        raise ValueError("the Wilson interval needs 0 <= k <= n and n > 0")
    p = k / n
    denominator = 1.0 + z * z / n
    centre = (p + z * z / (2.0 * n)) / denominator
    half = z * np.sqrt(p * (1.0 - p) / n + z * z / (4.0 * n * n)) / denominator
    lo = np.where(k == 0, 0.0, np.clip(centre - half, 0.0, 1.0))  # exact ends (no rounding past p)
    hi = np.where(k == n, 1.0, np.clip(centre + half, 0.0, 1.0))
    return (lo, hi) if lo.ndim else (float(lo), float(hi))


def percent_ci95(percent, n):
    """Wilson 95 % intervals [[lo, hi], ...] in percent of percentages `percent` of n sources."""
    k = np.rint(np.asarray(percent, dtype=np.float64) * n / 100.0)
    lo, hi = wilson_interval(k, n)
    return [[float(100.0 * a), float(100.0 * b)] for a, b in zip(np.atleast_1d(lo), np.atleast_1d(hi), strict=True)]


def e_percent_ci95(errors, kappa=KAPPA):
    """The Wilson 95 % interval of every E%(kappa), in percent: [[lo, hi], ...] (len(kappa) pairs).

    E% counts the n_kappa of n sources with an error >= kappa: a binomial proportion whose sampling error (which
    sources the catalogue happened to draw) the interval states.
    """
    errors = as_error_array(errors)
    return percent_ci95(e_percent(errors, kappa), errors.shape[0])


def max_abs_error_at(errors):
    """(row, parameter name) of the largest |error| over all sources and parameters of `errors` (n, 5)."""
    errors = as_error_array(errors)
    row, column = np.unravel_index(int(np.argmax(np.abs(errors))), errors.shape)
    return int(row), PARAMETERS[int(column)]


def parameter_summary(values):
    """Median, standard deviation (ddof=0), max |.|, quartiles q1 and q3 (linear interpolation), min and max."""
    values = _as_values(values)
    q1, median, q3 = np.percentile(values, [25.0, 50.0, 75.0])
    return {
        "median": float(median),
        "std": float(np.std(values)),
        "max_abs": float(np.max(np.abs(values))),
        "q1": float(q1),
        "q3": float(q3),
        "min": float(np.min(values)),
        "max": float(np.max(values)),
    }


def symmetric_log_edges(max_abs, floor=HISTOGRAM_FLOOR, bins_per_decade=HISTOGRAM_BINS_PER_DECADE):
    """Histogram edges -e_k ... -floor, floor ... e_k with e_j = floor 10^(j / bins_per_decade), e_k >= max_abs.

    The grid is fixed (only its extent follows the data), so histograms of different runs share their bins.
    """
    k_top = 1
    if max_abs > floor:
        k_top = max(1, int(np.ceil(bins_per_decade * np.log10(max_abs / floor) - 1e-9)))
        if floor * 10.0 ** (k_top / bins_per_decade) < max_abs:
            k_top += 1
    positive = floor * 10.0 ** (np.arange(k_top + 1) / bins_per_decade)
    return np.concatenate([-positive[::-1], positive])


def histograms(errors, floor=HISTOGRAM_FLOOR, bins_per_decade=HISTOGRAM_BINS_PER_DECADE):
    """Per parameter {"edges": [...], "counts": [...]} on the `symmetric_log_edges` grid; counts sum to n.

    Errors span from numerical noise (~1e-4 uas) to mas, so the bins are logarithmic in |error|; plot them
    against a symmetric-log axis. Edges in uas (positions, parallax) or uas/yr (proper motions).
    """
    errors = as_error_array(errors)
    result = {}
    for name, column in zip(PARAMETERS, errors.T, strict=True):
        edges = symmetric_log_edges(np.max(np.abs(column)), floor, bins_per_decade)
        counts, _ = np.histogram(column, bins=edges)
        result[name] = {"edges": edges.tolist(), "counts": counts.tolist()}
    return result


def parallax_zero_point_uas(parallax_errors):
    """Global parallax offset (uas): Tukey biweight location of the parallax errors, iterated from the median.

    Scale: the raw median absolute deviation (MAD), fixed; weights (1 - u^2)^2 with u = (x - mu) / (6 MAD),
    zero beyond. Sources far from the bulk (e.g. close to a planet) get zero weight, so a Sun-fixed
    deflection pattern's global offset is recovered unbiased by them. If MAD = 0 (over half of the
    values equal) the median is returned.
    """
    x = _as_values(parallax_errors)
    mu = np.median(x)
    mad = np.median(np.abs(x - mu))
    if mad == 0.0:
        return float(mu)
    scale = BIWEIGHT_C_MAD * mad
    for _ in range(100):
        u2 = ((x - mu) / scale) ** 2
        w = np.where(u2 < 1.0, (1.0 - u2) ** 2, 0.0)
        mu_next = np.sum(w * x) / np.sum(w)
        converged = abs(mu_next - mu) <= 1e-12 * scale
        mu = mu_next
        if converged:
            break
    return float(mu)


# The global parallax zero-point is estimated from, and removed from, a catalogue only where it means a global
# offset: at least ZERO_POINT_MIN_SOURCES sources, with at least ZERO_POINT_MIN_PER_CELL of them in each of the
# ZERO_POINT_SKY_CELLS equal-area sky cells (3 bands in sin(dec) split at +-1/3, times 4 quadrants in RA).
# A smaller or partial-sky sample would take its own (local, deflection-shaped) errors for the zero-point:
# one source's whole parallax error, for instance.
ZERO_POINT_MIN_SOURCES = 1000
ZERO_POINT_SKY_CELLS = 12
ZERO_POINT_MIN_PER_CELL = 20


def sky_cell_counts(ra_rad, dec_rad):
    """Sources in each of the 12 equal-area cells (3 bands in sin(dec) x 4 quadrants in RA), shape (12,)."""
    ra = np.remainder(np.asarray(ra_rad, dtype=np.float64), 2 * np.pi)
    band = np.clip(np.floor((np.sin(np.asarray(dec_rad, dtype=np.float64)) + 1.0) * 1.5), 0, 2).astype(int)
    quadrant = np.clip(np.floor(ra / (np.pi / 2)), 0, 3).astype(int)
    return np.bincount(4 * band + quadrant, minlength=ZERO_POINT_SKY_CELLS)


def parallax_zero_point_rule(ra_rad, dec_rad):
    """(applicable, reason): whether the sources (ra, dec in rad) can define a global parallax zero-point.

    Applicable for at least ZERO_POINT_MIN_SOURCES sources with at least ZERO_POINT_MIN_PER_CELL in every one of
    the ZERO_POINT_SKY_CELLS equal-area sky cells (`sky_cell_counts`); the reason says which test decided.
    """
    n = int(np.size(ra_rad))
    if n < ZERO_POINT_MIN_SOURCES:
        return False, (f"not removed: {n} sources, fewer than the {ZERO_POINT_MIN_SOURCES} needed to estimate a "
                       "global parallax zero-point")
    counts = sky_cell_counts(ra_rad, dec_rad)
    sparse = int(np.count_nonzero(counts < ZERO_POINT_MIN_PER_CELL))
    if sparse:
        return False, (f"not removed: {sparse} of the {ZERO_POINT_SKY_CELLS} equal-area sky cells hold fewer than "
                       f"{ZERO_POINT_MIN_PER_CELL} sources; a global zero-point needs the whole sky")
    return True, (f"removed: estimated from {n} sources covering the whole sky (at least {int(counts.min())} in "
                  f"each of {ZERO_POINT_SKY_CELLS} equal-area cells)")


def parallax_zero_point_decision(ra_rad, dec_rad, keep=False):
    """The stats.json keys parallax_zero_point_removed (bool) and parallax_zero_point_note (str, why).

    Removed when the rule allows it (`parallax_zero_point_rule`) unless `keep` (the run asked to keep it).
    """
    applicable, reason = parallax_zero_point_rule(ra_rad, dec_rad)
    if applicable and keep:
        reason = "not removed: keep_parallax_zero_point was requested"
    return {"parallax_zero_point_removed": bool(applicable and not keep), "parallax_zero_point_note": reason}


def error_statistics(errors, *, remove_parallax_zero_point=True, kappa=KAPPA, source_id=None,
                     fitted_zero_point_uas=None):
    """The statistics block of stats.json for `errors` (n, 5) in uas and uas/yr.

    `parallax_zero_point_uas` is always estimated from the raw parallax errors (robust location). The
    zero-point subtracted when `remove_parallax_zero_point` is true is `fitted_zero_point_uas` (the solve's
    global parameter) where given, else that estimate. "E_percent", "max_abs_error", "parameters" and
    "histograms" use the errors after the subtraction (else the raw errors); "E_percent_raw" and
    "max_abs_error_raw" always use the raw errors. "max_abs_error" is over all parameters and sources;
    "max_abs_error_source_id" (from `source_id` (n,), else the row) and "max_abs_error_parameter" say where it
    is, the "_raw" keys likewise; "E_percent_ci95" and "E_percent_raw_ci95" are Wilson 95 % intervals.
    """
    raw = as_error_array(errors)
    zero_point = parallax_zero_point_uas(raw[:, PARALLAX_COLUMN])
    corrected = raw.copy()
    if remove_parallax_zero_point:
        corrected[:, PARALLAX_COLUMN] -= zero_point if fitted_zero_point_uas is None else float(fitted_zero_point_uas)
    ids = np.arange(raw.shape[0]) if source_id is None else np.asarray(source_id)
    row, parameter = max_abs_error_at(corrected)
    row_raw, parameter_raw = max_abs_error_at(raw)
    return {
        "kappa": [float(k) for k in kappa],
        "E_percent": e_percent(corrected, kappa).tolist(),
        "E_percent_ci95": e_percent_ci95(corrected, kappa),
        "max_abs_error": float(np.max(np.abs(corrected))),
        "max_abs_error_source_id": int(ids[row]),
        "max_abs_error_parameter": parameter,
        "E_percent_raw": e_percent(raw, kappa).tolist(),
        "E_percent_raw_ci95": e_percent_ci95(raw, kappa),
        "max_abs_error_raw": float(np.max(np.abs(raw))),
        "max_abs_error_raw_source_id": int(ids[row_raw]),
        "max_abs_error_raw_parameter": parameter_raw,
        "parallax_zero_point_uas": zero_point,
        "parameters": {name: parameter_summary(column) for name, column in zip(PARAMETERS, corrected.T, strict=True)},
        "histograms": histograms(corrected),
    }
