"""`gaiarel serve`: lock the data folder and the job database, warn about an open exposure, run the app with uvicorn."""

import logging
import sys

import uvicorn

from app.jobs.lock import DataDirLocked, ServerLocks
from app.main import create_app
from app.settings import LOOPBACK_HOSTS, Settings

log = logging.getLogger("gaiarel.serve")


def exposure_warnings(host: str, settings: Settings) -> list[str]:
    """What is open to others when serving on `host` with these settings (empty on loopback)."""
    if host.strip("[]") in LOOPBACK_HOSTS or host.startswith("127."):
        return []
    warnings = []
    if settings.api_token is None:
        warnings.append(f"serving on {host} without GAIAREL_API_TOKEN: anyone who can reach this port can "
                        "submit and delete runs; set GAIAREL_API_TOKEN to protect writes (reads stay open)")
    if any(h.strip() in ("", "*") for h in settings.trusted_hosts):
        warnings.append("GAIAREL_TRUSTED_HOSTS allows any Host header (DNS rebinding); list the names served")
    elif all(h.strip("[]") in LOOPBACK_HOSTS for h in settings.trusted_hosts):
        warnings.append(f"GAIAREL_TRUSTED_HOSTS holds only loopback names ({','.join(settings.trusted_hosts)}): "
                        "requests naming this machine otherwise get 400; add the names clients use")
    return warnings


def serve(host: str = "127.0.0.1", port: int = 8000) -> None:
    """Serve the API (under /api, docs at /docs) until interrupted; exit 1 if another server holds the folder or
    the database."""
    settings = Settings()
    lock = ServerLocks(settings.data_dir, settings.db_path)
    try:
        lock.acquire()
    except DataDirLocked as exc:
        raise SystemExit(f"gaiarel serve: {exc}") from None
    try:
        logging.basicConfig(level=logging.INFO, format="%(levelname)s:     %(message)s", stream=sys.stderr)
        for warning in exposure_warnings(host, settings):
            log.warning(warning)
        uvicorn.run(create_app(settings), host=host, port=port, timeout_graceful_shutdown=10)
    finally:
        lock.release()
