"""Field stars of the Galaxy as point-mass microlenses: the astrometric noise limit they set, as E%(kappa) per
parameter group, and the accuracy floor (docs/noise.md).

A lens of mass M at distance D_L, at angular separation theta (vector from the lens to the source) from a
source at D_S, shifts the source's image (weak field, theta >> theta_E) by

    delta = theta_E^2 theta_vec / theta^2,   theta_E^2 = (4 G M / c^2) (1/D_L - 1/D_S)

(core.physics.microlensing). With theta_vec(t) = theta_0 + mu_rel t - pi_rel P(t) (mu_rel: relative source-lens
proper motion; pi_rel = AU (1/D_L - 1/D_S); P(t): the source's parallax displacement per unit parallax) the
five-parameter fit takes, while the separation changes little over the mission (theta >> mu_rel T):

* position:       theta_E^2 theta_vec / theta^2               (the constant part; norm theta_E^2 / theta);
* proper motion:  theta_E^2 (I - 2 u u^T) mu_rel / theta^2   (u = theta_vec / theta; norm theta_E^2 mu / theta^2);
* parallax:       theta_E^2 pi_rel (a cos 2 phi + b sin 2 phi) / theta^2, phi the position angle of u from
  e_alpha towards e_delta and (a, b) the fit's response of the source to the lensed parallax ellipse
  (`parallax_response`, from the real transits).

Counting lenses in the cone (independent lenses, a Poisson field), the expected number giving an error >= kappa
in a component (|alpha*| or |delta| as core.products.stats.e_percent takes it, directions uniform) is

    N_pm(kappa)  = C_pm (4 pi G / (c^2 kappa)) int rho <v_perp> (1 - x) dD_L                 (x = D_L / D_S)
    N_plx(kappa) = g (4 pi G AU / (c^2 kappa)) int rho (1 - x)^2 dD_L,   g = (2/pi) sqrt(a^2 + b^2)
    N_pos(kappa) = C_pos (pi / kappa^2) (4 G / c^2)^2 (<M^2>/<M>) int rho (1 - x)^2 dD_L

with C_pm = 2 sqrt(2) / pi and C_pos = 1/2 + 1/pi (the mean of max(|cos|, |sin|) and of its square). N_pm and
N_plx depend on the mass density only, N_pos on the mass-weighted mean mass <M^2>/<M> too. A source has an
error >= kappa with probability 1 - exp(-N); "some parameter" uses N_pos + N_plx + N_pm (an upper bound: one
lens can exceed in several groups). Assumptions (each in docs/noise.md):

1. density: an exponential thin disc (`ThinDisc`), the Sun in its mid-plane; no thick disc, bulge or halo;
2. kinematics: lens and source velocities isotropic Gaussian about the local standard of rest (dispersion
   `Kinematics.sigma_kms`, assumed), the observer moving with the solar motion of Schoenrich, Binney & Dehnen
   2010; no differential rotation, no asymmetric drift;
3. masses: the Kroupa 2001 mass function between `m_min` and `m_max` (present-day, assumed cut at 1 M_sun);
4. distances: D_S = 1 / parallax with parallaxes below PARALLAX_FLOOR_MAS (and non-finite ones) set to it,
   which overestimates the counts of those sources (the counts grow with D_S);
5. weak field, linear relative motion (theta >> mu_rel T, pi_rel) and, for the parallax, a negligible
   quadratic term (theta >> q mu^2 / (g pi_rel), see `parallax_response`): `validity` reports how much of
   each count satisfies this; where it fails the closed forms overestimate the proper-motion and position
   counts (a lens passing within mu T gives a bounded error: tested) and the linear parallax count misses the
   quadratic term.

The single-lens counts are exact in the tail (E% << 100); `aggregate_proper_motion_percent` sums all lenses for
the proper motion (a 2-d Cauchy law, exact) and `position_with_background_percent` adds the weak lenses'
Gaussian core to the position (logarithmically divergent: cut at BACKGROUND_RADIUS_RAD, a choice).

Units are in the names: pc, km/s, M_sun, uas (positions, parallax) and uas/yr (proper motions); directions
ICRS unless `_gal` (heliocentric Galactic Cartesian, x towards the Galactic centre, z to the north pole).
"""

