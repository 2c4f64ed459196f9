"""GREM against independent references: ERFA (pyerfa) for deflection and aberration, quadrature for J2."""

import erfa
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from core.physics import constants as const
from core.physics.grem import (
    RelativityModel,
    angular_distance,
    classical_aberration,
    coordinate_direction,
    direction_partials,
    monopole_deflection,
    quadrupole_deflection,
    relativistic_aberration,
    retarded_position,
    solar_system_deflector,
    unit,
)
from core.vocabulary import DEFAULT_BODIES

UAS = const.UAS
ERFA_GM_SUN_KM3_S2 = erfa.SRS * const.AU_KM * const.C_KMS**2 / 2.0  # the solar GM implied by ERFA's SRS


def _random_unit(rng, n):
    return unit(rng.normal(size=(n, 3)))


def _angle(a, b):
    return np.linalg.norm(np.cross(a, b), axis=-1)


def test_monopole_matches_erfa_ld():
    rng = np.random.default_rng(1)
    n = 2000
    k = _random_unit(rng, n)
    # Bodies from 1e-4 rad to 180 deg away from the source, at 0.3 to 30 AU.
    x_ob = _random_unit(rng, n) * rng.uniform(0.3, 30.0, (n, 1)) * const.AU_KM
    gm = const.GM_KM3_S2["jupiter"] * 1e3
    ours = unit(k + monopole_deflection(k, x_ob, gm))
    d = np.linalg.norm(x_ob, axis=-1)
    e = -x_ob / d[:, None]
    theirs = erfa.ld(gm / ERFA_GM_SUN_KM3_S2, k, k, e, d / const.AU_KM, 1e-30)
    assert _angle(ours, unit(theirs)).max() < 1e-3 * UAS


def _erfa_ldn(model, k, t, x_obs, retarded):
    """erfa.ldn for each observation. With retarded=True the bodies are placed at our retarded positions with
    zero velocity (ERFA's own light-time backtracking is then a no-op); otherwise ERFA gets the states at t
    and backtracks linearly to the time of closest approach.

    ERFA applies the bodies one after the other (each to the already deflected direction) where 1PN sums
    them; near a body the two differ by (other deflections) x (deflection / psi). Feeding the bodies in order
    of increasing psi makes that difference negligible (~1e-16 rad)."""
    bodies = np.zeros(len(model.deflectors), dtype=erfa.dt_eraLDBODY)
    out = np.empty_like(k)
    x_obs_body = model.body_positions(t, x_obs)
    x_ret = [x_ob + x_obs for x_ob in x_obs_body]
    psi = np.stack([angular_distance(k, x_ob) for x_ob in x_obs_body], axis=-1)
    for i in range(len(t)):
        for j, jb in enumerate(np.argsort(psi[i])):
            d = model.deflectors[jb]
            bodies[j]["bm"] = d.gm_km3_s2 / ERFA_GM_SUN_KM3_S2
            bodies[j]["dl"] = 1e-30
            if retarded:
                bodies[j]["pv"]["p"] = x_ret[jb][i] / const.AU_KM
                bodies[j]["pv"]["v"] = 0.0
            else:
                x_b, v_b = d.state(t[i:i + 1])
                bodies[j]["pv"]["p"] = x_b[0] / const.AU_KM
                bodies[j]["pv"]["v"] = v_b[0] * 86400.0 / const.AU_KM
        out[i] = unit(erfa.ldn(bodies, x_obs[i] / const.AU_KM, k[i]))
    return out


