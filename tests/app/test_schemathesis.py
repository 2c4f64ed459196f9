"""Property-based requests from the live /openapi.json (schemathesis): no input makes the server fail (5xx),
and every status code answered is one the operation documents."""

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from hypothesis.errors import Unsatisfiable
from schemathesis import GenerationMode

from tests.app.conftest import LiveServer

TOKEN = "fuzz-token"
EXAMPLES_PER_OPERATION_AND_MODE = 30


@pytest.fixture(scope="module")
def fuzz_server(tmp_path_factory):
    """A server with a token (sent by the cases, so bodies reach validation) and a low MAX_SOURCES."""
    tmp = tmp_path_factory.mktemp("fuzz")
    (tmp / "static").mkdir()
    server = LiveServer(tmp / "data", {
        "GAIAREL_STATIC_RUNS_DIR": str(tmp / "static"), "GAIAREL_API_TOKEN": TOKEN, "GAIAREL_MAX_SOURCES": "500",
    }, tmp / "server.log").start()
    yield server
    server.stop()


@pytest.mark.parametrize("mode", [GenerationMode.POSITIVE, GenerationMode.NEGATIVE])
def test_no_server_errors(fuzz_server, mode):
    schema = schemathesis.openapi.from_url(f"{fuzz_server.url}/openapi.json")
    operations = [result.ok() for result in schema.get_all_operations()]
    assert len(operations) >= 10
    failures = []
    for operation in operations:
        documented = set(operation.definition.raw["responses"]) | {"default"}

        @given(case=operation.as_strategy(generation_mode=mode))
        @settings(
            max_examples=EXAMPLES_PER_OPERATION_AND_MODE, deadline=None, derandomize=True, database=None,
            suppress_health_check=list(HealthCheck),
        )
        def check(case):  # called within this iteration: `documented` is this operation's
            response = case.call(base_url=fuzz_server.url, headers={"Authorization": f"Bearer {TOKEN}"}, timeout=60)
            if response.status_code >= 500 or str(response.status_code) not in documented:
                failures.append(f"{case.method} {case.formatted_path} {case.query} -> {response.status_code}")

        try:
            check()
        except Unsatisfiable:  # no invalid input exists (e.g. an operation without parameters)
            assert mode is GenerationMode.NEGATIVE
    assert not failures, "\n".join(failures[:20]) + "\n" + fuzz_server.log()[-3000:]