from dataclasses import dataclass

import numpy as np
from scipy.special import erf, ive

from core.experiment.analytic import scan_directions, scan_projected_partials, solve_normal_equations
from core.physics import constants as const
from core.physics.grem.source import normal_triad, time_since_epoch_yr
from core.physics.microlensing import PARSEC_KM
from core.physics.vectors import dot
from core.vocabulary import CHUNK_ROWS

GM_SUN_OVER_C2_PC = const.GM_KM3_S2["sun"] / const.C_KMS**2 / PARSEC_KM
AU_PC = const.AU_KM / PARSEC_KM
KMS_IN_PC_PER_YR = const.DAYS_PER_JULIAN_YEAR * const.SECONDS_PER_DAY / PARSEC_KM

# ICRS -> Galactic rotation (rows: the Galactic x, y, z axes in ICRS), the Hipparcos definition (ESA 1997,
# The Hipparcos and Tycho Catalogues, vol. 1, sect. 1.5.3), as astropy's Galactic frame (tested).
ICRS_TO_GALACTIC = np.array([[-0.0548755604162154, -0.8734370902348850, -0.4838350155487132],
                             [+0.4941094278755837, -0.4448296299600112, +0.7469822444972189],
                             [-0.8676661490190047, -0.1980763734312015, +0.4559837761750669]])

# Kroupa 2001 (MNRAS 322, 231) mass function dN/dM ~ M^-alpha: (M_low, M_high, alpha) in M_sun.
KROUPA_2001 = ((0.01, 0.08, 0.3), (0.08, 0.5, 1.3), (0.5, np.inf, 2.3))

# Mean over a uniform direction of max(|cos|, |sin|) (proper motion: N ~ 1/kappa) and of its square (position).
PROPER_MOTION_COMPONENT_FACTOR = 2.0 * np.sqrt(2.0) / np.pi
POSITION_COMPONENT_FACTOR = 0.5 + 1.0 / np.pi

PARALLAX_FLOOR_MAS = 0.1  # D_S <= 10 kpc
GROUPS = ("position", "parallax", "proper_motion")
# `validity`: theta_kappa >= MOTION_RATIO max(mu T, pi_rel) (the fitted proper-motion area around a moving lens
# is the closed form's within 10 % down to theta_kappa = 0.6 mu T, the position's within 3 % down to mu T, and
# both fall below it further in: tested), and
# for the parallax a quadratic term at most 1 / QUADRATIC_RATIO of the linear one.
MOTION_RATIO = 1.0
QUADRATIC_RATIO = 3.0
CHUNK_SOURCES = 8192
BACKGROUND_RADIUS_RAD = np.radians(1.0)  # lenses out to this separation make the position background


@dataclass(frozen=True)
class ThinDisc:
    """rho0 exp(-(R - R0)/h_R - |z|/h_z), M_sun/pc^3: local density (Bovy 2017, MNRAS 470, 1360: 0.040 in stars;
    McKee, Parravano & Hollenbach 2015, ApJ 814, 13: 0.043 with brown dwarfs and white dwarfs), scale length,
    scale height and R0 of Bland-Hawthorn & Gerhard 2016 (ARA&A 54, 529). The Sun at R0 in the mid-plane."""

    rho0_msun_pc3: float = 0.040
    scale_length_pc: float = 2600.0
    scale_height_pc: float = 300.0
    r0_pc: float = 8200.0

    def density_msun_pc3(self, x_gal_pc):
        """Mass density at heliocentric Galactic positions (pc, (..., 3))."""
        x = np.asarray(x_gal_pc, dtype=float)
        radius_pc = np.hypot(self.r0_pc - x[..., 0], x[..., 1])
        return self.rho0_msun_pc3 * np.exp(-(radius_pc - self.r0_pc) / self.scale_length_pc
                                           - np.abs(x[..., 2]) / self.scale_height_pc)


