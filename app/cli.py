"""The `gaiarel` console script: core's commands plus `serve` (the job service and its API)."""

import sys

from core.cli import build_parser
from core.cli import main as core_main


def _run_serve(args):
    from app.cli_serve import serve

    serve(host=args.host, port=args.port)


def main(argv=None):
    """Parse and run a command; returns the exit status."""
    parser, sub = build_parser()
    p = sub.add_parser("serve", help="start the job service: API under /api, OpenAPI docs at /docs")
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=8000)
    p.set_defaults(run=_run_serve)
    return core_main(argv, parser)


def console():
    """Console-script wrapper: exit with main()'s status."""
    sys.exit(main())
