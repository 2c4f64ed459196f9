"""Benchmark: RelativityModel.light_direction (10 default bodies, ephemeris look-ups included) against the
straightforward route in the same process (jplephem SPK evaluation of every body on the same kernel +
erfa.ldn). Prints the median of several repeats and the ratio ours/theirs.

    python3 bench/grem.py [--sizes 300000 1000000] [--repeats 3]
"""

import argparse
import statistics
import time

import erfa
import numpy as np
from jplephem.spk import SPK

from core import constants as const
from core.ephemeris import NAIF_CODE, default_ephemeris, default_kernel_path
from core.grem import RelativityModel, angular_distance, unit
from core.observer import GaiaLikeObserver

ERFA_GM_SUN_KM3_S2 = erfa.SRS * const.AU_KM * const.C_KMS**2 / 2.0


def straightforward(kernel, k, t, x_obs_km):
    """jplephem for each body (chained segments), then erfa.ldn over all observations."""
    bodies = np.zeros((len(t), len(const.DEFAULT_BODIES)), dtype=erfa.dt_eraLDBODY)
    segments = {(s.center, s.target): s for s in kernel.segments}
    for j, body in enumerate(const.DEFAULT_BODIES):
        code, pos, vel = NAIF_CODE[body], 0.0, 0.0
        while code != 0:
            seg = next(s for (c, tgt), s in segments.items() if tgt == code)
            p, v = seg.compute_and_differentiate(t)
            pos, vel, code = pos + p, vel + v, seg.center
        bodies["bm"][:, j] = const.GM_KM3_S2[body] / ERFA_GM_SUN_KM3_S2
        bodies["dl"][:, j] = 1e-30
        bodies["pv"]["p"][:, j] = pos.T / const.AU_KM
        bodies["pv"]["v"][:, j] = vel.T / const.AU_KM
    return erfa.ldn(bodies, x_obs_km / const.AU_KM, k)


def median_seconds(fn, repeats):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[300_000, 1_000_000])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    eph = default_ephemeris()
    kernel = SPK.open(default_kernel_path())
    observer = GaiaLikeObserver(eph)
    model = RelativityModel.full(eph).without("quadrupoles")  # monopoles only, as erfa.ldn
    rng = np.random.default_rng(0)
    print(f"{'observations':>12} {'ours [s]':>10} {'theirs [s]':>11} {'ratio':>7} {'max diff [uas]':>15}  (diff: sources > 45 deg from the Sun)")
    for n in args.sizes:
        t = rng.uniform(2456658.5, 2458484.5, n)
        k = unit(rng.normal(size=(n, 3)))
        x_obs, _ = observer.state(t)
        model.light_direction(k[:1000], t[:1000], x_obs[:1000])  # warm-up: grids and JIT
        ours = median_seconds(lambda: model.light_direction(k, t, x_obs), args.repeats)
        theirs = median_seconds(lambda: straightforward(kernel, k, t, x_obs), args.repeats)
        # agreement where a Gaia-like telescope looks (> 45 deg from the Sun, rays outside every disc); closer
        # to the Sun ERFA's sequential application of the deflections departs from the 1PN sum
        sun = eph.state("sun", t)[0] - x_obs
        seen = (angular_distance(k, sun) > np.radians(45.0)) & ~model.occulted(k, t, x_obs)
        ours_n, theirs_n = model.light_direction(k, t, x_obs), unit(straightforward(kernel, k, t, x_obs))
        diff = np.linalg.norm(np.cross(ours_n[seen], theirs_n[seen]), axis=-1).max() / const.UAS
        print(f"{n:>12} {ours:>10.3f} {theirs:>11.3f} {ours / theirs:>7.3f} {diff:>15.4f}")


if __name__ == "__main__":
    main()
