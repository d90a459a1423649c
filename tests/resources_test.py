"""Bounded memory: runs that would not fit are refused before allocating; long runs record less, exactly."""

from __future__ import annotations

import importlib
import subprocess
import sys
import time
import tracemalloc
import warnings
from pathlib import Path

import numpy as np
import pytest

import mfsmc
from mfsmc._resources import ResourceLimitError, memory_limit, parse_size
from mfsmc.scenarios import thesis_case
from mfsmc.sweeps import load_sweep

SUMS = ("rms_error", "iae", "u_total_variation")
simulate_module = importlib.import_module("mfsmc.simulation.simulate")


def test_sizes_parse_and_the_limit_follows_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    assert parse_size("8GiB") == 8 * 2**30 and parse_size("2.5G") == 2_500_000_000 and parse_size("1e9") == 10**9
    for bad in ("", "-1GB", "12 parsecs", "GB"):
        with pytest.raises(ValueError, match="MFSMC_MEMORY_LIMIT must be a size"):
            parse_size(bad)
    monkeypatch.setenv("MFSMC_MEMORY_LIMIT", "3MB")
    assert memory_limit() == 3_000_000
    monkeypatch.delenv("MFSMC_MEMORY_LIMIT")
    assert memory_limit() > 100_000_000  # half the machine


def test_a_run_too_big_to_record_is_refused_before_allocating() -> None:
    tracemalloc.start()
    start = time.perf_counter()
    try:
        with pytest.raises(ResourceLimitError, match=r"would take .* GB, more than the limit.*record_every"):
            mfsmc.simulate(mfsmc.mck_linear(), mfsmc.ModelFreeSMC(2, 20.0, 0.1), mfsmc.Sine(), 1e5, 1e-4)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 5e6 and time.perf_counter() - start < 5.0  # nothing near the 100 GB it would take


def test_the_limit_can_be_lowered_and_record_every_zero_fits_under_it(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MFSMC_MEMORY_LIMIT", "20MB")
    args = (mfsmc.mck_linear(), mfsmc.ModelFreeSMC(2, 20.0, 0.1), mfsmc.Sine(), 30.0, 1e-4)  # 300,001 samples: 31 MB
    with pytest.raises(ResourceLimitError, match=r"\$MFSMC_MEMORY_LIMIT"):
        mfsmc.simulate(*args)
    streamed = mfsmc.simulate(*args, record_every=0)
    assert streamed.t.size == 0 and streamed.metrics["samples"] == 300_001
    monkeypatch.delenv("MFSMC_MEMORY_LIMIT")
    full = mfsmc.simulate(*args)
    assert streamed.metrics["max_abs_error"] == full.metrics["max_abs_error"]


def test_a_huge_sweep_is_refused_on_load(tmp_path: Path) -> None:
    path = tmp_path / "huge.toml"
    axes = "\n".join(f'"controller.{k}" = {{start = 1.0, stop = 2.0, num = 100000}}' for k in ("lam", "eta"))
    path.write_text(f'scenario = "mf-lin2-sign"\n[axes]\n{axes}\n')
    start = time.perf_counter()
    with pytest.raises(ValueError, match=r"a sweep of 10,000,000,000 cells would take .* TB"):
        load_sweep(path)
    assert time.perf_counter() - start < 5.0


def test_the_command_line_refuses_a_run_too_big_in_one_line(tmp_path: Path) -> None:
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "mfsmc", "run", "mf-lin2-sign", "--t-final", "1e5"],
                          cwd=tmp_path, capture_output=True, text=True)  # fmt: skip
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr.count("\n") == 1 and "--record-every" in done.stderr and "Traceback" not in done.stderr
    assert time.perf_counter() - start < 30.0


