"""The model-free law against steps computed by hand (docs/method.md §1, thesis eq. 40–56)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mfsmc import ModelFreeSMC
from mfsmc._jit import pure_python
from mfsmc.controllers import law


def test_first_order_sign_two_steps_by_hand() -> None:
    # n = 1: s = x̃, ṡ = x̃'. k_s = λ = 20, K = η = 0.1, b̄ = 1.
    ctrl = ModelFreeSMC(1, lam=20.0, eta=0.1, reaching_gain=20.0)
    # k = 0: x = 0.1, ẋ = 0.5, x_d = 0, ẋ_d = 0.2 -> s = 0.1, ṡ = 0.3
    # u0 = 0 − (0.3 + 20·0.1 + 0.1·1) = −2.4
    assert ctrl.step((0.1, 0.5), (0.0, 0.2)) == pytest.approx(-2.4, abs=1e-15)
    # k = 1: x = −0.05, ẋ = 1.0, x_d = 0.01, ẋ_d = 0.3 -> s = −0.06, ṡ = 0.7
    # u1 = −2.4 − (0.7 + 20·(−0.06) + 0.1·(−1)) = −2.4 − (−0.6) = −1.8
    assert ctrl.step((-0.05, 1.0), (0.01, 0.3)) == pytest.approx(-1.8, abs=1e-15)
    terms = ctrl.terms
    assert terms.s == pytest.approx(-0.06)
    assert terms.sdot == pytest.approx(0.7)
    assert terms.w == pytest.approx(-0.1)


def test_second_order_sign_by_hand_with_input_gain() -> None:
    # n = 2: s = x̃' + λx̃, ṡ = x̃'' + λx̃'. λ = 2, K = 0.5, η = 0.1, k_s = 0, b̄ = 2.
    ctrl = ModelFreeSMC(2, lam=2.0, eta=0.1, K=0.5, input_gain=2.0)
    meas, ref = (1.0, 0.5, -1.0), (0.5, 0.0, 0.0)
    # x̃ = (0.5, 0.5, −1): s = 0.5 + 2·0.5 = 1.5, ṡ = −1 + 2·0.5 = 0
    # u = 0 − (0 + 0 + 0.5)/2 = −0.25
    assert ctrl.step(meas, ref) == pytest.approx(-0.25, abs=1e-15)
    assert ctrl.s == pytest.approx(1.5)
    assert ctrl.sdot == pytest.approx(0.0)
    # second step from u_{k-1} = −0.25; x̃ = (0, −0.1, 0.3): s = −0.1, ṡ = 0.3 − 0.2 = 0.1
    # u = −0.25 − (0.1 − 0.5)/2 = −0.05
    assert ctrl.step((0.0, -0.1, 0.3), (0.0, 0.0, 0.0)) == pytest.approx(-0.05, abs=1e-15)


def test_third_order_surface_and_saturation_by_hand() -> None:
    # n = 3, λ = 3: s = x̃'' + 6x̃' + 9x̃, ṡ = x̃''' + 6x̃'' + 9x̃'.
    ctrl = ModelFreeSMC(3, lam=3.0, eta=0.2, K=0.4, switching="sat", phi=0.5, reaching_gain=1.0)
    meas = (0.01, 0.02, 0.03, 0.04)
    ref = (0.0, 0.0, 0.0, 0.0)
    s = 0.03 + 6 * 0.02 + 9 * 0.01  # 0.24
    sdot = 0.04 + 6 * 0.03 + 9 * 0.02  # 0.40
    w = 0.4 * (s / 0.5)  # inside the layer
    u = ctrl.step(meas, ref)
    assert ctrl.s == pytest.approx(s, rel=1e-14)
    assert ctrl.sdot == pytest.approx(sdot, rel=1e-14)
    assert u == pytest.approx(-(sdot + 1.0 * s + w), rel=1e-14)
    # outside the layer sat = sgn: w = K
    ctrl.reset()
    ctrl.step((1.0, 0.0, 0.0, 0.0), ref)
    assert ctrl.terms.w == pytest.approx(0.4)


def test_sgn_of_zero_is_zero() -> None:
    ctrl = ModelFreeSMC(2, lam=20.0, eta=0.1)
    assert ctrl.step((1.0, 2.0, 3.0), (1.0, 2.0, 3.0)) == 0.0
    assert ctrl.terms.w == 0.0


def test_boundary_layer_moves_by_the_exact_layer_solution() -> None:
    lam, eta, dt = 20.0, 0.1, 1e-3
    ctrl = ModelFreeSMC(1, lam=lam, eta=eta, switching="boundary_layer", phi=0.05)
    ctrl.step((0.001, 0.0), (0.0, 0.0), dt=dt)
    t0 = ctrl.terms
    assert t0.phi == 0.05
    assert t0.phidot == pytest.approx(-lam * 0.05 + eta)  # eq. 55
    assert t0.w == pytest.approx((eta - t0.phidot) * 0.001 / 0.05)  # eq. 54, K = η
    ctrl.step((0.001, 0.0), (0.0, 0.0), dt=dt)
    expected = eta / lam + (0.05 - eta / lam) * math.exp(-lam * dt)
    assert ctrl.phi == pytest.approx(expected, rel=1e-14)


def test_boundary_layer_at_equilibrium_stays_constant() -> None:
    # φ(0) = η/λ is the equilibrium of φ̇ = −λφ + η (the thesis's "moving" layer is constant).
    ctrl = ModelFreeSMC(2, lam=20.0, eta=0.1, switching="boundary_layer")
    for _ in range(50):
        ctrl.step((0.0, 0.0, 0.0), (1e-3, 0.0, 0.0), dt=1e-4)
        assert ctrl.phi == pytest.approx(0.005, rel=1e-12)
        assert ctrl.terms.phidot == pytest.approx(0.0, abs=1e-15)


def test_actuator_limits_feed_back_the_applied_input() -> None:
    ctrl = ModelFreeSMC(1, lam=1.0, eta=0.1, u_limits=(-1.0, 1.0))
    u = ctrl.step((5.0, 0.0), (0.0, 0.0))  # commanded −0.1 − 0 ... s = 5, ṡ = 0 → u = −0.1
    assert u == pytest.approx(-0.1)
    u = ctrl.step((0.0, 10.0), (0.0, 0.0))  # commanded −0.1 − 10 = −10.1 → clipped to −1
    assert u == -1.0
    assert ctrl.terms.u_cmd == pytest.approx(-10.1)
    # The next step starts from the applied −1, not the commanded −10.1.
    u = ctrl.step((0.0, 0.0), (0.0, 0.0))
    assert u == pytest.approx(-1.0)


def test_compiled_and_pure_python_law_agree() -> None:
    rng = np.random.default_rng(7)
    ctrl = ModelFreeSMC(3, lam=5.0, eta=0.3, K=0.7, switching="boundary_layer", reaching_gain=2.0, input_gain=1.5)
    py_step = pure_python(law.model_free_step)
    p = ctrl.parameters.copy()
    state_c = ctrl.initial_state()
    state_p = ctrl.initial_state()
    for _ in range(200):
        meas, ref = rng.normal(size=4), rng.normal(size=4)
        uc = law.model_free_step(p, state_c, meas, ref, 0.0, 1e-3)
        up = py_step(p, state_p, meas, ref, 0.0, 1e-3)
        assert uc == pytest.approx(up, rel=1e-13, abs=1e-15)
    np.testing.assert_allclose(state_c, state_p, rtol=1e-12, atol=1e-15)


def test_surface_coefficients_are_binomial() -> None:
    np.testing.assert_array_equal(law.surface_coefficients(4, 2.0), [1.0, 6.0, 12.0, 8.0])
    np.testing.assert_array_equal(law.surface_coefficients(1, 7.0), [1.0])


@pytest.mark.parametrize("switching", ["sign", "sat", "boundary_layer", "super_twisting"])
def test_the_law_reads_only_the_memory_it_declares_carried(switching: str) -> None:
    # The batched loop keeps only the carried slots (u_prev, phi_next, v) of each law's memory between samples.
    rng = np.random.default_rng(11)
    gains = {"k1": 0.5, "k2": 2.0} if switching == "super_twisting" else {"K": 0.3}
    ctrl = ModelFreeSMC(2, lam=20.0, eta=0.1, switching=switching, phi=0.01 if switching == "sat" else None, **gains)
    carried = list(ctrl.carried_slots)  # what the batched loop keeps for this switching function
    assert carried == [law.S_UPREV, law.S_PHI_NEXT] + ([law.S_V] if switching == "super_twisting" else [])
    p = ctrl.parameters
    kept, full = ctrl.initial_state(), ctrl.initial_state()
    for _ in range(50):
        meas, ref = rng.normal(size=3), rng.normal(size=3)
        scrambled = rng.normal(size=law.STATE_SIZE)  # what the batched loop does not keep
        scrambled[carried] = kept[carried]
        u_kept = law.model_free_step(p, scrambled, meas, ref, 0.0, 1e-3)
        u_full = law.model_free_step(p, full, meas, ref, 0.0, 1e-3)
        assert u_kept == u_full
        untouched = [] if switching == "super_twisting" else [law.S_V]  # v: neither read nor written here
        np.testing.assert_array_equal(np.delete(scrambled, untouched), np.delete(full, untouched))
        kept = scrambled


@pytest.mark.parametrize("lo", [-math.inf, -1.5, 0.25])
@pytest.mark.parametrize("hi", [math.inf, 0.25, 2.0])
def test_the_scalar_clip_is_the_clip(lo: float, hi: float) -> None:
    # the single loop's clip (a test for the unlimited case first) and the batched loop's give the same numbers
    for u in (-math.inf, -3.0, -1.5, -0.0, 0.0, 0.25, 1.0, 2.0, 7.5, math.inf):
        assert law.apply_limits_scalar(u, lo, hi) == law.apply_limits(u, lo, hi) == min(max(u, lo), hi)
    assert math.isnan(law.apply_limits_scalar(math.nan, lo, hi)) and math.isnan(law.apply_limits(math.nan, lo, hi))


@pytest.mark.parametrize("u_limits", [None, (-math.inf, 0.3), (-0.2, math.inf), (-0.2, 0.3)])
def test_the_single_and_batched_steps_of_the_model_free_law_agree(u_limits: tuple[float, float] | None) -> None:
    ctrl = ModelFreeSMC(2, lam=20.0, eta=0.1, K=0.5, u_limits=u_limits)
    p, rng = ctrl.parameters, np.random.default_rng(7)
    single, batched = ctrl.initial_state(), ctrl.initial_state()
    for _ in range(50):
        meas, ref = rng.normal(size=3), rng.normal(size=3)
        u = law.model_free_loop_step(p, single, meas, ref, 0.0, 1e-3, 2, ctrl.variant)
        assert u == law.model_free_batch_step(p, batched, meas, ref, 0.0, 1e-3, 2, ctrl.variant)
        assert np.array_equal(single, batched)
    assert u_limits is None or np.all((single[0] >= u_limits[0]) & (single[0] <= u_limits[1]))
