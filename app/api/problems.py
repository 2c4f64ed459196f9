"""RFC 9457 problem details for every error the API returns."""

from http import HTTPStatus

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException

from app.schemas import Problem, ProblemField
from app.services.errors import InvalidInput, ServiceError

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


async def _on_http_error(request: Request, exc: HTTPException) -> JSONResponse:
    detail = exc.detail if isinstance(exc.detail, str) else HTTPStatus(exc.status_code).phrase
    return problem_response(request, exc.status_code, detail, headers=getattr(exc, "headers", None))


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
    app.add_exception_handler(ServiceError, _on_service_error)
    app.add_exception_handler(HTTPException, _on_http_error)
    app.add_exception_handler(Exception, _on_unexpected_error)
