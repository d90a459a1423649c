"""Sweeps: cells equal single runs, an interrupted sweep resumes to the identical dataset, bad files."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import mfsmc
from mfsmc.cli.main import cli
from mfsmc.sweeps import SweepError, load_sweep, open_sweep, run_sweep

BASE = """
[plant]
builtin = "mck-linear"
[controller]
lam = 20.0
eta = 0.1
[simulation]
t_final = 1.0
ts = 1e-3
settle = 0.5
"""

GRID = """
scenario = "base.toml"
[axes]
"controller.lam" = [10.0, 20.0, 40.0]
"plant.gain" = {start = 0.5, stop = 2.5, num = 5}
[run]
chunk = 4
"""


def _files(tmp: Path, sweep: str = GRID) -> Path:
    (tmp / "base.toml").write_text(BASE)
    (tmp / "sweep.toml").write_text(sweep)
    return tmp / "sweep.toml"


def test_a_small_sweeps_cells_equal_single_runs(tmp_path: Path) -> None:
    path = _files(tmp_path)
    outcome = run_sweep(path, tmp_path / "out")
    ds = open_sweep(tmp_path / "out")
    assert outcome.cells == 15 and ds["max_abs_error"].shape == (3, 5, 3)
    assert (tmp_path / "out" / "boundary_map.png").exists()
    for lam in (10.0, 40.0):
        for gain in (0.5, 2.5):
            ctrl = mfsmc.ModelFreeSMC(2, lam, 0.1)
            with pytest.warns(mfsmc.TDEStabilityWarning) if gain > 2 else _nothing():
                r = mfsmc.simulate(mfsmc.mck_linear().with_gain(gain), ctrl, mfsmc.Sine(), 1.0, 1e-3, settle=0.5)
            cell = ds.sel(controller__lam=lam, plant__gain=gain)
            assert bool(cell["diverged"]) == r.diverged
            if not r.diverged:
                np.testing.assert_array_equal(cell["max_abs_error"].values, r.metrics["max_abs_error"])
                np.testing.assert_array_equal(cell["max_abs_error_all"].values, r.metrics["max_abs_error_all"])
                assert float(cell["u_max"]) == r.metrics["u_max"]
                assert float(cell["u_total_variation"]) == pytest.approx(r.metrics["u_total_variation"], rel=1e-12)
                np.testing.assert_allclose(cell["rms_error"].values, r.metrics["rms_error"], rtol=1e-12)
                assert float(cell["sliding_condition"]) == r.metrics["sliding_condition"]
            else:
                assert float(cell["t_diverged"]) == r.t_diverged
    assert outcome.diverged == int(ds["diverged"].sum()) > 0  # b/b̄ = 2.5 diverges


def test_cells_with_a_disturbance_run_batched_and_equal_single_runs(tmp_path: Path) -> None:
    from mfsmc.sweeps.runner import _batch_key

    base = BASE + '[disturbance]\nkind = "sine"\namplitude = 1.0\nfrequency = 3.0\n'
    (tmp_path / "base.toml").write_text(base)
    (tmp_path / "sweep.toml").write_text(
        'scenario = "base.toml"\n[axes]\n"disturbance.amplitude" = [0.0, 5.0]\n"controller.lam" = [10.0, 40.0]\n'
    )
    sweep = load_sweep(tmp_path / "sweep.toml")
    keys = {_batch_key(sweep.scenario(i)) for i in range(sweep.cells)}
    assert None not in keys and len(keys) == 2  # batched, one group per disturbance
    run_sweep(sweep, tmp_path / "out")
    ds = open_sweep(tmp_path / "out")
    for amplitude in (0.0, 5.0):
        for lam in (10.0, 40.0):
            push = mfsmc.SineDisturbance(amplitude=amplitude, frequency=3.0)
            r = mfsmc.simulate(mfsmc.mck_linear(), mfsmc.ModelFreeSMC(2, lam, 0.1), mfsmc.Sine(), 1.0, 1e-3,
                               settle=0.5, disturbance=push)  # fmt: skip
            cell = ds.sel(disturbance__amplitude=amplitude, controller__lam=lam)
            np.testing.assert_array_equal(cell["max_abs_error"].values, r.metrics["max_abs_error"])
            assert float(cell["u_max"]) == r.metrics["u_max"]


def test_cells_with_actuators_run_batched_and_equal_single_runs(tmp_path: Path) -> None:
    from mfsmc.sweeps.runner import _batch_key

    (tmp_path / "base.toml").write_text(BASE + "[actuator]\nlimits = [-1.0, 1.0]\nrate_limit = 50.0\n")
    (tmp_path / "sweep.toml").write_text('scenario = "base.toml"\n[axes]\n"actuator.rate_limit" = [5.0, 50.0, 500.0]\n')
    sweep = load_sweep(tmp_path / "sweep.toml")
    assert len({_batch_key(sweep.scenario(i)) for i in range(sweep.cells)} - {None}) == 1  # one batch
    run_sweep(sweep, tmp_path / "out")
    ds = open_sweep(tmp_path / "out")
    for rate in (5.0, 50.0, 500.0):
        act = mfsmc.Actuator(limits=(-1.0, 1.0), rate_limit=rate)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", mfsmc.TDEStabilityWarning)
            r = mfsmc.simulate(mfsmc.mck_linear(), mfsmc.ModelFreeSMC(2, 20.0, 0.1), mfsmc.Sine(), 1.0, 1e-3, settle=0.5,
                               actuator=act)  # fmt: skip
        cell = ds.sel(actuator__rate_limit=rate)
        assert bool(cell["diverged"]) == r.diverged
        np.testing.assert_array_equal(cell["max_abs_error_all"].values, r.metrics["max_abs_error_all"])
        assert float(cell["u_total_variation"]) == pytest.approx(r.metrics["u_total_variation"], rel=1e-12)


class _nothing:
    def __enter__(self) -> None: ...
    def __exit__(self, *a: object) -> None: ...


def test_running_a_complete_sweep_again_does_nothing(tmp_path: Path) -> None:
    path = _files(tmp_path)
    run_sweep(path, tmp_path / "out")
    before = {p.name: p.stat().st_mtime_ns for p in (tmp_path / "out" / "chunks").iterdir()}
    again = run_sweep(path, tmp_path / "out")
    assert again.already_done and again.computed_chunks == 0
    assert before == {p.name: p.stat().st_mtime_ns for p in (tmp_path / "out" / "chunks").iterdir()}


def test_an_interrupted_sweep_resumes_to_the_identical_dataset(tmp_path: Path) -> None:
    # 40 one-cell chunks of 100,000 steps: long enough to be killed part-way, whatever the machine.
    many = GRID.replace("[10.0, 20.0, 40.0]", "[5.0, 10.0, 20.0, 40.0]").replace("num = 5", "num = 10")
    path = _files(tmp_path, many.replace("chunk = 4", "chunk = 1"))
    (tmp_path / "base.toml").write_text(BASE.replace("t_final = 1.0", "t_final = 10.0").replace("ts = 1e-3", "ts = 1e-4"))
    out = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-m", "mfsmc", "sweep", str(path), "--out", str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    chunk_dir = out / "chunks"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(list(chunk_dir.glob("chunk-*.json")) if chunk_dir.exists() else []) < 3:
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    survived = {p.name: p.stat().st_mtime_ns for p in chunk_dir.glob("chunk-*.json")}
    assert 3 <= len(survived) < 40 and not (out / "sweep.nc").exists()  # killed mid-run
    resumed = run_sweep(path, out)
    assert resumed.computed_chunks == 40 - len(survived)  # none lost, none computed twice
    assert all((chunk_dir / name).stat().st_mtime_ns == t for name, t in survived.items())
    run_sweep(path, tmp_path / "fresh")
    assert open_sweep(out).equals(open_sweep(tmp_path / "fresh"))


def test_latin_hypercube_sampling(tmp_path: Path) -> None:
    path = _files(tmp_path, """
