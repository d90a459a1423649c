"""Runs that must not look right: a drift that reads past its state, raises or returns NaN, and why a run stopped."""

from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import mfsmc
from mfsmc import ModelFreeSMC, Plant, Sine, UserFunctionError, simulate
from mfsmc._jit import indices_in_bounds
from mfsmc.simulation import kernels

LAW = ModelFreeSMC(order=2, lam=20.0, eta=0.1, switching="boundary_layer", input_gain=1.5)
TS = 1e-3


def pendulum(t, x):  # type: ignore[no-untyped-def]
    return -9.81 * math.sin(x[0]) - 0.2 * x[1]


def late_reader(t, x):  # type: ignore[no-untyped-def]
    """The pendulum, but past t = 0.5 s it reads x[2], which an order-2 plant does not have."""
    if t > 0.5:
        return -9.81 * math.sin(x[0]) - 0.2 * x[1] + x[2]
    return -9.81 * math.sin(x[0]) - 0.2 * x[1]


# -- which drifts are proven in bounds -------------------------------------------------------------------------------
TABLE = np.array([1.0, 2.0])


def helper(v):  # type: ignore[no-untyped-def]
    return 2.0 * v


def with_helper(t, x):  # type: ignore[no-untyped-def]
    return -helper(x[0]) - x[-1]


def loops(t, x):  # type: ignore[no-untyped-def]
    acc = 0.0
    for i in range(2):
        acc -= x[i]
    return acc


def table(t, x):  # type: ignore[no-untyped-def]
    return -TABLE[1] * x[0]


def passes_x_on(t, x):  # type: ignore[no-untyped-def]
    return -np.sum(x)


def raises(t, x):  # type: ignore[no-untyped-def]
    if x[0] > 1.0:
        raise RuntimeError("out of the model's range")
    return -x[0]


def params(t, x, p):  # type: ignore[no-untyped-def]
    return -p[0] * x[0] - p[1] * x[1]


@pytest.mark.parametrize(("fn", "sizes", "proven"), [
    (pendulum, {1: 2}, True),
    (late_reader, {1: 2}, False),  # x[2] on an order-2 plant
    (late_reader, {1: 3}, True),
    (with_helper, {1: 2}, True),  # x[-1] is in bounds; the helper indexes nothing
    (loops, {1: 2}, False),  # an index computed at run time
    (table, {1: 2}, False),  # a table of the module's
    (passes_x_on, {1: 2}, False),  # the array passed on
    (raises, {1: 2}, False),  # an exception of its own
    (params, {1: 2, 2: 2}, True),
    (params, {1: 2, 2: 1}, False),  # p[1] with one parameter
])  # fmt: skip
def test_a_drift_is_proven_in_bounds_only_when_every_index_is_a_literal_inside(fn, sizes, proven) -> None:  # type: ignore[no-untyped-def]
    assert indices_in_bounds(fn, sizes) is proven


def test_a_drift_proven_in_bounds_runs_unchecked_on_the_fast_loop() -> None:
    assert not kernels.checked(Plant(2, pendulum)) and kernels.checked(Plant(2, late_reader))
    assert not kernels.checked(mfsmc.mck_linear()) and not kernels.checked(mfsmc.two_link_arm())  # the built-ins


# -- a drift that reads past its state -------------------------------------------------------------------------------
@pytest.mark.parametrize("tier", ["first", "specialised"])
def test_a_drift_that_reads_past_its_state_is_an_error_naming_the_function_the_index_and_the_time(tier: str) -> None:
    with kernels.tier(tier), pytest.raises(UserFunctionError) as caught:
        simulate(Plant(order=2, drift=late_reader, gain=2.0), LAW, Sine(amplitude=0.5), t_final=1.0, ts=TS)
    err = caught.value
    assert err.function == "failure_test:late_reader"
    assert isinstance(err.__cause__, IndexError) and "index 2 is out of bounds" in str(err)
    assert 0.5 < err.t <= 0.501 and len(err.state) == 2  # the first call past t = 0.5 s, an RK4 stage
    assert "failure_test:late_reader raised IndexError" in str(err) and f"t = {err.t:.6g} s" in str(err)


def test_the_same_drift_runs_as_before_where_it_stays_in_bounds() -> None:
    right = simulate(Plant(2, pendulum, gain=2.0), LAW, Sine(amplitude=0.5), 0.5, TS)
    checked = simulate(Plant(2, late_reader, gain=2.0), LAW, Sine(amplitude=0.5), 0.5, TS)  # never past t = 0.5
    np.testing.assert_array_equal(checked.x, right.x)
    np.testing.assert_array_equal(checked.u, right.u)


