"""Errors the services raise; the API turns each into an RFC 9457 problem with its status."""


def _restored(cls, args: tuple, state: dict) -> "ServiceError":
    error = cls.__new__(cls)
    Exception.__init__(error, *args)
    error.__dict__.update(state)
    return error


class ServiceError(Exception):
    """Base class: an HTTP status, a short title and a one-line detail. Picklable whatever a subclass's
    constructor takes (raised in a request worker process, re-raised in the server)."""

    status = 500
    title = "Internal Server Error"
    headers: dict[str, str] | None = None

    def __init__(self, detail: str):
        super().__init__(detail)
        self.detail = detail

    def __reduce__(self):
        return _restored, (type(self), self.args, self.__dict__)


class NotFound(ServiceError):
    """The run or artefact does not exist."""

    status = 404
    title = "Not Found"


class Conflict(ServiceError):
    """The request does not fit the run's state (not finished yet, read-only, ...)."""

    status = 409
    title = "Conflict"


class DamagedArtefact(ServiceError):
    """A file of a done job's folder cannot be read (truncated, not JSON or FITS, missing keys); `file` names it
    relative to the folder."""

    status = 409
    title = "Conflict"

    def __init__(self, file: str, reason: BaseException | str, job: str | None = None):
        self.file, self.job = file, job
        self.reason = reason if isinstance(reason, str) else f"{type(reason).__name__}: {' '.join(str(reason).split())}"
        what = f"{job}: " if job else ""
        super().__init__(f"{what}{file} is damaged and is not served ({self.reason[:300]})")


class InvalidInput(ServiceError):
    """Input that passed the schema but not the service's checks; each (loc, msg) of `fields` names a field."""

    status = 422
    title = "Unprocessable Content"

    def __init__(self, detail: str, loc: tuple[str | int, ...], fields: list[tuple[tuple, str]] | None = None):
        super().__init__(detail)
        self.loc = loc
        self.fields = fields or [(loc, detail)]

    @classmethod
    def from_validation_error(cls, exc, prefix: tuple[str, ...] = ("body",)) -> "InvalidInput":
        """From a pydantic ValidationError of a model the service validated itself (e.g. against its limits)."""
        fields = [(prefix + tuple(error["loc"]), error["msg"].removeprefix("Value error, ")) for error in exc.errors()]
        detail = "; ".join(f"{'.'.join(str(p) for p in loc[len(prefix):])}: {msg}" for loc, msg in fields)
        return cls(detail, fields[0][0], fields)


class QueueFull(ServiceError):
    """The run queue holds its maximum of waiting runs; retry after `retry_after_s`."""

    status = 429
    title = "Too Many Requests"

    def __init__(self, detail: str, retry_after_s: int):
        super().__init__(detail)
        self.headers = {"Retry-After": str(int(retry_after_s))}


class Busy(QueueFull):
    """Every slot of a kind of request computed in the request is taken; retry after `retry_after_s`."""
