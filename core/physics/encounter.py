"""Single-source tracks, close encounters with a body, and the limb-deflection table (docs/physics.md, sections
Limb deflection and Scenarios).

`track` follows one source: its coordinate direction k(t) (black in plots) and light-ray direction n(t)
(red) with the deflection of the chosen bodies (monopoles, plus J2 for giant planets), per-body angular
distance psi and deflection. `encounter` first constructs the source whose direction at t_c sits at the
offsets (eps_alpha*, eps_delta) from the body's retarded position, then tracks it. All outputs are JSON-ready
with the keys listed in docs/service.md, section GREM tools; angles in deg, arcsec or mas as the key names say.

Both documents carry `warnings`, sentences for set-ups a reader should not take at face value: the source
behind a body's disc at some sample (occulted: not observable, the deflection there unphysical), the solar
elongation outside the band Gaia observes (a track: at any sample; an encounter: at t_c), and for an
encounter the source inside the body's disc at t_c and a duration above 1 or 0.1 mas clipped by the edge of
the finely sampled window (then only a lower bound; `window_clipped` says which).
"""

import numpy as np

from core.errors import FieldError
from core.physics import constants as const
from core.physics.ephemeris import default_ephemeris
from core.physics.grem import (RelativityModel, angular_distance, coordinate_direction, occulted, ra_dec,
                               tangent_vectors, unit)
from core.physics.observer import DEFAULT_OBSERVER, gaia_observer
from core.physics.time import jd_to_iso, julian_epoch_to_jd
from core.vocabulary import DEFAULT_BODIES

# Fine sampling around an encounter time: +-ENCOUNTER_HALF_WINDOW_DAYS at ENCOUNTER_FINE_STEP_DAYS.
ENCOUNTER_HALF_WINDOW_DAYS = 10.0
ENCOUNTER_FINE_STEP_DAYS = 1e-3
# Solar elongations (deg) Gaia observes: its spin axis keeps the solar aspect angle of 45 deg (the scanning
# law's xi, core.survey.scanning), so both fields of view stay 45..135 deg from the Sun.
GAIA_ELONGATION_BAND_DEG = (45.0, 135.0)
# The durations an encounter reports: key -> deflection level (mas).
DURATION_LEVELS_MAS = {"days_above_1mas": 1.0, "days_above_0p1mas": 0.1}


def limb_table():
    """Grazing-ray deflection 4 GM / (c^2 R) of the Sun and giant planets, with the study's constants."""
    rows = []
    for body, gm in const.LIMB_TABLE_GM_KM3_S2.items():
        radius = const.LIMB_TABLE_RADIUS_KM[body]
        deflection = 4.0 * const.gravitational_radius_km(gm) / radius
        rows.append({"body": body, "gm_km3_s2": gm, "radius_km": radius,
                     "limb_deflection_mas": deflection / const.MAS})
    return rows


def _validate_source(dec_deg, epoch_jyear, start_jyear, end_jyear, step_days, eph):
    if not -90.0 <= dec_deg <= 90.0:
        raise FieldError("dec", f"must be within [-90, 90] deg, got {dec_deg}")
    if not end_jyear > start_jyear:
        raise FieldError("end", f"must be after start ({start_jyear}), got {end_jyear}")
    if step_days is not None and not step_days > 0:
        raise FieldError("step_days", f"must be > 0, got {step_days}")
    for field, year in (("start", start_jyear), ("end", end_jyear), ("epoch", epoch_jyear)):
        try:
            eph.check_span(julian_epoch_to_jd(year))
        except ValueError as exc:
            raise FieldError(field, str(exc)) from None


def _model_for(bodies, eph):
    bodies = tuple(bodies)
    unknown = [b for b in bodies if b not in DEFAULT_BODIES]
    if unknown or not bodies:
        raise FieldError("bodies", f"unknown body {', '.join(unknown) or '(none)'}; "
                         f"valid: {', '.join(DEFAULT_BODIES)}")
    full = RelativityModel.full(eph)
    return full.without(*(b for b in DEFAULT_BODIES if b not in bodies))