def _sources_near_jupiter_and_random(eph, observer, n, seed):
    rng = np.random.default_rng(seed)
    t = rng.uniform(2456658.5, 2458484.5, n)
    x_obs, _ = observer.state(t)
    k = _random_unit(rng, n)
    x_jup = eph.state("jupiter", t)[0] - x_obs
    k[: n // 3] = unit(unit(x_jup[: n // 3]) + rng.normal(size=(n // 3, 3)) * 5e-4)
    # Rays through a disc are unobservable (and ERFA's 1 + k.e loses precision there), and a Gaia-like
    # telescope never looks within 45 deg of the Sun (closer in, ERFA's sequential application of the Sun's
    # deflection differs from the 1PN sum at second order by > 1e-3 uas): keep the others.
    sun = eph.state("sun", t)[0] - x_obs
    visible = ~RelativityModel.full(eph).occulted(k, t, x_obs) & (angular_distance(k, sun) > np.radians(45.0))
    return k[visible], t[visible], x_obs[visible]


def test_full_model_monopoles_match_erfa_ldn(eph, observer):
    k, t, x_obs = _sources_near_jupiter_and_random(eph, observer, 300, seed=2)
    model = RelativityModel.full(eph).without("quadrupoles")
    ours = model.light_direction(k, t, x_obs)
    assert _angle(ours, _erfa_ldn(model, k, t, x_obs, retarded=True)).max() < 1e-3 * UAS


def test_retarded_time_agrees_with_erfa_light_time_backtracking(eph, observer):
    # ERFA moves each body back linearly to the time of closest approach; that differs from the exact retarded
    # position by ~0.5 a dt^2 (~1 km for Jupiter), i.e. by a few 1e-6 of the deflection.
    k, t, x_obs = _sources_near_jupiter_and_random(eph, observer, 150, seed=3)
    model = RelativityModel.full(eph).without("quadrupoles")
    ours = model.light_direction(k, t, x_obs)
    theirs = _erfa_ldn(model, k, t, x_obs, retarded=False)
    deflection = _angle(ours, k)
    assert np.all(_angle(ours, theirs) < 1e-5 * deflection + 1e-3 * UAS)


def test_relativistic_aberration_matches_erfa_ab():
    rng = np.random.default_rng(3)
    n = 2000
    nat = _random_unit(rng, n)
    v = _random_unit(rng, n) * rng.uniform(25.0, 35.0, (n, 1))
    beta = v / const.C_KMS
    bm1 = np.sqrt(1.0 - np.sum(beta**2, axis=-1))
    theirs = erfa.ab(nat, beta, 1e300, bm1)  # the solar-potential term is switched off (distance -> inf)
    assert _angle(relativistic_aberration(nat, v), theirs).max() < 1e-3 * UAS


def test_relativistic_minus_classical_aberration_reaches_v_over_2c_squared():
    v = np.array([30.5, 0.0, 0.0])
    phi = np.radians(45.0)
    nat = np.array([np.cos(phi), np.sin(phi), 0.0])
    diff = _angle(relativistic_aberration(nat, v), classical_aberration(nat, v))
    assert diff / UAS == pytest.approx((30.5 / (2 * const.C_KMS)) ** 2 / UAS, rel=1e-3)
    assert 533.5 < diff / UAS < 533.9
    # and the maximum over phi is at 45 deg
    phis = np.radians(np.linspace(1, 179, 357))
    nats = np.stack([np.cos(phis), np.sin(phis), 0 * phis], axis=-1)
    diffs = _angle(relativistic_aberration(nats, v), classical_aberration(nats, v))
    assert abs(np.degrees(phis[np.argmax(diffs)]) - 45.0) < 1.0 or abs(np.degrees(phis[np.argmax(diffs)]) - 135.0) < 1.0


GAUSS_LEGENDRE_400 = np.polynomial.legendre.leggauss(400)  # nodes and weights on [-1, 1], computed once


def _quadrature_quadrupole(k, x_ob, gm, j2, radius, pole):
    """Independent Gauss-Legendre quadrature (400 nodes) of -(2/c^2)(I - ss^T) int grad U_Q dl (quadrupole part
    only)."""
    sigma = -k
    r = -x_ob
    L = sigma @ r
    b_vec = r - L * sigma
    b = np.linalg.norm(b_vec)
    u_nodes, w = GAUSS_LEGENDRE_400
    lo, hi = -np.pi / 2, np.arctan2(L, b)
    u = 0.5 * (hi - lo) * u_nodes + 0.5 * (hi + lo)
    w = 0.5 * (hi - lo) * w
    l = b * np.tan(u)
    x = b_vec[None, :] + l[:, None] * sigma[None, :]
    rr = np.linalg.norm(x, axis=-1)[:, None]
    zx = (x @ pole)[:, None]
    grad = -(gm * j2 * radius**2 / 2) * (6 * zx * pole / rr**5 - 15 * zx**2 * x / rr**7 + 3 * x / rr**5)
    integral = np.sum(grad * (w * b / np.cos(u) ** 2)[:, None], axis=0)
    proj = integral - (integral @ sigma) * sigma
    return -(2.0 / const.C_KMS**2) * proj


def test_quadrupole_closed_form_matches_quadrature():
    rng = np.random.default_rng(4)
    body = "jupiter"
    gm, j2, radius = const.GM_KM3_S2[body], const.J2[body], const.J2_REFERENCE_RADIUS_KM[body]
    worst = 0.0
    for _ in range(200):
        pole = unit(rng.normal(size=3))
        d = rng.uniform(4.0, 6.5) * const.AU_KM
        x_ob = unit(rng.normal(size=3)) * d
        # a ray passing at 1.01 to 20 radii from the centre
        b = rng.uniform(1.01, 20.0) * radius
        side = unit(np.cross(x_ob, rng.normal(size=3)))
        k = unit(x_ob + side * b * d / np.sqrt(d * d - b * b))
        ours = quadrupole_deflection(k, x_ob, gm, j2, radius, pole)
        ref = _quadrature_quadrupole(k, x_ob, gm, j2, radius, pole)
        worst = max(worst, np.linalg.norm(ours - ref))
    assert worst < 1e-3 * UAS


@pytest.mark.parametrize("body, expected_uas, tol", [("jupiter", 239, 1), ("saturn", 94, 1),
                                                      ("uranus", 7.3, 0.1), ("neptune", 9.0, 0.1)])
def test_grazing_equatorial_quadrupole(body, expected_uas, tol):
    gm, j2, radius = const.GM_KM3_S2[body], const.J2[body], const.J2_REFERENCE_RADIUS_KM[body]
    grazing = const.RADIUS_EQ_KM[body]  # 4 m J2 R_ref^2 / R_eq^3
    d = 1e12  # far observer
    pole = np.array([0.0, 0.0, 1.0])
    x_ob = np.array([d, 0.0, 0.0])
    k = unit(x_ob + np.array([0.0, grazing, 0.0]))  # grazing, in the equatorial plane
    dn = quadrupole_deflection(k, x_ob, gm, j2, radius, pole)
    assert np.linalg.norm(dn) / UAS == pytest.approx(expected_uas, abs=tol)
    # equatorial: pushed outward (along the monopole); polar: inward
    assert dn @ monopole_deflection(k, x_ob, gm) > 0
    k_polar = unit(x_ob + np.array([0.0, 0.0, grazing]))
    assert quadrupole_deflection(k_polar, x_ob, gm, j2, radius, pole) @ monopole_deflection(k_polar, x_ob, gm) < 0


def test_retarded_time_converges(eph, observer):
    t = np.linspace(2456658.5, 2458484.5, 200)
    x_obs, _ = observer.state(t)
    for body in ("sun", "jupiter", "neptune", "moon"):
        deflector = solar_system_deflector(eph, body)
        ours = retarded_position(deflector, t, x_obs)
        deep = retarded_position(deflector, t, x_obs, iterations=6)
        speed = np.linalg.norm(eph.state(body, t)[1], axis=-1)
        # position difference / speed = error of t_r: below 1 ns (or at the float64 rounding of ~1e9 km)
        miss_km = np.linalg.norm(ours - deep, axis=-1)
        assert np.all((miss_km / speed < 1e-9) | (miss_km < 1e-6))
        t_r = t - np.linalg.norm(deep - x_obs, axis=-1) / const.C_KMS / 86400.0
        np.testing.assert_allclose(deep, eph.state(body, t_r)[0], atol=1e-4)


unit_vectors = st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)).filter(
    lambda v: 0.1 < np.linalg.norm(v)).map(lambda v: np.asarray(v) / np.linalg.norm(v))


