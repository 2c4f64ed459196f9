"""Field stars as point-mass microlenses: the rate of the lensing shift of a moving lens against finite
differences of GREM, the analytic model's fitted errors of one lensed source against the closed forms, the
expected-count integrals against a Monte Carlo draw of lenses, their mass independence, the aggregate
proper-motion law, and E% and the floor."""

import numpy as np
import pytest
from astropy.coordinates import CartesianRepresentation, SkyCoord
from scipy.integrate import quad

from core.experiment import field_stars as fs
from core.experiment.analytic import analytic_errors
from core.experiment.noise import noise_floor_uas
from core.physics import constants as const
from core.physics.ephemeris import FictitiousBody, default_ephemeris
from core.physics.grem import Deflector, RelativityModel
from core.physics.grem.source import normal_triad
from core.physics.microlensing import PARSEC_KM
from core.physics.observer import GaiaLikeObserver
from core.survey.catalog import Catalog
from core.survey.scanning import ScanningLaw
from core.survey.transits import find_transits

START, END = 2456658.5, 2458484.5  # the nominal five years, 2014-01-01 .. 2019-01-01
EPOCH = 0.5 * (START + END)
KMS_TO_KM_PER_DAY = const.SECONDS_PER_DAY


def icrs_to_galactic_astropy():
    """The ICRS -> Galactic rotation of astropy (rows: Galactic axes in ICRS)."""
    e = np.eye(3)
    return SkyCoord(CartesianRepresentation(e[:, 0], e[:, 1], e[:, 2]), frame="icrs").galactic.cartesian.xyz.value


def test_galactic_rotation_is_astropys():
    # astropy's Galactic frame comes from FK4 (B1950 pole); the Hipparcos matrix differs by ~1e-7 rad
    np.testing.assert_allclose(fs.ICRS_TO_GALACTIC, icrs_to_galactic_astropy(), atol=2e-7)


def test_kroupa_moments_against_quadrature():
    def xi(m):
        return np.where(m < 0.08, (m / 0.08) ** -0.3,
                        np.where(m < 0.5, (m / 0.08) ** -1.3, (0.5 / 0.08) ** -1.3 * (m / 0.5) ** -2.3))
    m = [quad(lambda v, p=p: v**p * xi(v), 0.01, 1.0, points=[0.08, 0.5], limit=200)[0] for p in range(3)]
    mean, weighted = fs.mass_moments_msun(0.01, 1.0)
    assert mean == pytest.approx(m[1] / m[0], rel=1e-9) and weighted == pytest.approx(m[2] / m[1], rel=1e-9)
    assert weighted == pytest.approx(0.405, abs=1e-3)


def test_distances_clip_small_and_bad_parallaxes():
    d, clipped = fs.source_distances_pc([2.0, 0.05, -1.0, np.nan])
    np.testing.assert_allclose(d, [500.0, 1e4, 1e4, 1e4])
    assert clipped.tolist() == [False, True, True, True]


def test_rice_mean_of_the_transverse_speed_against_draws():
    kin = fs.Kinematics()
    rng = np.random.default_rng(1)
    n_dir = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    for x in (0.0, 0.4, 0.9):
        v = rng.normal(0, kin.sigma_kms, (400_000, 3)) - x * rng.normal(0, kin.sigma_kms, (400_000, 3)) \
            - (1 - x) * np.asarray(kin.solar_motion_kms)
        v_perp = v - (v @ n_dir)[:, None] * n_dir
        assert kin.mean_transverse_speed_kms(n_dir, x) == pytest.approx(np.linalg.norm(v_perp, axis=1).mean(),
                                                                        rel=3e-3)


def tangent_offset(l, e_alpha, e_delta, theta_rad, phi_rad):
    """Unit vector at angle theta from l towards position angle phi measured from e_alpha towards e_delta."""
    return np.cos(theta_rad) * l + np.sin(theta_rad) * (np.cos(phi_rad) * e_alpha + np.sin(phi_rad) * e_delta)