def _dates(t_jd):
    """'YYYY-MM-DD' (TDB) of the first and last of some sample times, as 'from A to B' or 'on A'."""
    first, last = (str(day)[:10] for day in jd_to_iso([t_jd[0], t_jd[-1]]))
    return f"on {first}" if first == last else f"from {first} to {last}"


def solar_elongation_deg(k, t_jd, x_obs_km, eph):
    """Angle (deg) between directions k (..., 3) and the Sun seen from the observer at t_jd (TDB JD)."""
    return np.degrees(angular_distance(k, eph.state("sun", t_jd)[0] - x_obs_km))


def elongation_warning(elongation_deg, t_jd, label=None):
    """The warning for solar elongations (deg) at t_jd outside GAIA_ELONGATION_BAND_DEG, None if all inside;
    `label` names a single epoch (e.g. 't_c')."""
    low, high = GAIA_ELONGATION_BAND_DEG
    outside = (elongation_deg < low) | (elongation_deg > high)
    if not outside.any():
        return None
    band, consequence = f"outside Gaia's {low:g}-{high:g} deg band", "Gaia does not observe the source then"
    if label is not None:
        return f"the solar elongation at {label}, {float(elongation_deg[0]):.4g} deg, is {band}: {consequence}"
    return (f"the solar elongation is {band} at {np.count_nonzero(outside)} of {outside.size} samples "
            f"({_dates(t_jd[outside])}): {consequence}")


def _occultation_warnings(model, k, t_jd, body_vectors):
    """One warning per body whose disc hides the source (ray behind it) at some sample."""
    warnings = []
    for deflector, x_ob in zip(model.deflectors, body_vectors, strict=True):
        behind = occulted(k, x_ob, deflector.radius_km)
        if behind.any():
            warnings.append(f"the source is behind the disc of {deflector.name} at {np.count_nonzero(behind)} of "
                            f"{behind.size} samples ({_dates(t_jd[behind])}): occulted, so not observable, and the "
                            "deflection shown there is not physical")
    return warnings


def _track_document(ra_deg, dec_deg, parallax_mas, pmra_mas_yr, pmdec_mas_yr, epoch_jd, t_jd, model, observer):
    """(track document, k (N, 3), observer positions (N, 3) km) of one source at the times t_jd."""
    x_obs, v_obs = observer.state(t_jd)
    k = coordinate_direction(np.radians(ra_deg), np.radians(dec_deg), parallax_mas, pmra_mas_yr, pmdec_mas_yr,
                             epoch_jd, t_jd, x_obs)
    terms = model.deflection_terms(k, t_jd, x_obs)
    n = unit(k + sum(terms.values()))
    per_body = {}
    body_vectors = model.body_positions(t_jd, x_obs)
    for name, x_ob in zip(model.body_names, body_vectors, strict=True):
        per_body[name] = {
            "psi_deg": np.degrees(angular_distance(k, x_ob)).tolist(),
            "deflection_mas": (np.linalg.norm(terms[name], axis=-1) / const.MAS).tolist(),
        }
    k_ra, k_dec = ra_dec(k)
    n_ra, n_dec = ra_dec(n)
    return {
        "t_jd": t_jd.tolist(),
        "observer_km": x_obs.tolist(),
        "observer_kms": v_obs.tolist(),
        "k": {"ra_deg": np.degrees(k_ra).tolist(), "dec_deg": np.degrees(k_dec).tolist()},
        "n": {"ra_deg": np.degrees(n_ra).tolist(), "dec_deg": np.degrees(n_dec).tolist()},
        "deflection_mas": (np.linalg.norm(n - k, axis=-1) / const.MAS).tolist(),
        "per_body": per_body,
        "gm_km3_s2": {d.name: d.gm_km3_s2 for d in model.deflectors},
        "warnings": _occultation_warnings(model, k, t_jd, body_vectors),
    }, k, x_obs


