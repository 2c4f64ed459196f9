"""`gaiarel serve`: run the app with uvicorn."""

import uvicorn

from app.main import create_app


def serve(host: str = "127.0.0.1", port: int = 8000) -> None:
    """Serve the API (under /api, docs at /docs) until interrupted."""
    uvicorn.run(create_app(), host=host, port=port, timeout_graceful_shutdown=10)
