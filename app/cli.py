"""The `gaiarel` console script: core's commands plus `serve` (the job service and its API) and `precompute`."""

import sys
from pathlib import Path

from core.cli import build_parser
from core.cli import main as core_main


def _run_serve(args):
    from app.cli_serve import serve

    serve(host=args.host, port=args.port)


def _run_precompute(args):
    from app.precompute import precompute
    from core.cli import _progress_bar

    if args.only == []:
        raise ValueError("--only: give at least one effect (default: every effect)")
    precompute(Path(args.out), sources=args.sources, start=args.start, end=args.end, only=args.only,
               top=args.top_sources, seed=args.seed, primary_sources=args.primary_sources,
               keep_full=args.keep_full and Path(args.keep_full), argv=args.command_line, progress=_progress_bar())


def main(argv=None):
    """Parse and run a command; returns the exit status."""
    from app.precompute import DEFAULT_SOURCES, DEFAULT_TOP_SOURCES
    from app.settings import PACKAGED_STATIC_RUNS_DIR

    parser, sub = build_parser()
    p = sub.add_parser("serve", help="start the job service: API under /api, OpenAPI docs at /docs, dashboard at /")
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=8000)
    p.set_defaults(run=_run_serve)

    p = sub.add_parser("precompute", help="regenerate the shipped study and analytic run (package data, "
                       "app/data/runs)")
    p.add_argument("--sources", type=int, default=DEFAULT_SOURCES,
                   help=f"sources of the uniform catalogue (default {DEFAULT_SOURCES})")
    p.add_argument("--out", default=str(PACKAGED_STATIC_RUNS_DIR),
                   help="folder replaced by the shipped runs (default: the package's app/data/runs)")
    p.add_argument("--only", type=lambda text: [n.strip() for n in text.split(",") if n.strip()], default=None,
                   help="comma-separated effects to refit (default: every effect); the fictitious deflector and "
                   "the analytic Jupiter run are always computed")
    p.add_argument("--start", default=None, help="start of the observations, ISO TDB (default 2014-01-01T00:00)")
    p.add_argument("--end", default=None, help="end of the observations, ISO TDB (default 2019-01-01T00:00)")
    p.add_argument("--seed", type=int, default=0, help="catalogue and primaries seed (default 0)")
    p.add_argument("--primary-sources", type=int, default=None,
                   help="at most this many sources determine the attitude (default 200000; fewer need less memory)")
    p.add_argument("--top-sources", type=int, default=DEFAULT_TOP_SOURCES,
                   help=f"per-source errors shipped per run: the most affected (default {DEFAULT_TOP_SOURCES})")
    p.add_argument("--keep-full", default=None, metavar="DIR",
                   help="also keep the full run folders (every source) in DIR")
    p.set_defaults(run=_run_precompute, command_line=list(sys.argv[1:] if argv is None else argv))
    return core_main(argv, parser)


def console():
    """Console-script wrapper: exit with main()'s status."""
    sys.exit(main())
