"""Worker processes that die with their parent.

A pool's workers must not outlive the process that started them: killed with
SIGKILL, it can run no clean-up, so each worker watches for it instead. On
Linux the kernel sends the worker SIGKILL the moment its parent dies
(``PR_SET_PDEATHSIG``); everywhere, a thread in the worker checks its parent
twice a second and ends the worker when the parent is gone. A pool left by an
error or an interrupt is torn down before the caller cleans up, so no worker
writes into a directory that is being removed.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import multiprocessing
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager

_PR_SET_PDEATHSIG = 1
POLL_S = 0.5


def _watch_parent(parent: int) -> None:
    while True:
        time.sleep(POLL_S)
        if os.getppid() != parent:
            os._exit(1)


def _arm_parent_death_signal() -> None:
    """On Linux: have the kernel send this process SIGKILL the moment its parent dies."""
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)


def die_with_parent(parent: int) -> None:
    """In a worker: end this process when the process ``parent`` ends (the pool's initializer)."""
    _arm_parent_death_signal()
    if os.getppid() != parent:  # the parent died before the signal was armed
        os._exit(1)
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True, name="mfsmc-parent-watch").start()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle: it tears the pool down


def _worker(parent: int) -> None:
    """A pool worker's start: it dies with ``parent``, and what the user's code prints goes to stderr.

    stdout is the parent's, and it carries only mfsmc's own output (one
    JSON object under ``--json``).
    """
    die_with_parent(parent)
    sys.stdout = sys.stderr


@contextmanager
def worker_pool(jobs: int) -> Iterator[ProcessPoolExecutor]:
    """A pool of ``jobs`` spawned worker processes that die with this one.

    On normal exit the pool is shut down; on an error or an interrupt its
    queued work is cancelled and its workers are killed and waited for before
    the exception travels on.
    """
    pool = ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn"),
                               initializer=_worker, initargs=(os.getpid(),))  # fmt: skip
    try:
        yield pool
    except BaseException:
        terminate(pool)
        raise
    pool.shutdown()


def terminate(pool: ProcessPoolExecutor) -> None:
    """Cancel a pool's queued work, kill its workers and wait for them."""
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in processes:
        with contextlib.suppress(Exception):
            proc.kill()
    for proc in processes:
        with contextlib.suppress(Exception):
            proc.join(timeout=5)


def run_child(command: list[str], env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    """Run a command to its end, its output captured; on Linux it is killed when this process dies."""
    linux = sys.platform.startswith("linux")
    return subprocess.run(command, capture_output=True, text=True, env=env, check=False,
                          preexec_fn=_arm_parent_death_signal if linux else None)  # fmt: skip


def last_error_line(done: subprocess.CompletedProcess[str]) -> str:
    """What a failed child said last on its error output (its exit code when it said nothing)."""
    return (done.stderr.strip().splitlines() or [f"exit code {done.returncode}"])[-1]


def default_jobs() -> int:
    """One worker per core, at most two."""
    return max(1, min(2, os.cpu_count() or 1))
