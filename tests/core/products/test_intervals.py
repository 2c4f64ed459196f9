"""The Wilson 95 % intervals of E%(kappa) and the source of the largest error (docs/statistics.md)."""

import numpy as np
import pytest

from core.products.stats import (
    KAPPA,
    Z95,
    e_percent,
    e_percent_ci95,
    error_statistics,
    max_abs_error_at,
    wilson_interval,
)


def quadratic_roots(k, n, z):
    """The Wilson interval as the two roots p0 of (p - p0)^2 = z^2 p0 (1 - p0) / n (its definition)."""
    p = k / n
    a = 1.0 + z * z / n
    b = -(2.0 * p + z * z / n)
    c = p * p
    disc = np.sqrt(b * b - 4.0 * a * c)
    return (-b - disc) / (2.0 * a), (-b + disc) / (2.0 * a)


@pytest.mark.parametrize("k, n", [(0, 10), (1, 10), (5, 10), (10, 10), (3, 1000), (997, 1000), (12345, 1_000_000)])
def test_wilson_interval_solves_its_defining_quadratic(k, n):
    lo, hi = wilson_interval(k, n)
    ref_lo, ref_hi = quadratic_roots(k, n, Z95)
    assert lo == pytest.approx(ref_lo, abs=1e-12) and hi == pytest.approx(ref_hi, abs=1e-12)
    assert 0.0 <= lo <= k / n <= hi <= 1.0


def test_wilson_interval_closed_forms_at_the_ends():
    n, z2 = 400, Z95**2
    assert wilson_interval(0, n) == pytest.approx((0.0, z2 / (n + z2)), abs=1e-15)
    assert wilson_interval(n, n) == pytest.approx((n / (n + z2), 1.0), abs=1e-15)


def test_wilson_interval_rejects_impossible_counts():
    with pytest.raises(ValueError):
        wilson_interval(11, 10)
    with pytest.raises(ValueError):
        wilson_interval(0, 0)


def test_e_percent_intervals_cover_the_value_and_shrink_with_n():
    rng = np.random.default_rng(3)
    small, large = rng.normal(0, 2.0, (1000, 5)), rng.normal(0, 2.0, (100_000, 5))
    for errors in (small, large):
        for e, (lo, hi) in zip(e_percent(errors), e_percent_ci95(errors), strict=True):
            assert lo <= e <= hi
    widths = [np.diff(e_percent_ci95(x)[1])[0] for x in (small, large)]  # kappa = 1 uas, E% ~ 90 %
    assert widths[1] < widths[0] / 5  # ~ 1/sqrt(n): a factor 10


def test_intervals_cover_the_population_fraction_at_95_percent():
    """Sampling truth: draws of 500 sources from a population with a known E%(1 uas) fall inside their own
    interval about 95 % of the time (binomial spread of 2000 trials: 93.5-96.5 %)."""
    rng = np.random.default_rng(11)
    p_true = 0.07
    hits = 0
    for _ in range(2000):
        worst = np.where(rng.random(500) < p_true, 2.0, 0.5)
        errors = np.zeros((500, 5))
        errors[:, 2] = worst
        lo, hi = e_percent_ci95(errors, [1.0])[0]
        hits += lo <= 100 * p_true <= hi
    assert 0.935 <= hits / 2000 <= 0.965


def test_max_abs_error_names_its_source_and_parameter():
    errors = np.zeros((4, 5))
    errors[2, 3] = -7.0
    errors[1, 0] = 5.0
    assert max_abs_error_at(errors) == (2, "pmra_uas_yr")
    stats = error_statistics(errors, source_id=np.array([10, 11, 12, 13]), remove_parallax_zero_point=False)
    assert stats["max_abs_error_source_id"] == 12 and stats["max_abs_error_parameter"] == "pmra_uas_yr"
    assert len(stats["E_percent_ci95"]) == len(KAPPA) == len(stats["E_percent_raw_ci95"])


def test_a_fitted_zero_point_is_the_one_removed():
    errors = np.zeros((2000, 5))
    errors[:, 2] = 3.0
    errors[:10, 2] = 50.0
    robust = error_statistics(errors)
    fitted = error_statistics(errors, fitted_zero_point_uas=2.0)
    assert robust["parallax_zero_point_uas"] == fitted["parallax_zero_point_uas"] == pytest.approx(3.0)
    assert robust["parameters"]["parallax_uas"]["median"] == pytest.approx(0.0)
    assert fitted["parameters"]["parallax_uas"]["median"] == pytest.approx(1.0)