@pytest.mark.parametrize("velocity_angle_deg", [0.0, 70.0, 200.0])
def test_shift_rate_of_a_moving_lens_is_theta_e2_mu_over_theta2(velocity_angle_deg):
    """(a) d delta / dt of GREM's monopole of a uniformly moving lens (finite differences) equals
    theta_E^2 (I - 2 u u^T) mu_rel / theta^2, of norm theta_E^2 mu / theta^2 whatever the direction of mu."""
    ra, dec = np.radians(123.0), np.radians(-35.0)
    e_alpha, e_delta, k = normal_triad(ra, dec)
    theta, phi = 2.0 * const.ARCSEC, np.radians(40.0)
    d_l_km = 100.0 * PARSEC_KM
    lens_dir = tangent_offset(k, e_alpha, e_delta, theta, np.pi + phi)  # source at phi from the lens
    a = np.radians(velocity_angle_deg)
    v_kms = 35.0 * (np.cos(a) * e_alpha + np.sin(a) * e_delta) + 12.0 * lens_dir  # with a radial component
    gm = const.GM_KM3_S2["sun"] * 0.7
    body = FictitiousBody("lens", gm, tuple(d_l_km * lens_dir), tuple(v_kms), EPOCH)
    model = RelativityModel(deflectors=(Deflector("lens", gm, 0.0, body.state),), retarded_time=False)
    h_days = 2.0

    def shift(t):
        return model.deflection_terms(k, t, np.zeros(3))["lens"]

    rate = (shift(EPOCH + h_days) - shift(EPOCH - h_days)) / (2 * h_days / const.DAYS_PER_JULIAN_YEAR)  # rad/yr
    theta_e2 = 4 * gm / const.C_KMS**2 / d_l_km
    u = np.cos(phi) * e_alpha + np.sin(phi) * e_delta  # lens -> source
    mu_lens = (v_kms - (v_kms @ lens_dir) * lens_dir) * const.SECONDS_PER_DAY * const.DAYS_PER_JULIAN_YEAR / d_l_km
    mu_rel = -mu_lens  # d theta_vec / dt for a source at rest
    expected = theta_e2 / theta**2 * (mu_rel - 2 * u * (u @ mu_rel))
    np.testing.assert_allclose(rate, expected, rtol=0, atol=2e-4 * np.linalg.norm(expected))
    assert np.linalg.norm(rate) == pytest.approx(theta_e2 * np.linalg.norm(mu_lens) / theta**2, rel=2e-4)


@pytest.fixture(scope="module")
def lensed_source():
    """One source (D_S = 500 pc) and its real scanning-law transits over the nominal five years."""
    ra, dec = np.radians(80.0), np.radians(20.0)
    catalog = Catalog("one", [0], [ra], [dec], [2.0], [0.0], [0.0])
    transits = find_transits(ScanningLaw(START, END), catalog.unit_vectors(), START, END)
    observer = GaiaLikeObserver(default_ephemeris())
    params = catalog.parameters_at(EPOCH)
    response = fs.parallax_response(params, transits.source_index, transits.t_jd, transits.theta_rad, observer)[0]
    return params, transits, observer, response