@pytest.mark.slow  # the single loops' (above) run in the default suite
def test_a_drift_that_reads_past_its_state_fails_in_the_batched_loop_too() -> None:
    plants = [Plant(2, late_reader, gain=g) for g in (1.5, 2.0)]
    for m in mfsmc.simulation.batch.simulate_batch(plants, [LAW, LAW], Sine(amplitude=0.5), 1.0, TS):
        assert m["diverged"] and m["failed"] and 0.5 < m["t_diverged"] <= 0.502


def test_many_channels_a_drift_that_reads_past_its_state_stops_the_run() -> None:
    def arm_reader(t, X):  # type: ignore[no-untyped-def]
        return (-X[0], -X[2] - (X[4] if t > 0.02 else 0.0))  # X[4] on a plant of 4 states

    plant = Plant(order=(2, 2), drift=arm_reader, gain=[[1.0, 0.0], [0.0, 1.0]])
    law = ModelFreeSMC(order=(2, 2), lam=20.0, eta=0.1)
    assert kernels.checked(plant)
    for compiled in (True, False):  # compiled: the loop stops, and the run up to there is replayed in Python
        with pytest.raises(UserFunctionError, match=r"arm_reader raised IndexError.*at t = 0.020"):
            simulate(plant, law, [Sine(), Sine()], 0.1, TS, compiled=compiled)


# -- every exception of the user's ------------------------------------------------------------------------------------
def raising(kind: type[Exception], after: float):  # type: ignore[no-untyped-def]
    def drift(t, x):  # type: ignore[no-untyped-def]
        if t >= after:
            raise kind("the user's own words")
        return -x[0] - x[1]

    return drift


@pytest.mark.parametrize("kind", [IndexError, ZeroDivisionError, KeyError, RuntimeError, ValueError])
@pytest.mark.parametrize("after", [0.0, 0.3])  # at the first check, mid-run
def test_any_exception_of_the_drift_is_one_user_function_error_chained_to_it(kind: type[Exception], after: float) -> None:
    with pytest.raises(UserFunctionError) as caught:
        simulate(Plant(2, raising(kind, after)), LAW, Sine(), 1.0, TS)
    err = caught.value
    assert type(err.__cause__) is kind and err.function.endswith("raising.<locals>.drift")
    assert after <= err.t <= after + TS and f"raised {kind.__name__}" in str(err)


def test_the_pure_python_loop_names_the_drift_too() -> None:
    with pytest.raises(UserFunctionError, match=r"late_reader raised IndexError.*t = 0.5005 s"):
        simulate(Plant(2, late_reader), LAW, Sine(amplitude=0.5), 1.0, TS, compiled=False)


# -- a drift that returns NaN or inf ----------------------------------------------------------------------------------
def nan_after(t, x):  # type: ignore[no-untyped-def]
    return math.nan if t > 0.3 else -x[0] - x[1]


def test_a_drift_that_returns_nan_ends_the_run_saying_so_with_the_state_and_the_input() -> None:
    r = simulate(Plant(2, nan_after), LAW, Sine(), 1.0, TS)
    f = r.failure
    assert r.diverged and r.t_diverged == pytest.approx(0.301)
    assert f.kind == "function" and f.function == "failure_test:nan_after" and math.isnan(f.value)
    assert f.t == pytest.approx(0.3005)  # the RK4 stage at the middle of the interval after t = 0.3
    np.testing.assert_allclose(f.state, r.x[-1, :2], atol=0.01)  # near the last sample's state
    assert f.input == pytest.approx(r.u[-1], rel=1e-12)  # the input held over that interval (the replay's, in Python)
    assert "failure_test:nan_after returned nan at t = 0.3005 s" in f.message and "u = " in f.message
    assert r.metrics["failed"] and not r.metrics["tracked"]


def test_a_division_by_zero_in_the_drift_is_named_though_compiled_code_gives_inf_there() -> None:
    def divides(t, x):  # type: ignore[no-untyped-def]
        return 1.0 / (t - 0.25) if t >= 0.2 else -x[0]

    with pytest.raises(UserFunctionError, match=r"divides raised ZeroDivisionError: float division by zero at t = 0.25 s"):
        simulate(Plant(2, divides), LAW, Sine(), 1.0, 0.05)  # t = 0.25 is an RK4 stage


def test_an_overflow_in_the_drift_is_a_non_finite_value_as_compiled_code_gives() -> None:
    def overflows(t, x):  # type: ignore[no-untyped-def]
        return math.exp(1e3 * t) if t >= 0.75 else -x[0]

    r = simulate(Plant(2, overflows), LAW, Sine(), 1.0, 0.05)
    assert r.failure.kind == "function" and r.failure.t == pytest.approx(0.75) and math.isinf(r.failure.value)


