"""One server per data folder and per job database: exclusive advisory locks on DATA_DIR/server.lock and on
`<database>.server.lock` beside the SQLite file (GAIAREL_DATABASE_PATH may put it outside the data folder), both
held while the server runs (`ServerLocks`).

Taken at start-up before any recovery of interrupted runs, so a second server on the same folder or database
refuses to start (and touches nothing) instead of failing the first server's live runs. The lock is `fcntl.flock` on
an open file: the operating system releases it when the process ends, however it ends, so a stale file
never blocks a restart. The file holds the holder's process id, for the refusal message. Within one
process the lock is re-entrant (`gaiarel serve` takes it before building the app, whose lifespan takes it
again).
"""

import os
import threading
from pathlib import Path

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows: no advisory locks; one server per folder is then on the user
    fcntl = None

LOCK_NAME = "server.lock"

_held: dict[Path, list] = {}  # resolved folder -> [open file, count] held by this process
_guard = threading.Lock()


class DataDirLocked(RuntimeError):
    """Another process holds the data folder's lock; the message names the folder and the process."""


def _holder(path: Path) -> str:
    try:
        pid = path.read_text().strip()
    except OSError:
        pid = ""
    return f"process {pid}" if pid.isdigit() else "another process"


class DataDirLock:
    """The exclusive lock of one data folder; `acquire()` raises DataDirLocked if another process holds it."""

    def __init__(self, data_dir: Path):
        self.data_dir = Path(data_dir)
        self.path = self.data_dir / LOCK_NAME
        self.what = f"the data folder {self.data_dir}"
        self.hint = "set GAIAREL_DATA_DIR to another folder"

    def _key(self) -> Path:
        return self.path.resolve()

    def acquire(self) -> "DataDirLock":
        with _guard:
            key = self._key()
            if key in _held:
                _held[key][1] += 1
                return self
            self.path.parent.mkdir(parents=True, exist_ok=True)
            handle = open(self.path, "a+")
            if fcntl is not None:
                try:
                    fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
                except OSError:
                    handle.close()
                    raise DataDirLocked(f"{self.what} is in use by another gaiarel server ({_holder(self.path)}); "
                                        f"stop it or {self.hint}") from None
            handle.seek(0)
            handle.truncate()
            handle.write(f"{os.getpid()}\n")
            handle.flush()
            _held[key] = [handle, 1]
            return self

    def release(self) -> None:
        with _guard:
            key = self._key()
            entry = _held.get(key)
            if entry is None:
                return
            entry[1] -= 1
            if entry[1] == 0:
                del _held[key]
                entry[0].close()  # closing the file releases the flock

    def __enter__(self) -> "DataDirLock":
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


class DatabaseLock(DataDirLock):
    """The exclusive lock of one SQLite job database: `<database>.server.lock` beside it."""

    def __init__(self, database: Path):
        database = Path(database)
        self.data_dir = database.parent
        self.path = database.with_name(f"{database.name}.{LOCK_NAME}")
        self.what = f"the job database {database}"
        self.hint = "set GAIAREL_DATABASE_PATH to another file"


class ServerLocks:
    """Both locks of a server: its data folder's, then its job database's (released in reverse; none held if
    either is taken by another process)."""

    def __init__(self, data_dir: Path, database: Path):
        self.locks = (DataDirLock(data_dir), DatabaseLock(database))

    def acquire(self) -> "ServerLocks":
        taken = []
        try:
            for lock in self.locks:
                taken.append(lock.acquire())
        except BaseException:
            for lock in reversed(taken):
                lock.release()
            raise
        return self

    def release(self) -> None:
        for lock in reversed(self.locks):
            lock.release()

    def __enter__(self) -> "ServerLocks":
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()