@pytest.mark.parametrize("speed_kms", [30.0, 60.0])
@pytest.mark.parametrize("phi_deg", [10.0, 75.0, 140.0])
def test_fitted_errors_of_one_moving_lens_are_the_closed_forms(lensed_source, phi_deg, speed_kms):
    """(b) the analytic model's five-parameter fit of one source (D_S = 500 pc) lensed by a moving star (1 M_sun
    at 100 pc) at theta = 10" >> mu T (0.3" or 0.6"): position theta_E^2 u / theta, proper motion
    theta_E^2 (I - 2uu^T) mu_rel / theta^2 and parallax theta_E^2 [pi_rel (a cos 2phi + b sin 2phi) / theta^2
    + c . w] with (a, b, c) of `parallax_response`. The quadratic term c . w is ~3 % (30 km/s) and ~10 %
    (60 km/s) of the linear one here: `validity` asks theta >> q mu^2 / (g pi_rel) for it. At phi = 140 deg
    the linear parallax response nearly vanishes, so the parallax is compared on the scale of its amplitude."""
    params, transits, observer, (a, b, c_alpha, c_delta) = lensed_source
    e_alpha, e_delta, l = normal_triad(params.ra_rad[0], params.dec_rad[0])
    d_s_pc, d_l_pc, mass_msun = 500.0, 100.0, 1.0
    theta, phi = 10.0 * const.ARCSEC, np.radians(phi_deg)
    lens_dir = tangent_offset(l, e_alpha, e_delta, theta, np.pi + phi)
    v_kms = speed_kms * (np.cos(1.0) * e_alpha + np.sin(1.0) * e_delta)
    gm = const.GM_KM3_S2["sun"] * mass_msun * (1 - d_l_pc / d_s_pc)  # a finite D_S, as StarLens.deflectors
    body = FictitiousBody("lens", gm, tuple(d_l_pc * PARSEC_KM * lens_dir), tuple(v_kms), EPOCH)
    errors = analytic_errors(params, transits.source_index, transits.t_jd, transits.theta_rad,
                             Deflector("lens", gm, 0.0, body.state), observer, retarded_time=False).errors_uas[0]
    theta_e2 = 4 * gm / const.C_KMS**2 / (d_l_pc * PARSEC_KM)
    u = np.array([np.cos(phi), np.sin(phi)])
    mu_rel = -np.array([v_kms @ e_alpha, v_kms @ e_delta]) * fs.KMS_IN_PC_PER_YR / d_l_pc  # rad/yr
    pi_rel = fs.AU_PC * (1 / d_l_pc - 1 / d_s_pc)
    position = theta_e2 * u / theta / const.UAS
    np.testing.assert_allclose(errors[:2], position, rtol=0, atol=1e-3 * np.linalg.norm(position))
    pm = theta_e2 / theta**2 * (mu_rel - 2 * u * (u @ mu_rel)) / const.UAS
    # the lensed parallax ellipse leaks into the proper motion at ~0.1 pi_rel / mu (2 % at 30 km/s)
    np.testing.assert_allclose(errors[3:], pm, rtol=0, atol=0.03 * np.linalg.norm(pm))
    amplitude = theta_e2 * pi_rel / theta**2 * np.hypot(a, b) / const.UAS
    linear = theta_e2 * pi_rel / theta**2 * (a * np.cos(2 * phi) + b * np.sin(2 * phi)) / const.UAS
    w = np.conj(complex(*mu_rel)) ** 2 / np.conj(theta * np.exp(1j * phi)) ** 3
    quadratic = theta_e2 * (c_alpha * w.real + c_delta * w.imag) / const.UAS
    assert errors[2] == pytest.approx(linear + quadratic, abs=0.01 * amplitude)
    assert errors[2] == pytest.approx(linear, abs=0.15 * amplitude)
    if speed_kms == 60.0 and phi_deg != 140.0:
        assert errors[2] - linear == pytest.approx(quadratic, rel=0.1)


