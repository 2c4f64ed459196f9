"""Benchmark: GREM as the experiment evaluates it (core.survey.synthesis, field angles included) and as the vectorised
core.physics.grem model does, against the straightforward route in the same process (bench/baseline.py: jplephem +
erfa.ldn for every observation). Prints medians and ratios ours/theirs for the ten monopoles and for the FULL
model (monopoles, the four giant-planet quadrupoles, retarded time, relativistic aberration).

    python3 bench/grem.py [--sizes 300000 1000000] [--repeats 3]
"""

import argparse
from functools import partial
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from baseline import median_seconds, random_observations, straightforward  # noqa: E402
from jplephem.spk import SPK  # noqa: E402

from core.physics import constants as const  # noqa: E402
from core.physics.ephemeris import default_ephemeris, default_kernel_path  # noqa: E402
from core.physics.grem import RelativityModel, angular_distance, unit  # noqa: E402
from core.survey.observations import SourceParameters  # noqa: E402
from core.physics.observer import GaiaLikeObserver  # noqa: E402
from core.survey.scanning import ScanningLaw  # noqa: E402
from core.survey.synthesis import ModelSet, state_grid, synthesise  # noqa: E402
from core.survey.transits import Transits  # noqa: E402


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[300_000, 1_000_000])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    eph = default_ephemeris()
    kernel = SPK.open(default_kernel_path())
    t0, t1 = 2456658.5, 2458484.5
    law = ScanningLaw(t0, t1)
    observer = GaiaLikeObserver(eph)
    observer_grid = state_grid(observer.state, t0, t1, eph)
    full = RelativityModel.full(eph)
    monopoles = full.without("quadrupoles")
    print(f"{'observations':>12} {'model':>10} {'synthesis [s]':>14} {'ratio':>6} "
          f"{'core.physics.grem [s]':>14} {'ratio':>6} {'theirs [s]':>11} {'max diff [uas]':>15}")
    for n in args.sizes:
        k, t, x_obs = random_observations(eph, n)
        ra, dec = np.arctan2(k[:, 1], k[:, 0]), np.arcsin(k[:, 2])
        params = SourceParameters(ra, dec, np.zeros(n), np.zeros(n), np.zeros(n), 0.5 * (t0 + t1))
        transits = Transits(np.arange(n, dtype=np.int32), t, np.zeros(n, np.int8), np.zeros(n), np.zeros(n))
        theirs = median_seconds(partial(straightforward, kernel, k, t, x_obs), args.repeats)
        for label, model in (("monopoles", monopoles), ("FULL", full)):
            models = ModelSet.of([model], t0, t1, eph)
            synthesise(params, transits, models, law, observer_grid)  # warm-up: JIT cache
            ours = median_seconds(partial(synthesise, params, transits, models, law, observer_grid), args.repeats)
            vectorised = median_seconds(partial(model.light_direction, k, t, x_obs), args.repeats)
            # agreement of the light directions where a Gaia-like telescope looks (> 45 deg from the Sun, rays
            # outside every disc); closer to the Sun ERFA's sequential deflections depart from the 1PN sum
            # (monopoles only: ERFA has no quadrupoles)
            diff = "-"
            if label == "monopoles":
                sun = eph.state("sun", t)[0] - x_obs
                seen = (angular_distance(k, sun) > np.radians(45.0)) & ~model.occulted(k, t, x_obs)
                diff = np.linalg.norm(np.cross(model.light_direction(k, t, x_obs)[seen],
                                               unit(straightforward(kernel, k, t, x_obs))[seen]), axis=-1).max()
                diff = f"{diff / const.UAS:.4f}"
            print(f"{n:>12} {label:>10} {ours:>14.3f} {ours / theirs:>6.3f} {vectorised:>14.3f} "
                  f"{vectorised / theirs:>6.3f} {theirs:>11.3f} {diff:>15}", flush=True)


if __name__ == "__main__":
    main()
