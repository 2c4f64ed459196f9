"""Field-of-view transits: counts of docs/scanning.md, completeness against brute force, exactness of the times."""

import math

import numpy as np
import pytest

from core.physics.constants import DEG, OBLIQUITY_J2000_RAD, SECONDS_PER_DAY
from core.physics.time import iso_to_jd
from core.survey.scanning import (
    AC_HALF_WIDTH_RAD,
    BASIC_ANGLE_RAD,
    FOV_FOLLOWING,
    FOV_PRECEDING,
    ScanningLaw,
    field_angles,
    scan_angle,
)
from core.survey.transits import Transits, _refine_crossing, find_transits

T0_JD = float(iso_to_jd("2014-01-01T00:00"))
T1_JD = float(iso_to_jd("2019-01-01T00:00"))
N_SOURCES = 4000

# Mean transits per source by |ecliptic latitude| (docs/scanning.md, section Transit counts; 5 years, no dead time).
LATITUDE_TABLE = [((0, 6), 66), ((17, 24), 74), ((30, 37), 91), ((37, 44), 119), ((44, 53), 135),
                  ((53, 64), 97), ((64, 90.1), 84)]


def _uniform_directions(n, seed):
    u = np.random.default_rng(seed).normal(size=(n, 3))
    return u / np.linalg.norm(u, axis=-1, keepdims=True)


@pytest.fixture(scope="module")
def law():
    return ScanningLaw(T0_JD, T1_JD)


@pytest.fixture(scope="module")
def sources():
    return _uniform_directions(N_SOURCES, 11)


@pytest.fixture(scope="module")
def transits(law, sources):
    return find_transits(law, sources, T0_JD, T1_JD)


def test_layout(transits):
    assert isinstance(transits, Transits)
    assert transits.source_index.dtype == np.int32 and transits.fov.dtype == np.int8
    assert transits.t_jd.dtype == transits.zeta_rad.dtype == transits.theta_rad.dtype == np.float64
    assert all(a.shape == (len(transits),) for a in (transits.source_index, transits.t_jd, transits.fov,
                                                     transits.zeta_rad, transits.theta_rad))
    assert np.all(np.diff(transits.t_jd) >= 0)
    assert set(np.unique(transits.fov)) == {FOV_PRECEDING, FOV_FOLLOWING}
    assert np.all((transits.t_jd >= T0_JD) & (transits.t_jd < T1_JD))
    assert np.max(np.abs(transits.zeta_rad)) < AC_HALF_WIDTH_RAD


def test_counts_per_source(transits):
    n = np.bincount(transits.source_index, minlength=N_SOURCES)
    assert n.mean() == pytest.approx(88, abs=1.5)  # (T / spin period) * AC width
    per_field = np.bincount(transits.fov) / N_SOURCES
    assert per_field == pytest.approx([44, 44], abs=1.0)
    assert n.min() >= 40 and 180 < n.max() < 260  # none zero; expected min ~46, max ~227


def test_counts_by_ecliptic_latitude(transits, sources):
    n = np.bincount(transits.source_index, minlength=N_SOURCES)
    beta_deg = np.degrees(np.abs(np.arcsin(sources @ [0.0, -math.sin(OBLIQUITY_J2000_RAD),
                                                       math.cos(OBLIQUITY_J2000_RAD)])))
    for (lo, hi), expected in LATITUDE_TABLE:
        in_bin = (beta_deg >= lo) & (beta_deg < hi)
        assert n[in_bin].mean() == pytest.approx(expected, rel=0.06), (lo, hi)


def test_angles_at_the_returned_times(law, sources, transits):
    """eta ~ 0 (to the float64 JD resolution), zeta and theta as computed from the attitude."""
    pick = np.random.default_rng(2).choice(len(transits), 3000, replace=False)
    t, u, fov = transits.t_jd[pick], sources[transits.source_index[pick]], transits.fov[pick]
    a = law.attitude_matrix(t)
    eta, zeta, _ = field_angles(a, u, fov)
    jd_ulp_s = np.spacing(t) * SECONDS_PER_DAY  # 40 us
    assert np.all(np.abs(eta) <= law.spin_rate_rad_s * jd_ulp_s)  # < 1.2e-8 rad
    # the exact crossing lies between the neighbouring representable JDs
    eta_before = field_angles(law.attitude_matrix(np.nextafter(t, -np.inf)), u, fov)[0]
    eta_after = field_angles(law.attitude_matrix(np.nextafter(t, np.inf)), u, fov)[0]
    assert np.all(eta_before > 0) and np.all(eta_after < 0)
    drift_rad = 2e-10  # AC drift x 40 us
    assert np.max(np.abs(zeta - transits.zeta_rad[pick])) < drift_rad
    d_theta = np.angle(np.exp(1j * (scan_angle(a, u) - transits.theta_rad[pick])))
    assert np.max(np.abs(d_theta)) < drift_rad


