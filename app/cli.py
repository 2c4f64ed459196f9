"""The `gaiarel` console script: core's commands plus `serve` (the job service and its API) and `precompute`."""

import sys

from core.cli import build_parser
from core.cli import main as core_main

# The runs shipped in static/runs: folder name -> RunConfig fields besides `sources` (defaults otherwise:
# gaia-bright catalogue, 2014-01-01..2019-01-01, linear mode, attitude fitted, seed 0).
PRECOMPUTED_RUNS = {
    "jupiter": {"missing": ["jupiter"]},
    "saturn": {"missing": ["saturn"]},
    "earth": {"missing": ["earth"]},
    "sun": {"missing": ["sun"]},
    "quadrupoles": {"missing": ["quadrupoles"]},
    "relativistic-aberration": {"missing": ["relativistic-aberration"]},
    "fictitious-deflector": {
        "missing": [], "extra_deflectors": [{"mass_mjup": 1000.0, "x_au": 0.0, "y_au": 0.0, "z_au": 100.0}],
    },
}
PRECOMPUTED_SOURCES = 20_000


def _run_serve(args):
    from app.cli_serve import serve

    serve(host=args.host, port=args.port)


def _run_precompute(args):
    from pathlib import Path

    from core.config import RunConfig
    from core.pipeline import run_pipeline

    if args.sources < 1:
        raise ValueError(f"--sources must be >= 1, got {args.sources}")
    unknown = sorted(set(args.only or ()) - PRECOMPUTED_RUNS.keys())
    if unknown:
        raise ValueError(f"--only: unknown run {', '.join(unknown)}; valid: {', '.join(PRECOMPUTED_RUNS)}")
    out = Path(args.out)
    for name, fields in PRECOMPUTED_RUNS.items():
        if args.only and name not in args.only:
            continue
        doc = run_pipeline(RunConfig(sources=args.sources, **fields), out / name)
        print(f"{name:<26}{doc['n_sources']:>8} sources  max |error| {doc['max_abs_error']:10.4f} uas  "
              f"{doc['timings_s']['total']:7.1f} s", flush=True)


def main(argv=None):
    """Parse and run a command; returns the exit status."""
    from app.settings import PACKAGED_STATIC_RUNS_DIR

    parser, sub = build_parser()
    p = sub.add_parser("serve", help="start the job service: API under /api, OpenAPI docs at /docs, dashboard at /")
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=8000)
    p.set_defaults(run=_run_serve)

    p = sub.add_parser("precompute", help="regenerate the precomputed runs shipped in static/runs")
    p.add_argument("--sources", type=int, default=PRECOMPUTED_SOURCES,
                   help=f"sources per run (default {PRECOMPUTED_SOURCES})")
    p.add_argument("--out", default=str(PACKAGED_STATIC_RUNS_DIR), help="folder of run folders (default static/runs)")
    p.add_argument("--only", type=lambda text: [n.strip() for n in text.split(",") if n.strip()], default=None,
                   help=f"comma-separated subset of {','.join(PRECOMPUTED_RUNS)}")
    p.set_defaults(run=_run_precompute)
    return core_main(argv, parser)


def console():
    """Console-script wrapper: exit with main()'s status."""
    sys.exit(main())
