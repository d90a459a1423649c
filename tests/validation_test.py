"""Bad input gets a clear error naming the parameter, the value and what is allowed."""

from __future__ import annotations

import math

import numpy as np
import pytest

import mfsmc
from mfsmc import ModelFreeSMC, Plant, Sine, SlotineSMC, simulate


def f1(t: float, x: np.ndarray) -> float:
    return -x[0]


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"order": 0}, ValueError, r"order must be an integer >= 1, got 0"),
        ({"order": 2.0}, TypeError, r"order must be an integer >= 1, got 2.0"),
        ({"order": True}, TypeError, r"order must be an integer"),
        ({"lam": 0.0}, ValueError, r"lam must be > 0, got 0.0"),
        ({"lam": -1}, ValueError, r"lam must be > 0, got -1"),
        ({"lam": math.nan}, ValueError, r"lam must be finite"),
        ({"eta": 0.0}, ValueError, r"eta must be > 0, got 0.0"),
        ({"K": 0.05}, ValueError, r"K must be >= eta = 0.1 \(the proof needs K >= eta\), got 0.05"),
        ({"switching": "tanh"}, ValueError, r"switching must be one of \('sign', 'sat', 'boundary_layer', 'super_twisting'\).*'tanh'"),
        ({"switching": "sat"}, ValueError, r"phi is required for switching='sat'"),
        ({"switching": "sat", "phi": 0.0}, ValueError, r"phi must be > 0, got 0.0"),
        ({"switching": "boundary_layer", "phi": -0.1}, ValueError, r"phi must be > 0, got -0.1"),
        ({"input_gain": 0.0}, ValueError, r"input_gain must be > 0, got 0.0"),
        ({"u_limits": (1.0, 1.0)}, ValueError, r"u_limits must have lo < hi, got \(1.0, 1.0\)"),
        ({"u_limits": (2.0, -2.0)}, ValueError, r"u_limits must have lo < hi"),
        ({"u_limits": 5.0}, TypeError, r"u_limits must be a pair \(lo, hi\)"),
        ({"reaching_gain": -1.0}, ValueError, r"reaching_gain must be >= 0, got -1.0"),
    ],
)
def test_model_free_constructor_rejects(kwargs: dict, error: type, match: str) -> None:
    args = {"order": 2, "lam": 20.0, "eta": 0.1} | kwargs
    with pytest.raises(error, match=match):
        ModelFreeSMC(**args)


def test_phi_with_sign_is_rejected() -> None:
    with pytest.raises(ValueError, match=r"phi applies to 'sat' and 'boundary_layer', not to 'sign'"):
        ModelFreeSMC(2, 20.0, 0.1, phi=0.1)


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"ts": 0.0}, ValueError, r"ts must be > 0, got 0.0"),
        ({"ts": -1e-4}, ValueError, r"ts must be > 0"),
        ({"t_final": 0.0}, ValueError, r"t_final must be > 0, got 0.0"),
        ({"t_final": 1e-5}, ValueError, r"t_final must be >= ts = 0.0001, got 1e-05"),
        ({"x0": (0.0,)}, ValueError, r"x0 must have length 2, got shape \(1,\)"),
        ({"x0": (0.0, math.inf)}, ValueError, r"x0 must be finite"),
        ({"x0": "ab"}, TypeError, r"x0 must be a sequence of 2 numbers"),
        ({"substeps": 0}, ValueError, r"substeps must be an integer >= 1, got 0"),
        ({"settle": 5.0}, ValueError, r"settle must be in \[0, t_final = 1.0\)"),
        ({"settle": -1.0}, ValueError, r"settle must be in \[0"),
    ],
)
def test_simulate_rejects(kwargs: dict, error: type, match: str) -> None:
    args = {"t_final": 1.0, "ts": 1e-4, "settle": 0.5} | kwargs
    with pytest.raises(error, match=match):
        simulate(mfsmc.mck_linear(), ModelFreeSMC(2, 20.0, 0.1), Sine(), **args)


def test_plant_and_controller_of_different_order() -> None:
    with pytest.raises(ValueError, match=r"plant order 1 and controller order 2 differ"):
        simulate(mfsmc.first_order_linear(), ModelFreeSMC(2, 20.0, 0.1), Sine(), 1.0, 1e-4, settle=0.0)


def test_simulate_rejects_wrong_kinds_of_object() -> None:
    with pytest.raises(TypeError, match=r"plant must be an mfsmc.Plant"):
        simulate(f1, ModelFreeSMC(1, 20.0, 0.1), Sine(), 1.0, 1e-4)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=r"reference must be an mfsmc reference"):
        simulate(Plant(1, f1), ModelFreeSMC(1, 20.0, 0.1), lambda t: t, 1.0, 1e-4)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("meas", "ref", "error", "match"),
    [
        ((0.0, 0.0), (0.0, 0.0, 0.0), ValueError, r"meas must have length order \+ 1 = 3, got 2"),
        ((0.0, 0.0, 0.0), (0.0,), ValueError, r"ref must have length order \+ 1 = 3, got 1"),
        ((0.0, math.nan, 0.0), (0.0, 0.0, 0.0), ValueError, r"meas\[1\] must be finite, got nan"),
        ((0.0, 0.0, 0.0), (0.0, 0.0, math.inf), ValueError, r"ref\[2\] must be finite, got inf"),
        ((0.0, "x", 0.0), (0.0, 0.0, 0.0), TypeError, r"meas\[1\] must be a number, got 'x'"),
        (5.0, (0.0, 0.0, 0.0), TypeError, r"meas must be a sequence of 3 numbers"),
    ],
)
def test_step_rejects(meas: object, ref: object, error: type, match: str) -> None:
    ctrl = ModelFreeSMC(2, 20.0, 0.1)
    with pytest.raises(error, match=match):
        ctrl.step(meas, ref)  # type: ignore[arg-type]
    assert ctrl.terms.u == 0.0  # a rejected step changes nothing


