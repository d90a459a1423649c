"""The compiled loop: disk cache across processes, fingerprints, the pure-Python fallback."""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import numpy as np
import pytest

import mfsmc
from mfsmc import ModelFreeSMC, Plant, Sine, simulate
from mfsmc._jit import fingerprint

PROBE = textwrap.dedent(
    """
    import json, sys
    sys.path.insert(0, sys.argv[1])
    import mfsmc
    from mfsmc.simulation import kernels
    from user_plant import drift
    plant = mfsmc.Plant(2, drift, gain=0.5)
    ctrl = mfsmc.ModelFreeSMC(2, 20.0, 0.1)
    r = mfsmc.simulate(plant, ctrl, mfsmc.Sine(), 0.05, 1e-4, settle=0.0)
    key = (kernels.kernel_key if r.info["specialised"] else kernels.first_tier_key)(plant, ctrl)
    loop = kernels._MODULES[key].closed_loop
    print(json.dumps({"specialised": r.info["specialised"], "hits": sum(loop.stats.cache_hits.values()),
                      "misses": sum(loop.stats.cache_misses.values()),
                      "x": r.x[-1, 0]}))
    """
)


@pytest.mark.parametrize("own_loop_after", [None, "0"], ids=["first-tier", "specialised"])
def test_a_second_process_loads_the_compiled_loop_from_disk(tmp_path: Path, own_loop_after: str | None) -> None:
    (tmp_path / "user_plant.py").write_text("def drift(t, x):\n    return -(0.8 * x[1] + 2.0 * x[0]) / 2.0\n")
    env = {**os.environ, "MFSMC_CACHE_DIR": str(tmp_path / "cache")}
    env.pop("MFSMC_OWN_LOOP_AFTER", None)
    if own_loop_after is not None:
        env["MFSMC_OWN_LOOP_AFTER"] = own_loop_after

    def probe() -> dict:
        out = subprocess.run([sys.executable, "-c", PROBE, str(tmp_path)], env=env, capture_output=True, text=True, check=True)
        return json.loads(out.stdout.strip().splitlines()[-1])

    first, second = probe(), probe()
    assert first["specialised"] == second["specialised"] == (own_loop_after == "0")
    assert first["misses"] == 1 and first["hits"] == 0  # compiled, then saved
    assert second["hits"] == 1 and second["misses"] == 0  # loaded: nothing compiled
    assert first["x"] == second["x"]


def test_editing_a_constant_of_the_drift_changes_the_kernel() -> None:
    def make(a: float):
        def drift(t: float, x: np.ndarray) -> float:
            return -a * x[0]

        return drift

    slow, fast = Plant(1, make(1.0)), Plant(1, make(50.0))
    assert fingerprint(slow.drift) != fingerprint(fast.drift)
    ctrl = mfsmc.ConstantInput(1, u=0.0)
    x_slow = simulate(slow, ctrl, Sine(), 0.1, 1e-3, x0=(1.0,), settle=0.0).x[-1, 0]
    x_fast = simulate(fast, ctrl, Sine(), 0.1, 1e-3, x0=(1.0,), settle=0.0).x[-1, 0]
    assert x_slow == pytest.approx(math.exp(-0.1), rel=1e-9)
    assert x_fast == pytest.approx(math.exp(-5.0), rel=1e-6)


GLOBAL_GAIN = 3.0


def global_drift(t: float, x: np.ndarray) -> float:
    return -GLOBAL_GAIN * x[0]


def test_fingerprint_follows_globals_the_drift_reads(monkeypatch: pytest.MonkeyPatch) -> None:
    before = fingerprint(global_drift)
    monkeypatch.setattr(sys.modules[__name__], "GLOBAL_GAIN", 4.0)
    assert fingerprint(global_drift) != before


class Gains:
    def __init__(self) -> None:
        self.k = {"spring": 2.0}


GAINS = Gains()


def uncompilable_drift(t: float, x: np.ndarray) -> float:
    return -GAINS.k["spring"] * x[0]  # an arbitrary Python object: Numba cannot type it


