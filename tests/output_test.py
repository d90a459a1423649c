"""Output directories: mfsmc replaces only what it wrote, refuses what it did not, and survives races."""

from __future__ import annotations

import json
import multiprocessing
import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest
from cli_test import main_exit

from mfsmc._output import MANIFEST, STAGING_PREFIX, OutputError, output_directory, write_atomic

SCENARIO = """
[plant]
builtin = "mck-linear"
[controller]
lam = 20.0
eta = 0.1
switching = "boundary_layer"
[simulation]
t_final = 0.5
ts = 1e-3
"""


def mfsmc(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "mfsmc", *args], cwd=cwd, capture_output=True, text=True,
                          env={**os.environ, "PYTHONPATH": ""})  # fmt: skip


@pytest.fixture
def scenario(tmp_path: Path) -> Path:
    path = tmp_path / "base.toml"
    path.write_text(SCENARIO)
    return path


def test_run_refuses_a_directory_holding_a_users_files_and_keeps_them(scenario: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = scenario.parent
    (out / "notes.txt").write_text("mine")
    assert main_exit("run", str(scenario), "--out", str(out)) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "holds files mfsmc did not write" in err and "base.toml" in err and "--force" in err
    assert sorted(p.name for p in out.iterdir()) == ["base.toml", "notes.txt"]  # nothing written, nothing removed
    assert scenario.read_text() == SCENARIO


def test_force_writes_beside_the_users_files_and_replaces_only_mfsmcs_own(scenario: Path) -> None:
    out = scenario.parent
    (out / "notes.txt").write_text("mine")
    assert main_exit("run", str(scenario), "--out", str(out), "--force", "--format", "csv") == 0
    assert {"run.csv", "metrics.json", MANIFEST} <= {p.name for p in out.iterdir()}
    assert main_exit("run", str(scenario), "--out", str(out), "--force") == 0  # npz now: the old csv is mfsmc's
    names = {p.name for p in out.iterdir()}
    assert "run.csv" not in names and {"run.npz", "metrics.json", "base.toml", "notes.txt"} <= names
    assert (out / "notes.txt").read_text() == "mine" and scenario.read_text() == SCENARIO
    manifest = json.loads((out / MANIFEST).read_text())
    assert sorted(manifest["files"]) == ["metrics.json", "run.npz"]


def test_out_dot_works_in_the_current_directory(tmp_path: Path) -> None:
    work = tmp_path / "empty"
    work.mkdir()
    (tmp_path / "base.toml").write_text(SCENARIO)
    done = mfsmc("run", "../base.toml", "--out", ".", cwd=work)
    assert done.returncode == 0, done.stderr
    assert {"run.npz", "metrics.json"} <= {p.name for p in work.iterdir()}
    again = mfsmc("run", "../base.toml", "--out", ".", "--format", "none", cwd=work)  # its own files: replaced
    assert again.returncode == 0, again.stderr
    assert sorted(p.name for p in work.iterdir()) == [MANIFEST, "metrics.json"]


def test_a_users_file_inside_mfsmcs_folder_survives_a_rerun(scenario: Path) -> None:
    out = scenario.parent / "o"
    assert main_exit("run", str(scenario), "--out", str(out), "--plot", "--format", "none") == 0
    (out / "figures" / "my-annotations.txt").write_text("mine")
    assert main_exit("run", str(scenario), "--out", str(out), "--format", "none") == 2  # refused: not all mfsmc's
    assert main_exit("run", str(scenario), "--out", str(out), "--format", "none", "--force") == 0
    assert (out / "figures" / "my-annotations.txt").read_text() == "mine"
    assert sorted(p.name for p in (out / "figures").iterdir()) == ["my-annotations.txt"]  # the old figures went


def test_a_users_file_of_the_same_name_is_never_replaced(scenario: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = scenario.parent
    (out / "metrics.json").write_text("mine")
    assert main_exit("run", str(scenario), "--out", str(out), "--force") == 2
    assert "would replace metrics.json" in capsys.readouterr().err
    assert (out / "metrics.json").read_text() == "mine"
    assert not (out / "run.npz").exists() and not any(p.name.startswith(STAGING_PREFIX) for p in out.iterdir())


def test_reproduce_and_study_refuse_before_running(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "r"
    out.mkdir()
    (out / "paper.tex").write_text("mine")
    assert main_exit("reproduce", "--out", str(out), "--cases", "mf-lin1-sign", "--t-final", "1") == 2
    assert main_exit("study", "gain", "--out", str(out), "--quick") == 2
    captured = capsys.readouterr()
    assert captured.err.count("holds files mfsmc did not write") == 2
    assert "cases" not in captured.err  # refused before the first case ran: no progress bar
    assert sorted(p.name for p in out.iterdir()) == ["paper.tex"]


def test_a_failed_run_leaves_the_target_as_it_was(tmp_path: Path) -> None:
    out = tmp_path / "new"
    with pytest.raises(RuntimeError), output_directory(out) as stage:
        (stage / "half.txt").write_text("half")
        raise RuntimeError("the run failed")
    assert not out.exists()  # made for the run, removed again
    out.mkdir()
    (out / "x.txt").write_text("x")
    with pytest.raises(KeyboardInterrupt), output_directory(out, force=True) as stage:
        (stage / "half.txt").write_text("half")
        raise KeyboardInterrupt
    assert sorted(p.name for p in out.iterdir()) == ["x.txt"]


def test_a_staging_directory_left_by_a_killed_run_is_cleaned_by_the_next(tmp_path: Path) -> None:
    out = tmp_path / "o"
    with output_directory(out) as stage:
        (stage / "a.txt").write_text("a")
    left = out / f"{STAGING_PREFIX}killed"
    left.mkdir()
    (left / "partial.png").write_text("…")  # no process holds its lock: its run is gone
    with output_directory(out) as stage:
        (stage / "a.txt").write_text("b")
    assert sorted(p.name for p in out.iterdir()) == [MANIFEST, "a.txt"]


def test_the_target_must_be_able_to_be_a_directory(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputError, match="is a file, not a directory"):
        output_directory(tmp_path / "file").__enter__()
    with pytest.raises(OutputError, match="cannot be a directory"):
        output_directory(tmp_path / "file" / "sub").__enter__()


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0, reason="root writes into read-only directories")
def test_a_read_only_parent_is_refused_before_the_run(scenario: Path, capsys: pytest.CaptureFixture[str]) -> None:
    parent = scenario.parent / "ro"
    parent.mkdir()
    parent.chmod(0o555)
    try:
        assert main_exit("run", str(scenario), "--out", str(parent / "o")) == 2
        assert "not writable" in capsys.readouterr().err
    finally:
        parent.chmod(0o755)


def _write_many(out: str, tag: str, rounds: int) -> None:
    for i in range(rounds):
        with output_directory(Path(out)) as stage:
            (stage / "figures").mkdir()
            for j in range(5):
                (stage / "figures" / f"f{j}.txt").write_text(f"{tag}{i}")
            (stage / "summary.json").write_text(json.dumps({"by": tag, "round": i}))


def test_concurrent_writers_do_not_step_on_each_other(tmp_path: Path) -> None:
    out = tmp_path / "shared"
    ctx = multiprocessing.get_context("spawn")
    writers = [ctx.Process(target=_write_many, args=(str(out), tag, 25)) for tag in "abc"]
    for w in writers:
        w.start()
    for w in writers:
        w.join(timeout=120)
    assert [w.exitcode for w in writers] == [0, 0, 0]
    manifest = json.loads((out / MANIFEST).read_text())
    files = sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file())
    assert files == sorted([MANIFEST, *manifest["files"]])  # every file accounted for, no leftovers
    last = json.loads((out / "summary.json").read_text())
    assert {(out / "figures" / f"f{j}.txt").read_text() for j in range(5)} == {f"{last['by']}{last['round']}"}


def test_files_get_the_ordinary_permissions(tmp_path: Path) -> None:
    old = os.umask(0o022)
    try:
        path = write_atomic(tmp_path / "a.json", "{}")
        with output_directory(tmp_path / "o") as stage:
            (stage / "b.txt").write_text("b")
    finally:
        os.umask(old)
    assert stat.S_IMODE(path.stat().st_mode) == 0o644
    assert stat.S_IMODE((tmp_path / "o" / "b.txt").stat().st_mode) == 0o644