def _equal_metrics(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for key in a:
        if key in SUMS:
            np.testing.assert_allclose(np.array(b[key], float), np.array(a[key], float), rtol=1e-12, atol=0)
        else:
            assert a[key] == b[key], key  # maxima, minima, counts: exactly


@pytest.fixture
def small_pieces(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(simulate_module, "SEGMENT", 128)  # many pieces in a short run


@pytest.mark.parametrize("every", [0, 3, 7, 1000])
@pytest.mark.parametrize("disturbance", [mfsmc.StepDisturbance(0.5, time=0.3), mfsmc.BandLimitedNoise(0.1, 20.0, seed=2)])
def test_recording_less_gives_every_samples_metrics_and_the_same_samples(small_pieces: None, every: int,
                                                                           disturbance: mfsmc.Disturbance) -> None:  # fmt: skip
    # Everything that carries memory between samples: sensor delay and noise, estimator, lag, delays.
    kw = dict(sensor=mfsmc.Sensor(noise_std=[1e-6, 1e-5, 0.0], seed=3, delay_samples=2, measured_up_to=1,
                                  estimator="filtered", cutoff=100.0),
              actuator=mfsmc.Actuator(limits=(-8.0, 8.0), rate_limit=1e3, lag=1e-3), disturbance=disturbance,
              computation_delay=1, substeps=2)  # fmt: skip
    for switching in ("sign", "boundary_layer"):
        ctrl = mfsmc.ModelFreeSMC(2, 20.0, 0.1, switching=switching)
        full = mfsmc.simulate(mfsmc.mck_linear(), ctrl, mfsmc.Sine(), 1.0, 1e-3, **kw)
        thin = mfsmc.simulate(mfsmc.mck_linear(), ctrl, mfsmc.Sine(), 1.0, 1e-3, record_every=every, **kw)
        _equal_metrics(full.metrics, thin.metrics)
        if every:
            np.testing.assert_array_equal(thin.x, full.x[::every])
            np.testing.assert_array_equal(thin.u, full.u[::every])
            np.testing.assert_array_equal(thin.t, full.t[::every])
        else:
            assert thin.t.size == 0 and thin.x.shape == (0, 3)
        assert thin.record_every == every


def test_a_band_that_follows_the_run_is_streamed_exactly(small_pieces: None) -> None:
    case = thesis_case("mb-slotine-sign")  # its quasi-sliding band is 2·max|w|·Ts: known only at the end
    full = mfsmc.simulate(case.plant, case.controller, case.reference, 2.0, 1e-4)
    thin = mfsmc.simulate(case.plant, case.controller, case.reference, 2.0, 1e-4, record_every=0)
    _equal_metrics(full.metrics, thin.metrics)


def test_a_diverging_run_streamed_stops_where_the_recorded_one_does(small_pieces: None) -> None:
    plant = mfsmc.mck_linear().with_gain(2.1)  # b/b̄ = 2.1: outside the TDE limit; diverges at 0.19 s, piece 2
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", mfsmc.TDEStabilityWarning)
        full = mfsmc.simulate(plant, mfsmc.ModelFreeSMC(2, 20.0, 0.1), mfsmc.Sine(), 5.0, 1e-3)
        thin = mfsmc.simulate(plant, mfsmc.ModelFreeSMC(2, 20.0, 0.1), mfsmc.Sine(), 5.0, 1e-3, record_every=10)
    assert full.diverged and thin.diverged and thin.t_diverged == full.t_diverged
    np.testing.assert_array_equal(thin.x, full.x[::10])
    _equal_metrics(full.metrics, thin.metrics)


def test_an_address_space_limit_lowers_the_limit_and_is_named(tmp_path: Path) -> None:
    code = ("import resource, mfsmc\n"
            "from mfsmc._resources import limit_and_source, _mapped_bytes\n"
            "cap = _mapped_bytes() + 3 * 2**30\n"
            "resource.setrlimit(resource.RLIMIT_AS, (cap, cap))\n"
            "limit, source = limit_and_source()\n"
            "print(limit <= 3 * 2**30, 'ulimit -v' in source)\n"
            "try:\n"
            "    mfsmc.simulate(mfsmc.mck_linear(), mfsmc.ModelFreeSMC(2, 20.0, 0.1), mfsmc.Sine(), 2000.0, 1e-4)\n"
            "except mfsmc._resources.ResourceLimitError as err:\n"
            "    print('refused', 'ulimit -v' in str(err))\n")  # fmt: skip
    env = {k: v for k, v in __import__("os").environ.items() if k != "MFSMC_MEMORY_LIMIT"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, env=env, timeout=120)
    # 20,000,001 samples of an order-2 plant take about 4 GB: under half this machine, over the 3 GiB the cap leaves
    assert out.stdout.split() == ["True", "True", "refused", "True"], out.stderr


def test_a_control_groups_memory_limit_less_its_use_is_a_limit(tmp_path: Path) -> None:
    from mfsmc._resources import _cgroup_room

    assert _cgroup_room(tmp_path / "none") is None  # no files: no limit
    (tmp_path / "unlimited").mkdir()
    (tmp_path / "unlimited" / "memory.max").write_text("max\n")  # cgroup v2 without a limit
    assert _cgroup_room(tmp_path / "unlimited") is None
    group = tmp_path / "limited"
    group.mkdir()
    (group / "memory.max").write_text(f"{8 * 2**30}\n")
    (group / "memory.current").write_text(f"{2 * 2**30}\n")
    assert _cgroup_room(group) == 6 * 2**30
    (group / "memory.current").write_text(f"{5 * 2**30}\n")  # the use is read at every check
    assert _cgroup_room(group) == 3 * 2**30
