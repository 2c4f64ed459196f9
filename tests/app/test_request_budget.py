"""Work inside requests is bounded, in process: the synchronous selection, cross section and star lensing are
priced by the cost model and refused beyond request_budget_s with a 422 naming the field; list fields have a
maximum length; a kind of heavy request whose slots are all taken answers 429 with Retry-After at once."""

import asyncio
import threading

import pytest

from app.services.compute import ComputeSlots
from app.services.errors import Busy
from core.experiment.cost import cross_section_seconds, selection_seconds
from tests.app.conftest import assert_problem

SELECTION = {"accuracy_uas": 1.0, "fraction": 0.01}
ROCK = {"gm_km3_s2": 1.0, "a_au": 2.5}


@pytest.fixture
def idle(make_client):
    return make_client(start_jobs=False)


@pytest.mark.parametrize(("path", "body", "field"), [
    ("/api/selection", SELECTION | {"sources": 20_000}, "sources"),  # 14 candidates: ~90 s
    ("/api/selection", SELECTION | {"sources": 5000, "candidates": ["jupiter"],
                                    "bodies": [ROCK | {"name": f"rock{i}"} for i in range(4)]}, "bodies"),
    ("/api/selection", SELECTION | {"sources": 1000, "candidates": ["jupiter"], "confirm_sources": 5000},
     "confirm_sources"),
    ("/api/cross-section", {"level_uas": 1.0, "sources": 200_000, "scenario": "extended"}, "sources"),
    ("/api/star-lensing", {"start": "2014-01-01T00:00", "end": "2033-12-01T00:00", "step_days": 1.0}, "end"),
])
def test_a_request_priced_beyond_the_budget_is_refused_at_the_field(make_client, path, body, field):
    client = make_client(start_jobs=False, request_budget_s=5.0)
    problem = assert_problem(client.post(path, json=body), 422)
    assert problem["errors"][0]["loc"] == ["body", field] and "request_budget_s" in problem["detail"], problem


def test_the_job_takes_what_the_request_refuses(idle):
    body = SELECTION | {"sources": 20_000}
    assert "POST /api/selections" in assert_problem(idle.post("/api/selection", json=body), 422)["detail"]
    assert idle.post("/api/selections", json=body).status_code == 202


def test_the_prices_grow_with_their_fields():
    small, large = selection_seconds(2000, 2, 0, 0, 5.0), selection_seconds(20_000, 14, 0, 0, 5.0)
    assert sum(small.values()) < 30.0 < sum(large.values())  # the API test's selection fits the default budget
    assert selection_seconds(2000, 1, 3, 0, 5.0)["bodies"] > selection_seconds(2000, 1, 1, 0, 5.0)["bodies"] > 0
    assert cross_section_seconds(20_000, 5.0) < 30.0 < cross_section_seconds(200_000, 10.0)


@pytest.mark.parametrize(("path", "body", "field"), [
    ("/api/selection", SELECTION | {"bodies": [ROCK | {"name": f"rock{i}"} for i in range(21)]}, "bodies"),
    ("/api/selections", SELECTION | {"candidates": ["jupiter"] * 15}, "candidates"),
    ("/api/runs", {"bodies": [ROCK | {"name": f"rock{i}"} for i in range(21)]}, "bodies"),
    ("/api/runs", {"extra_deflectors": [{"mass_mjup": 1.0, "x_au": 50.0 + i, "y_au": 0.0, "z_au": 0.0}
                                        for i in range(21)]}, "extra_deflectors"),
    ("/api/studies", {"only": [], "combinations": [["sun", "jupiter"]] * 101}, "combinations"),
])
def test_list_fields_have_a_maximum_length(idle, path, body, field):
    problem = assert_problem(idle.post(path, json=body), 422)
    assert problem["errors"][0]["loc"][:2] == ["body", field], problem


