"""The C yardsticks of the benchmarks compute what mfsmc computes."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest

import mfsmc
from mfsmc.simulation.batch import simulate_batch


@pytest.mark.skipif(shutil.which("gcc") is None and shutil.which("cc") is None, reason="needs a C compiler")
def test_both_c_sweep_yardsticks_compute_what_the_batched_loop_does() -> None:
    from mfsmc.bench import c_compiler
    from mfsmc.bench.sweep import c_yardsticks

    cells, steps = 70, 12_000  # two blocks, past the 1 s of settling
    laws = [mfsmc.ModelFreeSMC(2, float(lam), 0.1) for lam in np.geomspace(2.0, 200.0, cells)]
    ours = simulate_batch([mfsmc.mck_linear()] * cells, laws, mfsmc.Sine(), steps * 1e-4, 1e-4)[cells // 2]
    with c_yardsticks(c_compiler()) as builds:
        assert set(builds) == {"c", "c_contracted"}
        for yardstick in builds.values():
            wall, (c_max_error, c_variation) = yardstick(cells, steps, 2)
            assert wall > 0.0
            # the same loop; the C evaluates sin and cos where mfsmc tabulates the reference
            assert c_max_error == pytest.approx(ours["max_abs_error"][0], rel=1e-6)
            assert c_variation == pytest.approx(ours["u_total_variation"], rel=1e-9)
    with c_yardsticks(None) as builds:
        assert builds == {}


@pytest.mark.parametrize(("specialised", "channels"), [(False, False), (True, False), (False, True)],
                         ids=["first-tier", "specialised", "many-channels-first-tier"])  # fmt: skip
def test_a_new_drift_leaves_nothing_in_the_users_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                       specialised: bool, channels: bool) -> None:  # fmt: skip
    from mfsmc.bench import _arm, _case, new_drift_compile
    from mfsmc.simulation.kernels import tier

    monkeypatch.setenv("MFSMC_CACHE_DIR", str(tmp_path))
    plant, ctrl, ref = _arm() if channels else _case(0.01)[:3]
    with tier("first"):
        assert not mfsmc.simulate(plant, ctrl, ref, 0.01, 1e-4).info["specialised"]  # the law's loop, as a user has it
    before = sorted(tmp_path.rglob("*"))
    assert new_drift_compile(specialised, channels) > 0.0
    assert sorted(tmp_path.rglob("*")) == before  # the new drift compiled in memory, or in a cache of its own
    assert os.environ["MFSMC_CACHE_DIR"] == str(tmp_path)


@pytest.mark.parametrize("pairs", [1, pytest.param(2, marks=pytest.mark.slow)])
def test_the_first_run_benchmark_times_pairs_of_reproduce_runs_and_leaves_nothing(pairs: int,
                                                                                 monkeypatch: pytest.MonkeyPatch) -> None:  # fmt: skip
    import mfsmc.bench
    from mfsmc.bench import first_run

    caches = []  # the compile caches each reproduce run was given, and whether they held anything

    def run_child(command: list[str], env: dict[str, str]) -> object:
        caches.append((env["MFSMC_CACHE_DIR"], env["NUMBA_CACHE_DIR"], Path(env["MFSMC_CACHE_DIR"]).exists()))
        return real(command, env)

    real = mfsmc.bench.run_child
    monkeypatch.setattr(mfsmc.bench, "run_child", run_child)
    shared = Path(tempfile.gettempdir())  # this test's own (conftest): another process's runs leave nothing here
    figures = first_run(["mf-lin1-sign", "--no-figures"], t_final=0.2, pairs=pairs)
    assert len(caches) == 2 * pairs and all(Path(c[0]).is_relative_to(shared) for c in caches)  # made in it
    colds, warms = caches[0::2], caches[1::2]
    assert all(cold[:2] == warm[:2] for cold, warm in zip(colds, warms, strict=True))  # a pair shares its caches
    assert len({cold[:2] for cold in colds}) == pairs  # and no other pair's
    assert not any(cold[2] for cold in colds) and all(warm[2] for warm in warms)  # each cold run starts from nothing
    assert set(figures) == {"reproduce_cold_s", "reproduce_warm_s", "cold_over_warm"}
    assert figures["cold_over_warm"] == pytest.approx(figures["reproduce_cold_s"] / figures["reproduce_warm_s"])
    assert not list(shared.glob("mfsmc-first-run-*"))  # and removed
    with pytest.raises(RuntimeError, match="unknown case"):
        first_run(["no-such-case"], pairs=1)
    with pytest.raises(ValueError, match="pairs must be an integer >= 1"):
        first_run(pairs=0)


@pytest.mark.skipif(shutil.which("gcc") is None and shutil.which("cc") is None, reason="needs a C compiler")
def test_the_exported_step_benchmark_runs_the_law_python_runs(tmp_path: Path) -> None:
    from mfsmc.bench import TS, built_c, c_compiler, exported_c_step

    law = mfsmc.ModelFreeSMC(2, lam=20.0, eta=0.1)
    mfsmc.export_c(law, tmp_path, TS)
    with built_c("exported_step.c", c_compiler(), ["-O2", "-I", str(tmp_path), str(tmp_path / "mfsmc_controller.c")]) as run:
        ns, total = map(float, run(1, 3000))
    expected = 0.0
    for k in range(3000):
        x = 1e-4 * (k % 2000 - 1000)
        expected += law.step((x, 0.0, -0.5 * x), (0.0, 0.0, 0.0), dt=TS)
    assert total == pytest.approx(expected, rel=1e-12) and ns > 0
    assert exported_c_step(c_compiler(), 1) > 0  # type: ignore[arg-type]


@pytest.mark.skipif(shutil.which("gcc") is None and shutil.which("cc") is None, reason="needs a C compiler")
@pytest.mark.parametrize(("flags", "plant"), [((), (2.0, 0.8, 2.0)), (("-DPARAMETERS_AT_RUN_TIME",), (2.0, 0.8, 2.0)),
                                              (("-DPARAMETERS_AT_RUN_TIME",), (3.0, 0.5, 1.0))])  # fmt: skip
def test_the_c_yardstick_computes_what_simulate_does(flags: tuple[str, ...], plant: tuple[float, float, float]) -> None:
    from mfsmc.bench import STEPS, TS, _case, built_c, c_compiler

    _, law, ref, t_final = _case(STEPS * TS)
    ours = mfsmc.simulate(mfsmc.mck_linear(*plant), law, ref, t_final, TS).x[-1, 0]
    with built_c("mf_lin2_sign.c", c_compiler(), ["-O2", *flags]) as run:  # type: ignore[arg-type]
        ns, x_final = map(float, run(1, "fresh", *plant))
    # x(30 s) is the tracking error at a zero of x_d (about 1e-9): the C evaluates sin and cos
    # where mfsmc tabulates the reference, and agrees to within a small part of it
    assert abs(x_final - ours) < 1e-11 and abs(ours) > 1e-10 and ns > 0
