"""The field-star noise floor of docs/noise.md: E%(kappa) of the Galaxy's stars as point-mass microlenses
(core.experiment.field_stars) for a catalogue over a mission, per parameter group, the closed forms' validity,
and the accuracy floor for F = 0.1, 1, 10 %.

    python bench/field_stars.py [--sources 100000] [--catalog gaia-bright] [--scenario nominal] [--seed 0]
"""

import argparse
import os
import time

import numpy as np

from core.experiment import field_stars as fs
from core.experiment.noise import noise_floor_uas
from core.experiment.scenarios import PRESETS
from core.physics import constants as const
from core.physics.ephemeris import default_ephemeris
from core.physics.observer import GaiaLikeObserver
from core.survey.catalog import load_catalog
from core.survey.transits import find_transits

KAPPA_UAS = np.logspace(-3, 1, 13)
FLOOR_KAPPA_UAS = np.logspace(-7, 2, 181)  # the floors are interpolated on a finer, wider grid
FRACTIONS = (0.001, 0.01, 0.1)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sources", type=int, default=100_000)
    parser.add_argument("--catalog", default="gaia-bright")
    parser.add_argument("--scenario", default="nominal")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f}")
    started = time.perf_counter()
    catalog = load_catalog(args.catalog, n=args.sources, seed=args.seed)
    scenario = PRESETS[args.scenario]
    start_jd, end_jd = scenario.period_jd
    mission_yr = (end_jd - start_jd) / const.DAYS_PER_JULIAN_YEAR
    transits = find_transits(scenario.scanning_law(), catalog.unit_vectors(), start_jd, end_jd)
    tick = time.perf_counter()
    t_transits = tick - started
    response = fs.parallax_response(catalog.parameters_at(0.5 * (start_jd + end_jd)), transits.source_index,
                                    transits.t_jd, transits.theta_rad, GaiaLikeObserver(default_ephemeris()))
    solvable = np.all(np.isfinite(response), axis=1)
    g, q = fs.parallax_response_g(response[solvable]), fs.quadratic_response_q(response[solvable])
    ra, dec = catalog.ra_rad[solvable], catalog.dec_rad[solvable]
    d_s, clipped = fs.source_distances_pc(catalog.parallax_mas[solvable])
    t_response = time.perf_counter() - tick
    tick = time.perf_counter()
    model = fs.FieldStarModel()
    coefficients = fs.count_coefficients(ra, dec, d_s, g, model)
    e = fs.e_percent(fs.expected_counts(coefficients, KAPPA_UAS))
    aggregate = fs.aggregate_proper_motion_percent(coefficients, KAPPA_UAS)
    theta_e2 = fs.typical_theta_e2_rad2(ra, dec, d_s, model)
    background = fs.position_with_background_percent(coefficients, theta_e2, KAPPA_UAS)
    valid, weak_field = fs.validity(ra, dec, d_s, g, KAPPA_UAS, mission_yr, model, quadratic_response_q=q)
    t_counts = time.perf_counter() - tick

    print(f"{int(solvable.sum())} sources ({args.catalog}, seed {args.seed}), {args.scenario} mission "
          f"{mission_yr:.2f} yr, {transits.t_jd.size} transits; D_S median {np.median(d_s):.0f} pc, "
          f"{int(clipped.sum())} with parallax < {fs.PARALLAX_FLOOR_MAS} mas set to "
          f"{1000 / fs.PARALLAX_FLOOR_MAS:.0f} pc")
    print(f"parallax response g: median {np.median(g):.3f} (range {g.min():.3f} .. {g.max():.3f}); "
          f"quadratic q: median {np.median(q):.3f} yr^2; <M> = {fs.mass_moments_msun()[0]:.3f}, "
          f"<M^2>/<M> = {model.mass_weighted_mean_msun:.3f} M_sun")
    print("\n| kappa [uas, uas/yr] | E% position | E% position (with background) | E% parallax | E% proper motion "
          "| E% proper motion (all lenses) | E% any | valid pos / plx / pm |\n|---|---|---|---|---|---|---|---|")
    for i, k in enumerate(KAPPA_UAS):
        print(f"| {k:.3g} | {e['position'][i]:.3g} | {background[i]:.3g} | {e['parallax'][i]:.3g} | "
              f"{e['proper_motion'][i]:.3g} | {aggregate[i]:.3g} | {e['any'][i]:.3g} | {valid['position'][i]:.2f} / "
              f"{valid['parallax'][i]:.2f} / {valid['proper_motion'][i]:.2f} |")
    print(f"(weak field: theta_kappa / theta_E >= {weak_field:.3g} where valid)")
    print("\n| floor E [uas] for F | " + " | ".join(f"{100 * f:g} %" for f in FRACTIONS) + " |\n|---|"
          + "---|" * len(FRACTIONS))
    fine = fs.e_percent(fs.expected_counts(coefficients, FLOOR_KAPPA_UAS))
    rows = {"any parameter": fine["any"], "position": fine["position"],
            "position (with background)": fs.position_with_background_percent(coefficients, theta_e2, FLOOR_KAPPA_UAS),
            "parallax": fine["parallax"],
            "proper motion": fine["proper_motion"],
            "proper motion (all lenses)": fs.aggregate_proper_motion_percent(coefficients, FLOOR_KAPPA_UAS)}
    for label, values in rows.items():
        print(f"| {label} | " + " | ".join(f"{noise_floor_uas(FLOOR_KAPPA_UAS, values, f):.3g}" for f in FRACTIONS)
              + " |")
    a_pos = coefficients["position"] / fs.POSITION_COMPONENT_FACTOR
    print(f"position: N(|shift| >= kappa) = A / kappa^2 with A median {np.median(a_pos):.3g} uas^2 "
          f"(sqrt {np.sqrt(np.median(a_pos)):.3g} uas), mean {np.mean(a_pos):.3g} uas^2; typical theta_E median "
          f"{np.sqrt(np.median(theta_e2)) / const.MAS:.3g} mas; background radius "
          f"{np.degrees(fs.BACKGROUND_RADIUS_RAD):g} deg")
    print(f"\n(transits {t_transits:.1f} s, parallax response {t_response:.1f} s, "
          f"counts and validity {t_counts:.1f} s, total {time.perf_counter() - started:.1f} s)")


if __name__ == "__main__":
    main()