def track(ra_deg, dec_deg, parallax_mas, pmra_mas_yr, pmdec_mas_yr, epoch_jyear, start_jyear, end_jyear,
          step_days=1.0, bodies=("sun",), eph=None, observer=DEFAULT_OBSERVER):
    """The path of one source on the sky for k and n between two Julian epochs (the `track --json` document),
    seen by the named `observer` (core.physics.observer.OBSERVERS; the document's "observer")."""
    eph = eph or default_ephemeris()
    _validate_source(dec_deg, epoch_jyear, start_jyear, end_jyear, step_days, eph)
    model = _model_for(bodies, eph)
    t_jd = np.arange(julian_epoch_to_jd(start_jyear), julian_epoch_to_jd(end_jyear) + 1e-9, step_days)
    doc, k, x_obs = _track_document(ra_deg, dec_deg, parallax_mas, pmra_mas_yr, pmdec_mas_yr,
                                    float(julian_epoch_to_jd(epoch_jyear)), t_jd, model, gaia_observer(eph, observer))
    doc["observer"] = observer
    elongation = elongation_warning(solar_elongation_deg(k, t_jd, x_obs, eph), t_jd)
    doc["warnings"] += [elongation] if elongation else []
    return doc


def encounter_source(body, tc_jd, eps_ra_rad, eps_dec_rad, parallax_mas, pmra_mas_yr, pmdec_mas_yr, epoch_jd,
                     model, observer, tolerance_rad=1e-15, max_iterations=50):
    """(ra_rad, dec_rad) of the source with <k(t_c) + eps_a e_a^k + eps_d e_d^k> = <x_B(t_r(t_c)) - x_o(t_c)>."""
    t = np.array([tc_jd])
    x_obs, _ = observer.state(t)
    target = unit(model.body_positions(t, x_obs)[model.body_names.index(body)])[0]
    ra, dec = (float(a) for a in ra_dec(target))
    for _ in range(max_iterations):
        k = coordinate_direction(ra, dec, parallax_mas, pmra_mas_yr, pmdec_mas_yr, epoch_jd, t, x_obs)
        e_a, e_d = tangent_vectors(k)
        offset = unit(k + eps_ra_rad * e_a + eps_dec_rad * e_d)[0]
        miss = target - offset
        if np.linalg.norm(miss) < tolerance_rad:
            return ra, dec
        e_a0, e_d0 = tangent_vectors(offset)
        ra += float(miss @ e_a0) / np.cos(dec)
        dec += float(miss @ e_d0)
    raise RuntimeError("the encounter construction did not converge")  # pragma: no cover


