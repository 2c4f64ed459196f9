"""Benchmark: the catalogue-error experiment end to end (`gaiarel solve`), wall time per stage, peak memory
(ru_maxrss) and the E%(kappa) table, for one or more source counts.

    python3 bench/solve.py [--sources 10000 100000] [--missing jupiter] [--catalog gaia-bright]
"""

import argparse
import resource
import tempfile
import time

from core.config import RunConfig
from core.pipeline import run_pipeline


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sources", type=int, nargs="+", default=[10_000, 100_000])
    parser.add_argument("--missing", default="jupiter")
    parser.add_argument("--catalog", default="gaia-bright")
    parser.add_argument("--extra-deflector", default=None)
    args = parser.parse_args()
    print(f"{'sources':>9} {'obs':>10} {'wall [s]':>9} {'us/source':>10} {'peak RSS [GB]':>14}  E% (kappa = 0.1 1 3 10 25 50)  max [uas]")
    for n in args.sources:
        extra = []
        if args.extra_deflector:
            from core.config import ExtraDeflector

            extra = [ExtraDeflector.from_spec(args.extra_deflector)]
        config = RunConfig(sources=n, catalog=args.catalog, missing=args.missing, extra_deflectors=extra)
        start = time.perf_counter()
        with tempfile.TemporaryDirectory() as out:
            doc = run_pipeline(config, out)
        wall = time.perf_counter() - start
        peak_gb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6
        e = " ".join(f"{v:6.2f}" for v in doc["E_percent"])
        print(f"{n:>9} {doc['n_observations']:>10} {wall:>9.1f} {1e6 * wall / n:>10.0f} {peak_gb:>14.2f}  {e}  "
              f"{doc['max_abs_error']:.3f}")
        print(f"          stages [s]: {doc['timings_s']}; PCG iterations {len(doc['convergence'])}")


if __name__ == "__main__":
    main()