def test_a_drift_numba_cannot_compile_runs_in_python_with_a_warning() -> None:
    ctrl = ModelFreeSMC(1, 20.0, 0.1, reaching_gain=20.0)
    with pytest.warns(mfsmc.PerformanceWarning, match=r"Numba cannot compile the drift of plant 'uncompilable_drift'.*pure Python"):
        slow = simulate(Plant(1, uncompilable_drift), ctrl, Sine(), 0.05, 1e-4, settle=0.0)
    assert slow.info["compiled"] is False
    fast = simulate(Plant(1, lambda t, x: -2.0 * x[0]), ctrl, Sine(), 0.05, 1e-4, settle=0.0)
    np.testing.assert_allclose(slow.x, fast.x, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(slow.u, fast.u, rtol=1e-12, atol=1e-12)
    # The second call knows already: it warns again, without trying to compile.
    with pytest.warns(mfsmc.PerformanceWarning):
        simulate(Plant(1, uncompilable_drift), ctrl, Sine(), 0.01, 1e-4, settle=0.0)


def test_a_user_drift_with_parameters_compiles_once_for_every_value() -> None:
    def drift(t: float, x: np.ndarray, p: np.ndarray) -> float:
        return -p[0] * x[0] + p[1] * math.sin(t)

    ctrl = mfsmc.ConstantInput(1, u=0.0)
    plant = Plant(1, drift, params={"a": 2.0, "d": 0.0})
    runs = [simulate(plant.with_params(a=a), ctrl, Sine(), 0.2, 1e-3, x0=(1.0,), settle=0.0) for a in (1.0, 3.0)]
    assert runs[0].x[-1, 0] == pytest.approx(math.exp(-0.2), rel=1e-9)
    assert runs[1].x[-1, 0] == pytest.approx(math.exp(-0.6), rel=1e-9)
    from mfsmc.simulation import kernels

    assert kernels.kernel_key(plant.with_params(a=1.0), ctrl) == kernels.kernel_key(plant.with_params(a=3.0), ctrl)


def test_warnings_stay_quiet_for_ordinary_runs() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        simulate(mfsmc.slotine(), mfsmc.slotine_li_example(), Sine(), 0.1, 1e-4, settle=0.0)


def test_metrics_serialise_to_json() -> None:
    r = simulate(mfsmc.mck_linear(), ModelFreeSMC(2, 20.0, 0.1), Sine(), 1.5, 1e-4)
    json.loads(json.dumps(r.metrics, allow_nan=False))


HELPER_MODULE = textwrap.dedent(
    """
    import math
    import numpy as np

    STIFFNESS = 2.0

    def spring(x):
        return STIFFNESS * x

    def friction(v):
        return 0.4 * math.tanh(50.0 * v)

    def drift(t, x):
        return -spring(x[0]) - friction(x[1]) + np.cos(0.0 * t) - 1.0
    """
)


def test_a_drift_calling_helpers_of_its_own_module_compiles(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "helper_plant.py").write_text(HELPER_MODULE)
    monkeypatch.syspath_prepend(str(tmp_path))
    import helper_plant

    ctrl = ModelFreeSMC(2, 20.0, 0.1)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no PerformanceWarning: it runs compiled
        fast = simulate(Plant(2, helper_plant.drift, gain=0.5), ctrl, Sine(), 0.5, 1e-3)
    assert fast.info["compiled"] is True
    slow = simulate(Plant(2, helper_plant.drift, gain=0.5), ctrl, Sine(), 0.5, 1e-3, compiled=False)
    np.testing.assert_allclose(fast.x, slow.x, rtol=1e-12, atol=1e-14)
    assert helper_plant.spring(1.5) == 3.0 and not hasattr(helper_plant.spring, "py_func")  # the module is untouched


def test_the_warning_names_the_real_cause() -> None:
    with pytest.warns(mfsmc.PerformanceWarning) as caught:
        simulate(Plant(1, uncompilable_drift), ModelFreeSMC(1, 20.0, 0.1), Sine(), 0.01, 1e-4, settle=0.0)
    message = str(caught[0].message)
    assert "GAINS" in message and "NameError" not in message  # Numba's own words, from compiling it alone


def test_mfsmcs_own_functions_hash_by_their_module_source_and_what_they_close_over(monkeypatch: pytest.MonkeyPatch) -> None:
    from mfsmc._jit import _own_source
    from mfsmc.controllers import law
    from mfsmc.simulation import kernels

    assert _own_source("mfsmc.controllers.law") is not None and _own_source(__name__) is None
    namespace: dict = {}  # code run by exec without a __name__: its functions have no module
    exec("def drift(t, x):\n    return -x[0]\n", namespace)  # noqa: S102
    assert namespace["drift"].__module__ is None and _own_source(None) is None
    assert fingerprint(namespace["drift"]) == fingerprint(namespace["drift"])
    assert fingerprint(law.model_free_step) == fingerprint(law.model_free_step)
    assert fingerprint(law.model_free_step) != fingerprint(law.constant_step)  # one module, another function
    # a factory's closures: the values they close over, a user's function among them, still count
    assert fingerprint(kernels.term_recorder((1, 2))) != fingerprint(kernels.term_recorder((1, 3)))

    def user_step(p, memory, meas, ref, t, dt):  # type: ignore[no-untyped-def]
        return -GLOBAL_GAIN * meas[0]

    wrapped = kernels.loop_step(mfsmc.PID(1.0))  # a law without a batch step: its own step, wrapped
    assert fingerprint(wrapped) != fingerprint(kernels._batch_step(user_step))
    before = kernels._batch_step(user_step)
    monkeypatch.setattr(sys.modules[__name__], "GLOBAL_GAIN", 5.0)  # a global the user's step reads
    after = kernels._batch_step(user_step)  # a new copy, as its loop gets a new key: not the stale one
    assert after is not before and fingerprint(after) != fingerprint(before)


def test_a_law_without_terms_compiles_on_many_channels() -> None:
    import warnings

    from mfsmc.controllers.channels import PerChannel

    arm = mfsmc.two_link_arm()
    law = PerChannel([mfsmc.ConstantInput(2, 0.0), mfsmc.ConstantInput(2, 0.5)])
    with warnings.catch_warnings():
        warnings.simplefilter("error", mfsmc.PerformanceWarning)
        fast = simulate(arm, law, [Sine(), Sine()], 0.2, 1e-3)
    assert fast.info["compiled"] and dict(fast.terms) == {}
    slow = simulate(arm, law, [Sine(), Sine()], 0.2, 1e-3, compiled=False)
    np.testing.assert_array_equal(fast.x, slow.x)
    np.testing.assert_array_equal(fast.u[-1], [0.0, 0.5])


def _first_tier_then_specialised(run):  # type: ignore[no-untyped-def]
    """run() on the loop that calls the drift by its address, then on the loop specialised to the drift."""
    from mfsmc.simulation import kernels

    with kernels.tier("first"):
        first = run()
    with kernels.tier("specialised"):
        own = run()
    assert first.info["compiled"] and not first.info["specialised"] and own.info["specialised"]
    return first, own


def _assert_same_to_the_bit(a: mfsmc.SimulationResult, b: mfsmc.SimulationResult) -> None:
    for name in ("t", "x", "x_d", "u", "u_commanded"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.terms.keys() == b.terms.keys()
    for name in a.terms:
        np.testing.assert_array_equal(a.terms[name], b.terms[name], err_msg=name)
    assert json.dumps(a.metrics, sort_keys=True) == json.dumps(b.metrics, sort_keys=True)
    assert a.diverged == b.diverged


def _third_order_everything() -> mfsmc.SimulationResult:
    return simulate(mfsmc.builtin_plant("third-order"), mfsmc.TDC(3, 12.0, reaching_gain=5.0), Sine(), 0.3, 1e-3,
                    sensor=mfsmc.Sensor(noise_std=[1e-6, 1e-5, 1e-4, 0.0], seed=5, delay_samples=1, measured_up_to=1,
                                        estimator="filtered", cutoff=150.0),
                    actuator=mfsmc.Actuator(limits=(-40.0, 40.0), rate_limit=5e4, lag=2e-3),
                    disturbance=mfsmc.SineDisturbance(0.4, 2.0), computation_delay=1, settle=0.0)  # fmt: skip


def _pendulum_boundary_layer() -> mfsmc.SimulationResult:
    def drift(t: float, x: np.ndarray, p: np.ndarray) -> float:
        return -p[0] * math.sin(x[0]) - p[1] * x[1] + 0.1 * math.cos(3.0 * t)

    plant = Plant(2, drift, gain=1.5, params={"g_l": 9.81, "c": 0.3})
    law = ModelFreeSMC(2, lam=15.0, eta=0.5, switching="boundary_layer")
    return simulate(plant, law, Sine(), 0.5, 1e-3, substeps=3, disturbance=mfsmc.StepDisturbance(2.0, time=0.2),
                    settle=0.0)  # fmt: skip


def _first_order_ipid_streamed() -> mfsmc.SimulationResult:
    law = mfsmc.IntelligentPID(1, 10.0, 40.0, ki=5.0)
    return simulate(mfsmc.first_order_nonlinear(), law, Sine(), 2.0, 1e-3, record_every=7, settle=0.0)


@pytest.mark.parametrize(
    "run",
    [
        lambda: simulate(mfsmc.mck_linear(), ModelFreeSMC(2, 20.0, 0.1), Sine(), 0.5, 1e-4, settle=0.0),
        _pendulum_boundary_layer,
        _third_order_everything,
        _first_order_ipid_streamed,
        lambda: simulate(mfsmc.mck_nonlinear(), mfsmc.PID(400.0, 50.0, 30.0), Sine(), 0.05, 1e-3, settle=0.0),
    ],
    ids=[
        "mck-sign",
        "pendulum-params-boundary-layer-disturbance",
        "third-order-tdc-sensor-actuator",
        "first-order-ipid-streamed",
        "mck-nonlinear-pid",
    ],
)
def test_the_first_tier_loop_computes_what_the_specialised_loop_computes_to_the_bit(run) -> None:  # type: ignore[no-untyped-def]
    first, own = _first_tier_then_specialised(run)
    _assert_same_to_the_bit(first, own)


def test_a_run_that_diverges_stops_at_the_same_sample_on_both_loops() -> None:
    def drift(t: float, x: np.ndarray) -> float:
        return 40.0 * x[0] * x[0]  # finite-time blow-up

    first, own = _first_tier_then_specialised(
        lambda: simulate(Plant(1, drift), mfsmc.ConstantInput(1, u=0.0), Sine(), 1.0, 1e-3, x0=(1.0,), settle=0.0)
    )
    assert first.diverged and 0.0 < first.t_diverged < 0.03
    _assert_same_to_the_bit(first, own)


def test_a_new_drift_runs_on_the_first_tier_and_on_its_own_loop_once_it_has_run_long_enough(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from mfsmc.simulation import kernels

    def drift(t: float, x: np.ndarray) -> float:
        return -(0.8123 * x[1] + 2.0 * x[0]) / 2.0

    plant, ctrl = Plant(2, drift, gain=0.5), ModelFreeSMC(2, 20.0, 0.1)
    monkeypatch.setattr(kernels.first_tier, "_specialised_on_disk", lambda key, prefix: False)
    monkeypatch.setitem(kernels._SECONDS, kernels.kernel_key(plant, ctrl), 0.0)
    monkeypatch.setenv("MFSMC_OWN_LOOP_AFTER", "inf")
    runs = [simulate(plant, ctrl, Sine(), 0.1, 1e-4, settle=0.0) for _ in range(2)]
    monkeypatch.setenv("MFSMC_OWN_LOOP_AFTER", "1e-9")  # a run takes longer than a nanosecond
    runs += [simulate(plant, ctrl, Sine(), 0.1, 1e-4, settle=0.0)]
    assert [r.info["specialised"] for r in runs] == [False, False, True]
    assert kernels._SECONDS[kernels.kernel_key(plant, ctrl)] > 0.0
    _assert_same_to_the_bit(runs[0], runs[2])


def test_a_drift_whose_own_loop_is_on_disk_runs_there_at_once(monkeypatch: pytest.MonkeyPatch) -> None:
    from mfsmc.simulation import kernels

    def drift(t: float, x: np.ndarray) -> float:
        return -(0.8127 * x[1] + 2.0 * x[0]) / 2.0

    plant, ctrl = Plant(2, drift, gain=0.5), ModelFreeSMC(2, 20.0, 0.1)
    key = kernels.kernel_key(plant, ctrl)
    monkeypatch.setenv("MFSMC_OWN_LOOP_AFTER", "0")
    assert simulate(plant, ctrl, Sine(), 0.01, 1e-4).info["specialised"]  # compiled and saved
    monkeypatch.setenv("MFSMC_OWN_LOOP_AFTER", "inf")
    assert simulate(plant, ctrl, Sine(), 0.01, 1e-4).info["specialised"]  # loaded in this process
    monkeypatch.delitem(kernels._MODULES, key)
    assert kernels._specialised_on_disk(key, "mfsmc_loop")  # as a new process sees it: Numba's index of the copy holds its code


def test_a_copy_of_the_loop_without_machine_code_does_not_count_as_on_disk() -> None:
    from mfsmc.simulation import kernels

    def drift(t: float, x: np.ndarray) -> float:
        return -(0.8131 * x[1] + 2.0 * x[0]) / 2.0

    key = kernels.kernel_key(Plant(2, drift, gain=0.5), ModelFreeSMC(2, 20.0, 0.1))
    kernels._load_copy(key)  # the copy written and loaded, as by a process that stopped before compiling it
    assert not kernels._specialised_on_disk(key, "mfsmc_loop")
    assert not kernels._specialised_on_disk(key, "mfsmc_loop")  # and loading it did not make it so


@pytest.mark.parametrize("tier", ["first", "specialised"])
def test_a_drift_that_raises_reaches_the_caller_named_with_its_time(tier: str) -> None:
    def drift(t: float, x: np.ndarray) -> float:
        if x[0] > 2.0:
            raise ValueError("the model is only valid below x = 2")
        return 0.0

    from mfsmc.simulation import kernels

    ctrl = mfsmc.ConstantInput(1, u=100.0)  # x = 100·t: past 2 in the interval after t = 0.02
    with kernels.tier(tier), pytest.raises(mfsmc.UserFunctionError) as caught:
        simulate(Plant(1, drift), ctrl, Sine(), 0.1, 1e-3, x0=(0.0,), settle=0.0)
    err = caught.value
    assert isinstance(err.__cause__, ValueError) and "only valid below x = 2" in str(err)
    assert err.function.endswith(".drift") and err.function.startswith("kernels_test:")
    assert 0.02 <= err.t <= 0.021 and err.state[0] > 2.0
    with kernels.tier(tier):
        r = simulate(Plant(1, drift), ctrl, Sine(), 0.01, 1e-3, x0=(0.0,), settle=0.0)  # never above 2: runs
    assert r.info["specialised"] == (tier == "specialised") and r.x[-1, 0] == pytest.approx(100.0 * 0.01, rel=1e-12)


@pytest.mark.parametrize("value", ["-1", "many", "nan", "-inf"])
def test_a_bad_own_loop_after_is_refused_by_name(monkeypatch: pytest.MonkeyPatch, value: str) -> None:
    monkeypatch.setenv("MFSMC_OWN_LOOP_AFTER", value)
    with pytest.raises(ValueError, match=rf"MFSMC_OWN_LOOP_AFTER='{re.escape(value)}': give the seconds a drift runs"):
        simulate(mfsmc.mck_linear(), ModelFreeSMC(2, 20.0, 0.1), Sine(), 0.01, 1e-3)


def test_a_tier_other_than_first_or_specialised_is_refused() -> None:
    from mfsmc.simulation import kernels

    with pytest.raises(ValueError, match=r"tier must be 'first' or 'specialised', got 'fast'"), kernels.tier("fast"):
        pass