@dataclass(frozen=True)
class Kinematics:
    """Isotropic Gaussian velocities (km/s per axis, assumed) about the LSR for lenses and sources; the observer
    moves with the solar motion (U, V, W) of Schoenrich, Binney & Dehnen 2010 (MNRAS 403, 1829)."""

    sigma_kms: float = 27.0
    solar_motion_kms: tuple = (11.1, 12.24, 7.25)

    def mean_transverse_speed_kms(self, direction_gal, x):
        """<|v_perp|> (km/s) of v_L - x v_S - (1 - x) v_sun across the unit line of sight `direction_gal` (..., 3),
        x = D_L / D_S broadcast against direction_gal[..., 0].

        v_perp is a 2-d Gaussian of mean -(1 - x) v_sun,perp and dispersion sigma sqrt(1 + x^2) per axis: its
        norm has the Rice mean s sqrt(pi/2) L_1/2(-m^2 / 2 s^2)."""
        n = np.asarray(direction_gal, dtype=float)
        v_sun = np.asarray(self.solar_motion_kms, dtype=float)
        m = (1.0 - x) * np.linalg.norm(v_sun - (n @ v_sun)[..., None] * n, axis=-1)
        s = self.sigma_kms * np.sqrt(1.0 + np.square(x))
        a = 0.5 * np.square(m / s)
        return s * np.sqrt(np.pi / 2) * ((1.0 + a) * ive(0, a / 2) + a * ive(1, a / 2))


def mass_moments_msun(m_min=0.01, m_max=1.0, segments=KROUPA_2001):
    """(<M>, <M^2>/<M>) in M_sun of a broken power law dN/dM (continuous at the breaks) on [m_min, m_max]."""
    moments = np.zeros(3)
    scale = 1.0
    for lo, hi, alpha in segments:
        a, b = max(lo, m_min), min(hi, m_max)
        if b > a:
            for p in range(3):  # int scale (M/lo)^-alpha M^p dM
                e = p + 1 - alpha
                moments[p] += scale * lo**alpha * ((b**e - a**e) / e if abs(e) > 1e-12 else np.log(b / a))
        if np.isfinite(hi):
            scale *= (hi / lo) ** -alpha
    return float(moments[1] / moments[0]), float(moments[2] / moments[1])


@dataclass(frozen=True)
class FieldStarModel:
    """The lens population: density, kinematics, mass range of the Kroupa 2001 function, quadrature nodes."""

    disc: ThinDisc = ThinDisc()
    kinematics: Kinematics = Kinematics()
    m_min_msun: float = 0.01
    m_max_msun: float = 1.0
    nodes: int = 64

    @property
    def mass_weighted_mean_msun(self):
        """<M^2>/<M> (M_sun), the mass that sets N_pos."""
        return mass_moments_msun(self.m_min_msun, self.m_max_msun)[1]


def source_distances_pc(parallax_mas, floor_mas=PARALLAX_FLOOR_MAS):
    """(D_S pc, clipped mask): 1000 / parallax, with parallaxes < floor_mas or non-finite set to floor_mas."""
    plx = np.asarray(parallax_mas, dtype=float)
    clipped = ~(plx >= floor_mas)
    return 1000.0 / np.where(clipped, floor_mas, plx), clipped


def galactic_directions(ra_rad, dec_rad):
    """Heliocentric Galactic unit vectors (N, 3) of ICRS directions."""
    return normal_triad(np.asarray(ra_rad, dtype=float), np.asarray(dec_rad, dtype=float))[2] @ ICRS_TO_GALACTIC.T


def _line_of_sight(model, direction_gal, source_distance_pc):
    """Nodes x (K,), D_L (n, K) pc, weights dD_L (n, K) pc, rho (n, K) and <v_perp> (n, K) km/s."""
    x, w = np.polynomial.legendre.leggauss(model.nodes)
    x, w = 0.5 * (x + 1.0), 0.5 * w
    d_l = source_distance_pc[:, None] * x
    rho = model.disc.density_msun_pc3(d_l[..., None] * direction_gal[:, None, :])
    v = model.kinematics.mean_transverse_speed_kms(direction_gal[:, None, :], x[None, :])
    return x, d_l, source_distance_pc[:, None] * w, rho, v