def test_closed_form_area_holds_down_to_theta_kappa_near_mu_t_and_overestimates_below():
    """Sources scattered within 1.5" of a lens (1 M_sun, 100 pc, 30 km/s: theta_E = 9 mas, mu T = 0.32"): the
    area in which the analytic model's fitted proper motion (position) is >= kappa equals the closed form's
    C_pm pi theta_kappa^2 (C_pos pi theta_kappa^2) while theta_kappa >= mu T, and is smaller where
    theta_kappa << mu T (a passing lens gives a bounded error)."""
    rng = np.random.default_rng(6)
    ra0, dec0 = np.radians(80.0), np.radians(20.0)
    e_alpha, e_delta, l = normal_triad(ra0, dec0)
    n, radius = 4000, 1.5 * const.ARCSEC
    u = tangent_offset(l[None], e_alpha[None], e_delta[None], (radius * np.sqrt(rng.uniform(0, 1, n)))[:, None],
                       rng.uniform(0, 2 * np.pi, n)[:, None])
    catalog = Catalog("around", np.arange(n), np.arctan2(u[:, 1], u[:, 0]), np.arcsin(u[:, 2]), np.full(n, 1e-6),
                      np.zeros(n), np.zeros(n))
    transits = find_transits(ScanningLaw(START, END), catalog.unit_vectors(), START, END)
    d_l_pc, speed_kms, gm = 100.0, 30.0, const.GM_KM3_S2["sun"]
    body = FictitiousBody("lens", gm, tuple(d_l_pc * PARSEC_KM * l),
                          tuple(speed_kms * (np.cos(1.0) * e_alpha + np.sin(1.0) * e_delta)), EPOCH)
    errors = analytic_errors(catalog.parameters_at(EPOCH), transits.source_index, transits.t_jd, transits.theta_rad,
                             Deflector("lens", gm, 0.0, body.state), GaiaLikeObserver(default_ephemeris()),
                             retarded_time=False).errors_uas
    worst = np.max(np.abs(errors[:, 3:]), axis=1)
    theta_e2 = 4 * gm / const.C_KMS**2 / (d_l_pc * PARSEC_KM)
    mu, mission_yr = speed_kms * fs.KMS_IN_PC_PER_YR / d_l_pc, (END - START) / const.DAYS_PER_JULIAN_YEAR
    ratio = {}
    for theta_kappa_over_mu_t in (3.0, 1.8, 1.0, 0.3):
        kappa = theta_e2 * mu / (theta_kappa_over_mu_t * mu * mission_yr) ** 2  # rad/yr
        closed = fs.PROPER_MOTION_COMPONENT_FACTOR * np.pi * theta_e2 * mu / kappa
        ratio[theta_kappa_over_mu_t] = np.mean(worst >= kappa / const.UAS) * np.pi * radius**2 / closed
    assert all(ratio[r] == pytest.approx(1.0, abs=0.2) for r in (3.0, 1.8, 1.0)), ratio
    assert ratio[0.3] < 0.5, ratio
    shift = np.max(np.abs(errors[:, :2]), axis=1)  # the position, threshold radius theta_E^2 / kappa
    for theta_kappa_over_mu_t in (3.0, 1.0, 0.3):
        kappa = theta_e2 / (theta_kappa_over_mu_t * mu * mission_yr)  # rad
        closed = fs.POSITION_COMPONENT_FACTOR * np.pi * (theta_e2 / kappa) ** 2
        ratio[theta_kappa_over_mu_t] = np.mean(shift >= kappa / const.UAS) * np.pi * radius**2 / closed
    assert all(ratio[r] == pytest.approx(1.0, abs=0.2) for r in (3.0, 1.0)), ratio
    assert ratio[0.3] < 0.5, ratio


def test_parallax_response_is_largest_near_the_ecliptic(lensed_source):
    *_, response = lensed_source  # ecliptic latitude ~ -3 deg
    assert 0.5 < fs.parallax_response_g(response) < 0.8


SOURCE_LB_DEG = (60.0, 10.0)  # Galactic longitude, latitude of the Monte Carlo source
SOURCE_DISTANCE_PC = 2000.0


def source_triad():
    g = icrs_to_galactic_astropy()
    lon, lat = np.radians(SOURCE_LB_DEG)
    l_icrs = g.T @ np.array([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)])
    ra, dec = np.arctan2(l_icrs[1], l_icrs[0]), np.arcsin(l_icrs[2])
    return ra, dec, normal_triad(ra, dec)


