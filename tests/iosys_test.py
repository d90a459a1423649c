"""python-control: its systems as plants, the laws as its systems, the runs as its responses."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mfsmc import (
    PID,
    TDC,
    ConstantInput,
    ModelFreeSMC,
    PerChannel,
    Plant,
    Sensor,
    Sine,
    mck_linear,
    mck_nonlinear,
    simulate,
)

control = pytest.importorskip("control")

MCK = control.ss([[0.0, 1.0], [-1.0, -0.4]], [[0.0], [0.5]], [[1.0, 0.0]], [[0.0]], name="mck")  # 2ẍ + 0.8ẋ + 2x = u
LAW = ModelFreeSMC(2, lam=20.0, eta=0.1)


def test_a_state_space_plant_is_the_compiled_plant_it_writes() -> None:
    plant = Plant.from_iosys(MCK)
    assert plant.order == 2 and plant.gain.tolist() == [[0.5]]
    ours = simulate(plant, LAW, Sine(), 3.0, 1e-3)
    compiled = simulate(mck_linear(), LAW, Sine(), 3.0, 1e-3)  # RK4 against the exact step: both within 1e-12
    np.testing.assert_allclose(ours.x, compiled.x, rtol=0, atol=1e-11)
    np.testing.assert_allclose(ours.u, compiled.u, rtol=0, atol=1e-11)


@pytest.mark.parametrize("tf", [([2.0], [1.0, 3.0, 2.0]), ([1.0, 2.0], [1.0, 3.0, 1.0]), ([3.0], [1.0, 0.0, 0.0, 0.0])],
                         ids=["degree-2", "with-a-zero", "triple-integrator"])  # fmt: skip
def test_a_state_space_plant_under_a_held_input_is_python_control_s_own_response(tf: tuple) -> None:
    """Other coordinates, a zero (internal dynamics of relative degree 1), a pure chain: forced_response agrees."""
    sys = control.ss(control.tf(*tf))
    plant = Plant.from_iosys(sys)
    n = plant.order
    assert n == len(tf[1]) - len(tf[0])
    r = simulate(plant, ConstantInput(n, 1.0), Sine(), 3.0, 1e-3, x0=(0.0,) * n)
    theirs = control.forced_response(sys, r.t, np.ones_like(r.t))
    np.testing.assert_allclose(r.x[:, 0], theirs.outputs, rtol=0, atol=1e-11 * max(1.0, np.abs(theirs.outputs).max()))
    # the highest derivative under the input: y^(n) = C·A^n·x + C·A^(n−1)·B·u, against the response's own slope
    slope = np.gradient(r.x[:, n - 1], r.t)
    assert np.abs(slope[5:-5] - r.x[5:-5, n]).max() < 1e-3 * max(1.0, np.abs(r.x[:, n]).max())


def test_a_state_space_plant_of_two_channels() -> None:
    """Two masses coupled by a spring, each forced: (2, 2) channels with a full B, as a drift function would write it."""
    k, c = 3.0, 0.2
    A = np.array([[0, 1, 0, 0], [-2 * k, -c, k, 0], [0, 0, 0, 1], [k, 0, -k, -c]], dtype=float)
    B = np.array([[0, 0], [1.0, 0.3], [0, 0], [0.2, 0.5]])
    sys = control.ss(A, B, [[1, 0, 0, 0], [0, 0, 1, 0]], np.zeros((2, 2)))
    plant = Plant.from_iosys(sys)
    assert plant.order == (2, 2) and np.array_equal(plant.gain, B[[1, 3]])

    def drift(t, x):  # type: ignore[no-untyped-def]
        return (-2 * k * x[0] - c * x[1] + k * x[2], k * x[0] - k * x[2] - c * x[3])

    written = Plant(order=(2, 2), drift=drift, gain=B[[1, 3]].tolist())
    law = ModelFreeSMC(order=(2, 2), lam=15.0, eta=0.1, input_gain=B[[1, 3]])
    refs = [Sine(0.2), Sine(0.1, omega=2.0)]
    ours, compiled = simulate(plant, law, refs, 2.0, 1e-3), simulate(written, law, refs, 2.0, 1e-3)
    np.testing.assert_allclose(ours.x, compiled.x, rtol=0, atol=1e-10)
    np.testing.assert_allclose(ours.u, compiled.u, rtol=0, atol=1e-10)


def test_a_nonlinear_io_system_is_its_drift_function() -> None:
    """Its highest derivative estimated, as the compiled plant's is with the same sensor (from rest)."""

    def update(t, x, u, params):  # type: ignore[no-untyped-def]
        return [x[1], (-0.8 * x[1] * x[1] - 2.0 * x[0] + u[0]) / 2.0]

    sys = control.nlsys(update, None, inputs=1, states=2, outputs=2, name="mck-nonlinear")
    plant = Plant.from_iosys(sys, order=2, substeps=1)
    ours = simulate(plant, LAW, Sine(), 2.0, 1e-3, x0=(0.0, 0.0))
    compiled = simulate(mck_nonlinear(), LAW, Sine(), 2.0, 1e-3, x0=(0.0, 0.0), sensor=Sensor(measured_up_to=1))
    np.testing.assert_allclose(ours.u, compiled.u, rtol=0, atol=1e-10)
    np.testing.assert_allclose(ours.x[:, :2], compiled.x[:, :2], rtol=0, atol=1e-12)
    assert ours.info["highest_derivative"] == "estimated"