def count_coefficients(ra_rad, dec_rad, source_distance_pc, parallax_response_g, model=FieldStarModel()):
    """Per-source coefficients of the expected lens counts (dict group -> (N,)): N_pos = c / kappa_uas^2,
    N_plx = c / kappa_uas, N_pm = c / kappa_uas (kappa in uas, uas/yr). `parallax_response_g` is g = (2/pi)
    sqrt(a^2 + b^2) per source (or a scalar)."""
    d_s = np.asarray(source_distance_pc, dtype=float)
    n_dir = galactic_directions(ra_rad, dec_rad)
    g = np.broadcast_to(np.asarray(parallax_response_g, dtype=float), d_s.shape)
    i_mu, i_pi = np.empty(d_s.size), np.empty(d_s.size)
    for lo in range(0, d_s.size, CHUNK_SOURCES):
        sl = slice(lo, lo + CHUNK_SOURCES)
        x, _, dd, rho, v = _line_of_sight(model, n_dir[sl], d_s[sl])
        i_mu[sl] = np.sum(dd * rho * v * KMS_IN_PC_PER_YR * (1.0 - x), axis=1)  # M_sun/pc^2 pc/yr
        i_pi[sl] = np.sum(dd * rho * (1.0 - x) ** 2, axis=1)  # M_sun/pc^2
    return {
        "position": POSITION_COMPONENT_FACTOR * np.pi * (4 * GM_SUN_OVER_C2_PC) ** 2 * model.mass_weighted_mean_msun
        * i_pi / const.UAS**2,
        "parallax": g * 4 * np.pi * GM_SUN_OVER_C2_PC * AU_PC * i_pi / const.UAS,
        "proper_motion": PROPER_MOTION_COMPONENT_FACTOR * 4 * np.pi * GM_SUN_OVER_C2_PC * i_mu / const.UAS,
    }


def expected_counts(coefficients, kappa_uas):
    """Expected numbers of lenses giving an error >= kappa (dict group -> (N, K)), plus 'any', their sum."""
    kappa = np.asarray(kappa_uas, dtype=float)
    counts = {group: coefficients[group][:, None] / kappa ** (2 if group == "position" else 1) for group in GROUPS}
    counts["any"] = sum(counts[group] for group in GROUPS)
    return counts


def e_percent(counts):
    """E%(kappa) (dict group -> (K,)): 100 times the catalogue mean of 1 - exp(-N)."""
    return {group: 100.0 * np.mean(-np.expm1(-n), axis=0) for group, n in counts.items()}


def validity(ra_rad, dec_rad, source_distance_pc, parallax_response_g, kappa_uas, mission_yr,
             model=FieldStarModel(), quadratic_response_q=0.0):
    """Where the closed forms hold: per group, the fraction (K,) of the catalogue's expected count at each kappa
    that comes from lenses whose threshold radius theta_kappa is >= MOTION_RATIO times their motion over the
    mission, max(mu T, pi_rel) (a lens of the mass-weighted mean mass <M^2>/<M> moving at <v_perp>); for the
    parallax also theta_kappa >= QUADRATIC_RATIO q mu^2 / (g pi_rel) (the quadratic term of `parallax_response`
    at most 1/QUADRATIC_RATIO of the linear one; q per source, yr^2). Also returns the smallest
    theta_kappa / theta_E over the valid nodes (the weak-field margin)."""
    d_s = np.asarray(source_distance_pc, dtype=float)
    n_dir = galactic_directions(ra_rad, dec_rad)
    g = np.broadcast_to(np.asarray(parallax_response_g, dtype=float), d_s.shape)
    q = np.broadcast_to(np.asarray(quadratic_response_q, dtype=float), d_s.shape)
    kappa_rad = np.asarray(kappa_uas, dtype=float) * const.UAS
    valid = {group: np.zeros(kappa_rad.size) for group in GROUPS}
    total = {group: np.zeros(kappa_rad.size) for group in GROUPS}
    weak_field = np.inf
    for lo in range(0, d_s.size, CHUNK_SOURCES):
        sl = slice(lo, lo + CHUNK_SOURCES)
        x, d_l, dd, rho, v = _line_of_sight(model, n_dir[sl], d_s[sl])
        theta_e2 = 4 * GM_SUN_OVER_C2_PC * model.mass_weighted_mean_msun * (1.0 - x) / d_l  # rad^2
        mu = v * KMS_IN_PC_PER_YR / d_l  # rad/yr
        pi_rel = AU_PC * (1.0 - x) / d_l  # rad
        g_sl = np.maximum(g[sl, None], 1e-300)
        radius2 = {"position": theta_e2[..., None] ** 2 / kappa_rad**2,
                   "parallax": theta_e2[..., None] * (g_sl * pi_rel)[..., None] / kappa_rad,
                   "proper_motion": theta_e2[..., None] * mu[..., None] / kappa_rad}
        weight = {"position": dd * rho * (1 - x) ** 2, "parallax": g[sl, None] * dd * rho * (1 - x) ** 2,
                  "proper_motion": dd * rho * v * (1 - x)}
        motion = np.maximum(mu * mission_yr, pi_rel)
        needed = {group: MOTION_RATIO * motion for group in GROUPS}
        needed["parallax"] = np.maximum(needed["parallax"], QUADRATIC_RATIO * q[sl, None] * mu**2 / (g_sl * pi_rel))
        for group in GROUPS:
            ok = radius2[group] >= needed[group][..., None] ** 2
            valid[group] += np.sum(weight[group][..., None] * ok, axis=(0, 1))
            total[group] += np.sum(weight[group][..., None], axis=(0, 1)) * np.ones(kappa_rad.size)
            margin = np.where(ok, radius2[group] / theta_e2[..., None], np.inf)
            weak_field = min(weak_field, float(np.sqrt(np.min(margin))))
    return {group: valid[group] / np.maximum(total[group], 1e-300) for group in GROUPS}, weak_field


