"""The batched loop: every cell's metrics equal simulate's for that cell alone."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import mfsmc
from mfsmc.simulation.batch import simulate_batch


def _same(single: dict, batched: dict) -> None:
    assert set(single) == set(batched)
    for key, value in single.items():
        other = batched[key]
        if isinstance(value, list):
            if key in ("rms_error", "iae") and None not in value:
                np.testing.assert_allclose(other, value, rtol=1e-12)
            else:
                assert other == value, key  # maxima and minima: the very same numbers
        elif key == "u_total_variation":
            assert other == pytest.approx(value, rel=1e-12)
        else:
            assert other == value, key


def _cells_equal_single_runs(plants, laws, x0, t_final: float) -> None:  # type: ignore[no-untyped-def]
    """Batched and one by one, two substeps a sample, the last cell's b/b̄ = 5 diverging (and warned of)."""
    with pytest.warns(mfsmc.TDEStabilityWarning, match=rf"1 of {len(laws)} cells have b/b̄ outside \(0, 2\) \(5 to 5\)"):
        batched = simulate_batch(plants, laws, mfsmc.Sine(), t_final, 1e-4, x0=x0, settle=0.5, substeps=2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", mfsmc.TDEStabilityWarning)
        singles = [mfsmc.simulate(p, c, mfsmc.Sine(), t_final, 1e-4, x0=x, settle=0.5, substeps=2).metrics
                   for p, c, x in zip(plants, laws, x0, strict=True)]  # fmt: skip
    assert singles[-1]["diverged"] and not any(single["diverged"] for single in singles[:-1])
    for single, b in zip(singles, batched, strict=True):
        _same(single, b)


SAT = mfsmc.ModelFreeSMC(2, 30.0, 0.2, K=0.5, switching="sat", phi=0.01, reaching_gain=3.0, u_limits=(-3.0, 3.0))


def test_cells_of_three_kinds_equal_single_runs() -> None:
    """The default suite's share of the test below: a sign cell from its own x0, a saturated cell with limits and a
    reaching gain, and the diverging cell."""
    laws = [mfsmc.ModelFreeSMC(2, 10.0, 0.1), SAT, mfsmc.ModelFreeSMC(2, 20.0, 0.1)]
    plants = [mfsmc.mck_nonlinear(m=1.5), mfsmc.mck_nonlinear(c=2.0), mfsmc.mck_nonlinear().with_gain(5.0)]
    _cells_equal_single_runs(plants, laws, [(0.1, 1.0), None, None], 1.0)


@pytest.mark.slow
def test_cells_of_every_kind_equal_single_runs() -> None:
    laws = [mfsmc.ModelFreeSMC(2, 10.0, 0.1), mfsmc.ModelFreeSMC(2, 20.0, 0.1, switching="boundary_layer"), SAT,
            mfsmc.ModelFreeSMC(2, 20.0, 0.1, input_gain=2.0), mfsmc.ModelFreeSMC(2, 20.0, 0.1)]  # fmt: skip
    plants = [mfsmc.mck_nonlinear(m=1.5), mfsmc.mck_nonlinear(), mfsmc.mck_nonlinear(c=2.0),
              mfsmc.mck_nonlinear(m=1.0), mfsmc.mck_nonlinear().with_gain(5.0)]  # fmt: skip
    _cells_equal_single_runs(plants, laws, [None, (0.1, 1.0), None, None, None], 2.0)


def test_first_order_cells_and_more_cells_than_a_block() -> None:
    laws = [mfsmc.ModelFreeSMC(1, float(lam), 0.1, reaching_gain=float(lam)) for lam in np.linspace(5, 40, 11)]
    plants = [mfsmc.first_order_nonlinear(a=a) for a in np.linspace(1, 6, 11)]
    batched = simulate_batch(plants, laws, mfsmc.Sine(), 1.0, 1e-4, settle=0.2)
    for p, c, b in zip(plants, laws, batched, strict=True):
        _same(mfsmc.simulate(p, c, mfsmc.Sine(), 1.0, 1e-4, settle=0.2).metrics, b)


def test_batch_rejects_mixed_plants() -> None:
    with pytest.raises(ValueError, match=r"plants\[1\] must share the first plant's drift and order"):
        simulate_batch([mfsmc.mck_linear(), mfsmc.mck_nonlinear()], [mfsmc.ModelFreeSMC(2, 20.0, 0.1)] * 2,
                       mfsmc.Sine(), 0.1, 1e-3, settle=0.0)  # fmt: skip


def test_cells_diverging_at_different_samples_across_blocks() -> None:
    # 70 cells: a full block of 64 and a partial one. b/b̄ from 1.5 to 4 crosses the TDE limit (2),
    # so cells diverge at many different samples, some before settling, in both blocks.
    gains = np.linspace(1.5, 4.0, 70)
    plants = [mfsmc.mck_linear().with_gain(g) for g in gains]
    laws = [mfsmc.ModelFreeSMC(2, 20.0, 0.1)] * len(gains)
    with pytest.warns(mfsmc.TDEStabilityWarning):
        batched = simulate_batch(plants, laws, mfsmc.Sine(), 0.2, 1e-4, settle=0.0012, bound=1e3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", mfsmc.TDEStabilityWarning)
        singles = [mfsmc.simulate(p, laws[0], mfsmc.Sine(), 0.2, 1e-4, settle=0.0012, bound=1e3).metrics for p in plants]
    times = [s["t_diverged"] for s in singles if s["diverged"]]
    assert not singles[0]["diverged"] and singles[-1]["diverged"]
    assert len(set(times)) > 10 and min(times) < 0.0012 < max(times)
    assert singles[-1]["max_abs_error"] == [None, None, None]  # diverged before settling
    for single, b in zip(singles, batched, strict=True):
        _same(single, b)


def test_blocks_whose_every_cell_diverges_before_settling() -> None:
    # 70 cells past the TDE limit, all diverged before settling: both blocks stop before the
    # settling sample, so max |x̃| before settling comes out of the extrema when the block stops.
    gains = np.linspace(3.0, 4.0, 70)
    plants = [mfsmc.mck_linear().with_gain(g) for g in gains]
    laws = [mfsmc.ModelFreeSMC(2, 20.0, 0.1)] * len(gains)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", mfsmc.TDEStabilityWarning)
        batched = simulate_batch(plants, laws, mfsmc.Sine(), 0.2, 1e-4, settle=0.15, bound=1e3)
        singles = [mfsmc.simulate(p, laws[0], mfsmc.Sine(), 0.2, 1e-4, settle=0.15, bound=1e3).metrics for p in plants]
    assert all(s["diverged"] and s["t_diverged"] < 0.15 for s in singles)
    assert all(s["max_abs_error_all"][0] > 0.0 for s in singles)
    for single, b in zip(singles, batched, strict=True):
        _same(single, b)


def test_threads_do_not_change_the_numbers() -> None:
    laws = [mfsmc.ModelFreeSMC(2, float(lam), 0.1) for lam in np.geomspace(2.0, 200.0, 150)]
    plants = [mfsmc.mck_linear()] * len(laws)
    one = simulate_batch(plants, laws, mfsmc.Sine(), 0.2, 1e-4, settle=0.05, threads=1)
    three = simulate_batch(plants, laws, mfsmc.Sine(), 0.2, 1e-4, settle=0.05, threads=3)
    assert one == three


def test_a_shared_disturbance_acts_on_every_cell_as_in_simulate() -> None:
    push = mfsmc.SineDisturbance(amplitude=3.0, frequency=2.0)
    laws = [mfsmc.ModelFreeSMC(2, float(lam), 0.1, switching=sw) for lam in (5.0, 20.0, 80.0) for sw in ("sign", "boundary_layer")]
    plants = [mfsmc.mck_nonlinear()] * len(laws)
    batched = simulate_batch(plants, laws, mfsmc.Sine(), 1.0, 1e-4, settle=0.2, substeps=3, disturbance=push)
    calm = simulate_batch(plants, laws, mfsmc.Sine(), 1.0, 1e-4, settle=0.2, substeps=3)
    for p, c, b, quiet in zip(plants, laws, batched, calm, strict=True):
        _same(mfsmc.simulate(p, c, mfsmc.Sine(), 1.0, 1e-4, settle=0.2, substeps=3, disturbance=push).metrics, b)
        assert b["u_max"] > quiet["u_max"] + 1.0  # the law pushes back (b·u ≈ −d)


def test_batch_rejects_a_disturbance_of_the_wrong_type() -> None:
    with pytest.raises(TypeError, match="disturbance must be a Disturbance"):
        simulate_batch([mfsmc.mck_linear()], [mfsmc.ModelFreeSMC(2, 20.0, 0.1)], mfsmc.Sine(), 0.1, 1e-3,
                       settle=0.0, disturbance=lambda t: 0.0)  # fmt: skip


def _third_order(t: float, x: np.ndarray, p: np.ndarray) -> float:
    return -p[0] * x[2] - 3.0 * x[1] - x[0] + 0.5 * np.sin(x[0])


def test_third_order_user_plant_cells_equal_single_runs() -> None:
    plants = [mfsmc.Plant(3, _third_order, gain=g, params={"a": a}, name="third") for g, a in ((1.0, 2.0), (1.5, 1.0), (0.8, 3.0))]
    laws = [mfsmc.ModelFreeSMC(3, 10.0, 0.2, K=0.4, switching="sat", phi=0.05)] * 3
    batched = simulate_batch(plants, laws, mfsmc.Sine(), 0.5, 1e-4, settle=0.1)
    for p, c, b in zip(plants, laws, batched, strict=True):
        _same(mfsmc.simulate(p, c, mfsmc.Sine(), 0.5, 1e-4, settle=0.1).metrics, b)


class _Springs:
    k = {"spring": 2.0}


def _uncompilable(t: float, x: np.ndarray) -> float:
    return -_Springs.k["spring"] * x[0]  # a Python dict: Numba cannot type it


def _spring(t: float, x: np.ndarray) -> float:
    return -2.0 * x[0]


@pytest.mark.slow  # the single loop's (kernels_test) runs in the default suite
def test_a_drift_numba_cannot_compile_still_runs_with_a_warning() -> None:
    plants = [mfsmc.Plant(1, _uncompilable, gain=g) for g in (0.8, 1.2)]
    laws = [mfsmc.ModelFreeSMC(1, 20.0, 0.1, reaching_gain=20.0)] * 2
    with pytest.warns(mfsmc.PerformanceWarning, match="pure Python"):
        batched = simulate_batch(plants, laws, mfsmc.Sine(), 0.05, 1e-4, settle=0.01)
    fast = [mfsmc.Plant(1, _spring, gain=g) for g in (0.8, 1.2)]  # the same plant, compiled
    for slow, quick in zip(batched, simulate_batch(fast, laws, mfsmc.Sine(), 0.05, 1e-4, settle=0.01), strict=True):
        np.testing.assert_allclose(slow["max_abs_error"], quick["max_abs_error"], rtol=1e-9)


@settings(max_examples=25)
@given(
    lam=st.floats(2.0, 80.0),
    eta=st.floats(0.01, 1.0),
    extra_k=st.floats(0.0, 2.0),
    gain=st.floats(0.2, 2.6),
    switching=st.sampled_from(["sign", "sat", "boundary_layer"]),
    x0=st.tuples(st.floats(-1.0, 1.0), st.floats(-2.0, 2.0)),
    settle=st.floats(0.0, 0.0499),  # from the first sample to the last
)
def test_any_cell_equals_its_single_run(lam, eta, extra_k, gain, switching, x0, settle) -> None:  # type: ignore[no-untyped-def]
    law = mfsmc.ModelFreeSMC(2, lam, eta, K=eta + extra_k, switching=switching, phi=0.02 if switching == "sat" else None)
    plant = mfsmc.mck_nonlinear().with_gain(gain)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", mfsmc.TDEStabilityWarning)  # b/b̄ up to 2.6: some cells diverge
        single = mfsmc.simulate(plant, law, mfsmc.Sine(), 0.05, 1e-4, x0=x0, settle=settle).metrics
        # the cell in the middle of a block of copies of a neighbour, so that it shares vectors
        others = mfsmc.ModelFreeSMC(2, 10.0, 0.1)
        batched = simulate_batch([mfsmc.mck_nonlinear()] * 3 + [plant] + [mfsmc.mck_nonlinear()] * 3,
                                 [others] * 3 + [law] + [others] * 3, mfsmc.Sine(), 0.05, 1e-4,
                                 x0=[None] * 3 + [x0] + [None] * 3, settle=settle)[3]  # fmt: skip
    _same(single, batched)


@pytest.mark.parametrize("sw", ["sign", pytest.param("boundary_layer", marks=pytest.mark.slow)])
def test_cells_with_actuators_equal_single_runs(sw: str) -> None:
    acts = [None, mfsmc.Actuator(limits=(-1.5, 1.5)), mfsmc.Actuator(rate_limit=40.0), mfsmc.Actuator(lag=2e-3),
            mfsmc.Actuator(limits=(-1.2, 1.2), rate_limit=60.0, lag=1e-3),
            mfsmc.Actuator(limits=(-1.2, 1.2), feedback="commanded")]  # fmt: skip
    laws = [mfsmc.ModelFreeSMC(2, 20.0, 0.1, switching=sw)] * len(acts)
    plants = [mfsmc.mck_nonlinear()] * len(acts)
    push = mfsmc.StepDisturbance(amplitude=2.0, time=0.3)
    batched = simulate_batch(plants, laws, mfsmc.Sine(), 1.0, 1e-4, settle=0.2, substeps=2, disturbance=push,
                             actuators=acts)  # fmt: skip
    for p, c, a, b in zip(plants, laws, acts, batched, strict=True):
        single = mfsmc.simulate(p, c, mfsmc.Sine(), 1.0, 1e-4, settle=0.2, substeps=2, disturbance=push, actuator=a)
        _same(single.metrics, b)
    assert batched[1]["u_max"] == 1.5 and batched[-1]["u_max"] == 1.2  # the limits hold
    assert len({b["max_abs_error"][0] for b in batched}) == len(acts)  # each actuator shows


def test_batch_rejects_actuators_of_the_wrong_count() -> None:
    with pytest.raises(ValueError, match=r"actuators must be one Actuator or None per cell \(1\)"):
        simulate_batch([mfsmc.mck_linear()], [mfsmc.ModelFreeSMC(2, 20.0, 0.1)], mfsmc.Sine(), 0.1, 1e-3,
                       settle=0.0, actuators=[None, None])  # fmt: skip


def test_cells_run_one_by_one_in_python_give_the_batched_loops_metrics() -> None:
    laws = [mfsmc.ModelFreeSMC(2, 10.0, 0.1), mfsmc.ModelFreeSMC(2, 20.0, 0.1, switching="boundary_layer"),
            mfsmc.ModelFreeSMC(2, 20.0, 0.1)]  # fmt: skip
    plants = [mfsmc.mck_nonlinear(m=1.5), mfsmc.mck_nonlinear(), mfsmc.mck_nonlinear().with_gain(5.0)]
    acts = [mfsmc.Actuator(limits=(-3.0, 3.0)), None, None]
    kw = {"x0": [None, (0.1, 1.0), None], "settle": 0.2, "actuators": acts}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", mfsmc.TDEStabilityWarning)
        fast = simulate_batch(plants, laws, mfsmc.Sine(), 0.5, 1e-3, **kw)
        slow = simulate_batch(plants, laws, mfsmc.Sine(), 0.5, 1e-3, compiled=False, **kw)
    assert [m["diverged"] for m in slow] == [False, False, True]
    for a, b in zip(fast, slow, strict=True):
        assert set(a) == set(b)
        for key, value in a.items():
            if isinstance(value, list) and None not in value:
                np.testing.assert_allclose(b[key], value, rtol=1e-12, atol=1e-300)
            elif isinstance(value, float):
                assert b[key] == pytest.approx(value, rel=1e-12), key
            else:
                assert b[key] == value, key
    with pytest.raises(ValueError, match=r"actuators must hold one entry per cell \(3\), got 1"):
        simulate_batch(plants, laws, mfsmc.Sine(), 0.5, 1e-3, actuators=acts[:1], compiled=False)


def test_many_channel_cells_run_one_by_one_in_python_give_the_batched_loops_metrics() -> None:
    arm = mfsmc.builtin_plant("two-link-arm")
    bbar = arm.B(0.0, np.array([0.0, 0.0, np.pi / 2, 0.0]))
    laws = [mfsmc.ModelFreeSMC(order=(2, 2), lam=lam, eta=0.1, input_gain=bbar) for lam in (10.0, 20.0)]
    refs = [mfsmc.Sine(0.5), mfsmc.Sine(0.5, offset=np.pi / 2)]
    fast = simulate_batch([arm] * 2, laws, refs, 0.2, 1e-3, settle=0.1)
    slow = simulate_batch([arm] * 2, laws, refs, 0.2, 1e-3, settle=0.1, compiled=False)
    for a, b in zip(fast, slow, strict=True):
        np.testing.assert_allclose(np.array(b["max_abs_error"], float), np.array(a["max_abs_error"], float), rtol=1e-9)
        np.testing.assert_allclose(b["u_total_variation"], a["u_total_variation"], rtol=1e-9)