def test_refined_crossing_is_exact_in_elapsed_seconds(law, sources, transits):
    """On the elapsed-seconds scale the refinement is exact to the time resolution (|eta| < 1e-11 rad)."""
    from core.survey.scanning import law_angles_nb, srs_axes_nb

    half_gamma = 0.5 * law.basic_angle_rad
    for i in np.random.default_rng(4).choice(len(transits), 200, replace=False):
        u = sources[transits.source_index[i]]
        phi_field = half_gamma * (1 - 2 * int(transits.fov[i]))
        guess_s = (transits.t_jd[i] - T0_JD) * SECONDS_PER_DAY + 5.0
        tau, zeta, theta = _refine_crossing(guess_s, *u, phi_field, law.spin_rate_rad_s, law.params, law.table)
        axes = np.array(srs_axes_nb(*law_angles_nb(tau, law.params, law.table), law.params)).reshape(3, 3)
        eta = math.atan2(axes[1] @ u, axes[0] @ u) - phi_field
        assert abs(eta) <= law.spin_rate_rad_s * np.spacing(tau) + 1e-13  # float64 seconds: 30 ns at 5 years
        assert abs(tau / SECONDS_PER_DAY + T0_JD - transits.t_jd[i]) <= np.spacing(transits.t_jd[i])
        assert zeta == pytest.approx(transits.zeta_rad[i], abs=2e-10)


def test_complete_against_brute_force(law, sources, transits):
    """Every sign change of eta found by sampling every 10 s, for 200 sources over 20 days, and nothing else."""
    t0, t1 = T0_JD + 300.0, T0_JD + 320.0
    t = np.arange(t0, t1, 10.0 / SECONDS_PER_DAY)
    a = law.attitude_matrix(t)  # (t, 3, 3): columns are the SRS axes in the ICRS
    # samples k with the source inside the AC band at t[k] (the only ones that can start a crossing), then its
    # SRS longitude at t[k] and t[k + 1]; 10 sources at a time (fresh 100 MB temporaries cost seconds of page
    # faults on this machine)
    z_axis = np.ascontiguousarray(a[:-1, :, 2])
    inside = [np.nonzero(np.abs(z_axis @ sources[first:first + 10].T) < math.sin(AC_HALF_WIDTH_RAD))
              for first in range(0, 200, 10)]
    k = np.concatenate([steps for steps, _ in inside])
    src = np.concatenate([first + columns for first, (_, columns) in zip(range(0, 200, 10), inside, strict=True)])
    phi = [np.arctan2(np.einsum("ij,ij->i", a[i, :, 1], sources[src]), np.einsum("ij,ij->i", a[i, :, 0], sources[src]))
           for i in (k, k + 1)]
    expected = set()
    for fov in (FOV_PRECEDING, FOV_FOLLOWING):
        eta = [(p - (1 - 2 * fov) * 0.5 * law.basic_angle_rad + math.pi) % (2 * math.pi) - math.pi for p in phi]
        cross = (eta[0] > 0) & (eta[1] <= 0) & (np.abs(eta[0]) < 0.1)
        expected |= {(int(si), fov, int(ki)) for si, ki in zip(src[cross], k[cross], strict=True)}
    sel = (transits.source_index < 200) & (transits.t_jd >= t[0]) & (transits.t_jd < t[-1])
    step = np.searchsorted(t, transits.t_jd[sel], side="left") - 1  # t[step] < t_jd <= t[step + 1]
    found = set(zip(transits.source_index[sel].tolist(), transits.fov[sel].tolist(), step.tolist(), strict=True))
    assert len(expected) > 150
    # a transit with |zeta| within one 10 s step of AC drift (1.7 arcsec) of the edge may differ
    assert len(found ^ expected) <= 1


def test_preceding_field_leads_by_gamma_over_omega(transits):
    order = np.lexsort((transits.t_jd, transits.source_index))
    s, t, f = transits.source_index[order], transits.t_jd[order], transits.fov[order]
    pair = (s[1:] == s[:-1]) & (f[:-1] == FOV_PRECEDING) & (f[1:] == FOV_FOLLOWING)
    delay_min = (t[1:] - t[:-1])[pair] * 1440.0
    delay_min = delay_min[delay_min < 200]
    assert len(delay_min) > 0.25 * len(transits)  # the AC drift in 106 min is ~0.31 deg
    assert np.median(delay_min) == pytest.approx(106.5, abs=0.01)  # Gamma / omega_z = 6390 s
    assert np.all(np.abs(delay_min - 106.5) < 0.01)


