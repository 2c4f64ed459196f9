import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from core.products.stats import (
    KAPPA,
    PARAMETERS,
    ZERO_POINT_MIN_PER_CELL,
    ZERO_POINT_MIN_SOURCES,
    e_percent,
    error_statistics,
    histograms,
    parallax_zero_point_decision,
    parallax_zero_point_rule,
    parallax_zero_point_uas,
    parameter_summary,
    sky_cell_counts,
    symmetric_log_edges,
)

STATS_KEYS = {"kappa", "E_percent", "max_abs_error", "E_percent_raw", "max_abs_error_raw", "E_percent_ci95",
              "E_percent_raw_ci95", "max_abs_error_source_id", "max_abs_error_parameter",
              "max_abs_error_raw_source_id", "max_abs_error_raw_parameter",
              "parallax_zero_point_uas", "parameters", "histograms"}
SUMMARY_KEYS = {"median", "std", "max_abs", "q1", "q3", "min", "max"}


def designed_errors(counts, seed):
    """counts[j] sources whose worst |error| is exactly KAPPA[j] (random parameter and sign), plus
    counts[-1] sources below every kappa; all other entries are below KAPPA[0]."""
    rng = np.random.default_rng(seed)
    worst = np.concatenate([np.full(c, k) for c, k in zip(counts[:-1], KAPPA, strict=True)]
                           + [np.full(counts[-1], 0.05)])
    errors = rng.uniform(-0.09, 0.09, size=(worst.size, 5))
    column = rng.integers(0, 5, size=worst.size)
    errors[np.arange(worst.size), column] = worst * rng.choice([-1.0, 1.0], size=worst.size)
    return errors


@settings(max_examples=40, deadline=None)
@given(st.lists(st.integers(0, 30), min_size=len(KAPPA) + 1, max_size=len(KAPPA) + 1).filter(lambda c: sum(c) > 0),
       st.integers(0, 2**32 - 1))
def test_e_percent_counts_designed_sources(counts, seed):
    errors = designed_errors(counts, seed)
    n_kappa = np.cumsum(counts[:-1][::-1])[::-1]  # sources at or above each kappa
    np.testing.assert_allclose(e_percent(errors), 100.0 * n_kappa / errors.shape[0], rtol=0, atol=1e-12)


def test_e_percent_threshold_is_inclusive_and_per_source():
    kappa = 3.0
    errors = np.zeros((4, 5))
    errors[0, 2] = kappa                            # exactly at the threshold: counted
    errors[1, 4] = -np.nextafter(kappa, 0.0)        # just below: not counted
    errors[2, :] = 2.9                              # below in all five parameters: not counted
    errors[3, :] = -50.0                            # above in all five: counted once
    assert e_percent(errors, kappa=[kappa]).tolist() == [50.0]


@settings(max_examples=25, deadline=None)
@given(st.integers(1, 200), st.integers(0, 2**32 - 1))
def test_e_percent_is_invariant_under_signs_and_order(n, seed):
    rng = np.random.default_rng(seed)
    errors = rng.standard_cauchy(size=(n, 5))
    flipped = errors[rng.permutation(n)] * rng.choice([-1.0, 1.0], size=(n, 5))
    np.testing.assert_array_equal(e_percent(errors), e_percent(flipped))
    assert np.all(np.diff(e_percent(errors)) <= 0.0)


def test_parameter_summary_matches_numpy():
    values = np.random.default_rng(3).normal(2.0, 5.0, size=1001)
    summary = parameter_summary(values)
    assert set(summary) == SUMMARY_KEYS
    assert all(type(v) is float for v in summary.values())
    assert summary["median"] == np.median(values)
    assert summary["std"] == pytest.approx(np.std(values), rel=1e-12)
    assert summary["max_abs"] == np.max(np.abs(values))
    assert (summary["q1"], summary["q3"]) == tuple(np.percentile(values, [25, 75]))
    assert (summary["min"], summary["max"]) == (values.min(), values.max())