def test_full_slots_answer_busy_at_once_and_free_again(tmp_path):
    """One slot: while a call holds it (a request worker waiting for a file to appear) a second is refused at
    once with Busy (429, Retry-After); once the first returns, the slot serves again."""
    from concurrent.futures import ThreadPoolExecutor

    slots = ComputeSlots("test", 1, ThreadPoolExecutor(2), retry_after_s=5)
    release = threading.Event()

    async def scenario():
        first = asyncio.ensure_future(slots.run(release.wait, 30))
        await asyncio.sleep(0.05)
        with pytest.raises(Busy) as refused:
            await slots.run(abs, -1)
        release.set()
        assert await first is True
        return refused.value, await slots.run(abs, -2)

    refused, after = asyncio.run(scenario())
    assert refused.status == 429 and refused.headers == {"Retry-After": "5"} and after == 2


def test_service_errors_cross_process_boundaries_whole():
    """A DamagedArtefact or InvalidInput raised in a request worker is pickled back with its fields."""
    import pickle

    from app.services.errors import DamagedArtefact, InvalidInput

    damaged = pickle.loads(pickle.dumps(DamagedArtefact("errors.fits", ValueError("bad"))))
    assert (damaged.file, damaged.reason, damaged.status) == ("errors.fits", "ValueError: bad", 409)
    invalid = pickle.loads(pickle.dumps(InvalidInput("sources: too many", ("body", "sources"))))
    assert invalid.fields == [(("body", "sources"), "sources: too many")] and invalid.status == 422


def test_concurrent_first_reads_build_once():
    """app.services.results.single_flight: eight threads asking for one key at once share one computation."""
    import time

    from app.services.results import single_flight

    calls = []

    @single_flight(maxsize=2)
    def build(key):
        calls.append(key)
        time.sleep(0.2)
        return object()

    results = []
    threads = [threading.Thread(target=lambda: results.append(build("run"))) for _ in range(8)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert calls == ["run"] and len({id(r) for r in results}) == 1
    build("other")
    assert calls == ["run", "other"]


# Peak RSS measured by bench/study_memory.py 10000 ROWS (2026-12, 2 cores at load 6-10): rows -> GB.
MEASURED_STUDY_PEAKS_GB = {1: 0.408, 21: 0.622, 61: 0.920}


@pytest.mark.parametrize(("rows", "peak_gb"), MEASURED_STUDY_PEAKS_GB.items())
def test_a_studys_memory_is_priced_from_its_truncation_count(rows, peak_gb):
    """The estimate of the benchmark's studies lies within the model's stated bound of the measured peaks
    (core.experiment.cost: -3 % .. +25 %); the 61-row study was under-estimated by 35 % at 16 bytes per
    truncation-observation."""
    import itertools

    from core.experiment.config import EFFECTS, StudyConfig
    from core.experiment.cost import estimate_cost

    effects = [e for e in EFFECTS if e != "relativistic-aberration"]
    pairs = [list(p) for p in itertools.combinations(effects, 2)][: max(rows - len(effects), 0)]
    config = StudyConfig(sources=10_000, catalog="uniform", start="2014-01-01T00:00", end="2015-01-01T00:00",
                         only=effects[:rows], combinations=pairs)
    assert len(config.truncations()) == rows
    assert 0.97 * peak_gb <= estimate_cost(config).memory_bytes / 1e9 <= 1.25 * peak_gb


@pytest.mark.parametrize(("method", "path", "kind"), [
    ("POST", "/api/selection", "compute"), ("POST", "/api/star-lensing", "compute"),
    ("GET", "/api/track", "track"), ("GET", "/api/runs/any/errors", "download"),
])
def test_a_kind_whose_slots_are_full_is_refused_before_parsing(idle, method, path, kind):
    """With every slot of its kind taken, a heavy request gets 429 + Retry-After at once, even with a body or
    query that would be a 422 (BusyGate answers before anything is parsed); other kinds and reads still pass."""
    slots = getattr(idle.app.state.slots, kind)
    slots._taken = slots.slots  # as while `slots` requests of this kind compute
    try:
        response = idle.request(method, path, content=b"{not json", headers={"Content-Type": "application/json"})
        assert_problem(response, 429)
        assert response.headers["retry-after"] == "5"
        assert idle.get("/api/health").status_code == 200
        other = "/api/limb" if kind != "track" else "/api/limits"
        assert idle.get(other).status_code == 200
    finally:
        slots._taken = 0