def test_sub_period_matches_the_full_run(law, sources, transits):
    """A different chunk grid finds the same transits (chunk boundaries are handled exactly)."""
    t0, t1 = T0_JD + 123.4567, T0_JD + 140.0
    part = find_transits(law, sources, t0, t1)
    sel = (transits.t_jd >= t0) & (transits.t_jd < t1)
    assert len(part) == np.count_nonzero(sel)
    np.testing.assert_array_equal(part.source_index, transits.source_index[sel])
    np.testing.assert_array_equal(part.fov, transits.fov[sel])
    assert np.max(np.abs(part.t_jd - transits.t_jd[sel])) <= 2 * np.spacing(t1)


def test_progress_and_small_batches(law, sources, transits):
    seen = []
    part = find_transits(law, sources, T0_JD, T0_JD + 20, progress=seen.append, max_batch_slots=5000)
    assert len(seen) >= 3 and seen == sorted(seen) and seen[-1] == 1.0
    sel = transits.t_jd < T0_JD + 20
    np.testing.assert_array_equal(part.source_index, transits.source_index[sel])


def test_other_law_parameters():
    """Flight spin rate, another basic angle and an ecliptic-pole phase: eta ~ 0 with that basic angle."""
    law = ScanningLaw(T0_JD, T0_JD + 30, spin_rate_arcsec_s=59.9641857803, basic_angle_deg=90.0,
                      ecliptic_pole_days=10.0, nu0_deg=0.0, omega0_deg=30.0)
    u = _uniform_directions(500, 5)
    tr = find_transits(law, u, T0_JD, T0_JD + 30)
    assert len(tr) > 500
    eta, zeta, _ = field_angles(law.attitude_matrix(tr.t_jd), u[tr.source_index], tr.fov,
                                basic_angle_rad=90.0 * DEG)
    assert np.max(np.abs(eta)) < 1.2e-8 and np.max(np.abs(zeta)) < AC_HALF_WIDTH_RAD
    order = np.lexsort((tr.t_jd, tr.source_index))
    s, t, f = tr.source_index[order], tr.t_jd[order], tr.fov[order]
    pair = (s[1:] == s[:-1]) & (f[:-1] == FOV_PRECEDING) & (f[1:] == FOV_FOLLOWING)
    delay_s = (t[1:] - t[:-1])[pair] * SECONDS_PER_DAY
    delay_s = delay_s[delay_s < 3 * 3600]
    assert np.median(delay_s) == pytest.approx(90 * DEG / law.spin_rate_rad_s, abs=0.5)


def test_bad_input(law, sources):
    with pytest.raises(ValueError, match="span"):
        find_transits(law, sources, T0_JD - 1, T0_JD + 1)
    with pytest.raises(ValueError):
        find_transits(law, sources, T0_JD + 2, T0_JD + 1)


def test_no_sources(law):
    assert len(find_transits(law, np.zeros((0, 3)), T0_JD, T0_JD + 1)) == 0


def test_the_across_scan_field_is_0_69_deg_wide(law):
    """A source crossing the preceding field 0.343 deg off the scan circle is observed; at 0.347 deg it is not
    (each field of view covers |zeta| < 0.345 deg, the AC half-width of Gaia's focal plane)."""
    t_jd = T0_JD + 200.0
    phi = BASIC_ANGLE_RAD / 2 + 0.1 * DEG  # reaches the field centre 6 s later; the AC drift in 6 s is 1"
    zeta = np.radians([0.343, -0.343, 0.347, -0.347])
    srs = np.stack([np.cos(zeta) * math.cos(phi), np.cos(zeta) * math.sin(phi), np.sin(zeta)], axis=-1)
    u = srs @ law.attitude_matrix(t_jd).T
    found = find_transits(law, u, t_jd, t_jd + 30.0 / SECONDS_PER_DAY)
    assert sorted(found.source_index.tolist()) == [0, 1]
    assert np.all(found.fov == FOV_PRECEDING)
    by_source = np.argsort(found.source_index)
    np.testing.assert_allclose(np.degrees(found.zeta_rad[by_source]), [0.343, -0.343], atol=5e-4)
