"""Worker processes die with their parent, and an interrupted run leaves nothing behind."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads the process table in /proc")

SWEEP = """
scenario = "mf-lin2-sign"
[axes]
"controller.lam" = {start = 5.0, stop = 40.0, num = 16}
[run]
chunk = 1
"""


def children(pid: int) -> list[int]:
    """The processes whose parent is ``pid``."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                found.append(int(entry.name))
    return found


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def start(args: list[str], cwd: Path) -> subprocess.Popen[bytes]:
    return subprocess.Popen([sys.executable, "-m", "mfsmc", *args], cwd=cwd, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)  # fmt: skip


def wait_for_workers(proc: subprocess.Popen[bytes], count: int, timeout: float = 120.0) -> list[int]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        # The pool's workers (the resource tracker of spawn is a child too: count the python ones that work)
        kids = [k for k in children(proc.pid) if "spawn_main" in Path(f"/proc/{k}/cmdline").read_text(errors="replace")]
        if len(kids) >= count:
            time.sleep(1.0)  # let them start on their tasks
            return kids
        time.sleep(0.05)
    raise AssertionError("the workers did not start")


def gone_within(pids: list[int], seconds: float) -> bool:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if not any(alive(p) for p in pids):
            return True
        time.sleep(0.05)
    return False


COMMANDS = {
    "sweep": ["sweep", "s.toml", "--jobs", "2", "--out", "o"],
    "sweep-dask": ["sweep", "s.toml", "--dask-local", "2", "--out", "o"],
    "reproduce": ["reproduce", "--jobs", "2"],
}


@pytest.mark.parametrize("command", list(COMMANDS))
def test_workers_die_within_seconds_of_their_parents_sigkill(tmp_path: Path, command: str) -> None:
    (tmp_path / "s.toml").write_text(SWEEP.replace("num = 16", "num = 3000" if command == "sweep-dask" else "num = 16"))
    args = COMMANDS[command]
    proc = start(args, tmp_path)
    try:
        workers = wait_for_workers(proc, 2)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        assert gone_within(workers, 5.0), "workers outlived their parent"
    finally:
        with_suppress_kill(proc)


@pytest.mark.parametrize("how", ["ctrl-c", "sigterm"])
def test_an_interrupted_reproduce_leaves_nothing_behind(tmp_path: Path, how: str) -> None:
    proc = start(["reproduce", "--jobs", "2", "--out", "rep"], tmp_path)
    try:
        workers = wait_for_workers(proc, 2)
        if how == "ctrl-c":
            os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C does: the whole foreground group
        else:
            proc.terminate()
        assert proc.wait(timeout=60) == 130
        assert gone_within(workers, 5.0)
        assert list(tmp_path.iterdir()) == []  # no report, no hidden staging directory
    finally:
        with_suppress_kill(proc)


def with_suppress_kill(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the parent-death signal is Linux's")
def test_a_child_command_dies_with_its_parent(tmp_path: Path) -> None:
    """What the bench runs (reproduce twice, the sweep bench) through run_child is killed with the bench."""
    parent = subprocess.Popen([sys.executable, "-c", "from mfsmc._processes import run_child; "
                               "import sys; run_child([sys.executable, '-c', 'import time; time.sleep(60)'])"],
                              start_new_session=True)  # fmt: skip
    deadline = time.monotonic() + 30.0
    kids: list[int] = []
    while not kids and time.monotonic() < deadline:
        kids = [k for k in children(parent.pid) if "time.sleep(60)" in Path(f"/proc/{k}/cmdline").read_text(errors="replace")]
        time.sleep(0.05)
    assert kids, "the child did not start"
    os.kill(parent.pid, signal.SIGKILL)
    parent.wait()
    assert gone_within(kids, 5.0)
