"""Errors the services raise; the API turns each into an RFC 9457 problem with its status."""


class ServiceError(Exception):
    """Base class: an HTTP status, a short title and a one-line detail."""

    status = 500
    title = "Internal Server Error"

    def __init__(self, detail: str):
        super().__init__(detail)
        self.detail = detail


class NotFound(ServiceError):
    """The run or artefact does not exist."""

    status = 404
    title = "Not Found"


class Conflict(ServiceError):
    """The request does not fit the run's state (not finished yet, read-only, ...)."""

    status = 409
    title = "Conflict"


class InvalidInput(ServiceError):
    """Input that passed the schema but not the service's checks; loc names the field."""

    status = 422
    title = "Unprocessable Content"

    def __init__(self, detail: str, loc: tuple[str | int, ...]):
        super().__init__(detail)
        self.loc = loc