def parallax_response(params, source_index, t_jd, theta_rad, observer):
    """(a, b, c_alpha, c_delta) per source (N, 4), from the source's AL transits (index, TDB JD, scan angle rad):
    the fitted parallax error (uas per uas) of the lensed parallax ellipse R P(t), R = R0 (a) or R1 (b),
    R0 = diag(1, -1), R1 = [[0, 1], [1, 0]] in (e_alpha, e_delta), and (yr^2) of a quadratic drift
    e_alpha tau^2 (c_alpha) or e_delta tau^2 (c_delta), tau in Julian years from the epoch; NaN if unsolvable.

    A lens at theta_vec = theta e^{i phi} (complex alpha* + i delta, lens -> source) moving at mu_rel gives the
    parallax error theta_E^2 [pi_rel (a cos 2phi + b sin 2phi) / theta^2 + c . w], w = conj(mu)^2 / conj(theta)^3
    (the second-order term of theta_E^2 / conj(theta(t))), which `validity` bounds."""
    n = params.ra_rad.size
    normal, rhs = np.zeros((n, 5, 5)), np.zeros((4, n, 5))
    for lo in range(0, np.size(t_jd), CHUNK_ROWS):
        src, t, theta = (a[lo:lo + CHUNK_ROWS] for a in (source_index, t_jd, theta_rad))
        x_obs, _ = observer.state(t)
        e_alpha, e_delta, l = normal_triad(params.ra_rad[src], params.dec_rad[src])
        s = scan_directions(l, theta)
        tau_yr = time_since_epoch_yr(l, t, params.epoch_jd, x_obs)
        b = scan_projected_partials(s, e_alpha, e_delta, tau_yr, x_obs)
        p_alpha, p_delta = -dot(x_obs, e_alpha) / const.AU_KM, -dot(x_obs, e_delta) / const.AU_KM
        s_alpha, s_delta = dot(s, e_alpha), dot(s, e_delta)
        signals = (s_alpha * p_alpha - s_delta * p_delta, s_alpha * p_delta + s_delta * p_alpha,
                   s_alpha * tau_yr**2, s_delta * tau_yr**2)
        for i in range(5):
            for j in range(5):
                normal[:, i, j] += np.bincount(src, b[:, i] * b[:, j], n)
            for k, o in enumerate(signals):
                rhs[k, :, i] += np.bincount(src, b[:, i] * o, n)
    n_obs = np.bincount(source_index, minlength=n)
    return np.stack([solve_normal_equations(normal.copy(), r, n_obs.copy()).errors_uas[:, 2] for r in rhs], axis=-1)