def test_boundary_layer_step_needs_dt() -> None:
    ctrl = ModelFreeSMC(1, 20.0, 0.1, switching="boundary_layer")
    with pytest.raises(ValueError, match=r"dt is required by switching='boundary_layer'"):
        ctrl.step((0.0, 0.0), (0.0, 0.0))
    with pytest.raises(ValueError, match=r"dt must be a finite number > 0, got -1"):
        ctrl.step((0.0, 0.0), (0.0, 0.0), dt=-1)


@pytest.mark.parametrize(
    ("args", "error", "match"),
    [
        ((2, 5), TypeError, r"drift must be a function drift\(t, x\) -> float"),
        ((2, lambda t: t), TypeError, r"drift must take \(t, x\) or \(t, x, p\), got a function of 1 arguments"),
        ((2, f1, 0.0), ValueError, r"gain must be > 0, got 0.0"),
        ((0, f1), ValueError, r"order must be an integer >= 1"),
        ((2, lambda t, x, u: -x[0] + u), TypeError, r"drift takes a third argument 'u', but the drift is the dynamics "
                                                     r"without the input: write drift\(t, x\) and give b as gain"),
        ((2, lambda t, x, q: -q[0] * x[0]), TypeError, r"drift takes a third argument 'q', the plant's parameters p, "
                                                        r"but no params were given"),
    ],
)
def test_plant_rejects(args: tuple, error: type, match: str) -> None:
    with pytest.raises(error, match=match):
        Plant(*args)


def test_params_need_a_three_argument_drift() -> None:
    with pytest.raises(TypeError, match=r"params given, but drift takes no third argument p"):
        Plant(1, f1, params={"a": 1.0})


def test_builtin_plant_rejects_unknown_names() -> None:
    with pytest.raises(ValueError, match=r"unknown plant 'mck'; built-in plants are"):
        mfsmc.builtin_plant("mck")
    with pytest.raises(ValueError, match=r"unknown parameter\(s\) \['mass'\] for plant 'mck-linear'"):
        mfsmc.builtin_plant("mck-linear", mass=3.0)
    with pytest.raises(ValueError, match=r"m must be > 0, got 0.0"):
        mfsmc.mck_linear(m=0.0)


def test_a_drift_returning_no_number_is_rejected() -> None:
    plant = Plant(1, lambda t, x: (x[0], x[0]))
    with pytest.raises(TypeError, match=r"drift of plant '<lambda>' must return a real number, got tuple"):
        simulate(plant, ModelFreeSMC(1, 20.0, 0.1), Sine(), 0.1, 1e-3, settle=0.0)


def test_slotine_rejects() -> None:
    with pytest.raises(TypeError, match=r"fhat must be a function"):
        SlotineSMC(2, 1.0, f1, lam=1.0, eta=0.1)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"lam must be > 0"):
        SlotineSMC(2, f1, f1, lam=0.0, eta=0.1)


def test_reference_rejects() -> None:
    with pytest.raises(ValueError, match=r"omega must be > 0, got 0.0"):
        Sine(omega=0.0)
    with pytest.raises(ValueError, match=r"t1 must be > t0 = 1.0, got 1.0"):
        mfsmc.SmoothStep(t0=1.0, t1=1.0)
    with pytest.raises(ValueError, match=r"must return at least order \+ 1 = 3 derivatives"):
        mfsmc.FunctionReference(lambda t: (t, 1.0 + 0 * t)).table(1e-3, 10, 2)


def test_an_order_whose_surface_overflows_is_refused_at_construction() -> None:
    with pytest.raises(ValueError, match=r"order = 300 with lam = 20.0: the sliding surface's coefficients .* exceed"):
        ModelFreeSMC(order=300, lam=20.0, eta=0.1)
    assert ModelFreeSMC(order=30, lam=20.0, eta=0.1).step([0.0] * 31, [0.0] * 31) == 0.0


def test_the_default_settle_fits_any_horizon() -> None:
    r = simulate(mfsmc.mck_linear(), ModelFreeSMC(2, 20.0, 0.1), mfsmc.Sine(), t_final=1.0, ts=1e-3)
    assert r.settle == 0.5 and r.info["settle"] == 0.5 and r.metrics["max_abs_error"][0] is not None
    assert simulate(mfsmc.mck_linear(), ModelFreeSMC(2, 20.0, 0.1), mfsmc.Sine(), 3.0, 1e-3).settle == 1.0
