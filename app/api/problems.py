"""RFC 9457 problem details for every error the API returns."""

import asyncio
from http import HTTPStatus

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.routing import Match
from tornado.web import HTTPError as TornadoHTTPError
from starlette.exceptions import HTTPException

from app.schemas import Problem, ProblemField
from app.services.errors import DamagedArtefact, InvalidInput, ServiceError

PROBLEM_MEDIA_TYPE = "application/problem+json"

# For `responses=` of routers; `install_problem_handlers` files their schema under application/problem+json.
PROBLEM_RESPONSES = {
    status: {"model": Problem, "description": HTTPStatus(status).phrase} for status in (400, 404, 409, 413, 422)
}
AUTH_RESPONSES = {401: {"model": Problem, "description": HTTPStatus(401).phrase}}
QUEUE_RESPONSES = {429: {
    "model": Problem, "description": "the run queue is full (GAIAREL_MAX_QUEUED_RUNS); retry after Retry-After s",
    "headers": {"Retry-After": {"description": "seconds to wait", "schema": {"type": "integer"}}},
}}
BUSY_RESPONSES = {429: {
    "model": Problem, "description": "every slot of this kind of request is busy (GAIAREL_REQUEST_SLOTS); retry "
    "after Retry-After s",
    "headers": {"Retry-After": {"description": "seconds to wait", "schema": {"type": "integer"}}},
}}


def problem_response(
    request: Request, status: int, detail: str, errors: list[ProblemField] | None = None, headers=None
) -> JSONResponse:
    """A problem+json response; title is the status phrase."""
    problem = Problem(
        title=HTTPStatus(status).phrase, status=status, detail=detail, instance=request.url.path, errors=errors
    )
    return JSONResponse(
        problem.model_dump(mode="json", exclude_none=True), status_code=status, media_type=PROBLEM_MEDIA_TYPE,
        headers=headers,
    )


def _validation_detail(errors: list[ProblemField]) -> str:
    return "; ".join(f"{'.'.join(str(p) for p in e.loc[1:] or e.loc)}: {e.msg}" for e in errors)


async def _on_validation_error(request: Request, exc: RequestValidationError) -> JSONResponse:
    errors = [
        ProblemField(loc=list(error["loc"]), msg=error["msg"].removeprefix("Value error, "), type=error["type"])
        for error in exc.errors()
    ]
    return problem_response(request, 422, _validation_detail(errors), errors)


async def _on_service_error(request: Request, exc: ServiceError) -> JSONResponse:
    errors = None
    if isinstance(exc, InvalidInput):
        errors = [ProblemField(loc=list(loc), msg=msg, type="value_error") for loc, msg in exc.fields]
    return problem_response(request, exc.status, exc.detail, errors, headers=exc.headers)


async def _on_damaged(request: Request, exc: DamagedArtefact) -> JSONResponse:
    """A damaged file of a done job's folder: recorded on the job (listed as damaged), answered naming the file."""
    job_id = request.path_params.get("run_id") or request.path_params.get("study_id")
    if job_id is not None:
        await asyncio.to_thread(request.app.state.run_service.store.mark_damaged, job_id, f"{exc.file}: {exc.reason}")
    return await _on_service_error(request, DamagedArtefact(exc.file, exc.reason, job_id))


HTTP_METHODS = ("GET", "HEAD", "POST", "PUT", "PATCH", "DELETE", "OPTIONS")


def allowed_methods(request: Request) -> str:
    """Every method some route of the app serves at the request's path (the Allow header of a 405)."""
    def served(method: str) -> bool:
        scope = {**request.scope, "method": method}
        return any(route.matches(scope)[0] == Match.FULL for route in request.app.router.routes)

    return ", ".join(method for method in HTTP_METHODS if served(method))


async def _on_http_error(request: Request, exc: HTTPException) -> JSONResponse:
    detail = exc.detail if isinstance(exc.detail, str) else HTTPStatus(exc.status_code).phrase
    headers = getattr(exc, "headers", None)
    if exc.status_code == 405:
        headers = {**(headers or {}), "Allow": allowed_methods(request)}
    return problem_response(request, exc.status_code, detail, headers=headers)


async def _on_tornado_error(request: Request, exc) -> JSONResponse:
    """Panel's dashboard handlers raise tornado's HTTPError (an unknown /components/... path: 404)."""
    status = exc.status_code if 400 <= exc.status_code < 600 else 500
    return problem_response(request, status, exc.log_message or HTTPStatus(status).phrase)


async def _on_unexpected_error(request: Request, exc: Exception) -> JSONResponse:
    return problem_response(request, 500, "internal error; see the server log")


def _openapi_with_problem_media_type(app: FastAPI):
    base = app.openapi

    def openapi() -> dict:
        if app.openapi_schema is None:
            schema = base()
            for operation in (op for path in schema["paths"].values() for op in path.values()):
                for status, response in operation.get("responses", {}).items():
                    content = response.get("content", {})
                    if status[:1] in "45" and "application/json" in content:
                        content[PROBLEM_MEDIA_TYPE] = content.pop("application/json")
        return app.openapi_schema

    return openapi


def install_problem_handlers(app: FastAPI) -> None:
    """Render validation, service, HTTP and unexpected errors as problem details, and document them so."""
    app.openapi = _openapi_with_problem_media_type(app)
    app.add_exception_handler(RequestValidationError, _on_validation_error)
    app.add_exception_handler(DamagedArtefact, _on_damaged)
    app.add_exception_handler(ServiceError, _on_service_error)
    app.add_exception_handler(HTTPException, _on_http_error)
    app.add_exception_handler(TornadoHTTPError, _on_tornado_error)
    app.add_exception_handler(Exception, _on_unexpected_error)
