"""A plant that is a simulator runs in the sampled loop of the compiled plants, sample for sample."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mfsmc import (
    UserFunctionError,
    PID,
    Actuator,
    ModelFreeSMC,
    Sensor,
    SimulatorPlant,
    Sine,
    StepDisturbance,
    mck_linear,
    simulate,
    two_link_arm,
)


class RK4(SimulatorPlant):
    """A compiled plant's equations, stepped in Python by the loop's RK4: the same numbers by another path."""

    def __init__(self, plant, with_highest: bool = True, can_set_state: bool = True) -> None:  # type: ignore[no-untyped-def]
        self.plant, self.with_highest, self.can_set_state = plant, with_highest, can_set_state
        self.order, self.name = plant.order, f"rk4 {plant.name}"

    def reset(self, x0):  # type: ignore[no-untyped-def]
        self.t, self.x = 0.0, np.zeros(self.state_size) if x0 is None else np.array(x0, dtype=float)

    def rates(self, t, x, u):  # type: ignore[no-untyped-def]
        out = np.empty_like(x)
        hd = np.atleast_1d(self.plant.derivative(t, x, u if self.channels > 1 else u[0]))
        for i, (o, n) in enumerate(zip(self.offsets, self.orders)):
            out[o : o + n - 1] = x[o + 1 : o + n]
            out[o + n - 1] = hd[i]
        return out

    def advance(self, u, ts):  # type: ignore[no-untyped-def]
        x, t, h = self.x, self.t, ts
        k1 = self.rates(t, x, u)
        k2 = self.rates(t + 0.5 * h, x + 0.5 * h * k1, u)
        k3 = self.rates(t + 0.5 * h, x + 0.5 * h * k2, u)
        k4 = self.rates(t + h, x + h * k3, u)
        self.x, self.t = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4), t + ts

    def measure(self):  # type: ignore[no-untyped-def]
        return self.x.copy()

    def highest(self, u):  # type: ignore[no-untyped-def]
        if not self.with_highest:
            return None
        return np.atleast_1d(self.plant.derivative(self.t, self.x, u if self.channels > 1 else u[0]))


LAW = ModelFreeSMC(2, lam=20.0, eta=0.1)


def test_a_simulator_of_a_compiled_plant_gives_its_run() -> None:
    ours = simulate(RK4(mck_linear()), LAW, Sine(), 2.0, 1e-3)
    compiled = simulate(mck_linear(), LAW, Sine(), 2.0, 1e-3)
    np.testing.assert_allclose(ours.x, compiled.x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ours.u, compiled.u, rtol=0, atol=1e-12)
    for name in ("s", "sdot", "phi", "w"):
        np.testing.assert_allclose(ours.terms[name], compiled.terms[name], rtol=0, atol=1e-9)
    assert ours.metrics["max_abs_error"] == pytest.approx(compiled.metrics["max_abs_error"], rel=1e-9)
    assert ours.metrics["sliding_condition"] == compiled.metrics["sliding_condition"]
    assert ours.info["compiled"] is False and ours.info["highest_derivative"] == "measured"


def test_a_simulator_of_many_channels_gives_the_arm_s_run() -> None:
    arm = two_link_arm()
    bbar = arm.B(0.0, np.array([0.0, 0.0, math.pi / 2, 0.0]))
    law = ModelFreeSMC(order=(2, 2), lam=20.0, eta=0.1, input_gain=bbar, u_limits=(-30.0, 30.0))
    refs = [Sine(0.5), Sine(0.5, offset=math.pi / 2)]
    ours = simulate(RK4(arm), law, refs, 1.0, 1e-3)
    compiled = simulate(arm, law, refs, 1.0, 1e-3)
    np.testing.assert_allclose(ours.x, compiled.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(ours.u, compiled.u, rtol=0, atol=1e-9)
    np.testing.assert_allclose(ours.metrics["max_abs_error"], compiled.metrics["max_abs_error"], rtol=1e-6)
    assert [c.info["channel"] for c in ours.channels] == [1, 2]


def test_without_its_highest_derivative_the_estimator_supplies_it() -> None:
    """Started at rest (x^(n)(0) = 0 is then no guess), the run is the compiled one with ẍ estimated alike."""
    ours = simulate(RK4(mck_linear(), with_highest=False), LAW, Sine(), 2.0, 1e-3, x0=(0.0, 0.0))
    compiled = simulate(mck_linear(), LAW, Sine(), 2.0, 1e-3, x0=(0.0, 0.0), sensor=Sensor(measured_up_to=1))
    np.testing.assert_allclose(ours.u, compiled.u, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ours.x[:, :2], compiled.x[:, :2], rtol=0, atol=1e-12)
    assert ours.info["highest_derivative"] == "estimated"
    with pytest.raises(ValueError, match="must estimate it"):
        simulate(RK4(mck_linear(), with_highest=False), LAW, Sine(), 0.1, 1e-3, sensor=Sensor(noise_std=1e-6, seed=1))


def test_actuator_limits_and_the_applied_input_fed_back_are_the_compiled_loop_s() -> None:
    act = Actuator(limits=(-2.0, 2.0), rate_limit=500.0, feedback="applied")
    pid = PID(200.0, 50.0, 20.0, derivative="difference")
    ours = simulate(RK4(mck_linear()), pid, Sine(), 1.0, 1e-3, actuator=act, computation_delay=1)
    compiled = simulate(mck_linear(), pid, Sine(), 1.0, 1e-3, actuator=act, computation_delay=1)
    assert np.abs(compiled.u).max() == pytest.approx(2.0)  # the limits bite
    np.testing.assert_allclose(ours.u, compiled.u, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ours.u_commanded, compiled.u_commanded, rtol=0, atol=1e-12)


def test_recording_every_kth_sample_keeps_the_metrics_of_all() -> None:
    full = simulate(RK4(mck_linear()), LAW, Sine(), 1.0, 1e-3)
    thin = simulate(RK4(mck_linear()), LAW, Sine(), 1.0, 1e-3, record_every=10)
    none = simulate(RK4(mck_linear()), LAW, Sine(), 1.0, 1e-3, record_every=0)
    assert len(thin.t) == 101 and np.array_equal(thin.t, full.t[::10]) and len(none.t) == 0
    for key in ("max_abs_error", "rms_error", "u_max", "u_total_variation", "sliding_condition"):
        assert thin.metrics[key] == pytest.approx(full.metrics[key], rel=1e-12) == none.metrics[key]


def test_a_simulator_that_cannot_set_its_state_starts_at_its_own() -> None:
    plant = RK4(mck_linear(), can_set_state=False)
    r = simulate(plant, LAW, Sine(), 0.5, 1e-3)
    assert r.x[0, :2].tolist() == [0.0, 0.0]  # its own initial state, not the reference's
    with pytest.raises(ValueError, match="x0 cannot be given"):
        simulate(plant, LAW, Sine(), 0.5, 1e-3, x0=(0.0, 0.0))


def test_a_diverging_simulator_stops_the_run() -> None:
    r = simulate(RK4(mck_linear()), ModelFreeSMC(2, lam=20.0, eta=0.1, input_gain=0.2), Sine(), 2.0, 1e-3, bound=1e3)
    assert r.diverged and r.t_diverged is not None and len(r.t) < 2001 and np.all(np.isfinite(r.x))


class Broken(RK4):
    def measure(self):  # type: ignore[no-untyped-def]
        return self.x[:1]


@pytest.mark.parametrize(("plant", "kwargs", "message"), [
    (Broken(mck_linear()), {}, "measure\\(\\) must return X, 2 values"),
    (RK4(mck_linear()), {"actuator": Actuator(lag=1e-3)}, "actuator lag must be 0"),
    (RK4(mck_linear()), {"disturbance": StepDisturbance(1.0, 0.1)}, "disturbance must be None"),
    (RK4(mck_linear()), {"substeps": 4}, "substeps must be 1"),
    (RK4(two_link_arm()), {}, "has channels of order \\(2, 2\\)"),
])  # fmt: skip
def test_bad_input_is_named(plant: SimulatorPlant, kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        simulate(plant, LAW, Sine(), 0.1, 1e-3, **kwargs)


class Faulty(RK4):
    def advance(self, u, ts):  # type: ignore[no-untyped-def]
        if self.t >= 0.05:
            raise RuntimeError("the simulator lost its licence")
        super().advance(u, ts)


def test_a_simulator_that_raises_is_named_with_the_time() -> None:
    with pytest.raises(UserFunctionError, match=r"Faulty.advance raised RuntimeError: the simulator lost its licence "
                                                      r"at t = 0.05 s") as caught:  # fmt: skip
        simulate(Faulty(mck_linear()), LAW, Sine(), 0.1, 1e-2)
    assert isinstance(caught.value.__cause__, RuntimeError)