@settings(max_examples=30, deadline=None)
@given(st.integers(1, 300), st.floats(-6, 4), st.integers(0, 2**32 - 1))
def test_histograms_hold_every_source_on_a_fixed_symmetric_grid(n, log_scale, seed):
    errors = np.random.default_rng(seed).standard_cauchy(size=(n, 5)) * 10.0**log_scale
    result = histograms(errors)
    assert list(result) == list(PARAMETERS)
    for name, column in zip(PARAMETERS, errors.T, strict=True):
        edges, counts = np.array(result[name]["edges"]), np.array(result[name]["counts"])
        assert counts.sum() == n and counts.size == edges.size - 1
        np.testing.assert_array_equal(edges, -edges[::-1])
        positive = edges[edges > 0]
        np.testing.assert_allclose(np.log10(positive / 1e-3) * 5, np.arange(positive.size), atol=1e-9)
        assert positive[-1] >= np.max(np.abs(column))
        assert positive.size == 2 or positive[-2] < np.max(np.abs(column))  # the grid stops at the data


def test_histogram_edges_reach_a_maximum_lying_on_the_grid():
    edges = symmetric_log_edges(10.0)  # 1e-3 * 10^(20/5)
    assert edges[-1] >= 10.0 and edges.size == 2 * 21
    counts, _ = np.histogram([10.0, -10.0, 0.0], bins=edges)
    assert counts.sum() == 3


