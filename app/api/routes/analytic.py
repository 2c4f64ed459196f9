"""/api/analytic: submit an analytic-model run (its results are served by /api/runs like any run's)."""

from fastapi import APIRouter, Request, Response

from app.api.deps import RunServiceDep, TokenDep
from app.api.problems import AUTH_RESPONSES, PROBLEM_RESPONSES, QUEUE_RESPONSES
from app.api.strict import strict_body
from app.schemas import AnalyticCreate, RunCreated

router = APIRouter(prefix="/analytic", tags=["runs"], responses=PROBLEM_RESPONSES)


@router.post("", status_code=202, response_model=RunCreated, dependencies=[TokenDep, strict_body(AnalyticCreate)],
             responses=AUTH_RESPONSES | QUEUE_RESPONSES)
def create_analytic_run(run: AnalyticCreate, service: RunServiceDep, request: Request,
                        response: Response) -> RunCreated:
    """Queue an analytic-model run (the fields of `gaiarel analytic`): listed by GET /api/runs with kind
    'analytic', with stats, errors and maps like any run. 422 names the field (the cost limits are those of a
    solve of the same catalogue and period with the attitude fixed); 429 when the queue is full."""
    created = service.create_analytic(run)
    response.headers["Location"] = request.url_for("get_run", run_id=created.id).path
    return created