def kroupa_draw(rng, n, m_min=0.01, m_max=1.0):
    grid = np.geomspace(m_min, m_max, 20001)
    pdf = np.where(grid < 0.08, (grid / 0.08) ** -0.3, np.where(grid < 0.5, (grid / 0.08) ** -1.3,
                                                                (0.5 / 0.08) ** -1.3 * (grid / 0.5) ** -2.3))
    cdf = np.concatenate([[0.0], np.cumsum(0.5 * (pdf[1:] + pdf[:-1]) * np.diff(grid))])
    return np.interp(rng.uniform(0, cdf[-1], n), cdf, grid)


def monte_carlo_counts(kappa_uas, ab, masses, n=1_000_000, seed=0, v_max_kms=600.0):
    """Expected numbers of lenses with a component error >= kappa (position, parallax, proper motion) for the
    source at SOURCE_LB_DEG, from lenses drawn in its cone: D_L uniform on [0, D_S], theta^2 uniform within an
    envelope theta_max(D_L) = C / D_L that holds every lens above threshold, position angles uniform, 3-d
    Gaussian velocities for lens and source, masses from `masses(rng, n)` (number-weighted); each lens counts
    with the weight (cone volume element) x (number density rho / <M>), its errors from the closed forms."""
    rng = np.random.default_rng(seed)
    ra, dec, (e_alpha, e_delta, l) = source_triad()
    disc, kin = fs.ThinDisc(), fs.Kinematics()
    g_rot = icrs_to_galactic_astropy()
    kappa = kappa_uas * const.UAS
    mass = masses(rng, n)
    m_max = mass.max()
    gm_pc = 4 * const.GM_KM3_S2["sun"] / const.C_KMS**2 / PARSEC_KM  # 4 G M_sun / c^2, pc
    envelope = {"position": gm_pc * m_max / kappa, "parallax": np.sqrt(gm_pc * m_max * fs.AU_PC / kappa),
                "proper_motion": np.sqrt(gm_pc * m_max * v_max_kms * fs.KMS_IN_PC_PER_YR / kappa)}
    d_s = SOURCE_DISTANCE_PC
    out = {}
    for group, c in envelope.items():
        d_l = rng.uniform(0, d_s, n)
        theta_max = np.minimum(c / d_l, 0.05)
        theta = theta_max * np.sqrt(rng.uniform(0, 1, n))
        phi = rng.uniform(0, 2 * np.pi, n)  # position angle of lens -> source, from e_alpha to e_delta
        lens_icrs = (np.cos(theta)[:, None] * l - np.sin(theta)[:, None] * (np.cos(phi)[:, None] * e_alpha
                                                                            + np.sin(phi)[:, None] * e_delta))
        lens_gal = (d_l[:, None] * lens_icrs) @ g_rot.T
        radius = np.hypot(disc.r0_pc - lens_gal[:, 0], lens_gal[:, 1])
        rho = disc.rho0_msun_pc3 * np.exp(-(radius - disc.r0_pc) / disc.scale_length_pc
                                          - np.abs(lens_gal[:, 2]) / disc.scale_height_pc)
        weight = d_s * np.pi * theta_max**2 * d_l**2 * rho / mass.mean() / n  # number density rho / <M>
        x = d_l / d_s
        theta_e2 = gm_pc * mass * (1 - x) / d_l
        u = np.stack([np.cos(phi), np.sin(phi)], axis=-1)
        if group == "position":
            error = theta_e2[:, None] * u / theta[:, None]
        elif group == "parallax":
            pi_rel = fs.AU_PC * (1 - x) / d_l
            error = (theta_e2 * pi_rel / theta**2 * (ab[0] * np.cos(2 * phi) + ab[1] * np.sin(2 * phi)))[:, None]
        else:
            v = rng.normal(0, kin.sigma_kms, (n, 3)) - x[:, None] * rng.normal(0, kin.sigma_kms, (n, 3)) \
                - (1 - x)[:, None] * np.asarray(kin.solar_motion_kms)
            v_icrs = v @ g_rot  # Galactic -> ICRS components
            mu = -np.stack([v_icrs @ e_alpha, v_icrs @ e_delta], -1) * (fs.KMS_IN_PC_PER_YR / d_l)[:, None]
            assert np.all(np.linalg.norm(mu, axis=1) * d_l / fs.KMS_IN_PC_PER_YR < v_max_kms)  # the envelope holds
            along = np.sum(u * mu, axis=1)
            error = (theta_e2 / theta**2)[:, None] * (mu - 2 * u * along[:, None])
        hit = np.max(np.abs(error), axis=1) >= kappa
        out[group] = (np.sum(weight * hit), np.sqrt(np.sum((weight * hit) ** 2)))  # estimate, its standard error
    return out


