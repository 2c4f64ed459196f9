"""Benchmark of the analytic error model (core.experiment.analytic): the finite fit (a) given the transits, and the
N -> infinity limit (c), uniform sources over 5 years (2014-01-01 .. 2019-01-01), Jupiter missing.

    python3 bench/analytic.py [--sources 100000 1000000] [--limit-sources 1000000] [--repeat 3]

Prints the median wall time of `repeat` calls (after a warm-up that compiles the numba kernels), the
transit-finding time (not part of (a)'s figure) and the peak resident memory (ru_maxrss).
"""

import argparse
from functools import partial
import resource
import sys
import time
from pathlib import Path


sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from baseline import median_seconds  # noqa: E402

from core.experiment.analytic import analytic_errors, infinite_limit_errors  # noqa: E402
from core.physics.deflectors import named_deflectors  # noqa: E402
from core.survey.catalog import uniform_catalog  # noqa: E402
from core.physics.ephemeris import default_ephemeris  # noqa: E402
from core.physics.observer import GaiaLikeObserver  # noqa: E402
from core.survey.scanning import ScanningLaw  # noqa: E402
from core.physics.time import iso_to_jd  # noqa: E402
from core.survey.transits import find_transits  # noqa: E402


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sources", type=int, nargs="+", default=[100_000, 1_000_000])
    parser.add_argument("--limit-sources", type=int, default=1_000_000)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    eph = default_ephemeris()
    observer, (jupiter,) = GaiaLikeObserver(eph), named_deflectors(eph, "jupiter")
    t0, t1 = float(iso_to_jd("2014-01-01T00:00")), float(iso_to_jd("2019-01-01T00:00"))
    law = ScanningLaw(t0, t1)
    warm = uniform_catalog(10)
    infinite_limit_errors(warm.ra_rad, warm.dec_rad, jupiter, observer, t0, t1)
    find_transits(law, warm.unit_vectors(), t0, t1)
    for n in args.sources:
        catalog = uniform_catalog(n)
        truth = catalog.parameters_at(0.5 * (t0 + t1))
        tick = time.perf_counter()
        tr = find_transits(law, catalog.unit_vectors(), t0, t1)
        transits_s = time.perf_counter() - tick
        seconds = median_seconds(
            partial(analytic_errors, truth, tr.source_index, tr.t_jd, tr.theta_rad, jupiter, observer), args.repeat)
        print(f"(a) {n:>9} sources {len(tr):>11} transits: {seconds:8.2f} s median of {args.repeat} "
              f"({1e9 * seconds / len(tr):.0f} ns/transit; find_transits {transits_s:.1f} s), "
              f"peak RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6:.2f} GB")
    catalog = uniform_catalog(args.limit_sources)
    seconds = median_seconds(
        partial(infinite_limit_errors, catalog.ra_rad, catalog.dec_rad, jupiter, observer, t0, t1), args.repeat)
    print(f"(c) {args.limit_sources:>9} sources, 4 nodes/day: {seconds:8.2f} s median of {args.repeat}")


if __name__ == "__main__":
    main()