def encounter(body, tc_jyear, eps_ra_arcsec, eps_dec_arcsec, parallax_mas, pmra_mas_yr, pmdec_mas_yr,
              epoch_jyear, start_jyear, end_jyear, step_days=None, eph=None, observer=DEFAULT_OBSERVER):
    """Construct the close-encounter source and its track (the `encounter --json` document), seen by the named
    `observer` (the document's "observer").

    The track is sampled every `step_days` (default 1 d) plus every 1e-3 d within +-10 d of t_c, so the
    deflection ellipse is resolved; the model holds the body alone (monopole, and J2 for giant planets).
    """
    eph = eph or default_ephemeris()
    if body not in DEFAULT_BODIES:
        raise FieldError("body", f"unknown body {body!r}; valid: {', '.join(DEFAULT_BODIES)}")
    _validate_source(0.0, epoch_jyear, start_jyear, end_jyear, step_days, eph)
    if not start_jyear <= tc_jyear <= end_jyear:
        raise FieldError("tc", f"must lie between start ({start_jyear}) and end ({end_jyear}), got {tc_jyear}")
    model = _model_for((body,), eph)
    observer_name, observer = observer, gaia_observer(eph, observer)
    tc_jd, epoch_jd = float(julian_epoch_to_jd(tc_jyear)), float(julian_epoch_to_jd(epoch_jyear))
    ra, dec = encounter_source(body, tc_jd, eps_ra_arcsec * const.ARCSEC, eps_dec_arcsec * const.ARCSEC,
                               parallax_mas, pmra_mas_yr, pmdec_mas_yr, epoch_jd, model, observer)
    start_jd, end_jd = float(julian_epoch_to_jd(start_jyear)), float(julian_epoch_to_jd(end_jyear))
    fine = np.arange(max(start_jd, tc_jd - ENCOUNTER_HALF_WINDOW_DAYS),
                     min(end_jd, tc_jd + ENCOUNTER_HALF_WINDOW_DAYS), ENCOUNTER_FINE_STEP_DAYS)
    t_jd = np.unique(np.concatenate([np.arange(start_jd, end_jd + 1e-9, step_days or 1.0), fine, [tc_jd]]))
    doc, k, x_obs = _track_document(np.degrees(ra), np.degrees(dec), parallax_mas, pmra_mas_yr, pmdec_mas_yr,
                                    epoch_jd, t_jd, model, observer)
    doc["observer"] = observer_name
    deflection = np.asarray(doc["per_body"][body]["deflection_mas"])
    in_fine = (t_jd >= fine[0]) & (t_jd <= fine[-1])
    i_c = int(np.searchsorted(t_jd, tc_jd))
    x_ob_c = model.body_positions(t_jd[i_c:i_c + 1], x_obs[i_c:i_c + 1])[0]
    psi_tc_arcsec = doc["per_body"][body]["psi_deg"][i_c] * 3600.0
    radius_tc_arcsec = float(np.arcsin(const.MEAN_RADIUS_KM[body] / np.linalg.norm(x_ob_c)) / const.ARCSEC)
    elongation_tc_deg = float(solar_elongation_deg(k[i_c], t_jd[i_c], x_obs[i_c], eph))
    # A duration is clipped when the deflection is still above its level at an edge of the fine window.
    edges = deflection[np.flatnonzero(in_fine)[[0, -1]]]
    clipped = {key: bool(np.any(edges > level)) for key, level in DURATION_LEVELS_MAS.items()}
    durations = {key: float(np.count_nonzero(deflection[in_fine] > level) * ENCOUNTER_FINE_STEP_DAYS)
                 for key, level in DURATION_LEVELS_MAS.items()}
    if psi_tc_arcsec < radius_tc_arcsec:
        doc["warnings"].insert(0, f"at t_c the source is {psi_tc_arcsec:.4g} arcsec from the centre of {body}, "
                                  f"inside its disc (radius {radius_tc_arcsec:.4g} arcsec): it is occulted")
    elongation = elongation_warning(np.array([elongation_tc_deg]), t_jd[i_c:i_c + 1], "t_c")
    doc["warnings"] += [elongation] if elongation else []
    doc["warnings"] += [
        f"{key} = {durations[key]:.4g} is a lower bound: the deflection is still {edges.max():.3g} mas, above "
        f"{DURATION_LEVELS_MAS[key]:g} mas, at the edge of the finely sampled window (t_c +-"
        f"{ENCOUNTER_HALF_WINDOW_DAYS:g} d, within start..end)" for key in DURATION_LEVELS_MAS if clipped[key]]
    doc.update({
        "source": {"ra_deg": float(np.degrees(ra) % 360.0), "dec_deg": float(np.degrees(dec)),
                   "parallax_mas": parallax_mas, "pmra_mas_yr": pmra_mas_yr, "pmdec_mas_yr": pmdec_mas_yr,
                   "epoch_jyear": epoch_jyear},
        "body": body,
        "tc_jd": tc_jd,
        "psi_tc_arcsec": psi_tc_arcsec,
        "body_radius_tc_arcsec": radius_tc_arcsec,
        "solar_elongation_tc_deg": elongation_tc_deg,
        "deflection_tc_mas": float(deflection[i_c]),
        "peak_deflection_mas": float(deflection.max()),
        **durations,
        "window_clipped": clipped,
    })
    return doc
