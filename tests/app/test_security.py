"""Bearer token on POST/DELETE when configured, open otherwise; CORS only when configured."""

from tests.app.conftest import SMALL_RUN, assert_problem, submit


def test_token_required_when_configured(start_server):
    server = start_server(api_token="s3cret")
    with server.client() as client:
        response = client.post("/api/runs", json=SMALL_RUN)
        assert_problem(response, 401)
        assert response.headers["www-authenticate"] == "Bearer"
        assert_problem(client.post("/api/runs", json=SMALL_RUN, headers={"Authorization": "Bearer wrong"}), 401)
        assert_problem(client.post("/api/runs", json=SMALL_RUN, headers={"Authorization": "Basic s3cret"}), 401)
        run_id = submit(client, SMALL_RUN, headers={"Authorization": "Bearer s3cret"})
        assert client.get(f"/api/runs/{run_id}").status_code == 200  # reading stays open
        assert client.get("/api/runs").status_code == 200
        assert_problem(client.delete(f"/api/runs/{run_id}"), 401)
        assert client.delete(f"/api/runs/{run_id}", headers={"Authorization": "Bearer s3cret"}).status_code == 200


def test_open_without_token_and_no_cors_by_default(start_server):
    server = start_server()
    with server.client() as client:
        run_id = submit(client, SMALL_RUN)
        assert client.delete(f"/api/runs/{run_id}").status_code == 200
        response = client.get("/api/health", headers={"Origin": "https://example.org"})
        assert "access-control-allow-origin" not in response.headers


def test_cors_when_configured(start_server):
    server = start_server(cors_origins="https://example.org")
    with server.client() as client:
        preflight = client.options("/api/runs", headers={
            "Origin": "https://example.org", "Access-Control-Request-Method": "POST",
        })
        assert preflight.headers["access-control-allow-origin"] == "https://example.org"
        other = client.get("/api/health", headers={"Origin": "https://evil.example"})
        assert "access-control-allow-origin" not in other.headers
