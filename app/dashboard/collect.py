"""Collect: the dashboard's documents, fetched from the service's own REST API in process.

`ApiClient` sends real HTTP requests through the FastAPI app over an in-process ASGI transport, so the
dashboard sees exactly what any API client sees (validation as 422 problem details, auth, paging) without a
socket and without blocking the event loop the Panel sessions share with the API.
"""

import httpx

# The base URL of in-process requests (never resolved: the ASGI transport calls the app directly). The
# reserved .internal name has no public DNS, so no foreign page can reach the server under it.
IN_PROCESS_HOST = "gaiarel.internal"
IN_PROCESS_URL = f"http://{IN_PROCESS_HOST}"
RUNS_PAGE_LIMIT = 1000
# The cross section is computed in the request: seconds.
COMPUTE_TIMEOUT_S = 900.0


class ApiError(Exception):
    """A non-2xx answer: its status and RFC 9457 problem document (or a minimal one)."""

    def __init__(self, status: int, problem: dict):
        self.status, self.problem = status, problem
        super().__init__(problem_message(problem))


def problem_message(problem: dict) -> str:
    """One line per invalid field ('sources: Input should be greater than 0'; the field named once), else the
    problem's detail."""
    lines = []
    for error in problem.get("errors") or ():
        field = ".".join(str(part) for part in error.get("loc", ())[1:]) or "input"
        message = str(error.get("msg", ""))
        lines.append(message if message.startswith(f"{field}:") else f"{field}: {message}")
    return "\n".join(lines) or str(problem.get("detail") or problem.get("title") or "request failed")


class ApiClient:
    """Async access to /api of one FastAPI app, in process."""

    def __init__(self, app, timeout_s: float = 120.0):
        self._transport = httpx.ASGITransport(app=app)
        self._timeout_s = timeout_s

    async def _request(self, method: str, path: str, **kwargs):
        async with httpx.AsyncClient(transport=self._transport, base_url=IN_PROCESS_URL,
                                     timeout=self._timeout_s) as client:
            response = await client.request(method, f"/api{path}", **kwargs)
        if response.is_success:
            return response.json()
        try:
            problem = response.json()
        except ValueError:
            problem = {"status": response.status_code, "detail": response.text[:500]}
        raise ApiError(response.status_code, problem if isinstance(problem, dict) else {"detail": str(problem)})

    async def track(self, **query) -> dict:
        """GET /api/track: the `gaiarel track --json` document."""
        return await self._request("GET", "/track", params=query)

    async def encounter(self, **query) -> dict:
        """GET /api/encounter: the `gaiarel encounter --json` document."""
        return await self._request("GET", "/encounter", params=query)

    async def runs(self) -> list[dict]:
        """GET /api/runs: every run (newest first), precomputed ones included."""
        return (await self._request("GET", "/runs", params={"limit": RUNS_PAGE_LIMIT}))["data"]

    @staticmethod
    def _auth(token: str) -> dict:
        return {"Authorization": f"Bearer {token}"} if token else {}

    async def submit(self, body: dict, token: str = "") -> dict:
        """POST /api/runs: {"id", "status": "queued"}; ApiError (422 naming the field) when invalid."""
        return await self._request("POST", "/runs", json=body, headers=self._auth(token))

    async def submit_analytic(self, body: dict, token: str = "") -> dict:
        """POST /api/analytic: an analytic run, {"id", "status": "queued"}."""
        return await self._request("POST", "/analytic", json=body, headers=self._auth(token))

    async def delete_run(self, run_id: str, token: str = "") -> dict:
        """DELETE /api/runs/{id}: {"id", "action": "cancelled" | "removed"}."""
        return await self._request("DELETE", f"/runs/{run_id}", headers=self._auth(token))

    async def stats(self, run_id: str) -> dict:
        """GET /api/runs/{id}/stats: the run's stats.json."""
        return await self._request("GET", f"/runs/{run_id}/stats")

    async def sky_map(self, run_id: str, parameter: str, nside: int | None = None) -> dict:
        """GET /api/runs/{id}/maps/{parameter}?format=json[&nside=N]: {"nside", "values", "counts", ...}."""
        params = {"format": "json", **({"nside": nside} if nside is not None else {})}
        return await self._request("GET", f"/runs/{run_id}/maps/{parameter}", params=params)

    async def errors(self, run_id: str, **filters) -> dict:
        """GET /api/runs/{id}/errors with filters (nside + pixel, ra_deg/dec_deg/radius_deg, source_id, limit)."""
        return await self._request("GET", f"/runs/{run_id}/errors", params=filters)

    async def source(self, run_id: str, source_id: int) -> dict:
        """GET /api/runs/{id}/sources/{source_id}: its parameters, five errors and the run's period."""
        return await self._request("GET", f"/runs/{run_id}/sources/{source_id}")

    async def submit_selection(self, body: dict, token: str = "") -> dict:
        """POST /api/selections: the selection (the body of POST /api/selection) as a job of the queue,
        {"id", "status": "queued"}; ApiError (422 naming the field) when invalid."""
        return await self._request("POST", "/selections", json=body, headers=self._auth(token))

    async def selection_job(self, job_id: str) -> dict:
        """GET /api/selections/{id}: the job's status, stage, progress, elapsed time, ETA and error."""
        return await self._request("GET", f"/selections/{job_id}")

    async def selection_result(self, job_id: str) -> dict:
        """GET /api/selections/{id}/result: the ranking of the candidates, the selected set, the greedy steps and
        the confirmation of the borderline candidates of a done selection job."""
        return await self._request("GET", f"/selections/{job_id}/result")

    async def cross_section(self, body: dict, token: str = "") -> dict:
        """POST /api/cross-section: a body's 2 m / d and cap radius over the mission, the sky and catalogue
        fractions it deflects beyond a level (computed in the request)."""
        return await self._request("POST", "/cross-section", json=body, headers=self._auth(token),
                                   timeout=COMPUTE_TIMEOUT_S)

    async def studies(self) -> list[dict]:
        """GET /api/studies: every study (without tables)."""
        return (await self._request("GET", "/studies", params={"limit": RUNS_PAGE_LIMIT}))["data"]

    async def study(self, study_id: str) -> dict:
        """GET /api/studies/{id}: the study with its table and runs once done."""
        return await self._request("GET", f"/studies/{study_id}")


ERROR_FORMATS = ("csv", "fits", "votable")


def download_links(run_id: str, parameters) -> list[tuple[str, str]]:
    """(label, URL) of a done run's stats.json, its per-source errors (CSV, FITS, VOTable) and its FITS maps
    (the REST endpoints)."""
    links = [("stats.json", f"/api/runs/{run_id}/stats")]
    links += [(f"errors.{fmt}", f"/api/runs/{run_id}/errors?format={fmt}") for fmt in ERROR_FORMATS]
    links += [(f"{name}.fits", f"/api/runs/{run_id}/maps/{name}?format=fits") for name in parameters]
    return links
