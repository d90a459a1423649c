"""The compiled loop: disk cache across processes, fingerprints, the pure-Python fallback."""

from __future__ import annotations

import json
import math
import os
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
    loop = kernels._MODULES[kernels.kernel_key(plant, ctrl)].closed_loop
    print(json.dumps({"hits": sum(loop.stats.cache_hits.values()),
                      "misses": sum(loop.stats.cache_misses.values()),
                      "x": r.x[-1, 0]}))
    """
)


def test_a_second_process_loads_the_compiled_loop_from_disk(tmp_path: Path) -> None:
    (tmp_path / "user_plant.py").write_text("def drift(t, x):\n    return -(0.8 * x[1] + 2.0 * x[0]) / 2.0\n")
    env = {**os.environ, "MFSMC_CACHE_DIR": str(tmp_path / "cache")}

    def probe() -> dict:
        out = subprocess.run([sys.executable, "-c", PROBE, str(tmp_path)], env=env, capture_output=True, text=True, check=True)
        return json.loads(out.stdout.strip().splitlines()[-1])

    first, second = probe(), probe()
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