@pytest.fixture(scope="module")
def quadrature_coefficients():
    ra, dec, _ = source_triad()
    ab = np.array([0.45, -0.3])
    return ab, fs.count_coefficients([ra], [dec], [SOURCE_DISTANCE_PC], fs.parallax_response_g(ab))


def test_expected_counts_against_monte_carlo_lenses(quadrature_coefficients):
    """(c) the quadrature of the count integrals along the line of sight against a 3-d Monte Carlo of lenses
    (Kroupa 2001 masses, so N_pos checks the mass-weighted mean mass)."""
    ab, coefficients = quadrature_coefficients
    kappa = 0.3
    counts = {group: n[0, 0] for group, n in fs.expected_counts(coefficients, [kappa]).items()}
    mc = monte_carlo_counts(kappa, ab, kroupa_draw)
    for group in fs.GROUPS:
        estimate, sigma = mc[group]
        assert sigma < 0.015 * estimate
        assert counts[group] == pytest.approx(estimate, abs=4 * sigma), group


def test_proper_motion_and_parallax_counts_do_not_depend_on_the_lens_mass(quadrature_coefficients):
    """(d) lenses of 0.1 or of 1 M_sun at the same mass density give the same N_pm and N_plx (Monte Carlo), while
    N_pos scales with the mass."""
    ab, coefficients = quadrature_coefficients
    counts = {group: n[0, 0] for group, n in fs.expected_counts(coefficients, [0.3]).items()}
    light = monte_carlo_counts(0.3, ab, lambda rng, n: np.full(n, 0.1), n=600_000, seed=1)
    heavy = monte_carlo_counts(0.3, ab, lambda rng, n: np.full(n, 1.0), n=600_000, seed=2)
    for group in ("parallax", "proper_motion"):
        for mc in (light, heavy):
            assert counts[group] == pytest.approx(mc[group][0], abs=4 * mc[group][1]), group
    assert heavy["position"][0] / light["position"][0] == pytest.approx(10.0, rel=0.05)


def test_aggregate_proper_motion_law_against_a_poisson_field():
    """The summed proper-motion error of a Poisson field of lenses with N(>= r) = A / r, uniform directions."""
    rng = np.random.default_rng(3)
    a, r_min, trials = 1.0, 3e-3, 20_000
    counts = rng.poisson(a / r_min, trials)
    owner = np.repeat(np.arange(trials), counts)
    r = r_min / rng.uniform(0, 1, owner.size)
    psi = rng.uniform(0, 2 * np.pi, owner.size)
    total = np.stack([np.bincount(owner, r * np.cos(psi), trials), np.bincount(owner, r * np.sin(psi), trials)], 1)
    worst = np.max(np.abs(total), axis=1)
    kappa = np.array([0.3, 1.0, 3.0, 10.0])
    coefficients = {"proper_motion": np.array([fs.PROPER_MOTION_COMPONENT_FACTOR * a])}
    expected = fs.aggregate_proper_motion_percent(coefficients, kappa)
    measured = 100 * np.mean(worst[:, None] >= kappa, axis=0)
    np.testing.assert_allclose(measured, expected, rtol=0.05)
    single = fs.e_percent(fs.expected_counts({**coefficients, "position": np.zeros(1), "parallax": np.zeros(1)},
                                             [100.0]))["proper_motion"]
    assert fs.aggregate_proper_motion_percent(coefficients, [100.0]) == pytest.approx(single, rel=0.01)