def test_zero_point_of_a_shifted_gaussian_with_outliers():
    rng = np.random.default_rng(7)
    n, offset, sigma = 20_000, -1.43, 0.2
    parallax = rng.normal(offset, sigma, size=n)
    outliers = rng.choice(n, size=n // 10, replace=False)  # 10 % one-sided gross errors (near-planet sources)
    parallax[outliers] += rng.uniform(5.0, 500.0, size=outliers.size)
    estimate = parallax_zero_point_uas(parallax)
    assert type(estimate) is float
    assert estimate == pytest.approx(offset, abs=5 * sigma / np.sqrt(n))
    assert abs(np.mean(parallax) - offset) > 10.0  # the plain mean would be ruined


def test_zero_point_is_the_median_when_most_values_are_equal():
    parallax = np.full(11, -4770.0)
    parallax[:3] = [1e4, -2e4, 3.0]
    assert parallax_zero_point_uas(parallax) == -4770.0


def test_error_statistics_removes_the_zero_point_from_parallax_only():
    rng = np.random.default_rng(11)
    errors = rng.normal(0.0, 0.01, size=(5000, 5))
    errors[:, 2] += -1.43  # a missing Earth: the same parallax offset for every source
    stats = error_statistics(errors)
    assert set(stats) == STATS_KEYS
    assert stats["parallax_zero_point_uas"] == pytest.approx(-1.43, abs=1e-3)
    assert stats["kappa"] == list(KAPPA)
    assert stats["E_percent_raw"][:2] == [100.0, 100.0] and stats["E_percent"][1] == 0.0
    assert stats["max_abs_error_raw"] == np.max(np.abs(errors))
    assert stats["max_abs_error"] < 0.1
    assert abs(stats["parameters"]["parallax_uas"]["median"]) < 1e-3
    assert stats["parameters"]["dec_uas"] == parameter_summary(errors[:, 1])
    assert max(abs(e) for e in stats["histograms"]["parallax_uas"]["edges"]) < 0.2

    kept = error_statistics(errors, remove_parallax_zero_point=False)
    assert kept["parallax_zero_point_uas"] == stats["parallax_zero_point_uas"]
    assert kept["E_percent"] == kept["E_percent_raw"] == stats["E_percent_raw"]
    assert kept["max_abs_error"] == kept["max_abs_error_raw"]
    assert kept["parameters"]["parallax_uas"] == parameter_summary(errors[:, 2])


def test_error_statistics_is_strict_json():
    errors = np.random.default_rng(5).normal(size=(50, 5))
    stats = error_statistics(errors)
    assert json.loads(json.dumps(stats, allow_nan=False)) == stats
    assert list(stats["parameters"]) == list(PARAMETERS) == list(stats["histograms"])
    assert all(set(s) == SUMMARY_KEYS for s in stats["parameters"].values())
    assert len(stats["E_percent"]) == len(stats["E_percent_raw"]) == len(KAPPA)


@pytest.mark.parametrize("errors, message", [
    (np.zeros((0, 5)), "n = 0"),
    (np.array([[0.0, np.nan, 0.0, 0.0, 0.0]]), "finite"),
    (np.array([[0.0, 0.0, np.inf, 0.0, 0.0]]), "finite"),
    (np.zeros((3, 4)), "shape"),
    (np.zeros(5), "shape"),
])
def test_bad_errors_are_rejected(errors, message):
    for function in (error_statistics, e_percent, histograms):
        with pytest.raises(ValueError, match=message):
            function(errors)


@pytest.mark.parametrize("values", [np.array([]), np.array([1.0, np.nan])])
def test_bad_values_are_rejected(values):
    for function in (parameter_summary, parallax_zero_point_uas):
        with pytest.raises(ValueError):
            function(values)


def uniform_sky(n, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(0, 2 * np.pi, n), np.arcsin(rng.uniform(-1, 1, n))


def test_sky_cells_are_the_twelve_equal_area_cells():
    # one point at the centre of each cell: bands sin(dec) in (-1, -1/3), (-1/3, 1/3), (1/3, 1); RA quadrants
    ra = np.tile(np.radians([45.0, 135.0, 225.0, 315.0]), 3)
    dec = np.repeat(np.arcsin([-2 / 3, 0.0, 2 / 3]), 4)
    assert sky_cell_counts(ra, dec).tolist() == [1] * 12
    assert sky_cell_counts([0.0, 2 * np.pi], [np.pi / 2, -np.pi / 2]).tolist() == [1] + [0] * 7 + [1] + [0] * 3
    counts = sky_cell_counts(*uniform_sky(120_000))
    assert counts.sum() == 120_000 and np.all(np.abs(counts - 10_000) < 5 * 100)  # equal areas: Poisson 1 sigma


def test_zero_point_rule_needs_enough_sources():
    applied, reason = parallax_zero_point_rule(*uniform_sky(ZERO_POINT_MIN_SOURCES - 1))
    assert not applied and f"{ZERO_POINT_MIN_SOURCES - 1} sources" in reason and "not removed" in reason
    applied, reason = parallax_zero_point_rule(np.radians([145.19]), np.radians([14.77]))  # the one source
    assert not applied and "1 sources, fewer than the 1000" in reason


def test_zero_point_rule_needs_the_whole_sky():
    ra, dec = uniform_sky(20_000)
    north = dec > 0  # the southern band's 4 cells are empty
    applied, reason = parallax_zero_point_rule(ra[north], dec[north])
    assert not applied and "4 of the 12 equal-area sky cells" in reason
    half = ra < np.pi  # two RA quadrants of every band are empty
    assert "6 of the 12" in parallax_zero_point_rule(ra[half], dec[half])[1]
    applied, reason = parallax_zero_point_rule(ra, dec)
    assert applied and reason.startswith("removed: estimated from 20000 sources")


def test_zero_point_rule_threshold_per_cell():
    ra, dec = uniform_sky(12 * 200)
    in_cell = np.flatnonzero((ra < np.pi / 2) & (np.sin(dec) < -1 / 3))  # the first cell, ~200 sources
    keep = np.ones(ra.size, bool)
    keep[in_cell[ZERO_POINT_MIN_PER_CELL:]] = False  # exactly the minimum left in that cell
    assert parallax_zero_point_rule(ra[keep], dec[keep])[0]
    keep[in_cell[ZERO_POINT_MIN_PER_CELL - 1]] = False
    assert not parallax_zero_point_rule(ra[keep], dec[keep])[0]


@pytest.mark.parametrize(("n", "keep", "removed", "words"), [
    (5000, False, True, "removed: estimated from 5000"),
    (5000, True, False, "keep_parallax_zero_point was requested"),
    (10, False, False, "10 sources, fewer than"),
    (10, True, False, "10 sources, fewer than"),
])
def test_zero_point_decision(n, keep, removed, words):
    decision = parallax_zero_point_decision(*uniform_sky(n), keep=keep)
    assert decision["parallax_zero_point_removed"] is removed
    assert words in decision["parallax_zero_point_note"]
    assert json.loads(json.dumps(decision)) == decision
