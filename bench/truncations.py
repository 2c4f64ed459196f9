"""The catalogue-error table of the study: E%(kappa) and max |error| for every truncation of the model.

One catalogue, one set of transits and partials, one generating (FULL) model; each truncation refits the
same observations. The fictitious deflector (1000 Jupiter masses at rest at (0, 0, 100) AU, in the
generating model only, nothing missing) is a separate experiment in the last row. Statistics are frame-free
with the global parallax zero-point removed (the zero-point is printed).

    python3 bench/truncations.py [--sources 100000] [--catalog gaia-bright] [--effects jupiter,saturn] [--no-fictitious]
"""

import argparse
import time

import numpy as np

from core.config import EFFECTS, ExtraDeflector, RunConfig
from core.pipeline import Experiment, fitting_model
from core.solver import fit_frame
from core.stats import error_statistics


def table_row(label, experiment, errors, solvable, seconds):
    c = experiment.catalog
    _, _, frame_free = fit_frame(c.ra_rad[solvable], c.dec_rad[solvable], errors[solvable])
    stats = error_statistics(frame_free)
    e = " ".join(f"{v:7.3f}" for v in stats["E_percent"])
    print(f"{label:<24} {e} {stats['max_abs_error']:10.3f} {stats['parallax_zero_point_uas']:10.4f} {seconds:7.1f}",
          flush=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sources", type=int, default=100_000)
    parser.add_argument("--catalog", default="gaia-bright")
    parser.add_argument("--effects", default=",".join(EFFECTS))
    parser.add_argument("--no-fictitious", action="store_true")
    args = parser.parse_args()
    effects = [e for e in args.effects.split(",") if e]
    start = time.perf_counter()
    experiment = Experiment(RunConfig(sources=args.sources, catalog=args.catalog, missing=effects[:1]))
    print(f"{args.sources} sources ({args.catalog}), {len(experiment.all_transits)} observations, "
          f"knots {experiment.knot_seconds:.0f} s; set-up {time.perf_counter() - start:.1f} s")
    print(f"{'missing':<24} {'E%(0.1)':>7} {'E%(1)':>7} {'E%(3)':>7} {'E%(10)':>7} {'E%(25)':>7} {'E%(50)':>7} "
          f"{'max [uas]':>10} {'zp [uas]':>10} {'[s]':>7}")
    for effect in effects:
        tick = time.perf_counter()
        experiment.fitting = fitting_model(RunConfig(missing=[effect]), experiment.eph)
        errors, solution = experiment.run_linear()
        table_row(effect, experiment, errors, solution.solvable, time.perf_counter() - tick)
    if not args.no_fictitious:
        tick = time.perf_counter()
        extra = ExtraDeflector.from_spec("mass_mjup=1000,x_au=0,y_au=0,z_au=100")
        fictitious = Experiment(RunConfig(sources=args.sources, catalog=args.catalog, missing=[],
                                          extra_deflectors=[extra]))
        errors, solution = fictitious.run_linear()
        table_row("fictitious 1000 MJ", fictitious, errors, solution.solvable, time.perf_counter() - tick)


if __name__ == "__main__":
    main()