@pytest.mark.filterwarnings("ignore::mfsmc.TDEStabilityWarning")
def test_a_run_that_passes_the_bound_says_which_value_and_the_likely_causes() -> None:
    r = simulate(mfsmc.mck_linear().with_gain(3.0), ModelFreeSMC(2, 20.0, 0.1), Sine(), 2.0, TS)
    assert r.failure.kind == "bound" and r.failure.t == r.t_diverged and "passed the bound 1e+10" in r.failure.message
    assert any("b/b̄ = 3 is outside (0, 2)" in h for h in r.failure.hints)
    fast = simulate(mfsmc.mck_linear(), ModelFreeSMC(2, 2e4, 0.1), Sine(), 1.0, TS)  # λ·Ts = 20
    assert any("λ·Ts = 20" in h for h in fast.failure.hints) and "likely" in fast.failure.summary()
    ok = simulate(mfsmc.mck_linear(), ModelFreeSMC(2, 20.0, 0.1), Sine(), 2.0, TS)
    assert ok.failure is None and not ok.metrics["failed"]


# -- on the command line ----------------------------------------------------------------------------------------------
SCENARIO = """
[plant]
function = "{module}:{name}"
order = 2
gain = 2.0
[reference]
amplitude = 0.5
[controller]
law = "model_free"
lam = 20.0
eta = 0.1
switching = "boundary_layer"
input_gain = 1.5
[simulation]
t_final = 1.0
ts = 1e-3
"""

DRIFTS = '''
import math

def late(t, x):
    if t > 0.5:
        return -9.81 * math.sin(x[0]) + x[2]
    return -9.81 * math.sin(x[0])

def nan_after(t, x):
    return math.nan if t > 0.3 else -x[0]

def keyerror(t, x):
    if t > 0.2:
        raise KeyError("mass")
    return -x[0]
'''


@pytest.mark.parametrize(("name", "code", "words"), [
    ("late", 2, r"^mfsmc: error: my_drifts:late raised IndexError: index 2 is out of bounds .* at t = 0.5005 s"),
    ("keyerror", 2, r"^mfsmc: error: my_drifts:keyerror raised KeyError: 'mass' at t = 0.2005 s"),
    ("nan_after", 0, r"^failed: my_drifts:nan_after returned nan at t = 0.3005 s, x = \[.*\], u = "),
])  # fmt: skip
def test_the_command_line_says_which_function_failed_how_and_when(tmp_path: Path, name: str, code: int,
                                                                   words: str) -> None:  # fmt: skip
    (tmp_path / "my_drifts.py").write_text(DRIFTS)
    (tmp_path / "s.toml").write_text(SCENARIO.format(module="my_drifts", name=name))
    done = subprocess.run([sys.executable, "-m", "mfsmc", "run", "s.toml"], cwd=tmp_path, capture_output=True, text=True)
    assert done.returncode == code and "Traceback" not in done.stderr
    text = done.stderr if code else done.stdout
    assert any(re.search(words, line) for line in text.splitlines()), text


def coupled(t, X):  # type: ignore[no-untyped-def]
    return ((0.5, 0.1 * math.cos(X[0])), (0.1, 1.0))


def coupled_at_run_time(t, X):  # type: ignore[no-untyped-def]
    i = 0  # the same input matrix, its index computed at run time: not proven, so checked
    return [[0.5, 0.1 * math.cos(X[i])], [0.1, 1.0]]


def springs(t, X):  # type: ignore[no-untyped-def]
    return (-(0.8 * X[1] + 2.0 * X[0]) / 2.0, -(0.8 * X[3] + 2.0 * X[2]) / 2.0)


def springs_as_array(t, X):  # type: ignore[no-untyped-def]
    return np.array([-(0.8 * X[1] + 2.0 * X[0]) / 2.0, -(0.8 * X[3] + 2.0 * X[2]) / 2.0]) + 0.0 * np.sum(X)


@pytest.mark.parametrize("tier", ["first", pytest.param("specialised", marks=pytest.mark.slow)])  # 19 s of compile
def test_a_checked_many_channel_plant_computes_what_the_proven_one_does_to_the_bit(tier: str) -> None:
    law = ModelFreeSMC(order=(2, 2), lam=20.0, eta=0.1, K=0.2, input_gain=[[0.5, 0.1], [0.1, 1.0]])
    refs = [Sine(), Sine(0.3)]
    proven = Plant(order=(2, 2), drift=springs, gain=coupled)
    checked = Plant(order=(2, 2), drift=springs_as_array, gain=coupled_at_run_time)
    assert not kernels.checked(proven) and kernels.checked(checked)
    with kernels.tier(tier):
        a, b = (simulate(p, law, refs, 0.2, TS) for p in (proven, checked))
    assert a.info["specialised"] == b.info["specialised"] == (tier == "specialised")
    for name in ("x", "u", "u_commanded"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