@settings(max_examples=200, deadline=None)
@given(k=unit_vectors, body_dir=unit_vectors, distance_au=st.floats(0.5, 40.0))
def test_monopole_magnitude_direction_and_unit_length(k, body_dir, distance_au):
    x_ob = body_dir * distance_au * const.AU_KM
    psi = angular_distance(k, x_ob)
    if psi < 1e-3:
        return
    gm = const.GM_KM3_S2["sun"]
    dn = monopole_deflection(k, x_ob, gm)
    m = const.gravitational_radius_km(gm)
    expected = 2 * m / np.linalg.norm(x_ob) / np.tan(psi / 2)
    assert np.linalg.norm(dn) == pytest.approx(expected, rel=1e-9)
    # perpendicular to k and pointing away from the body, to 1e-20 rad (2e-9 uas: the rounding of the
    # components of a 1e-15 rad vector whose tiny components come from a cancellation)
    assert abs(dn @ k) < 1e-12 * np.linalg.norm(dn) + 1e-20
    assert dn @ body_dir <= 1e-12 * np.linalg.norm(dn) + 1e-20
    n = unit(k + dn)
    assert abs(np.linalg.norm(n) - 1) < 1e-15


def _sample(eph, observer, n=2000, seed=5):
    rng = np.random.default_rng(seed)
    t = rng.uniform(2456658.5, 2458484.5, n)
    x, v = observer.state(t)
    return _random_unit(rng, n), t, x, v


def _tangential(dv, k):
    """Length of the part of dv perpendicular to k (the angular part; normalisation acts along k)."""
    return np.linalg.norm(dv - np.sum(dv * k, axis=-1, keepdims=True) * k, axis=-1)


