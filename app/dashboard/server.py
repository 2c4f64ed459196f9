"""Mount the dashboard in the FastAPI app: the Panel pages at /, Bokeh and Panel assets served locally."""

import asyncio
import functools

from fastapi import FastAPI


def serialise_websocket_messages() -> None:
    """Send each Bokeh protocol message whole: bokeh-fastapi's WSHandler.send_message writes a message as several
    websocket frames (header, metadata, content, buffers) with an await between each and no lock, so two
    document patches sent at once (a periodic poll while a sky map is sent) interleave their frames and the
    browser drops the connection ("Expected binary fragment but received text fragment"). Bokeh's own
    Tornado handler holds a write lock for this; this gives bokeh-fastapi's handler one per connection."""
    from bokeh_fastapi.handler import WSHandler

    original = WSHandler.send_message
    if getattr(original, "serialised", False):
        return

    @functools.wraps(original)
    async def send_message(self, message):
        lock = self.__dict__.setdefault("_gaiarel_write_lock", asyncio.Lock())
        async with lock:
            return await original(self, message)

    send_message.serialised = True
    WSHandler.send_message = send_message


def resolve_panel_stylesheets_locally() -> None:
    """Never point the browser at Panel's CDN. When Panel renders or updates a component's stylesheets
    (loading.css, markdown.css) for a document that has no `dist_url` template variable yet, it falls back to
    its CDN (panel.reactive.Reactive._get_properties / _update_model use the module's CDN_DIST), which an offline
    browser cannot load; the browser tests saw it intermittently on tabs first drawn from a server-side change.
    The dashboard is always served with its assets at /static/extensions/panel/, so that is the fallback."""
    import panel.reactive as reactive
    from panel.io.resources import LOCAL_DIST

    reactive.CDN_DIST = f"/{LOCAL_DIST}"


def mount_dashboard(app: FastAPI) -> None:
    """Serve `pages.dashboard` at / (websocket /ws, assets under /static); none of it in the OpenAPI schema."""
    from fastapi.responses import FileResponse
    from panel.io.fastapi import add_applications
    from panel.io.resources import DIST_DIR

    from app.dashboard.collect import ApiClient
    from app.dashboard.pages import dashboard

    serialise_websocket_messages()
    resolve_panel_stylesheets_locally()
    client = ApiClient(app)
    token_required = app.state.settings.api_token is not None
    before = set(map(id, app.router.routes))
    add_applications({"/": lambda: dashboard(client, token_required)}, app=app, title="gaiarel")
    app.add_api_route("/favicon.ico", lambda: FileResponse(DIST_DIR / "images" / "favicon.ico"), methods=["GET"])
    for route in app.router.routes:
        if id(route) not in before and hasattr(route, "include_in_schema"):
            route.include_in_schema = False
