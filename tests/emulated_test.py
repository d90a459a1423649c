"""The exported law on emulated cores (QEMU's Cortex-M4F and Cortex-M7 boards) and its float32 twin in simulation.

Every exportable law is replayed through a recorded closed-loop run: the Cortex-M7's double build gives the Python
law's inputs to 1e-12, the Cortex-M4F's float build the float32 twin's bits, sample for sample.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
from deploy_test import CASES, replay

from mfsmc import PID, ModelFreeSMC, Sine, mck_linear, mck_nonlinear, simulate, two_link_arm
from mfsmc.deploy.emulated import missing
from mfsmc.deploy.emulated import replay as on_target
from mfsmc.deploy.twin import float32_twin
from mfsmc.scenarios import load_scenario

M4F, M7, HOST = missing("cortex-m4f"), missing("cortex-m7"), missing("host")
if os.environ.get("MFSMC_REQUIRE_EMULATION") and (M4F or M7 or HOST):  # CI installs them: a skip there is a failure
    raise RuntimeError(f"MFSMC_REQUIRE_EMULATION is set, but the emulated cores' tests cannot run: {M4F or M7 or HOST}")
needs_m4f = pytest.mark.skipif(M4F is not None, reason=f"the Cortex-M4F replay {M4F}")
needs_m7 = pytest.mark.skipif(M7 is not None, reason=f"the Cortex-M7 replay {M7}")
needs_cc = pytest.mark.skipif(HOST is not None, reason=f"the float32 twin {HOST}")


def python_inputs(law, meas: np.ndarray, refs: np.ndarray, ts: float) -> np.ndarray:  # type: ignore[no-untyped-def]
    python = law.replace()
    return np.array([np.atleast_1d(python.step(meas[k], refs[k], t=k * ts, dt=ts)) for k in range(len(meas))])


@needs_m7
@pytest.mark.parametrize("case", list(CASES))
def test_the_cortex_m7_double_build_is_the_python_law(case: str) -> None:
    plant, law, ref = CASES[case]()
    _, meas, refs, _, ts = replay(plant, law, ref, t_final=0.3)
    out = on_target(law, ts, meas, refs, target="cortex-m7")
    expected = python_inputs(law, meas, refs, ts)
    assert np.ptp(expected, axis=0).max() > 0 or case == "constant"  # the run moves the input
    np.testing.assert_allclose(out.u, expected, rtol=0, atol=1e-12)
    assert (out.status == 0).all() and out.tick_instructions == 40.0


@needs_m4f
@needs_cc
@pytest.mark.parametrize("case", list(CASES))
def test_the_cortex_m4f_float_build_is_the_float32_twin_to_the_bit(case: str) -> None:
    """The float build on the emulated M4F, the same C built for this computer and the twin law that simulate steps:
    the same bits at every sample, and single precision (not the double law's values)."""
    plant, law, ref = CASES[case]()
    _, meas, refs, _, ts = replay(plant, law, ref, t_final=0.3)
    core = on_target(law, ts, meas, refs, target="cortex-m4f")
    host = on_target(law, ts, meas, refs, target="host", real="float")
    np.testing.assert_array_equal(core.u, host.u)
    twin = float32_twin(law, ts)
    u_twin = np.array([np.atleast_1d(twin.step(meas[k], refs[k], t=k * ts, dt=ts)) for k in range(len(meas))])
    np.testing.assert_array_equal(core.u, u_twin)
    assert (core.u == core.u.astype(np.float32)).all()
    if case != "constant":
        assert np.abs(core.u - python_inputs(law, meas, refs, ts)).max() > 0


@needs_m4f
def test_a_non_finite_sample_is_held_on_the_core() -> None:
    law = ModelFreeSMC(2, lam=20.0, eta=0.1, K=0.5, switching="boundary_layer", input_gain=0.5)
    meas = np.array([[0.1, 0.0, 0.2], [np.nan, 0.0, 0.0], [0.1, np.inf, 0.0], [0.2, 0.1, 0.0]])
    refs = np.zeros_like(meas)
    out = on_target(law, 1e-3, meas, refs, target="cortex-m4f")
    assert out.status.tolist() == [0, 1, 1, 0]
    assert out.u[1, 0] == out.u[2, 0] == out.u[0, 0] != out.u[3, 0]


@needs_m4f
@needs_m7
def test_the_instruction_counts_are_exact_and_their_sizes_read() -> None:
    """QEMU's -icount makes the count a function of the program alone: the same on every replay, the tick 40
    instructions; a law that does more costs more; the law's object has code and no static data."""
    plant, law, ref = CASES["model_free-boundary_layer-order3"]()
    _, meas, refs, _, ts = replay(plant, law, ref, t_final=0.2)
    first, again = (on_target(law, ts, meas, refs, target="cortex-m4f") for _ in range(2))
    assert first.instructions_per_step == again.instructions_per_step and first.tick_instructions == 40.0
    constant = on_target(CASES["constant"]()[1], ts, meas, refs, target="cortex-m4f")
    assert 0 < constant.instructions_per_step < first.instructions_per_step
    m7 = on_target(law, ts, meas, refs, target="cortex-m7")
    assert m7.flash > 0 and first.flash > 0 and m7.ram == first.ram == 0
    assert first.state_bytes == 4 * law.initial_state().size + 4 and m7.state_bytes == 8 * law.initial_state().size + 8


def test_a_target_that_cannot_run_the_precision_is_refused() -> None:
    law = PID(2.0, 1.0, 0.5)
    with pytest.raises(ValueError, match="target must be one of"):
        on_target(law, 1e-3, np.zeros((2, 3)), np.zeros((2, 3)), target="cortex-m0")
    with pytest.raises(ValueError, match="single precision only"):
        on_target(law, 1e-3, np.zeros((2, 3)), np.zeros((2, 3)), target="cortex-m4f", real="double")


@needs_cc
def test_simulate_in_float32_steps_the_exported_c() -> None:
    """law_precision="float32": every input is a float32 value, the loop is the Python twin, and it tracks as the
    double law does (a smooth law on a smooth plant: the same error to a few parts in 10^3)."""
    law = ModelFreeSMC(2, lam=20.0, eta=0.1, K=0.5, switching="boundary_layer", input_gain=0.5, u_limits=(-10.0, 10.0))
    r32 = simulate(mck_nonlinear(), law, Sine(), 2.0, 1e-3, law_precision="float32")
    r64 = simulate(mck_nonlinear(), law, Sine(), 2.0, 1e-3)
    assert (r32.u == r32.u.astype(np.float32)).all() and not (r64.u == r64.u.astype(np.float32)).all()
    assert r32.info["controller"].startswith("Float32(ModelFreeSMC(") and not r32.info["compiled"]
    e32, e64 = r32.metrics["max_abs_error"][0], r64.metrics["max_abs_error"][0]
    assert e32 != e64 and abs(e32 - e64) < 1e-2 * e64
    with pytest.raises(ValueError, match="law_precision must be one of"):
        simulate(mck_linear(), law, Sine(), 0.1, 1e-3, law_precision="half")


@needs_cc
def test_the_twin_of_a_many_channel_law_and_from_a_scenario(tmp_path) -> None:  # type: ignore[no-untyped-def]
    arm = two_link_arm()
    law = ModelFreeSMC(order=(2, 2), lam=20.0, eta=0.1, K=[0.2, 0.3], switching=["sign", "boundary_layer"],
                       input_gain=arm.B(0.0, np.array([0.0, 0.0, math.pi / 2, 0.0])), u_limits=(-40.0, 40.0))  # fmt: skip
    refs = [Sine(0.5), Sine(0.5, offset=math.pi / 2)]
    r32 = simulate(arm, law, refs, 0.5, 1e-3, law_precision="float32")
    assert r32.u.shape[1] == 2 and (r32.u == r32.u.astype(np.float32)).all() and not r32.diverged
    twin = float32_twin(law, 1e-3)
    assert twin.replace(lam=10.0).lam == (10.0, 10.0) and repr(twin.replace(lam=10.0)).startswith("Float32(")
    scenario = tmp_path / "pitch.toml"
    scenario.write_text('id = "pitch"\ntitle = "t"\n[plant]\nbuiltin = "mck-linear"\n[reference]\nkind = "sine"\n'
                        '[controller]\nlaw = "model_free"\nlam = 20.0\neta = 0.1\ninput_gain = 0.5\n'
                        '[simulation]\nt_final = 0.2\nts = 1e-3\nlaw_precision = "float32"\n')  # fmt: skip
    case = load_scenario(scenario)
    assert case.law_precision == "float32" and not case.batchable
    run = case.run()
    assert (run.u == run.u.astype(np.float32)).all() and run.info["controller"].startswith("Float32(")


@needs_m4f
@needs_m7
def test_the_cost_table_has_every_law_on_both_cores() -> None:
    from mfsmc.deploy.emulated import cost_table, format_cost_table

    rows = cost_table(samples=200)
    assert [r["law"] for r in rows][:6] == ["model-free, sign", "model-free, boundary layer", "model-free, super-twisting",
                                             "TDC", "iPID", "PID"]  # fmt: skip
    one, two = rows[0], rows[6]
    assert 0 < one["m4f_instructions"] < two["m4f_instructions"] and two["channels"] == 2
    assert all(r["samples"] == 200 and r["ram"] == 0 and r["m4f_flash"] > 0 for r in rows)
    assert math.isclose(one["m4f_10khz_percent"], 10 * one["m4f_1khz_percent"])
    assert math.isclose(one["m4f_1khz_percent"], 100 * one["m4f_instructions"] * 1e3 / 168e6)
    table = format_cost_table(rows)
    assert table.count("\n") == len(rows) + 1 and "| model-free, sign |" in table


@needs_cc
def test_the_twin_fed_errors_is_the_same_law_and_only_for_laws_that_read_errors() -> None:
    """errors=True hands the C meas − ref and a zero reference: with a zero reference already, the same bits; PID,
    whose step reads the measurement itself, is refused."""
    law = ModelFreeSMC(2, lam=20.0, eta=0.1, K=0.5, switching="boundary_layer", input_gain=0.5)
    plain, errors = float32_twin(law, 1e-3), float32_twin(law, 1e-3, errors=True)
    rng = np.random.default_rng(3)
    for _ in range(20):
        meas = rng.normal(size=3)
        assert plain.step(meas, (0.0, 0.0, 0.0), dt=1e-3) == errors.step(meas, (0.0, 0.0, 0.0), dt=1e-3)
    assert repr(errors).endswith(", errors=True)") and repr(errors.replace(K=0.4)).endswith(", errors=True)")
    with pytest.raises(ValueError, match="reads the measurement itself"):
        float32_twin(PID(2.0, 1.0, 0.5), 1e-3, errors=True)


@needs_cc
def test_the_float32_study_finds_where_float32_breaks_and_the_fix() -> None:
    from mfsmc.studies import run_study

    result = run_study("float32", quick=True)
    cases = {c["case"]: c for c in result.data["cases"]}
    assert not cases["mb-slotine-sign"]["exported"] and cases["two-link-arm"]["exported"]
    assert all(0.5 < c["error_ratio"] < 2.0 for c in cases.values() if c["exported"])  # the thesis's cases hold
    sign100 = next(r for r in result.data["errors_in"] if r["switching"] == "sign")
    assert sign100["error_ratio"] > 1.3 and sign100["errors_ratio"] < 1.05  # the floor at ulp(100), and the fix
    layer = {r["load"]: r for r in result.data["loads"] if r["switching"] == "boundary_layer"}
    assert abs(layer[100.0]["error_ratio"] - 1.0) < 0.05  # a steady u ≈ 200: its increments are not lost
    assert "breaks" in result.finding and set(result.figures) == {"float32"}