def parallax_response_g(response):
    """g = (2/pi) sqrt(a^2 + b^2): the mean of |a cos 2phi + b sin 2phi| over uniform phi."""
    return (2.0 / np.pi) * np.hypot(response[..., 0], response[..., 1])


def quadratic_response_q(response):
    """q = (2/pi) |c| (yr^2): the mean parallax response to a quadratic drift of uniform direction."""
    return (2.0 / np.pi) * np.hypot(response[..., 2], response[..., 3])


def aggregate_proper_motion_percent(coefficients, kappa_uas):
    """E%(kappa) (K,) of the summed proper-motion error of all lenses (not only the nearest one).

    With N(|dmu| >= r) = A / r and uniform directions the vector sum is the isotropic 2-d Cauchy law of scale A
    (characteristic function exp(-A |k|), since int_0^inf (1 - J0(u)) / u^2 du = 1), so
    P(max(|dmu_alpha*|, |dmu_delta|) >= kappa) = 1 - (2/pi) arctan(kappa^2 / (A sqrt(2 kappa^2 + A^2))); this
    tends to C_pm A / kappa, the single-lens count, where it is small."""
    a = (coefficients["proper_motion"] / PROPER_MOTION_COMPONENT_FACTOR)[:, None]
    kappa = np.asarray(kappa_uas, dtype=float)
    inside = (2.0 / np.pi) * np.arctan(kappa**2 / np.maximum(a * np.sqrt(2 * kappa**2 + a**2), 1e-300))
    return 100.0 * np.mean(1.0 - inside, axis=0)


def typical_theta_e2_rad2(ra_rad, dec_rad, source_distance_pc, model=FieldStarModel()):
    """theta_E^2 (rad^2, (N,)) of a lens of mass <M^2>/<M>, geometric mean along the line of sight weighted as
    the position count (rho (1 - x)^2)."""
    d_s = np.asarray(source_distance_pc, dtype=float)
    n_dir = galactic_directions(ra_rad, dec_rad)
    out = np.empty(d_s.size)
    for lo in range(0, d_s.size, CHUNK_SOURCES):
        sl = slice(lo, lo + CHUNK_SOURCES)
        x, d_l, dd, rho, _ = _line_of_sight(model, n_dir[sl], d_s[sl])
        w = dd * rho * (1 - x) ** 2
        log_theta_e2 = np.log(4 * GM_SUN_OVER_C2_PC * model.mass_weighted_mean_msun * (1 - x) / d_l)
        out[sl] = np.exp(np.sum(w * log_theta_e2, axis=1) / np.maximum(np.sum(w, axis=1), 1e-300))
    return out


def position_with_background_percent(coefficients, theta_e2_rad2, kappa_uas, radius_rad=BACKGROUND_RADIUS_RAD):
    """E%(kappa) (K,) of the position with the summed shift of the weak lenses, not only the strongest one.

    With N(|shift| >= r) = A / r^2 the lenses whose shift lies between theta_E^2 / radius (the farthest counted)
    and kappa sum to a 2-d Gaussian of variance A ln(kappa radius / theta_E^2) per component (the sum diverges
    logarithmically: `radius` is a choice). P = 1 - (1 - P_lens)(1 - P_gauss), P_lens = 1 - exp(-N_pos), P_gauss
    the chance that a Gaussian component is >= kappa: within ~20 % of a Poisson field (tested)."""
    kappa = np.asarray(kappa_uas, dtype=float)
    a = (coefficients["position"] / POSITION_COMPONENT_FACTOR)[:, None]
    log_ratio = np.log(kappa * const.UAS * radius_rad / np.asarray(theta_e2_rad2, dtype=float)[:, None])
    sigma = np.sqrt(a * np.maximum(log_ratio, 0.0))
    inside = erf(kappa / np.maximum(sigma * np.sqrt(2.0), 1e-300)) ** 2
    lens = -np.expm1(-POSITION_COMPONENT_FACTOR * a / kappa**2)
    return 100.0 * np.mean(1.0 - (1.0 - lens) * inside, axis=0)
