"""Property-based requests from the app's /openapi.json (schemathesis, in process over ASGI): no input makes the
service fail (5xx or an exception), and every status code answered is one the operation documents."""

from collections import Counter

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from hypothesis.errors import Unsatisfiable
from schemathesis import GenerationMode
from schemathesis.python.asgi import shutdown_lifespans

from app.main import create_app
from app.settings import Settings
from tests.app.conftest import IN_PROCESS_BASE_URL

# The slow tier: 30 generated cases per operation and mode (~900 requests) are a fuzzing run, not a unit check;
# the fast tier checks each route's validation with explicit cases (test_runs, test_limits, test_grem_api, ...).
pytestmark = pytest.mark.slow

TOKEN = "fuzz-token"
EXAMPLES_PER_OPERATION_AND_MODE = 30
HOST = IN_PROCESS_BASE_URL.removeprefix("http://")


@pytest.fixture(scope="module")
def fuzz_schema(tmp_path_factory):
    """The schema of an app with a token (sent by the cases, so bodies reach validation), a low MAX_SOURCES, a
    short longest period (what the routes computed in the request, e.g. /api/star-lensing, may cost) and
    an idle queue (accepted runs stay queued: fuzzing computes nothing). Schemathesis runs the app's lifespan."""
    tmp = tmp_path_factory.mktemp("fuzz")
    (tmp / "static").mkdir()
    app = create_app(Settings(data_dir=tmp / "data", static_runs_dir=tmp / "static", api_token=TOKEN,
                              max_sources=500, max_span_years=0.6))
    app.state.run_service.manager.max_concurrent = 0
    schema = schemathesis.openapi.from_asgi("/openapi.json", app, headers={"host": HOST})
    yield schema
    shutdown_lifespans()


@pytest.mark.parametrize("mode", [GenerationMode.POSITIVE, GenerationMode.NEGATIVE])
def test_no_server_errors(fuzz_schema, mode):
    operations = [result.ok() for result in fuzz_schema.get_all_operations()]
    assert len(operations) >= 10
    failures, statuses = [], []
    for operation in operations:
        documented = set(operation.definition.raw["responses"]) | {"default"}

        @given(case=operation.as_strategy(generation_mode=mode))
        @settings(
            max_examples=EXAMPLES_PER_OPERATION_AND_MODE, deadline=None, derandomize=True, database=None,
            suppress_health_check=list(HealthCheck),
        )
        def check(case):  # called within this iteration: `documented` is this operation's
            response = case.call(base_url=IN_PROCESS_BASE_URL, headers={"Authorization": f"Bearer {TOKEN}"})
            statuses.append(response.status_code)
            if response.status_code >= 500 or str(response.status_code) not in documented:  # noqa: B023
                failures.append(f"{case.method} {case.formatted_path} {case.query} -> {response.status_code}")

        try:
            check()
        except Unsatisfiable:  # no invalid input exists (e.g. an operation without parameters)
            assert mode is GenerationMode.NEGATIVE
    print(f"{mode}: {len(statuses)} cases over {len(operations)} operations, statuses "
          f"{dict(sorted(Counter(statuses).items()))}")
    assert not failures, "\n".join(failures[:20])
    assert 200 in statuses, sorted(set(statuses))  # the cases pass the host check and reach the routes
