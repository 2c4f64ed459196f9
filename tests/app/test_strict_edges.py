"""Strict edges in process: the Host allow-list (well-formed headers only, ports checked where configured, the
dashboard's in-process name only in process), the websocket Origin compared with its scheme, and strict JSON
numbers and booleans on every submission route."""

import httpx
import pytest
from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

from app.api.middleware import HostPattern, parse_authority
from app.dashboard.collect import IN_PROCESS_HOST
from tests.app.conftest import assert_problem, error_fields
from tests.app.test_guards import SOCKET_HOST, _echo_app


@pytest.mark.parametrize("host", ["127.0.0.1:1@evil.com", "127.0.0.1:99999", "127.0.0.1:", "127.0.0.1 evil",
                                  "localhost:80:80", IN_PROCESS_HOST, f"{IN_PROCESS_HOST}:80"])
def test_malformed_hosts_and_the_in_process_name_from_outside_get_a_400(client, host):
    response = client.get("/api/health", headers={"host": host})
    assert_problem(response, 400)


def test_the_in_process_name_is_served_in_process_only(make_client):
    app = make_client(start_jobs=False).app

    async def in_process():
        async with httpx.AsyncClient(transport=httpx.ASGITransport(app=app), base_url=f"http://{IN_PROCESS_HOST}") as c:
            return (await c.get("/api/health")).status_code

    import asyncio

    assert asyncio.run(in_process()) == 200


def test_a_trusted_host_with_a_port_serves_that_port_only(make_client):
    client = make_client(start_jobs=False, trusted_hosts="gaiarel.example.org:8443,lab.example")
    assert client.get("/api/health", headers={"host": "gaiarel.example.org:8443"}).status_code == 200
    assert_problem(client.get("/api/health", headers={"host": "gaiarel.example.org:8444"}), 400)
    assert_problem(client.get("/api/health", headers={"host": "gaiarel.example.org"}), 400)  # http: port 80
    assert client.get("/api/health", headers={"host": "lab.example:1234"}).status_code == 200


def test_authorities_and_patterns():
    assert parse_authority("Example.ORG:80") == ("example.org", 80)
    assert parse_authority("[::1]:8000") == ("[::1]", 8000) and parse_authority("::1") == ("::1", None)
    assert parse_authority("a@b") is None and parse_authority("x:0") is None
    assert HostPattern("*.lab.example").matches("n1.lab.example", None, "http")
    assert not HostPattern("*.lab.example").matches("lab.example.evil", None, "http")
    with pytest.raises(ValueError, match="TRUSTED_HOSTS"):
        HostPattern("a@b")


@pytest.mark.parametrize(("origin", "scheme", "accepted"), [
    ("http://127.0.0.1:8000", "ws", True),
    ("https://127.0.0.1:8000", "ws", False),  # the same host and port under another scheme is another origin
    ("http://127.0.0.1:8000", "wss", False),
    ("https://127.0.0.1:8000", "wss", True),
    ("http://127.0.0.1", "ws", False),  # port 80, not 8000
    ("127.0.0.1:8000", "ws", False),  # no scheme
])
def test_the_socket_origin_is_compared_with_its_scheme(origin, scheme, accepted):
    client = TestClient(_echo_app(trusted_hosts=["127.0.0.1"]))
    url, headers = f"{scheme}://127.0.0.1:8000/ws", SOCKET_HOST | {"origin": origin}
    if accepted:
        with client.websocket_connect(url, headers=headers) as ws:
            assert ws.receive_text() == "hello"
    else:
        with pytest.raises(WebSocketDisconnect) as info, client.websocket_connect(url, headers=headers):
            pass
        assert info.value.code == 1008


SELECTION = {"accuracy_uas": 1.0, "fraction": 0.01}


@pytest.mark.parametrize(("path", "body", "field"), [
    ("/api/selection", SELECTION | {"sources": True}, "sources"),
    ("/api/selections", SELECTION | {"seed": 1.5}, "seed"),
    ("/api/selection", SELECTION | {"accuracy_uas": True}, "accuracy_uas"),
    ("/api/selection", SELECTION | {"bodies": [{"name": "rock", "gm_km3_s2": True, "a_au": 2.0}]}, "gm_km3_s2"),
    ("/api/cross-section", {"level_uas": 1.0, "sources": True}, "sources"),
    ("/api/cross-section", {"level_uas": "1.0"}, "level_uas"),
    ("/api/star-lensing", {"step_days": True}, "step_days"),
    ("/api/star-lensing", {"star": {"ra_deg": True, "dec_deg": 0.0, "mass_msun": 1.0, "distance_pc": 5.0}},
     "ra_deg"),
    ("/api/runs", {"sources": 2000, "fix_attitude": 1}, "fix_attitude"),
    ("/api/runs", {"sources": 2000.0}, "sources"),
    ("/api/studies", {"sources": 2000, "seed": True}, "seed"),
    ("/api/analytic", {"missing": ["jupiter"], "sources": True}, "sources"),
])
def test_booleans_decimals_and_text_are_not_numbers(make_client, path, body, field):
    client = make_client(start_jobs=False)
    problem = assert_problem(client.post(path, json=body), 422)
    assert field in error_fields(problem)


def test_numbers_still_pass(make_client):
    client = make_client(start_jobs=False)
    assert client.post("/api/runs", json={"sources": 2000, "sigma_ac_over_al": 5, "catalog": "uniform",
                                          "start": "2014-01-01T00:00", "end": "2015-01-01T00:00"}).status_code == 202
    assert client.post("/api/selections", json=SELECTION | {"sources": 2000}).status_code == 202