def test_position_background_against_a_poisson_field():
    """The summed position shift of a Poisson field with N(>= r) = A / r^2 for r >= theta_E^2 / radius."""
    rng = np.random.default_rng(7)
    a, r_min, trials = 1.0, 0.05, 10_000
    owner = np.repeat(np.arange(trials), rng.poisson(a / r_min**2, trials))
    r = r_min / np.sqrt(rng.uniform(0, 1, owner.size))
    psi = rng.uniform(0, 2 * np.pi, owner.size)
    total = np.stack([np.bincount(owner, r * np.cos(psi), trials), np.bincount(owner, r * np.sin(psi), trials)], 1)
    worst = np.max(np.abs(total), axis=1)
    kappa = np.array([1.0, 2.0, 3.0, 5.0])
    coefficients = {"position": np.array([fs.POSITION_COMPONENT_FACTOR * a])}
    theta_e2 = np.array([r_min * const.UAS * fs.BACKGROUND_RADIUS_RAD])  # so that theta_E^2 / radius = r_min
    expected = fs.position_with_background_percent(coefficients, theta_e2, kappa)
    measured = 100 * np.mean(worst[:, None] >= kappa, axis=0)
    np.testing.assert_allclose(measured, expected, rtol=0.2)
    lens_only = 100 * -np.expm1(-fs.POSITION_COMPONENT_FACTOR * a / kappa**2)
    assert np.all(measured[:3] > 1.4 * lens_only[:3])  # the background matters where the strongest lens is weak


def test_e_percent_rises_as_kappa_falls_and_the_floor_matches_it():
    """(e) E%(kappa) of a small catalogue falls monotonically with kappa and the floor for F is where E% = 100 F."""
    rng = np.random.default_rng(4)
    n = 300
    ra, dec = rng.uniform(0, 2 * np.pi, n), np.arcsin(rng.uniform(-1, 1, n))
    d_s, _ = fs.source_distances_pc(rng.uniform(0.5, 10.0, n))
    coefficients = fs.count_coefficients(ra, dec, d_s, rng.uniform(0.0, 0.64, n))
    kappa = np.logspace(-3, 1, 41)
    e = fs.e_percent(fs.expected_counts(coefficients, kappa))
    for group in (*fs.GROUPS, "any"):
        assert np.all(np.diff(e[group]) <= 0) and np.all(np.diff(e[group])[e[group][1:] < 99.9] < 0), group
    assert np.all(e["any"] >= np.max([e[g] for g in fs.GROUPS], axis=0))
    for fraction in (0.001, 0.01, 0.1):
        floor = noise_floor_uas(kappa, e["any"], fraction)
        at_floor = fs.e_percent(fs.expected_counts(coefficients, [floor]))["any"][0]
        assert at_floor == pytest.approx(100 * fraction, rel=0.02)
        assert fs.e_percent(fs.expected_counts(coefficients, [1.01 * floor]))["any"][0] < 100 * fraction


def test_validity_holds_for_small_kappa_and_fails_for_large():
    rng = np.random.default_rng(5)
    n = 200
    ra, dec = rng.uniform(0, 2 * np.pi, n), np.arcsin(rng.uniform(-1, 1, n))
    d_s, _ = fs.source_distances_pc(rng.uniform(2.0, 10.0, n))
    valid, weak_field = fs.validity(ra, dec, d_s, 0.5, [1e-3, 1e2], 5.0)
    assert valid["proper_motion"][0] > 0.99 and valid["proper_motion"][1] < 0.01
    assert valid["position"][0] == pytest.approx(1.0)
    assert weak_field > 10