def test_removing_an_effect_changes_only_that_effect(eph, observer):
    k, t, x, v = _sample(eph, observer)
    full = RelativityModel.full(eph)
    n_full = full.light_direction(k, t, x)
    terms = full.deflection_terms(k, t, x)
    for body in ("jupiter", "sun", "moon"):
        n_without = full.without(body).light_direction(k, t, x)
        # the angular difference is the body's own term, to second order in the deflections (< 1e-3 uas)
        assert _tangential(n_full - n_without - terms[body], k).max() < 1e-3 * UAS
    n_no_quad = full.without("quadrupoles").light_direction(k, t, x)
    quad = sum(quadrupole_deflection(k, x_ob, d.gm_km3_s2, d.j2, d.j2_radius_km, d.pole)
               for d, x_ob in zip(full.deflectors, full.body_positions(t, x), strict=True) if d.j2)
    assert _tangential(n_full - n_no_quad - quad, k).max() < 1e-3 * UAS
    # aberration switch leaves n untouched and changes s by at most (v/2c)^2
    s_full = full.observed_direction(k, t, x, v)
    s_classical = full.without("relativistic-aberration").observed_direction(k, t, x, v)
    assert _angle(s_full, s_classical).max() <= (np.linalg.norm(v, axis=-1).max() / (2 * const.C_KMS)) ** 2 * 1.0001


def test_without_and_effects():
    full = RelativityModel.full()
    assert full.effects == DEFAULT_BODIES + ("quadrupoles", "relativistic-aberration")
    trunc = full.without("jupiter", "quadrupoles")
    assert "jupiter" not in trunc.effects and "quadrupoles" not in trunc.effects
    assert "jupiter" in full.effects  # immutable
    with pytest.raises(ValueError, match="unknown effect 'pluto'"):
        full.without("pluto")


def test_with_deflector_adds_a_fictitious_body(eph, observer):
    k, t, x, v = _sample(eph, observer, n=500)
    full = RelativityModel.full(eph)
    gm = 1000 * const.GM_JUPITER_KM3_S2
    extra = full.with_deflector("fictitious", gm, (0.0, 0.0, 100 * const.AU_KM))
    diff = extra.light_direction(k, t, x) - full.light_direction(k, t, x)
    expected = monopole_deflection(k, np.array([0.0, 0.0, 100 * const.AU_KM]) - x, gm)
    assert np.abs(diff - expected).max() < 1e-3 * UAS
    with pytest.raises(ValueError):
        full.with_deflector("jupiter", gm, (0, 0, 0))


def test_broadcasting_and_chunking(eph, observer, monkeypatch):
    import core.physics.grem.model as model_module

    k, t, x, v = _sample(eph, observer, n=1000)
    full = RelativityModel.full(eph)
    whole = full.observed_direction(k, t, x, v)
    monkeypatch.setattr(model_module, "CHUNK_ROWS", 77)
    np.testing.assert_array_equal(full.observed_direction(k, t, x, v), whole)
    one_source = full.light_direction(k[0], t[:10], x[:10])
    assert one_source.shape == (10, 3)
    np.testing.assert_allclose(one_source, full.light_direction(np.tile(k[0], (10, 1)), t[:10], x[:10]), atol=1e-17)


def test_occultation_is_flagged_not_silent(eph, observer):
    t = np.array([2457000.5])
    x, _ = observer.state(t)
    model = RelativityModel.full(eph)
    jupiter = eph.state("jupiter", t)[0] - x
    behind = unit(jupiter)
    assert model.occulted(behind, t, x).all()
    n = model.light_direction(behind, t, x)
    assert np.all(np.isfinite(n))
    assert not model.occulted(-behind, t, x).any()


def test_source_direction_and_partials_against_finite_differences(observer):
    t = np.array([2457200.0, 2458000.0])
    x, _ = observer.state(t)
    epoch = 2457388.5
    a = np.array([np.radians(40.0), np.radians(-30.0), 20.0, 5.0, -3.0])  # rad, rad, mas, mas/yr, mas/yr

    def k_of(p):
        return coordinate_direction(p[0], p[1], p[2], p[3], p[4], epoch, t, x)

    k = k_of(a)
    tau = (t - epoch) / 365.25 + np.sum(k * x, axis=-1) / const.C_KMS / (365.25 * 86400)
    partials = direction_partials(k, a[0], a[1], tau, x)
    steps = [1e-7 / np.cos(a[1]), 1e-7, 1e-7 / const.MAS, 1e-7 / const.MAS, 1e-7 / const.MAS]
    scale = [1.0, 1.0, const.MAS, const.MAS, const.MAS]  # numerical derivative per rad (per rad/yr)
    for i in range(5):
        da = np.zeros(5)
        da[i] = steps[i]
        numerical = (k_of(a + da) - k_of(a - da)) / (2 * steps[i] * scale[i])
        if i == 0:
            numerical = numerical / np.cos(a[1])  # per alpha* = alpha cos(delta)
        np.testing.assert_allclose(partials[:, i, :], numerical, atol=2e-5)
