"""Mount the dashboard in the FastAPI app: the Panel pages at /, Bokeh and Panel assets served locally."""

from fastapi import FastAPI


def mount_dashboard(app: FastAPI) -> None:
    """Serve `pages.dashboard` at / (websocket /ws, assets under /static); none of it in the OpenAPI schema."""
    from fastapi.responses import FileResponse
    from panel.io.fastapi import add_applications
    from panel.io.resources import DIST_DIR

    from app.dashboard.collect import ApiClient
    from app.dashboard.pages import dashboard

    client = ApiClient(app)
    token_required = app.state.settings.api_token is not None
    before = set(map(id, app.router.routes))
    add_applications({"/": lambda: dashboard(client, token_required)}, app=app, title="gaiarel")
    app.add_api_route("/favicon.ico", lambda: FileResponse(DIST_DIR / "images" / "favicon.ico"), methods=["GET"])
    for route in app.router.routes:
        if id(route) not in before and hasattr(route, "include_in_schema"):
            route.include_in_schema = False
