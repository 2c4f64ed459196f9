"""Start-up of a request worker process (app.services.compute's pool), importing nothing heavy: it runs nicer
than the server, is named for `ps` and /proc (REQUEST_WORKER_NAME, told apart from job workers), and exits when
the server process dies, so a killed server leaves no idle worker behind."""

import multiprocessing
import os
import threading

# The process name (/proc/PID/comm) of a request worker; job workers keep Python's.
REQUEST_WORKER_NAME = "gaiarel-request"


def initialize(niceness: int) -> None:
    """In a new request worker: lower its CPU priority by `niceness`, name it, and watch the server process."""
    if hasattr(os, "nice"):
        os.nice(niceness)
    try:
        with open("/proc/self/comm", "w") as comm:
            comm.write(REQUEST_WORKER_NAME)
    except OSError:  # not Linux
        pass
    parent = multiprocessing.parent_process()
    if parent is not None:
        threading.Thread(target=lambda: (parent.join(), os._exit(3)), daemon=True).start()
