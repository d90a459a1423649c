"""Sensors, estimators, actuators, delays and disturbances (docs/method.md §4), each shown by real runs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import mfsmc
from mfsmc import (
    Actuator,
    ConstantInput,
    FunctionDisturbance,
    ModelFreeSMC,
    Sensor,
    Sine,
    SineDisturbance,
    StepDisturbance,
    simulate,
)


def law(**kw) -> ModelFreeSMC:
    return ModelFreeSMC(2, 20.0, 0.1, **kw)


def test_tde_is_stable_at_b_over_bbar_1_8_and_diverges_at_2_2() -> None:
    ctrl = law(input_gain=1.0)
    stable = simulate(mfsmc.mck_linear().with_gain(1.8), ctrl, Sine(), 10.0, 1e-4)
    with pytest.warns(mfsmc.TDEStabilityWarning):
        unstable = simulate(mfsmc.mck_linear().with_gain(2.2), ctrl, Sine(), 10.0, 1e-4)
    assert not stable.diverged and stable.metrics["max_abs_error"][0] < 1e-5
    assert unstable.diverged and unstable.t_diverged < 1.0


def test_tde_margin_by_hand() -> None:
    m = mfsmc.tde_margin((0.4, 1.2), input_gain=0.5)  # ratios 0.8 … 2.4
    assert m.ratio == (0.8, 2.4) and not m.stable and m.margin == pytest.approx(-0.4)
    assert m.best_input_gain == pytest.approx(0.8)
    centred = mfsmc.tde_margin((0.4, 1.2), input_gain=m.best_input_gain)
    assert centred.stable and centred.ratio == pytest.approx((0.5, 1.5)) and centred.margin == pytest.approx(0.5)
    with pytest.raises(ValueError, match=r"gain range must have lo <= hi"):
        mfsmc.tde_margin((2.0, 1.0))


NOISY_VELOCITY = {"noise_std": [0.0, 1e-5, 0.0], "measured_up_to": 1}


def test_filtered_estimator_chatters_less_than_raw_differences_at_equal_noise() -> None:
    raw = simulate(mfsmc.mck_linear(), law(), Sine(), 5.0, 1e-4, sensor=Sensor(**NOISY_VELOCITY, estimator="difference"))
    filt = simulate(mfsmc.mck_linear(), law(), Sine(), 5.0, 1e-4,
                    sensor=Sensor(**NOISY_VELOCITY, estimator="filtered", cutoff=100.0))  # fmt: skip
    assert not raw.diverged and not filt.diverged
    assert filt.metrics["u_total_variation"] < 0.7 * raw.metrics["u_total_variation"]


def test_a_seeded_noisy_run_repeats_bit_for_bit_and_another_seed_differs() -> None:
    def run(seed: int) -> mfsmc.SimulationResult:
        sensor = Sensor(noise_std=1e-6, seed=seed, measured_up_to=1, estimator="filtered", cutoff=300.0)
        return simulate(mfsmc.mck_nonlinear(), law(), Sine(), 1.0, 1e-4, sensor=sensor, settle=0.5)

    a, b, c = run(7), run(7), run(8)
    for name in ("x", "u", "s", "sdot"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert not np.array_equal(a.u, c.u)


def test_levant_differentiator_converges_on_a_known_signal() -> None:
    ts = 1e-4
    t = np.arange(40000) * ts
    f = np.sin(2 * t) + 0.5 * np.cos(t)
    # L = 50 bounds |f'''| <= 8.5 with room: the differentiator converges in finite time
    est = mfsmc.levant_differentiate(f, ts, order=2, L=50.0)
    late = t > 1.0
    np.testing.assert_allclose(est[late, 1], 2 * np.cos(2 * t[late]) - 0.5 * np.sin(t[late]), atol=2e-3)
    np.testing.assert_allclose(est[late, 2], -4 * np.sin(2 * t[late]) - 0.5 * np.cos(t[late]), atol=0.1)
    first = slice(0, int(0.05 / ts))
    assert np.abs(est[first, 1] - (2 * np.cos(2 * t[first]) - 0.5 * np.sin(t[first]))).max() > 0.1  # it had to converge
    # from a wrong start it still converges (finite time), and faster than the horizon
    est2 = mfsmc.levant_differentiate(f, ts, order=1, L=10.0, z0=[5.0, -3.0])
    assert abs(est2[-1, 1] - (2 * math.cos(2 * t[-1]) - 0.5 * math.sin(t[-1]))) < 2e-3


def _saturating_run(feedback: str) -> mfsmc.SimulationResult:
    # A push of -8 on the acceleration over 2 <= t < 2.5 needs |u| ~ 16 > 8: the actuator saturates.
    push = FunctionDisturbance(lambda t: np.where((t >= 2.0) & (t < 2.5), -8.0, 0.0))
    return simulate(mfsmc.mck_linear(), law(reaching_gain=5.0), Sine(), 8.0, 1e-4, settle=0.5, disturbance=push,
                    actuator=Actuator(limits=(-8.0, 8.0), feedback=feedback))  # fmt: skip


def test_with_limits_the_applied_input_fed_back_recovers_and_the_commanded_one_does_worse() -> None:
    applied, commanded = _saturating_run("applied"), _saturating_run("commanded")
    during = (applied.t > 2.1) & (applied.t < 2.5)
    assert np.all(np.abs(applied.u[during]) == 8.0)  # it did saturate
    after = applied.t >= 5.0  # 2.5 s after the push ended
    err_applied = np.abs(applied.error[after, 0]).max()
    err_commanded = np.abs(commanded.error[after, 0]).max()
    assert err_applied < 1e-6  # back on the reference
    assert err_commanded > 1.0  # still lost: the estimate wound up
    assert np.abs(commanded.u_commanded).max() > 1e3 * np.abs(applied.u_commanded).max()


def test_one_sample_computation_delay_applies_the_previous_command() -> None:
    r = simulate(mfsmc.mck_linear(), law(), Sine(), 0.05, 1e-4, computation_delay=1, settle=0.0)
    np.testing.assert_array_equal(r.u[1:], r.u_commanded[:-1])
    assert r.u[0] == 0.0


def test_rate_limit_and_lag() -> None:
    r = simulate(mfsmc.mck_linear(), ConstantInput(2, u=3.0), Sine(), 0.2, 1e-3, settle=0.0,
                 actuator=Actuator(rate_limit=10.0))  # fmt: skip
    np.testing.assert_allclose(r.u[:5], [0.01, 0.02, 0.03, 0.04, 0.05])
    assert np.all(np.abs(np.diff(r.u)) <= 10.0 * 1e-3 + 1e-15)
    # a first-order lag from 0 towards 3 with τ = 0.05: u(t) = 3(1 − e^{−t/τ}) at the samples
    tau = 0.05
    lag = simulate(mfsmc.mck_linear(), ConstantInput(2, u=3.0), Sine(), 0.2, 1e-3, settle=0.0, actuator=Actuator(lag=tau))
    np.testing.assert_allclose(lag.u, 3.0 * (1.0 - np.exp(-lag.t / tau)), atol=1e-12)


def test_a_lagged_input_and_a_disturbance_enter_the_integration_exactly() -> None:
    tau, x0 = 0.05, (0.2, -0.1)
    dist = SineDisturbance(0.7, frequency=3.0)
    r = simulate(mfsmc.mck_linear(), ConstantInput(2, u=2.0), Sine(), 1.0, 1e-2, x0=x0, substeps=5, settle=0.0,
                 actuator=Actuator(lag=tau), disturbance=dist)  # fmt: skip

    def rhs(t, y):
        u = 2.0 * (1.0 - math.exp(-t / tau))
        return [y[1], -(0.8 * y[1] + 2.0 * y[0]) / 2.0 + 0.5 * u + 0.7 * math.sin(2 * math.pi * 3.0 * t)]

    sol = solve_ivp(rhs, (0, 1.0), list(x0), t_eval=r.t, rtol=1e-12, atol=1e-14, method="DOP853")
    np.testing.assert_allclose(r.x[:, 0], sol.y[0], atol=1e-9)


def test_a_step_disturbance_is_rejected_by_the_law() -> None:
    r = simulate(mfsmc.mck_linear(), law(), Sine(), 4.0, 1e-4, disturbance=StepDisturbance(3.0, time=2.0))
    late = r.t > 2.5
    assert np.abs(r.error[late, 0]).max() < 1e-6


def test_sensor_delay_bias_and_quantisation_by_hand() -> None:
    # With ConstantInput the law ignores meas; watch what the law would read through a probe law.
    sensor = Sensor(delay_samples=2, bias=[0.5, 0.0], quantization=[0.25, 0.0])
    from mfsmc.sensors.steps import sensor_sense

    setup = sensor.resolve(1, 1e-3, np.array([0.0, 0.0]))
    out = np.zeros(2)
    noise = np.zeros(2)  # this sample's noise row
    seen = []
    for k, value in enumerate([0.1, 0.2, 0.3, 0.4, 0.5]):
        u = sensor_sense(setup.ps, setup.ss, k, np.array([value, 0.0]), 10.0 * k, noise, out)
        seen.append((float(out[0]), u))
    # k reads the sample of k − 2 (of 0 first), plus 0.5, rounded to 0.25
    assert seen == [(0.5, 0.0), (0.5, 0.0), (0.5, 0.0), (0.75, 10.0), (0.75, 20.0)]


def test_delayed_measurements_pair_with_the_input_of_their_time() -> None:
    # Measurements 3 samples old, each paired with the input that was acting when it was taken.
    r = simulate(mfsmc.mck_linear(), law(switching="boundary_layer"), Sine(), 5.0, 1e-4,
                 sensor=Sensor(delay_samples=3))  # fmt: skip
    ideal = simulate(mfsmc.mck_linear(), law(switching="boundary_layer"), Sine(), 5.0, 1e-4)
    assert not r.diverged and r.metrics["max_abs_error"][0] < 1e-3
    assert r.metrics["max_abs_error"][0] > ideal.metrics["max_abs_error"][0]  # the delay costs accuracy


def test_everything_at_once_compiled_equals_pure_python() -> None:
    kw = dict(
        sensor=Sensor(noise_std=[1e-6, 1e-5], seed=3, bias=[1e-6, 0.0], quantization=[1e-7, 0.0], delay_samples=1,
                      measured_up_to=0, estimator="filtered", cutoff=200.0),
        actuator=Actuator(limits=(-20.0, 20.0), rate_limit=2e4, lag=1e-3),
        disturbance=SineDisturbance(0.3, 1.0), computation_delay=1, settle=0.0,
    )  # fmt: skip
    plant, ctrl = mfsmc.first_order_nonlinear(), ModelFreeSMC(1, 20.0, 0.1, reaching_gain=20.0, switching="boundary_layer")
    fast = simulate(plant, ctrl, Sine(), 0.2, 1e-3, **kw)
    slow = simulate(plant, ctrl, Sine(), 0.2, 1e-3, compiled=False, **kw)
    np.testing.assert_allclose(fast.x, slow.x, rtol=1e-11, atol=1e-13)
    np.testing.assert_allclose(fast.u_commanded, slow.u_commanded, rtol=1e-11, atol=1e-12)


@pytest.mark.parametrize(
    ("make", "error", "match"),
    [
        (lambda: Sensor(delay_samples=-1), ValueError, r"delay_samples must be an integer >= 0, got -1"),
        (lambda: Sensor(measured_up_to=-2), ValueError, r"measured_up_to must be an integer >= 0"),
        (lambda: Sensor(estimator="kalman"), ValueError, r"estimator must be 'difference', 'filtered' or 'levant'"),
        (lambda: Sensor(estimator="filtered"), ValueError, r"estimator 'filtered' needs cutoff"),
        (lambda: Sensor(estimator="levant"), ValueError, r"estimator 'levant' needs L"),
        (lambda: Sensor(seed=1.5), TypeError, r"seed must be an int or a numpy.random.Generator"),
        (lambda: Actuator(limits=(1.0, -1.0)), ValueError, r"limits must have lo < hi"),
        (lambda: Actuator(rate_limit=0.0), ValueError, r"rate_limit must be > 0, got 0.0"),
        (lambda: Actuator(lag=-1.0), ValueError, r"lag must be >= 0, got -1.0"),
        (lambda: Actuator(feedback="both"), ValueError, r"feedback must be 'applied' or 'commanded'"),
        (lambda: SineDisturbance(1.0, frequency=0.0), ValueError, r"frequency must be > 0"),
        (lambda: mfsmc.BandLimitedNoise(std=-1.0, cutoff=5.0), ValueError, r"std must be >= 0"),
    ],
)
def test_new_parameters_are_validated(make, error: type, match: str) -> None:
    with pytest.raises(error, match=match):
        make()


def test_sensor_channel_counts_are_checked_against_the_plant() -> None:
    with pytest.raises(ValueError, match=r"noise_std must be one number or 3 \(one per channel x … x\^\(n\)\), got 2"):
        simulate(mfsmc.mck_linear(), law(), Sine(), 0.1, 1e-3, settle=0.0, sensor=Sensor(noise_std=[0.1, 0.2]))
    with pytest.raises(ValueError, match=r"measured_up_to must be <= the plant order 2, got 3"):
        simulate(mfsmc.mck_linear(), law(), Sine(), 0.1, 1e-3, settle=0.0, sensor=Sensor(measured_up_to=3))
    with pytest.raises(ValueError, match=r"computation_delay must be an integer >= 0, got -1"):
        simulate(mfsmc.mck_linear(), law(), Sine(), 0.1, 1e-3, settle=0.0, computation_delay=-1)


def test_band_limited_noise_is_seeded_and_has_its_std() -> None:
    a = mfsmc.BandLimitedNoise(0.2, cutoff=5.0, seed=1).table(1e-3, 20001, 1)
    b = mfsmc.BandLimitedNoise(0.2, cutoff=5.0, seed=1).table(1e-3, 20001, 1)
    np.testing.assert_array_equal(a, b)
    assert a.std() == pytest.approx(0.2, rel=1e-9)
    spectrum = np.abs(np.fft.rfft(a))
    freqs = np.fft.rfftfreq(a.shape[0], 0.5e-3)
    assert spectrum[freqs > 5.0].max() < 1e-9 * spectrum.max()
