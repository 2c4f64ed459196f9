"""The SQLite run store: WAL mode, status transitions, leases, restart recovery, read-only runs."""

import pytest

from app.jobs.store import RunStore, is_valid_run_id, run_path


@pytest.fixture
def store(tmp_path):
    store = RunStore(tmp_path / "db" / "jobs.sqlite3")
    store.initialize()
    return store


def test_wal_mode(store):
    assert store.journal_mode() == "wal"


def test_queued_running_done(store):
    record = store.add("a1", {"sources": 10})
    assert (record.status, record.progress, record.config, record.read_only) == ("queued", 0.0, {"sources": 10}, False)
    claim = store.claim_next(max_running=1)
    assert claim.record.id == "a1" and claim.record.status == "running" and claim.record.started_at
    assert store.report_progress("a1", claim.lease, "solve", 0.5)
    assert store.report_progress("a1", claim.lease, "solve", 0.25)
    assert store.get("a1").progress == 0.5, "progress never decreases"
    assert not store.report_progress("a1", "stale-lease", "solve", 0.9)
    assert store.get("a1").stage == "solve"
    assert store.finish("a1", claim.lease, "done")
    done = store.get("a1")
    assert (done.status, done.progress, done.error) == ("done", 1.0, None) and done.finished_at
    assert not store.finish("a1", claim.lease, "failed", "late"), "final states do not change"
    assert not store.cancel("a1")


def test_claims_respect_the_limit_and_the_order(store):
    for run_id in ("r1", "r2", "r3"):
        store.add(run_id, {})
    first = store.claim_next(max_running=2)
    second = store.claim_next(max_running=2)
    assert (first.record.id, second.record.id) == ("r1", "r2")
    assert store.claim_next(max_running=2) is None
    assert store.count_by_status() == {"queued": 1, "running": 2, "done": 0, "failed": 0, "cancelled": 0}
    store.finish("r1", first.lease, "failed", "boom")
    assert store.get("r1").error == "boom"
    assert store.claim_next(max_running=2).record.id == "r3"


def test_cancel_and_delete(store):
    store.add("q", {})
    store.add("r", {})
    claim = store.claim_next(max_running=5)
    assert not store.delete("q"), "an active run is cancelled first"
    assert store.cancel("q") and store.cancel("r")
    assert store.get("r").status == "cancelled"
    assert not store.report_progress("r", claim.lease, "solve", 0.7), "a cancelled run ignores its worker"
    assert not store.finish("r", claim.lease, "done")
    assert store.delete("q") and store.get("q") is None
    assert not store.delete("q")


@pytest.mark.parametrize("requeue", [False, True])
def test_recover_interrupted(store, requeue):
    store.add("done", {})
    store.finish("done", store.claim_next(1).lease, "done")
    store.add("busy", {})
    lease = store.claim_next(1).lease
    store.add("waiting", {})
    assert store.recover_interrupted(requeue=requeue, reason="interrupted by server restart") == ["busy"]
    busy = store.get("busy")
    assert busy.status == ("queued" if requeue else "failed")
    assert "interrupted by server restart" in busy.error
    assert store.get("done").status == "done" and store.get("waiting").status == "queued"
    assert not store.report_progress("busy", lease, "solve", 0.5), "the old worker's lease is void"


def test_read_only_runs(store):
    store.add("mine", {})
    store.sync_read_only({"static-a": ({"sources": 1}, "2024-01-01T00:00:00.000+00:00"), "mine": ({}, "x")})
    static = store.get("static-a")
    assert (static.status, static.read_only, static.config) == ("done", True, {"sources": 1})
    assert store.get("mine").read_only is False, "a writable run keeps its id"
    assert not store.delete("static-a") and not store.cancel("static-a")
    store.sync_read_only({})
    assert store.get("static-a") is None and store.get("mine") is not None


def test_progress_is_clamped(store):
    store.add("p", {})
    lease = store.claim_next(1).lease
    store.report_progress("p", lease, "solve", 7.0)
    assert store.get("p").progress == 1.0


def test_run_ids_and_paths(tmp_path):
    assert is_valid_run_id("0123456789abcdef0123456789abcdef") and is_valid_run_id("jupiter-1e5")
    for bad in ("", "../etc", "a/b", "A", "x" * 65, "a\nb", "a b"):
        assert not is_valid_run_id(bad)
        with pytest.raises(ValueError):
            run_path(tmp_path, bad)
    assert run_path(tmp_path, "abc") == tmp_path / "abc"


def test_overall_progress_of_the_pipeline_stages():
    from app.jobs.workers import PIPELINE_STAGES, overall_progress

    values = [overall_progress(stage, f) for stage in PIPELINE_STAGES for f in (0.0, 0.5, 1.0)]
    assert values == sorted(values) and values[0] == 0.0 and values[-1] == 1.0
    assert overall_progress("done", 1.0) == 1.0 and overall_progress("unheard-of", 0.7) == 0.0


def test_add_refuses_beyond_the_queue_bound(store):
    assert store.add("q1", {}, max_queued=2) and store.add("q2", {}, max_queued=2)
    assert store.add("q3", {}, max_queued=2) is None
    assert store.get("q3") is None and store.count_by_status()["queued"] == 2
    claim = store.claim_next(max_running=1)  # a running run no longer counts as waiting
    assert claim.record.id == "q1"
    assert store.add("q3", {}, max_queued=2).status == "queued"


def test_an_older_table_is_widened_to_selections_and_keeps_its_rows(tmp_path):
    """A file whose runs table predates the selection kind (its CHECK allowed run and study only) is rebuilt at
    start-up with every row kept, and then takes selection jobs."""
    import sqlite3

    path = tmp_path / "old.sqlite3"
    with sqlite3.connect(path) as conn:
        conn.execute("CREATE TABLE runs (id TEXT PRIMARY KEY, config TEXT NOT NULL, status TEXT NOT NULL, stage TEXT, "
                     "progress REAL NOT NULL DEFAULT 0, created_at TEXT NOT NULL, started_at TEXT, finished_at TEXT, "
                     "error TEXT, read_only INTEGER NOT NULL DEFAULT 0, lease TEXT, "
                     "kind TEXT NOT NULL DEFAULT 'run' CHECK (kind IN ('run', 'study')))")
        conn.execute("INSERT INTO runs (id, config, status, created_at) VALUES ('old', ?, 'done', 'x')",
                     ('{"sources": 3}',))
        with pytest.raises(sqlite3.IntegrityError):
            conn.execute("INSERT INTO runs (id, config, status, created_at, kind) VALUES ('s', '{}', 'queued', 'x', "
                         "'selection')")
    store = RunStore(path)
    store.initialize()
    store.initialize()  # idempotent
    assert store.get("old").config == {"sources": 3} and store.get("old").status == "done"
    assert store.add("new", {}, kind="selection").kind == "selection"
    assert [r.id for r in store.page(kind="selection")[0]] == ["new"]
