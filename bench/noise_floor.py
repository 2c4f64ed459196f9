"""The asteroid-belt noise floor of docs/noise.md: E%(kappa) of the rank-mass population on the shipped
bodies' orbits (core.experiment.noise), with every body left out and with the four largest in the model, and
the accuracy floor for F = 0.1, 1, 10 %.

    python bench/noise_floor.py [--sources 20000] [--catalog uniform] [--bodies 100000] [--scenario nominal]
"""

import argparse
import time

import numpy as np

from core.experiment.noise import (
    noise_floor_uas,
    population_e_percent,
    population_gm,
    rank_mass_law,
)
from core.experiment.selection import SelectionConfig, candidate_errors
from core.physics.minor_bodies import MINOR_BODY_NAMES, shipped_minor_bodies

KAPPA_UAS = np.logspace(-8, 0, 17)
FRACTIONS = (0.001, 0.01, 0.1)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sources", type=int, default=20_000)
    parser.add_argument("--catalog", default="uniform")
    parser.add_argument("--bodies", type=int, default=100_000)
    parser.add_argument("--scenario", default="nominal")
    args = parser.parse_args()
    started = time.perf_counter()
    config = SelectionConfig(accuracy_uas=1.0, fraction=0.01, candidates=list(MINOR_BODY_NAMES), sources=args.sources,
                             catalog=args.catalog, scenario=args.scenario)
    errors, _, solvable, _ = candidate_errors(config, config.sources)
    reference = {name: e[solvable] for name, e in errors.items()}
    reference_gm = {name: shipped_minor_bodies()[name].gm_km3_s2 for name in reference}
    gm_1, beta = rank_mass_law()
    print(f"rank-mass law GM_k = {gm_1:.4g} k^-{beta:.4f} km^3/s^2, ranks up to {args.bodies}; {int(solvable.sum())} "
          f"sources ({args.catalog}), {args.scenario} mission")
    for name, e in reference.items():
        print(f"  {name}: largest error {np.max(np.abs(e)):.3g} uas")
    rows = {}
    for label, first in (("every body left out", 1), ("the four largest in the model", 5)):
        rows[label] = population_e_percent(reference, reference_gm, population_gm(first, args.bodies, gm_1, beta),
                                           KAPPA_UAS)
    print("\n| kappa [uas] | " + " | ".join(rows) + " |\n|---|" + "---|" * len(rows))
    for i, k in enumerate(KAPPA_UAS):
        print(f"| {k:.3g} | " + " | ".join(f"{v[i]:.3g}" for v in rows.values()) + " |")
    print("\n| floor E [uas] for F | " + " | ".join(f"{100 * f:g} %" for f in FRACTIONS) + " |\n|---|"
          + "---|" * len(FRACTIONS))
    for label, values in rows.items():
        print(f"| {label} | " + " | ".join(f"{noise_floor_uas(KAPPA_UAS, values, f):.3g}" for f in FRACTIONS) + " |")
    print(f"\n(total {time.perf_counter() - started:.0f} s)")


if __name__ == "__main__":
    main()
