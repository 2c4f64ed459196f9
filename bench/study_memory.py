"""Peak memory of a study against the cost model's estimate: `python bench/study_memory.py SOURCES TRUNCATIONS`
runs core.experiment.study on SOURCES uniform sources over 2014 (the effects but relativistic aberration one by
one, then pairs of them up to TRUNCATIONS rows) in this process and prints the estimate and the peak RSS (GB).
Run one case per process: the peak is the process's. 10,000 sources: 1 row 7 s, 21 rows 2.3 min, 61 rows 12 min
at load 6-10 on 2 cores."""

import itertools
import json
import resource
import sys
import tempfile
import time

from core.experiment.config import EFFECTS, StudyConfig
from core.experiment.cost import estimate_cost
from core.experiment.study import run_study

if __name__ == "__main__":
    sources, rows = int(sys.argv[1]), int(sys.argv[2])
    effects = [e for e in EFFECTS if e != "relativistic-aberration"]
    only = effects[:rows]
    pairs = [list(p) for p in itertools.combinations(effects, 2)][: max(rows - len(only), 0)]
    config = StudyConfig(sources=sources, catalog="uniform", start="2014-01-01T00:00", end="2015-01-01T00:00",
                         only=only, combinations=pairs)
    estimate = estimate_cost(config)
    started = time.perf_counter()
    with tempfile.TemporaryDirectory() as folder:
        run_study(config, folder)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    print(json.dumps({"sources": sources, "truncations": len(config.truncations()),
                      "system_observations": round(estimate.system_observations),
                      "estimate_gb": round(estimate.memory_bytes / 1e9, 3), "peak_gb": round(peak / 1e9, 3),
                      "wall_s": round(time.perf_counter() - started, 1)}))
