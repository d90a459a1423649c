"""b̄ from an experiment: estimate_input_gain on plants it was not written for, with noise."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

import mfsmc
from mfsmc.tuning import estimate_input_gain


def _experiment(plant, bbar: float, seed: int, noise: float, delay: int):  # type: ignore[no-untyped-def]
    """A closed-loop run with a rough b̄, recorded as a loop measures it: (u, y_n with noise)."""
    n = plant.order
    ctrl = mfsmc.ModelFreeSMC(n, 10.0, 0.5, K=1.0, input_gain=bbar)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", mfsmc.TDEStabilityWarning)
        r = mfsmc.simulate(plant, ctrl, mfsmc.Sine(0.5), 1.0, 1e-3, settle=0.0)
    assert not r.diverged
    u = r.u
    if delay == 0:
        y = r.x[:, n]  # x^(n) at t_k⁺, under u_k
    else:  # what a sensor reads at t_k: x^(n) under u_{k-1}
        y = r.x[:, n] - plant.gain * (u - np.concatenate([[0.0], u[:-1]]))
    rng = np.random.default_rng(seed)
    steps = np.abs(np.diff(u))
    return u, y + noise * np.median(steps[steps > 0]) * abs(plant.gain) * rng.standard_normal(len(y))


def _cubic_drift(t: float, x: np.ndarray) -> float:
    return -3.0 * x[0] ** 3 - 0.5 * x[1] * abs(x[1]) + math.sin(2.0 * t)


@pytest.mark.parametrize(
    ("plant", "bbar"),
    [
        (mfsmc.mck_nonlinear(), 1.0),
        (mfsmc.slotine(), 1.5),
        (mfsmc.first_order_nonlinear(), 0.7),
        (mfsmc.builtin_plant("third-order", b=2.5), 3.0),
        (mfsmc.Plant(2, _cubic_drift, gain=3.7, name="cubic, driven"), 2.0),
    ],
)
@pytest.mark.parametrize("delay", [0, 1])
def test_the_gain_is_recovered_within_5_percent_with_noise(plant, bbar: float, delay: int) -> None:  # type: ignore[no-untyped-def]
    u, y = _experiment(plant, bbar, seed=7, noise=0.05, delay=delay)
    est = estimate_input_gain(u, y, delay=delay)
    assert est.gain == pytest.approx(plant.gain, rel=0.05)
    assert est.steps > 100 and est.spread[0] <= est.gain <= est.spread[1]


def test_without_noise_a_square_wave_gives_b_to_second_order_in_ts() -> None:
    # A hand-made record: ẍ = −2x − 0.4ẋ + b·u under a square wave, integrated finely, sampled at Ts.
    b, ts, fine = 0.5, 1e-3, 50
    u = np.repeat(np.tile([1.0, -1.0], 10), 50)
    x, v, y = 0.0, 0.0, []
    for k, uk in enumerate(u):
        y.append(-2.0 * x - 0.4 * v + b * (u[k - 1] if k else 0.0))  # measured under the previous input
        h = ts / fine
        for _ in range(fine):
            a = -2.0 * x - 0.4 * v + b * uk
            x, v = x + h * v + 0.5 * h * h * a, v + h * a
    est = estimate_input_gain(u, np.array(y))
    assert est.steps == 19
    # The drift's own change is taken out by the neighbouring differences; what remains is the input's
    # effect on the drift's rate over the sample: ∂f/∂ẋ·b·Δu·Ts/2 = −0.4·Ts/2 of b.
    assert est.gain == pytest.approx(b * (1.0 - 0.4 * ts / 2.0), rel=2e-5)
    lo, hi = est.input_gain_range
    assert lo == pytest.approx(est.spread[1] / 1.75) and hi == pytest.approx(est.spread[0] / 0.25)


def test_the_b_bar_range_keeps_the_tde_condition_with_its_margin() -> None:
    u = np.repeat([0.0, 1.0, -1.0, 2.0, 0.0], 10)
    y = np.concatenate([[0.0], 2.0 * u[:-1]])
    est = estimate_input_gain(u, y, margin=0.5)
    lo, hi = est.input_gain_range
    assert (lo, hi) == pytest.approx((2.0 / 1.5, 2.0 / 0.5))
    for bbar in (lo, hi, 0.5 * (lo + hi)):
        assert mfsmc.tde_margin(est.gain, input_gain=bbar).margin >= 0.5 - 1e-12
    flipped = estimate_input_gain(u, -y)
    assert flipped.gain == -2.0 and flipped.input_gain_range == pytest.approx((-2.0 / 0.25, -2.0 / 1.75))


def test_the_arms_input_matrix_from_one_excitation_per_joint() -> None:
    arm = mfsmc.two_link_arm()
    samples, ts = 400, 1e-3
    X = np.array([[0.0, 0.0, 0.5 + 0.2 * k * ts, 0.2] for k in range(samples)])  # a slow motion of the elbow
    U = np.zeros((samples, 2))
    U[50:100, 0], U[100:150, 0], U[250:300, 1], U[300:350, 1] = 1.0, -1.0, 2.0, -2.0
    rng = np.random.default_rng(3)
    Y = np.array([np.asarray(arm.f(k * ts, X[k])) + arm.B(k * ts, X[k]) @ U[k - 1 if k else 0] for k in range(samples)])
    Y += 1e-4 * rng.standard_normal(Y.shape)
    est = estimate_input_gain(U, Y)
    truth = arm.B(0.0, X[samples // 2])
    np.testing.assert_allclose(est.gain, truth, rtol=0.05, atol=0.02 * np.abs(truth).max())
    assert est.steps.tolist() == [3, 3] and est.input_gain_range is None
    proposal = est.propose("full")
    assert proposal.stable and proposal.spectral_radius < 0.5


@pytest.mark.parametrize(
    ("args", "kwargs", "match"),
    [
        (([0.0, 1.0, 1.0], [0.0, 1.0]), {}, r"u and y_n must be arrays of one shape"),
        (([0.0, 1.0, np.nan], [0.0, 1.0, 1.0]), {}, r"u and y_n must be finite"),
        (([0.0, 1.0, 1.0], [0.0, 1.0, 1.0]), {"delay": 2}, r"delay must be 0 \(y_n\[k\] under u\[k\]\) or 1"),
        (([0.0, 1.0, 1.0], [0.0, 1.0, 1.0]), {"margin": 1.0}, r"margin must be in \(0, 1\), got 1.0"),
        (([0.0, 1.0, 1.0], [0.0, 1.0, 1.0]), {"min_step": 0.0}, r"min_step must be > 0, got 0.0"),
        (([1.0, 1.0, 1.0, 1.0], [0.0, 1.0, 1.0, 2.0]), {}, r"u never steps"),
        ((np.ones((5, 2)) * np.arange(5)[:, None], np.zeros((5, 2))), {}, r"input 0 never steps .* with the others held"),
    ],
)
def test_bad_experiments_are_named(args, kwargs, match: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ValueError, match=match):
        estimate_input_gain(*args, **kwargs)
