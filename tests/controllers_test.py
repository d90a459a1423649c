"""Contract tests over the laws: reset, sizes, the real-time object against the simulator."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import mfsmc
from mfsmc import ModelFreeSMC, Sine, SlotineSMC, simulate

finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False)


def _laws(order: int) -> list[mfsmc.SampledLaw]:
    laws: list[mfsmc.SampledLaw] = [
        ModelFreeSMC(order, 20.0, 0.1),
        ModelFreeSMC(order, 5.0, 0.2, K=1.0, switching="sat", phi=0.05, reaching_gain=3.0),
        ModelFreeSMC(order, 10.0, 0.1, switching="boundary_layer", phi=0.3, input_gain=2.0, u_limits=(-50, 50)),
    ]
    if order == 2:
        laws.append(mfsmc.slotine_li_example(switching="boundary_layer"))
    return laws


@given(order=st.integers(1, 4), data=st.data())
def test_finite_input_gives_finite_output(order: int, data: st.DataObject) -> None:
    for ctrl in _laws(order):
        for _ in range(5):
            meas = data.draw(st.lists(finite, min_size=order + 1, max_size=order + 1))
            ref = data.draw(st.lists(finite, min_size=order + 1, max_size=order + 1))
            u = ctrl.step(meas, ref, dt=1e-4)
            assert math.isfinite(u)
            assert all(math.isfinite(v) for v in ctrl.terms.values())


@given(order=st.integers(1, 4), data=st.data())
def test_reset_restores_the_exact_initial_behaviour(order: int, data: st.DataObject) -> None:
    seq = [
        (data.draw(st.lists(finite, min_size=order + 1, max_size=order + 1)),
         data.draw(st.lists(finite, min_size=order + 1, max_size=order + 1)))
        for _ in range(4)
    ]  # fmt: skip
    for ctrl in _laws(order):
        first = [ctrl.step(m, r, dt=1e-4) for m, r in seq]
        ctrl.reset()
        again = [ctrl.step(m, r, dt=1e-4) for m, r in seq]
        assert first == again  # bit for bit


def test_real_time_object_drives_the_plant_like_the_simulator() -> None:
    # Step the real-time controller by hand around an RK4 plant: the same law, the same numbers.
    plant, ts, steps = mfsmc.mck_nonlinear(), 1e-3, 400
    ctrl = ModelFreeSMC(2, 20.0, 0.1, switching="boundary_layer")
    ref = Sine()
    sim = simulate(plant, ctrl, ref, steps * ts, ts, settle=0.0, x0=(0.02, 1.0))
    x = np.array([0.02, 1.0])
    u_hold = 0.0

    def rhs(t: float, x: np.ndarray, u: float) -> np.ndarray:
        return np.array([x[1], plant.f(t, x) + plant.gain * u])

    for k in range(steps + 1):
        t = k * ts
        meas = (x[0], x[1], plant.f(t, x) + plant.gain * u_hold)
        u = ctrl.step(meas, ref.derivatives(t, 2), t=t, dt=ts)
        assert u == pytest.approx(sim.u[k], rel=1e-9, abs=1e-12)
        assert ctrl.s == pytest.approx(sim.s[k], rel=1e-9, abs=1e-13)
        k1 = rhs(t, x, u)
        k2 = rhs(t + ts / 2, x + ts / 2 * k1, u)
        k3 = rhs(t + ts / 2, x + ts / 2 * k2, u)
        k4 = rhs(t + ts, x + ts * k3, u)
        x = x + ts / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        u_hold = u


def test_parameters_have_the_documented_size_and_are_read_only() -> None:
    for order in (1, 2, 5):
        ctrl = ModelFreeSMC(order, 3.0, 0.1)
        p = ctrl.parameters
        assert p.shape == (mfsmc.controllers.law.P_COEF + order,)
        with pytest.raises(ValueError):
            p[0] = 1.0


def test_repr_echoes_the_arguments() -> None:
    ctrl = ModelFreeSMC(2, 20.0, 0.1, switching="sat", phi=0.1)
    assert repr(ctrl) == (
        "ModelFreeSMC(order=2, lam=20.0, eta=0.1, K=0.1, switching='sat', phi=0.1, reaching_gain=0.0, "
        "input_gain=1.0, u_limits=None)"
    )


def test_slotine_law_by_hand() -> None:
    # n = 2, λ = 20, η = 0.1; f̂ = −1.5ẋ²cos3x, F = 0.5ẋ²|cos3x|
    ctrl = mfsmc.slotine_li_example()
    x, xdot = 0.1, 0.5
    xd, xd1, xd2 = 0.2, 0.3, -0.4
    u = ctrl.step((x, xdot, 123.0), (xd, xd1, xd2))  # the law never reads x^(n)
    fhat = -1.5 * xdot**2 * math.cos(3 * x)
    k = 0.5 * xdot**2 * abs(math.cos(3 * x)) + 0.1
    s = (xdot - xd1) + 20 * (x - xd)
    expected = -fhat + xd2 - 20 * (xdot - xd1) - k * math.copysign(1.0, s)  # eq. 33
    assert u == pytest.approx(expected, rel=1e-14)


def test_slotine_boundary_layer_by_hand() -> None:
    ctrl = mfsmc.slotine_li_example(switching="boundary_layer")
    meas, ref = (0.0, 0.2, 0.0), (0.0, 0.2, 0.0)
    ctrl.step(meas, ref, dt=1e-3)
    kd = 0.5 * 0.2**2 + 0.1  # k(x_d)
    assert ctrl.terms.phidot == pytest.approx(-20 * (0.1 / 20) + kd)  # eq. 38
    assert ctrl.terms.w == 0.0  # s = 0


def test_user_supplied_slotine_model_for_a_first_order_plant() -> None:
    def fhat(t: float, x: np.ndarray) -> float:
        return -4.0 * x[0]

    def bound(t: float, x: np.ndarray) -> float:
        return 1.0 * abs(x[0])

    ctrl = SlotineSMC(1, fhat, bound, lam=10.0, eta=0.1)
    ts = 1e-4
    r = simulate(mfsmc.first_order_linear(a=5.0), ctrl, Sine(), 3.0, ts)
    # n = 1: s = x̃ and the sampled sign law chatters in a band of a few k·Ts, k = F + η ≤ 1.1 + 0.1
    assert not r.diverged and r.metrics["max_abs_error"][0] < 5 * 1.2 * ts


def test_a_copied_or_pickled_law_steps_a_memory_of_its_own() -> None:
    import copy
    import pickle

    from mfsmc.controllers.base import ARM_AFTER

    rng = np.random.default_rng(7)
    samples = [(tuple(rng.normal(size=3)), tuple(rng.normal(size=3))) for _ in range(3 * ARM_AFTER)]
    for make in (copy.copy, copy.deepcopy, lambda law: pickle.loads(pickle.dumps(law))):
        law = mfsmc.ModelFreeSMC(2, 20.0, 0.1, switching="boundary_layer")
        for meas, ref in samples[:ARM_AFTER + 1]:
            law.step(meas, ref, dt=1e-3)
        assert law._fast is not None  # armed: its machine code is bound to the law's own buffers
        twin = make(law)
        before = law._state.copy()
        for meas, ref in samples[ARM_AFTER + 1 :]:  # the copy arms again on the way, on its own buffers
            twin.step(meas, ref, dt=1e-3)
        assert twin._fast is not None
        np.testing.assert_array_equal(law._state, before)  # stepping the copy left the original alone
        for meas, ref in samples[ARM_AFTER + 1 :]:
            law.step(meas, ref, dt=1e-3)
        assert dict(twin.terms) == dict(law.terms)  # and the terms read the memory the fast path wrote
        assert twin.terms["s"] != before[mfsmc.controllers.law.S_S]


def test_the_fast_real_time_step_checks_as_the_slow_one_and_a_refused_sample_changes_nothing() -> None:
    import mfsmc
    from mfsmc.controllers.base import ARM_AFTER

    laws = [mfsmc.ModelFreeSMC(2, 20.0, 0.1, switching="boundary_layer"), mfsmc.PID(2.0, 1.0, 0.5),
            mfsmc.TDC(2, 20.0, reaching_gain=3.0), mfsmc.IntelligentPID(2, 1.5, 10.0, 1.0, 2.0)]  # fmt: skip
    rng = np.random.default_rng(5)
    samples = [(tuple(rng.normal(size=3)), tuple(rng.normal(size=3))) for _ in range(2 * ARM_AFTER)]
    for law in laws:
        twin = law.replace()
        for i, (meas, ref) in enumerate(samples):  # tuples, lists and arrays: the same numbers, slow then fast
            form = (tuple, list, np.array)[i % 3]
            assert law.step(form(meas), form(ref), t=0.1 * i, dt=1e-3) == twin.step(meas, ref, t=0.1 * i, dt=1e-3)
        assert law._fast is not None  # armed: the checks below go through the fast path first
        for bad, match in (((0.0, math.nan, 0.0), r"meas\[1\] must be finite"), ((0.0, 0.0), "length order \\+ 1 = 3"),
                           ((0.0, "x", 0.0), r"meas\[1\] must be a number")):  # fmt: skip
            before = law._state.copy()
            with pytest.raises((ValueError, TypeError), match=match):
                law.step(bad, (0.0, 0.0, 0.0), dt=1e-3)
            np.testing.assert_array_equal(law._state, before)  # a refused sample leaves the memory alone
        with pytest.raises(ValueError, match="dt must be a finite number > 0"):
            law.step((0.0,) * 3, (0.0,) * 3, dt=-1.0)


@pytest.mark.parametrize("make", [
    lambda: mfsmc.ModelFreeSMC(order=(2, 2), lam=20.0, eta=0.1, input_gain=np.array([[1.0, 0.2], [0.0, 2.0]])),
    lambda: mfsmc.ModelFreeSMC(order=2, lam=20.0, eta=0.1),
    lambda: mfsmc.TDC(order=2, lam=20.0, input_gain=2.0),
])  # fmt: skip
def test_no_array_of_a_law_can_be_edited_in_place_nor_an_attribute_deleted(make) -> None:  # type: ignore[no-untyped-def]
    import copy
    import pickle

    law = make()
    for twin in (law, copy.deepcopy(law), pickle.loads(pickle.dumps(law))):
        arrays = {k: v for k, v in vars(twin).items() if not k.startswith("_") and isinstance(v, np.ndarray)}
        for name, value in arrays.items():
            with pytest.raises(ValueError, match="read-only"):
                value.flat[0] = 5.0
        with pytest.raises(ValueError, match="read-only"):
            twin.parameters[0] = 5.0
        with pytest.raises(AttributeError, match="immutable"):
            del twin.lam


def test_a_law_keeps_the_input_gain_it_was_given_when_the_callers_array_changes() -> None:
    given = np.array([[1.0, 0.0], [0.0, 2.0]])
    law = mfsmc.ModelFreeSMC(order=(2, 2), lam=20.0, eta=0.1, input_gain=given)
    given[0, 0] = 5.0
    assert law.input_gain[0, 0] == 1.0 and law.replace(lam=10.0).input_gain[0, 0] == 1.0
    assert "5.0" not in repr(law)


def test_a_plants_parameters_and_input_matrix_cannot_be_edited_in_place() -> None:
    import pickle

    plant = mfsmc.mck_linear()
    with pytest.raises(TypeError, match=r"with_params\(m=...\)"):
        plant.params["m"] = 3.0
    with pytest.raises(TypeError):
        plant.params.update(m=3.0)
    assert pickle.loads(pickle.dumps(plant)).params == {"m": 2.0, "c": 0.8, "k": 2.0}
    assert plant.with_params(m=4.0).gain == 0.25
    many = mfsmc.Plant(order=(1, 1), drift=lambda t, x: (-x[0], -x[1]), gain=[[1.0, 0.5], [0.0, 1.0]])
    with pytest.raises(ValueError, match="read-only"):
        many.gain[0, 1] = 0.0
