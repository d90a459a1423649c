"""The sampled closed loop (docs/method.md §2): integrator, sampling semantics, divergence, exports."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import mfsmc
from mfsmc import ConstantInput, ModelFreeSMC, Plant, Sine, simulate


def mck(t: float, x: np.ndarray) -> float:
    return -(0.8 * x[1] + 2.0 * x[0]) / 2.0


def test_rk4_matches_solve_ivp_on_a_linear_plant_under_a_fixed_input() -> None:
    plant = Plant(2, mck, gain=0.5)
    r = simulate(plant, ConstantInput(2, u=1.0), Sine(), t_final=5.0, ts=1e-2, x0=(0.3, -0.2), substeps=4, settle=0.0)
    sol = solve_ivp(
        lambda t, y: [y[1], -(0.8 * y[1] + 2.0 * y[0]) / 2.0 + 0.5],
        (0.0, 5.0), [0.3, -0.2], t_eval=r.t, rtol=1e-12, atol=1e-14, method="DOP853",
    )  # fmt: skip
    np.testing.assert_allclose(r.x[:, 0], sol.y[0], atol=2e-11)
    np.testing.assert_allclose(r.x[:, 1], sol.y[1], atol=2e-11)
    # the recorded highest derivative is f(x(t_k)) + b·u_k
    np.testing.assert_allclose(r.x[:, 2], mck(0.0, sol.y) + 0.5, atol=5e-11)


def test_rk4_is_fourth_order() -> None:
    plant = Plant(1, lambda t, x: -x[0] * x[0] + math.sin(t))
    exact = simulate(plant, ConstantInput(1, u=0.3), Sine(), 2.0, 0.5, x0=(1.0,), substeps=2000, settle=0.0).x[-1, 0]
    errors = [
        abs(simulate(plant, ConstantInput(1, u=0.3), Sine(), 2.0, 0.5, x0=(1.0,), substeps=m, settle=0.0).x[-1, 0] - exact)
        for m in (4, 8, 16)
    ]
    rates = [math.log2(errors[i] / errors[i + 1]) for i in range(2)]
    assert all(3.8 < r < 4.2 for r in rates), rates


def test_sampling_semantics_of_the_first_samples_by_hand() -> None:
    # First-order plant ẋ = −a·x + b·u, one sample by hand (docs/method.md §2).
    a, b, ts = 5.0, 1.5, 0.01
    plant = Plant(1, lambda t, x: -a * x[0], gain=b)
    ctrl = ModelFreeSMC(1, lam=20.0, eta=0.1, reaching_gain=20.0)
    r = simulate(plant, ctrl, Sine(), t_final=0.02, ts=ts, x0=(0.2,), settle=0.0)
    xd, xd1 = 0.0, math.pi / 2
    meas1 = -a * 0.2 + b * 0.0  # highest derivative under the held u_{-1} = 0
    s, sdot = 0.2 - xd, meas1 - xd1
    u0 = 0.0 - (sdot + 20.0 * s + 0.1)
    assert r.u[0] == pytest.approx(u0, rel=1e-14)
    assert r.s[0] == pytest.approx(s)
    assert r.x[0, 1] == pytest.approx(-a * 0.2 + b * u0)  # recorded: the rate during [t0, t1)
    assert r.sdot[0] == pytest.approx(r.x[0, 1] - xd1)
    # x(t1) from one RK4 step of ẋ = −a x + b u0
    h, f = ts, lambda x: -a * x + b * u0
    k1 = f(0.2)
    k2 = f(0.2 + h / 2 * k1)
    k3 = f(0.2 + h / 2 * k2)
    k4 = f(0.2 + h * k3)
    assert r.x[1, 0] == pytest.approx(0.2 + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), rel=1e-14)


def test_initial_state_matches_the_reference_by_default() -> None:
    r = simulate(mfsmc.mck_linear(), ModelFreeSMC(2, 20.0, 0.1), Sine(amplitude=2.0, phase=0.3), 0.01, 1e-3, settle=0.0)
    assert r.x[0, 0] == pytest.approx(2.0 * math.sin(0.3))
    assert r.x[0, 1] == pytest.approx(2.0 * math.pi / 2 * math.cos(0.3))


def test_compiled_and_pure_python_loops_agree() -> None:
    for plant, ctrl in [
        (mfsmc.mck_nonlinear(), ModelFreeSMC(2, 20.0, 0.1, switching="boundary_layer")),
        (mfsmc.first_order_nonlinear(), ModelFreeSMC(1, 20.0, 0.1, reaching_gain=20.0, u_limits=(-3, 3))),
        (mfsmc.slotine(), mfsmc.slotine_li_example(switching="boundary_layer")),
    ]:
        fast = simulate(plant, ctrl, Sine(), 0.3, 1e-3, x0=[0.1] * plant.order, substeps=2, settle=0.0)
        slow = simulate(plant, ctrl, Sine(), 0.3, 1e-3, x0=[0.1] * plant.order, substeps=2, settle=0.0, compiled=False)
        assert fast.info["compiled"] is True and slow.info["compiled"] is False
        np.testing.assert_allclose(fast.x, slow.x, rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(fast.u, slow.u, rtol=1e-12, atol=1e-12)


def test_same_inputs_same_result_bit_for_bit() -> None:
    args = (mfsmc.mck_nonlinear(), ModelFreeSMC(2, 20.0, 0.1), Sine(), 0.5, 1e-4)
    a, b = simulate(*args, settle=0.1), simulate(*args, settle=0.1)
    for name in ("t", "x", "x_d", "u", "s", "sdot", "phi", "w"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def test_simulate_leaves_the_controller_untouched() -> None:
    ctrl = ModelFreeSMC(2, 20.0, 0.1)
    ctrl.step((0.1, 0.2, 0.3), (0.0, 0.0, 0.0))
    before = ctrl.terms
    simulate(mfsmc.mck_linear(), ctrl, Sine(), 0.1, 1e-3, settle=0.0)
    assert ctrl.terms == before


def test_divergence_stops_the_run_and_says_so() -> None:
    # b/b̄ = 2.5 > 2: time-delay estimation is unstable whatever K is (docs/method.md §4).
    plant = mfsmc.mck_linear().with_gain(2.5)
    with np.errstate(all="raise"), pytest.warns(mfsmc.TDEStabilityWarning, match=r"b/b̄ = 2.5, outside \(0, 2\)"):
        r = simulate(plant, ModelFreeSMC(2, 20.0, 0.1), Sine(), 30.0, 1e-4, settle=0.0)
    assert r.diverged
    assert 0.0 < r.t_diverged < 1.0
    assert len(r.t) == round(r.t_diverged / 1e-4)
    assert np.all(np.isfinite(r.x)) and np.all(np.abs(r.x) <= 1e10)
    m = r.metrics
    assert m["diverged"] is True and m["t_diverged"] == r.t_diverged
    json.dumps(m, allow_nan=False)  # nothing NaN in the metrics


@pytest.mark.filterwarnings("ignore::mfsmc.TDEStabilityWarning")
def test_pure_python_run_diverges_at_the_same_sample() -> None:
    plant = mfsmc.mck_linear().with_gain(2.5)
    fast = simulate(plant, ModelFreeSMC(2, 20.0, 0.1), Sine(), 0.2, 1e-4, settle=0.0)
    slow = simulate(plant, ModelFreeSMC(2, 20.0, 0.1), Sine(), 0.2, 1e-4, settle=0.0, compiled=False)
    assert fast.diverged and slow.diverged
    assert fast.t_diverged == slow.t_diverged


def test_an_overflow_in_python_math_counts_as_divergence() -> None:
    def blows_up(t: float, x: np.ndarray) -> float:
        return math.exp(x[0])

    r = simulate(Plant(1, blows_up), ConstantInput(1, u=0.0), Sine(), 2.0, 0.01, x0=(0.0,), settle=0.0, compiled=False)
    assert r.diverged and np.all(np.isfinite(r.x))


def test_metrics_hold_the_documented_keys_and_values() -> None:
    r = simulate(mfsmc.mck_linear(), ModelFreeSMC(2, 20.0, 0.1), Sine(), 2.0, 1e-4)
    m = r.metrics
    assert set(m) == set(mfsmc.METRIC_KEYS)
    e = np.abs(r.error[r.t >= 1.0])
    assert m["max_abs_error"] == pytest.approx(e.max(axis=0).tolist())
    assert m["max_abs_error_all"][0] >= m["max_abs_error"][0]
    assert m["u_total_variation"] == pytest.approx(np.abs(np.diff(r.u)).sum())
    assert m["u_max"] == pytest.approx(np.abs(r.u).max())
    assert len(m["rms_error"]) == 3 and m["rms_error"][0] <= m["max_abs_error"][0]
    assert m["quasi_sliding_band"] == pytest.approx(2 * 0.1 * 1e-4)
    assert 0.0 <= m["sliding_condition"] <= 1.0
    assert m["samples"] == 20001 and m["diverged"] is False and m["t_diverged"] is None


def _result(s: list[float], sdot: list[float], switching: str = "sign", phi: float = 0.0) -> mfsmc.SimulationResult:
    n = len(s)
    z = np.zeros(n)
    terms = {"s": np.array(s), "sdot": np.array(sdot), "phi": np.full(n, phi), "w": z}
    return mfsmc.SimulationResult(
        t=np.arange(n) * 1e-3, x=np.zeros((n, 2)), x_d=np.zeros((n, 2)), u=z, u_commanded=z, terms=terms,
        ts=1e-3, settle=0.0, eta=0.1, switching=switching, quasi_sliding_gain=1.0,
    )  # fmt: skip


def test_sliding_condition_by_hand() -> None:
    # band = 2·1·1e-3 = 2e-3; η = 0.1
    r = _result(s=[1.0, 1.0, -1.0, 1e-3, 0.5], sdot=[0.0, -1.0, 0.5, 5.0, -0.1])
    # held: 0 ≤ −0.1 no; −1 ≤ −0.1 yes; −0.5 ≤ −0.1 yes; inside band yes; −0.05 ≤ −0.05 yes
    assert r.metrics["sliding_condition"] == pytest.approx(4 / 5)
    assert r.metrics["sliding_violations"] == 1
    layer = _result(s=[0.1, -0.3, 0.25, 0.0], sdot=[0, 0, 0, 0], switching="boundary_layer", phi=0.25)
    assert layer.metrics["sliding_condition"] == pytest.approx(3 / 4)
    assert layer.metrics["quasi_sliding_band"] is None


def test_sliding_condition_fails_when_the_loop_does_not_slide() -> None:
    # b/b̄ = 1.9, close to the TDE limit of 2: the estimate rings and s·ṡ > −η|s| often.
    plant = mfsmc.mck_linear().with_gain(0.95)
    r = simulate(plant, ModelFreeSMC(2, 20.0, 0.1, input_gain=0.5), Sine(), 1.0, 1e-4, x0=(0.05, 0.0), settle=0.0)
    good = simulate(mfsmc.mck_linear(), ModelFreeSMC(2, 20.0, 0.1, input_gain=0.5), Sine(), 1.0, 1e-4, settle=0.0)
    assert good.metrics["sliding_condition"] > 0.999
    assert r.metrics["sliding_condition"] < 0.5 < good.metrics["sliding_condition"]


def test_exports_round_trip(tmp_path) -> None:
    r = simulate(mfsmc.first_order_linear(), ModelFreeSMC(1, 20.0, 0.1, reaching_gain=20.0), Sine(), 0.05, 1e-3, settle=0.0)
    cols = r.columns()
    assert list(cols) == ["t", "x0", "x1", "xd0", "xd1", "u", "u_cmd", "s", "sdot", "phi", "w"]
    csv_path = r.to_csv(tmp_path / "run.csv")
    data = np.genfromtxt(csv_path, delimiter=",", names=True)
    np.testing.assert_array_equal(data["u"], r.u)
    np.testing.assert_array_equal(data["x0"], r.x[:, 0])
    npz = np.load(r.to_npz(tmp_path / "run.npz"))
    np.testing.assert_array_equal(npz["xd1"], r.x_d[:, 1])
    assert float(npz["ts"]) == 1e-3
    df = r.to_pandas()
    assert df.index.name == "t" and list(df.columns)[:2] == ["x0", "x1"]
    np.testing.assert_array_equal(df["s"].to_numpy(), r.s)


def test_sample_count_handles_floating_point_ratios() -> None:
    from mfsmc.simulation.grid import sample_count

    assert sample_count(30.0, 1e-4) == 300_001
    assert sample_count(0.3, 0.1) == 4
    assert sample_count(0.35, 0.1) == 4


# -- did the run track? ------------------------------------------------------------------------------------------------
def test_a_run_tracks_when_its_error_after_settling_is_within_a_tenth_of_the_references_range() -> None:
    law = ModelFreeSMC(2, lam=20.0, eta=0.1)
    good = simulate(mfsmc.mck_linear(), law, Sine(amplitude=0.5), 4.0, 1e-3)  # x_d over a whole period: range 1
    assert good.metrics["tolerance"] == pytest.approx(0.1) and good.metrics["tracked"] and not good.metrics["failed"]
    limited = simulate(mfsmc.mck_linear(), law, Sine(amplitude=0.5), 4.0, 1e-3, actuator=mfsmc.Actuator(limits=(-0.1, 0.1)))
    assert not limited.diverged and limited.metrics["max_abs_error"][0] > 0.1  # held back by the limits
    assert limited.metrics["tracked"] is False and limited.metrics["failed"] is True
    given = simulate(mfsmc.mck_linear(), law, Sine(amplitude=0.5), 2.0, 1e-3, tolerance=1e-9)
    assert given.metrics["tolerance"] == 1e-9 and not given.metrics["tracked"]  # the user's tolerance, strict


def test_a_constant_reference_takes_a_tenth_of_its_value_and_zero_takes_none() -> None:
    law = ModelFreeSMC(2, lam=20.0, eta=0.1)
    held = simulate(mfsmc.mck_linear(), law, mfsmc.Polynomial([2.0]), 2.0, 1e-3)
    assert held.metrics["tolerance"] == pytest.approx(0.2) and held.metrics["tracked"]
    zero = simulate(mfsmc.mck_linear(), law, mfsmc.Polynomial([0.0]), 2.0, 1e-3, x0=(0.5, 0.0))
    assert zero.metrics["tolerance"] is None and zero.metrics["tracked"] is None and not zero.metrics["failed"]


@pytest.mark.filterwarnings("ignore::mfsmc.TDEStabilityWarning")
def test_a_run_that_diverged_has_not_tracked_and_its_tolerance_is_the_whole_references() -> None:
    r = simulate(mfsmc.mck_linear().with_gain(3.0), ModelFreeSMC(2, 20.0, 0.1), Sine(), 4.0, 1e-3)
    assert r.diverged and r.t_diverged < 1.0  # before x_d reached its range
    assert r.metrics["tracked"] is False and r.metrics["failed"] and r.metrics["tolerance"] == pytest.approx(0.2)


@pytest.mark.parametrize("every", [0, 7])
def test_the_streamed_verdict_is_the_recorded_ones(every: int) -> None:
    law = ModelFreeSMC(2, lam=20.0, eta=0.1)
    for actuator in (None, mfsmc.Actuator(limits=(-0.2, 0.2))):
        whole = simulate(mfsmc.mck_linear(), law, Sine(), 2.0, 1e-3, actuator=actuator)
        streamed = simulate(mfsmc.mck_linear(), law, Sine(), 2.0, 1e-3, actuator=actuator, record_every=every)
        for key in ("tolerance", "tracked", "failed"):
            assert streamed.metrics[key] == whole.metrics[key]


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf, "0.1", True])
def test_a_tolerance_that_is_not_a_positive_number_is_refused_by_name(bad: object) -> None:
    with pytest.raises(ValueError, match="tolerance must be a number > 0"):
        simulate(mfsmc.mck_linear(), ModelFreeSMC(2, 20.0, 0.1), Sine(), 0.1, 1e-3, tolerance=bad)  # type: ignore[arg-type]


@pytest.mark.slow  # batch_test's cells with actuators compare every metric, tracked and failed among them
def test_the_batched_loop_judges_each_cell_as_simulate_does() -> None:
    from mfsmc.simulation.batch import simulate_batch

    law = ModelFreeSMC(2, lam=20.0, eta=0.1)
    acts = [None, mfsmc.Actuator(limits=(-0.1, 0.1))]
    for tolerance in (None, 0.05):
        cells = simulate_batch([mfsmc.mck_linear()] * 2, [law] * 2, Sine(), 2.0, 1e-3, actuators=acts, tolerance=tolerance)
        for m, act in zip(cells, acts, strict=True):
            one = simulate(mfsmc.mck_linear(), law, Sine(), 2.0, 1e-3, actuator=act, tolerance=tolerance).metrics
            assert (m["tolerance"], m["tracked"], m["failed"]) == (one["tolerance"], one["tracked"], one["failed"])
        assert [m["failed"] for m in cells] == [False, True]


def two_springs(t, X):  # type: ignore[no-untyped-def]
    return (-(0.8 * X[1] + 2.0 * X[0]) / 2.0, -(0.8 * X[3] + 2.0 * X[2]) / 2.0)


def test_many_channels_judge_each_channel_and_the_run() -> None:
    plant = Plant(order=(2, 2), drift=two_springs, gain=[[0.5, 0.0], [0.0, 0.5]])
    law = ModelFreeSMC(order=(2, 2), lam=20.0, eta=0.1, input_gain=[[0.5, 0.0], [0.0, 0.5]])
    refs = [Sine(), Sine(amplitude=0.2)]
    r = simulate(plant, law, refs, 2.0, 1e-3)
    m = r.metrics
    assert m["tracked_channels"] == [True, True] and m["tracked"] and not m["failed"]
    assert m["tolerance"] == [pytest.approx(0.1), pytest.approx(0.02)]  # sin(πt/2) over 2 s spans 0 … 1
    held = simulate(plant, law, refs, 2.0, 1e-3, actuator=[None, mfsmc.Actuator(limits=(-0.05, 0.05))])
    assert held.metrics["tracked_channels"] == [True, False] and held.metrics["failed"]
    assert held.channels[1].metrics["failed"] and not held.channels[0].metrics["failed"]