scenario = "base.toml"
[axes]
"controller.lam" = {start = 5.0, stop = 40.0}
"plant.gain" = {start = 0.2, stop = 1.0}
[sampling]
method = "latin_hypercube"
samples = 6
seed = 3
""")
    sweep = load_sweep(path)
    lam = sweep.axes["controller.lam"]
    assert sorted(np.floor((lam - 5.0) / 35.0 * 6).astype(int).tolist()) == [0, 1, 2, 3, 4, 5]  # one per stratum
    run_sweep(path, tmp_path / "o")
    ds = open_sweep(tmp_path / "o")
    assert ds.sizes["point"] == 6 and np.allclose(ds["controller__lam"].values, lam)


@pytest.mark.parametrize(
    ("sweep", "message"),
    [
        (GRID.replace('"controller.lam"', '"controller.gamma"'), "axes.controller.gamma: = 10 gives a bad scenario: controller.gamma: unknown key"),
        (GRID.replace("[10.0, 20.0, 40.0]", "[-1.0, 20.0]"), "axes.controller.lam: = -1 gives a bad scenario: controller.lam: input should be greater than 0"),
        (GRID.replace("num = 5", 'num = "five"'), "axes.plant.gain"),
        (GRID.replace('scenario = "base.toml"', 'scenario = "missing.toml"'), "scenario: no scenario file"),
        (GRID + "\n[extra]\nx = 1\n", "extra: unknown key"),
        (GRID.replace("[run]", "[run\n"), "TOML syntax error"),
        (GRID.replace("[run]\nchunk = 4", "[sampling]\nmethod = \"random\""), "sampling.samples: missing"),
        (GRID.replace("num = 5", "num = 0"), "axes.plant.gain.num: input should be greater than or equal to 1, got 0"),
        (GRID.replace("[10.0, 20.0, 40.0]", "[]"), "axes.controller.lam: list should have at least 1 item"),
    ],
)
def test_bad_sweep_files_get_one_line_and_exit_2(sweep: str, message: str, tmp_path: Path) -> None:
    path = _files(tmp_path, sweep)
    with pytest.raises(SweepError):
        load_sweep(path)
    proc = subprocess.run([sys.executable, "-m", "mfsmc", "sweep", str(path), "--out", str(tmp_path / "o")],
                          capture_output=True, text=True)  # fmt: skip
    assert proc.returncode == 2 and proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], lines
    assert not (tmp_path / "o").exists()


def test_sweep_command_json(tmp_path: Path) -> None:
    path = _files(tmp_path)
    result = CliRunner().invoke(cli, ["sweep", str(path), "--out", str(tmp_path / "o"), "--json", "--jobs", "2"])
    assert result.exit_code == 0, result.output
    doc = json.loads(result.stdout)
    assert doc["cells"] == 15 and doc["diverged"] >= 1 and doc["wall_s"] > 0 and doc["throughput"] > 0


def test_a_local_dask_cluster_gives_the_local_result(tmp_path: Path) -> None:
    pytest.importorskip("distributed")
    from mfsmc.sweeps import run_sweep_on_dask

    path = _files(tmp_path)
    on_dask = run_sweep_on_dask(path, tmp_path / "dask", local_workers=2)
    run_sweep(path, tmp_path / "local")
    assert on_dask.cells == 15 and on_dask.computed_chunks == 4
    assert open_sweep(tmp_path / "dask").equals(open_sweep(tmp_path / "local"))


@pytest.mark.parametrize("name", ["gain-ts", "lam-k"])
def test_the_shipped_sweeps_load(name: str) -> None:
    from mfsmc.sweeps import shipped_sweep

    path = shipped_sweep(name)
    assert path is not None
    sweep = load_sweep(path)
    assert sweep.cells in (250, 182) and sweep.gridded
    assert sweep.scenario(sweep.cells - 1).t_final == 10.0


PLANT_MODULE = "STIFFNESS = {k}\n\ndef spring(x):\n    return STIFFNESS * x\n\ndef drift(t, x):\n    return -spring(x[0]) - 0.4 * x[1]\n"
USER_BASE = BASE.replace('builtin = "mck-linear"', 'function = "user_plant:drift"\norder = 2\ngain = 0.5')


def _user_sweep(tmp: Path, stiffness: float) -> Path:
    (tmp / "user_plant.py").write_text(PLANT_MODULE.format(k=stiffness))
    (tmp / "base.toml").write_text(USER_BASE)
    (tmp / "sweep.toml").write_text(GRID.replace("chunk = 4", "chunk = 1"))
    return tmp / "sweep.toml"


def _sweep_in(tmp: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "mfsmc", "sweep", "sweep.toml", "--out", "o", *args], cwd=tmp,
                          capture_output=True, text=True)  # fmt: skip


def test_a_plant_edited_between_runs_is_never_served_from_old_checkpoints(tmp_path: Path) -> None:
    _user_sweep(tmp_path, 2.0)
    assert _sweep_in(tmp_path).returncode == 0
    old = open_sweep(tmp_path / "o")
    _user_sweep(tmp_path, 3.25)  # the helper's constant changes (and the file's size: Python's bytecode cache)
    again = _sweep_in(tmp_path)
    assert again.returncode == 2 and again.stderr.count("\n") == 1
    assert "computed with other code of plant.function" in again.stderr and "--restart" in again.stderr
    assert open_sweep(tmp_path / "o").equals(old)  # nothing served, nothing mixed
    assert _sweep_in(tmp_path, "--restart").returncode == 0
    new = open_sweep(tmp_path / "o")
    (tmp_path / "fresh").mkdir()
    _user_sweep(tmp_path / "fresh", 3.25)
    assert _sweep_in(tmp_path / "fresh").returncode == 0
    assert new.equals(open_sweep(tmp_path / "fresh" / "o")) and not new.equals(old)


def test_a_partial_sweep_is_not_resumed_with_other_code(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)  # where the scenario imports its plant from
    path = _user_sweep(tmp_path, 2.0)
    run_sweep(path, tmp_path / "o")
    for chunk in sorted((tmp_path / "o" / "chunks").glob("chunk-*.json"))[5:]:
        chunk.unlink()  # as a killed run leaves it
    (tmp_path / "o" / "sweep.nc").unlink()
    _user_sweep(tmp_path, 3.25)  # another size too: Python's bytecode cache goes by size and mtime
    monkeypatch.delitem(sys.modules, "user_plant")  # imported again, as by a new process
    with pytest.raises(ValueError, match="computed with other code of plant.function"):
        run_sweep(path, tmp_path / "o")
    assert len(list((tmp_path / "o" / "chunks").glob("chunk-*.json"))) == 5


def test_checkpoints_of_another_mfsmc_are_not_served(tmp_path: Path) -> None:
    path = _files(tmp_path)
    run_sweep(path, tmp_path / "o")
    manifest = tmp_path / "o" / "chunks" / "sweep.json"
    doc = json.loads(manifest.read_text())
    doc["parts"]["mfsmc"] = "0" * 20  # as mfsmc's source was when another version wrote them
    manifest.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match="another version of mfsmc's code"):
        run_sweep(path, tmp_path / "o")


def test_a_sweep_keeps_away_from_a_users_files(tmp_path: Path) -> None:
    path = _files(tmp_path)
    out = tmp_path / "o"
    out.mkdir()
    (out / "sweep.nc").write_text("my own dataset")
    with pytest.raises(ValueError, match="would replace sweep.nc, which mfsmc did not write"):
        run_sweep(path, out, force=True)
    (out / "sweep.nc").unlink()
    (out / "notes.md").write_text("mine")
    with pytest.raises(ValueError, match="holds files mfsmc did not write"):
        run_sweep(path, out)
    run_sweep(path, out, force=True)
    assert (out / "notes.md").read_text() == "mine" and (out / "sweep.nc").exists()


def test_the_dataset_and_checkpoints_are_readable_by_others(tmp_path: Path) -> None:
    import os
    import stat

    old = os.umask(0o022)
    try:
        run_sweep(_files(tmp_path), tmp_path / "o")
    finally:
        os.umask(old)
    for path in [tmp_path / "o" / "sweep.nc", tmp_path / "o" / "boundary_map.png", *(tmp_path / "o" / "chunks").iterdir()]:
        assert stat.S_IMODE(path.stat().st_mode) == 0o644, path


LIMITED = """
[plant]
builtin = "mck-linear"
[controller]
lam = 20.0
eta = 0.1
[actuator]
limits = [-4.0, 4.0]
[simulation]
t_final = 2.0
ts = 1e-3
"""


def test_a_sweep_counts_cells_that_run_on_but_do_not_track_as_failed_and_its_map_draws_them(tmp_path: Path) -> None:
    (tmp_path / "base.toml").write_text(LIMITED)
    (tmp_path / "sweep.toml").write_text('scenario = "base.toml"\n[axes]\n"controller.input_gain" = [0.1, 0.5, 1.0]\n'
                                         '"plant.gain" = [0.5, 1.0]\n')  # b/b̄ up to 10, limits holding u
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", mfsmc.TDEStabilityWarning)
        outcome = run_sweep(tmp_path / "sweep.toml", tmp_path / "out")
    ds = open_sweep(tmp_path / "out")
    assert outcome.diverged == 0 < outcome.failed == int(ds["failed"].sum())  # "0 diverged" is not "all track"
    for cell in ds["failed"].values.ravel().nonzero()[0]:
        err = ds["max_abs_error"].isel(derivative=0).values.ravel()[cell]
        assert err > ds["tolerance"].values.ravel()[cell] == pytest.approx(0.1)  # sin(πt/2) over 2 s spans 0 … 1
    good = ds.sel(controller__input_gain=0.5, plant__gain=0.5)  # b/b̄ = 1
    assert not int(good["failed"]) and float(good["max_abs_error"].isel(derivative=0)) < 1e-3
    bad = ds.sel(controller__input_gain=0.1, plant__gain=1.0)  # b/b̄ = 10: held by the limits, off by 0.13
    assert int(bad["failed"]) and not int(bad["diverged"]) and outcome.failed == 1
    from mfsmc.sweeps.boundary import MISSED, draw_boundary_map

    fig = draw_boundary_map(ds)
    assert MISSED in [t.get_text() for legend in fig.legends for t in legend.get_texts()]


def test_a_sweep_finds_its_scenarios_module_from_another_directory(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    folder = tmp_path / "study"
    folder.mkdir()
    (folder / "my_plant.py").write_text("def drift(t, x):\n    return -2.0 * x[0] - 0.5 * x[1]\n")
    (folder / "base.toml").write_text(BASE.replace('builtin = "mck-linear"', 'function = "my_plant:drift"\norder = 2'))
    (folder / "sweep.toml").write_text('scenario = "base.toml"\n[axes]\n"controller.lam" = [10.0, 20.0]\n')
    monkeypatch.chdir(tmp_path)  # the parent of the sweep's folder
    outcome = run_sweep(Path("study") / "sweep.toml", tmp_path / "out")
    assert outcome.cells == 2 and outcome.failed == 0


def test_a_sweeps_json_goes_out_whole_whatever_its_workers_print(tmp_path: Path) -> None:
    (tmp_path / "loud.py").write_text("print('imported in a worker')\n\ndef drift(t, x):\n    return -x[0] - x[1]\n")
    (tmp_path / "base.toml").write_text(BASE.replace('builtin = "mck-linear"', 'function = "loud:drift"\norder = 2'))
    (tmp_path / "sweep.toml").write_text('scenario = "base.toml"\n[axes]\n"controller.lam" = [10.0, 20.0]\n[run]\nchunk = 1\n')
    done = subprocess.run([sys.executable, "-m", "mfsmc", "sweep", "sweep.toml", "--out", "out", "--jobs", "2", "--json"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=300)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["cells"] == 2 and "imported in a worker" in done.stderr