def test_a_nonlinear_io_system_with_other_outputs_starts_at_its_initial_state() -> None:
    def update(t, x, u, params):  # type: ignore[no-untyped-def]
        return [x[1], -x[0] + u[0]]

    def output(t, x, u, params):  # type: ignore[no-untyped-def]
        return [2.0 * x[0], 2.0 * x[1]]  # y = 2q: the outputs are not the states

    sys = control.nlsys(update, output, inputs=1, states=2, outputs=2)
    plant = Plant.from_iosys(sys, order=2, initial_state=[0.5, 0.0])
    r = simulate(plant, LAW, Sine(), 0.5, 1e-3)
    assert r.x[0, :2].tolist() == [1.0, 0.0]
    with pytest.raises(ValueError, match="x0 cannot be given"):
        simulate(plant, LAW, Sine(), 0.5, 1e-3, x0=(0.0, 0.0))


@pytest.mark.parametrize("law", [ModelFreeSMC(2, 20.0, 0.1, switching="boundary_layer"), TDC(2, 20.0, 5.0, 0.5),
                                 PID(40.0, 5.0, 8.0, derivative="difference")], ids=["model_free-bl", "tdc", "pid"])  # fmt: skip
def test_a_law_as_a_discrete_io_system_steps_as_the_law(law) -> None:  # type: ignore[no-untyped-def]
    r = simulate(mck_linear(), law, Sine(), 0.5, 1e-3)
    samples = np.hstack([r.x, r.x_d]).T  # the run's measurements and references, as the system's inputs
    sys = law.to_nlsys(1e-3)
    theirs = control.input_output_response(sys, r.t, samples, initial_state=law.initial_state())
    fresh = law.replace()
    ours = [fresh.step(samples[: 3, k], samples[3:, k], t=r.t[k], dt=1e-3) for k in range(len(r.t))]
    np.testing.assert_allclose(theirs.outputs[0], ours, rtol=0, atol=1e-12)
    assert sys.state_labels == list(law.kind.memory.names)


def test_a_law_of_many_channels_as_a_discrete_io_system() -> None:
    law = PerChannel([PID(4.0, order=1), PID(9.0, 1.0, order=1)])
    sys = law.to_nlsys(0.01, name="pids")
    assert sys.input_labels == ["x0_1", "x1_1", "x0_2", "x1_2", "xd0_1", "xd1_1", "xd0_2", "xd1_2"]
    assert sys.output_labels == ["u_1", "u_2"] and sys.name == "pids"
    u = np.zeros((8, 3))
    u[0], u[2] = 0.1, -0.2
    out = control.input_output_response(sys, np.array([0.0, 0.01, 0.02]), u, initial_state=law.initial_state()).outputs
    np.testing.assert_allclose(out[0], [-0.4] * 3, rtol=0, atol=1e-15)
    np.testing.assert_allclose(out[1], [1.8 + 0.002 * (k + 1) for k in range(3)], rtol=0, atol=1e-12)  # P + the integral


def test_a_run_as_a_time_response_with_named_signals() -> None:
    r = simulate(mck_linear(), LAW, Sine(), 0.2, 1e-3)
    resp = r.to_timeresponse()
    assert resp.input_labels == ["u"] and resp.output_labels == ["x0", "x1", "x2", "xd0", "xd1", "xd2", "u_cmd", "s",
                                                                 "sdot", "phi", "w"]  # fmt: skip
    np.testing.assert_array_equal(resp.time, r.t)
    np.testing.assert_array_equal(resp.outputs[resp.output_labels.index("x1")], r.x[:, 1])
    np.testing.assert_array_equal(resp.inputs[0], r.u)
    arm = simulate(Plant.from_iosys(control.ss(np.zeros((2, 2)), np.eye(2), np.eye(2), np.zeros((2, 2)))),
                   PerChannel([PID(4.0, order=1), PID(9.0, order=1)]), [Sine(), Sine(math.pi)], 0.1, 1e-3)  # fmt: skip
    assert arm.to_timeresponse().input_labels == ["u_1", "u_2"]


@pytest.mark.parametrize(("sys", "kwargs", "message"), [
    (control.ss(MCK.A, MCK.B, MCK.C, MCK.D, dt=0.01), {}, "continuous-time"),
    (control.ss(MCK.A, MCK.B, MCK.C, [[1.0]]), {}, "no feedthrough"),
    (control.ss(MCK.A, MCK.B, np.eye(2), np.zeros((2, 1))), {}, "as many outputs as inputs"),
    (MCK, {"order": 1}, "differs from the relative degrees"),
    (control.nlsys(lambda t, x, u, p: -x, None, inputs=1, states=2, outputs=2), {}, "order is required"),
    (control.nlsys(lambda t, x, u, p: -x, None, inputs=1, states=2, outputs=2), {"order": 1}, "outputs must be X"),
])  # fmt: skip
def test_bad_systems_are_named(sys, kwargs: dict, message: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ValueError, match=message):
        Plant.from_iosys(sys, **kwargs)


def test_what_is_not_a_system_is_refused() -> None:
    with pytest.raises(TypeError, match="python-control StateSpace or NonlinearIOSystem"):
        Plant.from_iosys(mck_linear())
