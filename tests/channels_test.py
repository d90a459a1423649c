"""Many channels (MIMO): the law, the loop, the TDE condition, results, scenario files and the command line."""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import mfsmc
from mfsmc.cli.main import cli
from mfsmc.scenarios import parse_scenario

TS = 1e-4


def mck2(t, X):  # type: ignore[no-untyped-def]
    """Two uncoupled mass-spring-dampers 2ẍ + 0.8ẋ + 2x = u (b = 0.5), the thesis's mck-linear twice."""
    return (-(0.8 * X[1] + 2.0 * X[0]) / 2.0, -(0.8 * X[3] + 2.0 * X[2]) / 2.0)


def mck_and_first(t, X):  # type: ignore[no-untyped-def]
    """mck-linear (order 2) and first-order-linear ẋ = −5x + u (order 1), uncoupled."""
    return (-(0.8 * X[1] + 2.0 * X[0]) / 2.0, -5.0 * X[2])


def one_mck(t, X):  # type: ignore[no-untyped-def]
    return (-(0.8 * X[1] + 2.0 * X[0]) / 2.0,)


def coupled_gain(t, X):  # type: ignore[no-untyped-def]
    return ((0.5, 0.1 * math.cos(X[0])), (0.1, 1.0))


ARM_POSE = np.array([0.0, 0.0, math.pi / 2, 0.0])
ARM_REFS = [mfsmc.Sine(0.5), mfsmc.Sine(0.5, offset=math.pi / 2)]


# -- the law -----------------------------------------------------------------------------------------------------------
def test_a_two_channel_step_by_hand() -> None:
    # Channel 1, n = 2: x̃ = (0.01, 0.02, 0.3), λ = 10 → s = 0.02 + 10·0.01 = 0.12, ṡ = 0.3 + 10·0.02 = 0.5,
    #   k_s = 2 → bracket = 0.5 + 2·0.12 + K·sgn(s) = 0.74 + 0.2 = 0.94.
    # Channel 2, n = 1: x̃ = (−0.1, 0.4), λ = 5 (unused for n = 1) → s = −0.1, ṡ = 0.4, k_s = 3
    #   → bracket = 0.4 − 0.3 − 0.5 = −0.4.
    # B̄ = [[2, 1], [1, 1]] → B̄⁻¹ = [[1, −1], [−1, 2]]; u_{−1} = 0 → u = −B̄⁻¹·(0.94, −0.4) = (−1.34, 1.74).
    ctrl = mfsmc.ModelFreeSMC(order=(2, 1), lam=[10.0, 5.0], eta=0.1, K=[0.2, 0.5], reaching_gain=[2.0, 3.0],
                              input_gain=[[2.0, 1.0], [1.0, 1.0]])  # fmt: skip
    u = ctrl.step(meas=(0.01, 0.02, 0.3, -0.1, 0.4), ref=(0.0,) * 5)
    assert u == pytest.approx([-1.34, 1.74], abs=1e-12)
    assert ctrl.terms[0].s == pytest.approx(0.12) and ctrl.terms[1].s == pytest.approx(-0.1)
    assert ctrl.terms[0].w == 0.2 and ctrl.terms[1].w == -0.5
    # The next step starts from u_{k-1} = u: the same measurement moves u by the same increment again.
    assert ctrl.step(meas=(0.01, 0.02, 0.3, -0.1, 0.4), ref=(0.0,) * 5) == pytest.approx([-2.68, 3.48], abs=1e-12)


def test_one_channel_in_the_vector_form_is_the_scalar_law() -> None:
    vec = mfsmc.ModelFreeSMC(order=(2,), lam=20.0, eta=0.1, K=0.3, switching="boundary_layer", input_gain=0.7)
    one = mfsmc.ModelFreeSMC(order=2, lam=20.0, eta=0.1, K=0.3, switching="boundary_layer", input_gain=0.7)
    rng = np.random.default_rng(3)
    for _ in range(50):
        meas, ref = rng.normal(size=3), rng.normal(size=3)
        assert vec.step(meas, ref, dt=TS)[0] == one.step(meas, ref, dt=TS)


def test_the_vector_law_is_immutable_and_replace_makes_a_checked_copy() -> None:
    ctrl = mfsmc.ModelFreeSMC(order=(2, 2), lam=20.0, eta=0.1)
    with pytest.raises(AttributeError, match="replace"):
        ctrl.lam = (5.0, 5.0)  # type: ignore[misc]
    assert ctrl.replace(lam=[5.0, 6.0]).lam == (5.0, 6.0)
    with pytest.raises(ValueError, match="channel 2: lam must be > 0"):
        ctrl.replace(lam=[5.0, -1.0])


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"lam": [1.0, 2.0, 3.0]}, "lam must have one value per channel"),
        ({"input_gain": [[1.0, 2.0], [2.0, 4.0]]}, "input_gain must be invertible"),
        ({"input_gain": [[1.0, 2.0, 3.0]]}, "input_gain must be a number, a list of 2 or an 2×2 matrix"),
        ({"input_gain": [1.0, 2.0, 3.0]}, "input_gain must be a number, a list of 2"),
        ({"u_limits": [(-1.0, 1.0)] * 3}, "u_limits must have one value per channel"),
        ({"order": (2, 0)}, r"order\[1\] must be an integer >= 1"),
    ],
)
def test_bad_vector_laws_are_refused_naming_what_is_wrong(kwargs: dict, message: str) -> None:
    args = {"order": (2, 2), "lam": 20.0, "eta": 0.1, **kwargs}
    with pytest.raises((ValueError, TypeError), match=message):
        mfsmc.ModelFreeSMC(**args)


# -- the loop ----------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("compiled", [True, False])
@pytest.mark.parametrize("switching", ["sign", "boundary_layer", "super_twisting"])
def test_a_decoupled_plant_equals_one_run_per_channel(compiled: bool, switching: str) -> None:
    extra = {"k1": 0.5, "k2": 0.2} if switching == "super_twisting" else {}
    t_final = 1.0 if compiled else 0.02
    plant = mfsmc.Plant(order=(2, 1), drift=mck_and_first, gain=[0.5, 1.0])
    ctrl = mfsmc.ModelFreeSMC(order=(2, 1), lam=20.0, eta=0.1, reaching_gain=[0.0, 20.0], switching=switching, **extra)
    refs = [mfsmc.Sine(), mfsmc.Sine(amplitude=0.5, omega=3.0)]
    x0 = [0.1, 0.0, 0.3]  # off the reference: the reaching phase too
    both = mfsmc.simulate(plant, ctrl, refs, t_final, TS, x0=x0, compiled=compiled, settle=0.0)
    singles = [
        mfsmc.simulate(mfsmc.mck_linear(), mfsmc.ModelFreeSMC(2, 20.0, 0.1, switching=switching, **extra), refs[0],
                       t_final, TS, x0=x0[:2], compiled=compiled, settle=0.0),
        mfsmc.simulate(mfsmc.first_order_linear(), mfsmc.ModelFreeSMC(1, 20.0, 0.1, reaching_gain=20.0,
                       switching=switching, **extra), refs[1], t_final, TS, x0=x0[2:], compiled=compiled, settle=0.0),
    ]  # fmt: skip
    assert both.x.shape == (len(both.t), 5) and both.u.shape == (len(both.t), 2)
    for channel, single in zip(both.channels, singles, strict=True):
        np.testing.assert_allclose(channel.x, single.x, rtol=0, atol=1e-12)
        np.testing.assert_allclose(channel.u, single.u, rtol=0, atol=1e-12)
        for name in single.terms:
            np.testing.assert_allclose(channel.terms[name], single.terms[name], rtol=0, atol=1e-12)
        assert channel.metrics["max_abs_error"] == pytest.approx(single.metrics["max_abs_error"], abs=1e-12)
        assert channel.metrics["sliding_violations"] == single.metrics["sliding_violations"]


def test_one_channel_through_the_many_channel_loop_is_the_single_loop_with_every_piece() -> None:
    """Sensor noise and a filtered estimate, a limited lagging actuator, a disturbance: the same run either way."""
    sensor = mfsmc.Sensor(noise_std=[1e-7, 1e-6, 0.0], seed=4, measured_up_to=1, estimator="filtered", cutoff=200.0)
    actuator = mfsmc.Actuator(limits=(-3.0, 3.0), rate_limit=1e3, lag=2e-3)
    dist = mfsmc.SineDisturbance(0.2, 1.5)
    ctrl = mfsmc.ModelFreeSMC(2, 20.0, 0.1, K=0.5)
    one = mfsmc.simulate(mfsmc.mck_linear(), ctrl, mfsmc.Sine(), 1.0, TS, substeps=2, sensor=sensor, actuator=actuator,
                         disturbance=dist)  # fmt: skip
    plant = mfsmc.Plant(order=(2,), drift=one_mck, gain=0.5)
    sensor_1 = mfsmc.Sensor(noise_std=[1e-7, 1e-6, 0.0], seed=np.random.default_rng(4), measured_up_to=1,
                            estimator="filtered", cutoff=200.0)  # a generator: the same draws, not a seed per channel
    vec = mfsmc.simulate(plant, mfsmc.ModelFreeSMC((2,), 20.0, 0.1, K=0.5), [mfsmc.Sine()], 1.0, TS, substeps=2,
                         sensor=[sensor_1], actuator=[actuator], disturbance=[dist])  # fmt: skip
    np.testing.assert_allclose(vec.channels[0].x, one.x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(vec.channels[0].u, one.u, rtol=0, atol=1e-12)
    np.testing.assert_allclose(vec.channels[0].u_commanded, one.u_commanded, rtol=0, atol=1e-12)


def test_a_coupled_gain_function_runs_compiled_as_in_python() -> None:
    plant = mfsmc.Plant(order=(2, 2), drift=mck2, gain=coupled_gain)
    ctrl = mfsmc.ModelFreeSMC(order=(2, 2), lam=20.0, eta=0.1, K=0.2, input_gain=[[0.5, 0.1], [0.1, 1.0]])
    refs = [mfsmc.Sine(), mfsmc.Sine(0.3)]
    fast = mfsmc.simulate(plant, ctrl, refs, 0.05, TS)
    slow = mfsmc.simulate(plant, ctrl, refs, 0.05, TS, compiled=False)
    assert fast.info["compiled"] and not slow.info["compiled"]
    np.testing.assert_allclose(fast.x, slow.x, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(fast.u, slow.u, rtol=1e-9, atol=1e-12)


def test_the_plant_integrates_the_coupled_dynamics() -> None:
    """Open loop u ≡ 0 is the law with zero gains impossible here; check one interval against RK4 by hand instead."""
    plant = mfsmc.Plant(order=(2, 2), drift=mck2, gain=coupled_gain)
    X = np.array([0.2, -0.1, 0.05, 0.3])
    u = np.array([1.0, -2.0])
    expected = np.array([mck2(0, X)[0] + 0.5 * 1.0 + 0.1 * math.cos(0.2) * -2.0, mck2(0, X)[1] + 0.1 * 1.0 - 2.0])
    np.testing.assert_allclose(plant.derivative(0.0, X, u), expected, rtol=1e-15)


def test_streamed_metrics_of_many_channels_are_those_of_the_recorded_run() -> None:
    plant = mfsmc.two_link_arm()
    ctrl = mfsmc.ModelFreeSMC(order=(2, 2), lam=20.0, eta=0.1, input_gain=plant.B(0.0, ARM_POSE))
    whole = mfsmc.simulate(plant, ctrl, ARM_REFS, 2.0, TS)
    thin = mfsmc.simulate(plant, ctrl, ARM_REFS, 2.0, TS, record_every=100)
    assert len(thin.t) == 201 and thin.x.shape == (201, 6)
    np.testing.assert_array_equal(thin.x, whole.x[::100])
    a, b = whole.metrics, thin.metrics
    assert a["max_abs_error"] == b["max_abs_error"] and a["u_max"] == b["u_max"]
    assert a["sliding_violations"] == b["sliding_violations"]
    for joint in range(2):
        assert b["rms_error"][joint] == pytest.approx(a["rms_error"][joint], rel=1e-12)


# -- the arm and the TDE condition ------------------------------------------------------------------------------------
def test_the_arm_tracks_both_joints_inside_the_quasi_sliding_band() -> None:
    """With the sign law, |s_i| ≤ 2·K·Ts in the band, and x̃ = s/(p + λ) then keeps |x̃_i| ≤ 2·K·Ts/λ = 1e-6 rad."""
    arm = mfsmc.two_link_arm()
    ctrl = mfsmc.ModelFreeSMC(order=(2, 2), lam=20.0, eta=0.1, K=0.1, input_gain=arm.B(0.0, ARM_POSE))
    r = mfsmc.simulate(arm, ctrl, ARM_REFS, 5.0, TS)
    assert not r.diverged
    bound = 2 * 0.1 * TS / 20.0
    for joint in range(2):
        assert r.metrics["max_abs_error"][joint][0] < bound
        assert r.metrics["quasi_sliding_band"][joint] == pytest.approx(2 * 0.1 * TS)
        assert r.metrics["sliding_condition"][joint] > 0.999


def test_the_diagonal_inertia_estimate_violates_the_condition_diverges_and_is_warned() -> None:
    arm = mfsmc.two_link_arm()
    B = arm.B(0.0, ARM_POSE)  # M = [[3, 1], [1, 1]] at the pose
    diag = [1 / 3.0, 1.0]  # diag(1/M_ii)
    margin = mfsmc.tde_margin(B, input_gain=diag)
    assert margin.spectral_radius == pytest.approx(1 / (1 - 1 / math.sqrt(3)) - 1, rel=1e-12)  # r/(1 − r), r = M12/√(M11·M22)
    ctrl = mfsmc.ModelFreeSMC(order=(2, 2), lam=20.0, eta=0.1, input_gain=diag)
    with pytest.warns(mfsmc.TDEStabilityWarning, match="at the initial state"):
        r = mfsmc.simulate(arm, ctrl, ARM_REFS, 2.0, TS)
    assert r.diverged and r.t_diverged < 0.1
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the full estimate: no warning, no divergence
        good = mfsmc.simulate(arm, ctrl.replace(input_gain=B), ARM_REFS, 2.0, TS)
    assert not good.diverged


@pytest.mark.parametrize(("ratio", "diverges"), [(1.8, False), (2.2, True)])
def test_a_constant_input_matrix_diverges_exactly_where_rho_reaches_one(ratio: float, diverges: bool) -> None:
    """B = ratio·B̄ on both channels: ρ(I − B·B̄⁻¹) = |1 − ratio| — stable below 2, divergent above, warned."""
    bbar = np.array([[1.0, 0.3], [0.2, 1.0]])
    plant = mfsmc.Plant(order=(2, 2), drift=mck2, gain=ratio * bbar)
    ctrl = mfsmc.ModelFreeSMC(order=(2, 2), lam=20.0, eta=0.1, input_gain=bbar)
    assert mfsmc.tde_margin(ratio * bbar, input_gain=bbar).spectral_radius == pytest.approx(abs(1 - ratio))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        r = mfsmc.simulate(plant, ctrl, [mfsmc.Sine(), mfsmc.Sine()], 2.0, TS)
    warned = any(issubclass(w.category, mfsmc.TDEStabilityWarning) for w in caught)
    assert r.diverged is diverges and warned is diverges


def test_the_matrix_margin_of_one_channel_is_the_scalar_condition() -> None:
    for b in (0.3, 1.0, 1.9, 2.5):
        scalar = mfsmc.tde_margin(b, input_gain=1.0)
        matrix = mfsmc.tde_margin(np.array([[b]]), input_gain=1.0)
        assert matrix.stable is scalar.stable
        assert matrix.spectral_radius == pytest.approx(abs(1 - b))


def test_the_arm_margin_over_its_motion_and_the_proposed_estimates() -> None:
    arm = mfsmc.two_link_arm()
    q2 = np.linspace(math.pi / 2 - 0.5, math.pi / 2 + 0.5, 41)
    samples = np.array([arm.B(0.0, [0.0, 0.0, q, 0.0]) for q in q2])
    full = mfsmc.tde_margin(samples, input_gain=arm.B(0.0, ARM_POSE))
    assert full.stable and full.worst in (0, len(q2) - 1)  # worst where the pose is farthest from the estimate's
    assert mfsmc.tde_margin(samples[20], input_gain=arm.B(0.0, ARM_POSE)).spectral_radius < 1e-12
    assert not mfsmc.tde_margin(samples, input_gain=[1 / 3.0, 1.0]).stable
    for structure in ("scalar", "diagonal", "full"):
        proposed = mfsmc.propose_input_gain(samples, structure)
        assert proposed.stable
        assert mfsmc.tde_margin(samples, input_gain=proposed.input_gain).spectral_radius == proposed.spectral_radius
    assert mfsmc.propose_input_gain(samples, "diagonal").spectral_radius <= mfsmc.propose_input_gain(samples, "scalar").spectral_radius + 1e-9


def test_no_positive_scalar_or_diagonal_estimate_exists_for_an_input_of_both_signs() -> None:
    B = np.diag([1.0, -1.0])
    for structure in ("scalar", "diagonal"):
        with pytest.raises(ValueError, match=f"no {structure} input_gain"):
            mfsmc.propose_input_gain(B, structure)
    assert mfsmc.propose_input_gain(B, "full").stable


# -- results -----------------------------------------------------------------------------------------------------------
def test_columns_and_pandas_name_every_channel() -> None:
    plant = mfsmc.Plant(order=(2, 1), drift=mck_and_first, gain=[0.5, 1.0])
    ctrl = mfsmc.ModelFreeSMC(order=(2, 1), lam=20.0, eta=0.1, reaching_gain=[0.0, 20.0])
    r = mfsmc.simulate(plant, ctrl, [mfsmc.Sine(), mfsmc.Sine()], 0.01, TS)
    df = r.to_pandas()
    assert list(df.columns[:9]) == ["x0_1", "x1_1", "x2_1", "xd0_1", "xd1_1", "xd2_1", "u_1", "u_cmd_1", "s_1"]
    assert "x1_2" in df.columns and "x2_2" not in df.columns and "w_2" in df.columns
    np.testing.assert_array_equal(df["u_2"].to_numpy(), r.u[:, 1])
    m = r.metrics
    assert len(m["max_abs_error"]) == 2 and len(m["max_abs_error"][0]) == 3 and len(m["max_abs_error"][1]) == 2
    assert len(m["u_max"]) == 2 and isinstance(m["samples"], int)
    json.dumps(m, allow_nan=False)


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda p, c: mfsmc.simulate(p, c, [mfsmc.Sine()], 0.01, TS), "reference must have one entry per channel"),
        (lambda p, c: mfsmc.simulate(p, c, mfsmc.Sine(), 0.01, TS), "reference of a plant of 2 channels must be a list"),
        (lambda p, c: mfsmc.simulate(p, mfsmc.ModelFreeSMC((2, 2), 20.0, 0.1), [mfsmc.Sine()] * 2, 0.01, TS),
         "orders"),
        (lambda p, c: mfsmc.simulate(p, mfsmc.ModelFreeSMC(2, 20.0, 0.1), [mfsmc.Sine()] * 2, 0.01, TS),
         "needs a law over channels"),
        (lambda p, c: mfsmc.simulate(p, c, [mfsmc.Sine()] * 2, 0.01, TS, x0=[0.0, 0.0]), "x0 must have length 3"),
        (lambda p, c: mfsmc.simulate(mfsmc.Plant((2, 1), one_mck, gain=1.0), c, [mfsmc.Sine()] * 2, 0.01, TS),
         "must return 2 values"),
        (lambda p, c: mfsmc.simulate(mfsmc.Plant((2, 1), mck_and_first, gain=coupled_gain3), c, [mfsmc.Sine()] * 2,
                                     0.01, TS), "must return an 2×2 matrix"),
    ],
)
def test_bad_runs_of_many_channels_are_refused(call, message: str) -> None:  # type: ignore[no-untyped-def]
    plant = mfsmc.Plant(order=(2, 1), drift=mck_and_first, gain=[0.5, 1.0])
    ctrl = mfsmc.ModelFreeSMC(order=(2, 1), lam=20.0, eta=0.1)
    with pytest.raises((ValueError, TypeError), match=message):
        call(plant, ctrl)


def coupled_gain3(t, X):  # type: ignore[no-untyped-def]
    return ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0))


def test_a_gain_of_the_wrong_shape_is_refused_at_construction() -> None:
    with pytest.raises(ValueError, match="gain must be a number, a list of 2 or an 2×2 matrix"):
        mfsmc.Plant(order=(2, 2), drift=mck2, gain=[[1.0, 0.0, 0.0]])


# -- scenario files and the command line -------------------------------------------------------------------------------
ARM_FILE = """
[plant]
builtin = "two-link-arm"
[[reference]]
amplitude = 0.5
[[reference]]
amplitude = 0.5
offset = 1.5707963267948966
[controller]
lam = 20.0
eta = 0.1
input_gain = [[0.5, -0.5], [-0.5, 1.5]]
[simulation]
t_final = 0.5
ts = 1e-4
"""


def test_the_shipped_arm_example_runs_from_the_command_line(tmp_path: Path) -> None:
    res = CliRunner().invoke(cli, ["run", "two-link-arm", "--t-final", "1", "--json", "--out", str(tmp_path / "o"),
                                   "--format", "csv"])  # fmt: skip
    assert res.exit_code == 0, res.output
    doc = json.loads(res.output)
    assert len(doc["metrics"]["max_abs_error"]) == 2 and not doc["metrics"]["diverged"]
    header = (tmp_path / "o" / "run.csv").read_text().splitlines()[0].split(",")
    assert header[:2] == ["t", "x0_1"] and "u_2" in header


def test_a_scenario_of_many_channels_with_a_disturbance_on_one_channel() -> None:
    text = ARM_FILE + '[[disturbance]]\nkind = "step"\namplitude = 1.0\ntime = 0.2\nchannel = 2\n'
    import tomllib

    sc = parse_scenario(tomllib.loads(text))
    assert sc.disturbance[0] is None and isinstance(sc.disturbance[1], mfsmc.StepDisturbance)
    r = sc.run()
    assert not r.diverged and r.metrics["max_abs_error_all"][1][0] < 1e-4


@pytest.mark.parametrize(
    ("edit", "where"),
    [
        (lambda t: t.replace("[[reference]]\namplitude = 0.5\noffset", "[[x]]\namplitude = 0.5\noffset"), ""),
        (lambda t: t.replace("lam = 20.0", "lam = [20.0, 20.0, 20.0]"), "controller"),
        (lambda t: t.replace("[controller]", '[controller]\nlaw = "pid"\nkp = [1.0, 2.0, 3.0]').replace("lam = 20.0\neta = 0.1\n", "").replace("input_gain = [[0.5, -0.5], [-0.5, 1.5]]\n", ""), "controller.kp"),
        (lambda t: t.replace("input_gain = [[0.5, -0.5], [-0.5, 1.5]]", "input_gain = [[1.0, 1.0], [1.0, 1.0]]"), "controller"),
        (lambda t: t.replace("ts = 1e-4", "ts = 1e-4\nx0 = [0.0, 0.0]"), "simulation.x0"),
        (lambda t: t + '[[disturbance]]\nkind = "step"\namplitude = 1.0\n', "disturbance"),
    ],
)
def test_bad_scenarios_of_many_channels_give_one_line_and_exit_2(tmp_path: Path, edit, where: str) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "arm.toml"
    path.write_text(edit(ARM_FILE))
    out = tmp_path / "out"
    res = CliRunner().invoke(cli, ["run", str(path), "--out", str(out)])
    assert res.exit_code == 2, res.output
    assert len(res.output.strip().splitlines()) == 1 and "Traceback" not in res.output
    assert f": {where}:" in res.output or not where
    assert not out.exists()


# -- batched cells and sweeps ------------------------------------------------------------------------------------------
def _same_metrics(batched: dict, single: dict) -> None:
    assert batched.keys() == single.keys()
    for key, value in single.items():
        if key in ("rms_error", "iae", "u_total_variation"):  # sums: the same terms, added in another order
            for b, s in zip(batched[key], value, strict=True):
                np.testing.assert_allclose(b, s, rtol=1e-12, atol=0)
        else:
            assert batched[key] == value, key


def test_batched_cells_of_many_channels_equal_their_single_runs() -> None:
    from mfsmc.simulation.batch import simulate_batch

    arm = mfsmc.two_link_arm()
    B0 = arm.B(0.0, ARM_POSE)
    plants = [arm.with_params(m2=m) for m in (0.8, 1.0, 1.3, 1.0, 0.9)]
    laws = [mfsmc.ModelFreeSMC((2, 2), 20.0, 0.1, K=K, input_gain=B0) for K in (0.1, 0.5, 1.0, 0.3, 0.2)]
    laws[3] = laws[3].replace(switching="sat", phi=0.01)  # the same step: another switching function per cell
    acts = [None, mfsmc.Actuator(limits=(-20.0, 20.0)), None, [None, mfsmc.Actuator(lag=1e-3)], None]
    x0 = [None, None, [0.05, 0.0, 1.5, 0.0], None, None]
    dist = [mfsmc.SineDisturbance(0.5, 2.0), None]
    batch = simulate_batch(plants, laws, ARM_REFS, 0.6, TS, x0=x0, disturbance=dist, actuators=acts, threads=2)
    for p, c, a, x, b in zip(plants, laws, acts, x0, batch, strict=True):
        _same_metrics(b, mfsmc.simulate(p, c, ARM_REFS, 0.6, TS, x0=x, actuator=a, disturbance=dist).metrics)


def test_a_sweep_of_one_channels_parameter_runs_batched_with_a_channel_dimension(tmp_path: Path) -> None:
    (tmp_path / "arm.toml").write_text(ARM_FILE)
    (tmp_path / "sweep.toml").write_text('scenario = "arm.toml"\n[axes]\n"controller.lam[1]" = [10.0, 40.0]\n'
                                         '"plant.params.m2" = [0.8, 1.2]\n')  # fmt: skip
    res = CliRunner().invoke(cli, ["sweep", str(tmp_path / "sweep.toml"), "--out", str(tmp_path / "out")])
    assert res.exit_code == 0, res.output
    ds = mfsmc.sweeps.open_sweep(tmp_path / "out")
    assert ds["max_abs_error"].dims == ("controller__lam_1", "plant__params__m2", "channel", "derivative")
    assert ds["u_max"].dims == ("controller__lam_1", "plant__params__m2", "channel")
    import tomllib

    for lam in (10.0, 40.0):
        for m2 in (0.8, 1.2):
            data = tomllib.loads(ARM_FILE)
            data["controller"]["lam"] = [20.0, lam]
            data["plant"]["params"] = {"m2": m2}
            single = parse_scenario(data).run().metrics
            cell = ds.sel(controller__lam_1=lam, plant__params__m2=m2)
            for ch in (1, 2):
                got = cell["max_abs_error"].sel(channel=ch).values
                assert got.tolist() == single["max_abs_error"][ch - 1]
                assert float(cell["u_max"].sel(channel=ch)) == single["u_max"][ch - 1]


@pytest.mark.parametrize(
    ("data", "key", "message"),
    [
        ({"reference": [{}, {}], "controller": {"lam": [1.0, 2.0]}}, "controller.lam[2]", "index 2 is out of range"),
        ({"reference": {}, "controller": {"lam": 1.0}}, "controller.lam[0]", "lam is not a list"),
        ({"reference": [{}, {}], "controller": {}}, "controller.eta[0]", "has no 'eta'"),
        ({"reference": [{}, {}], "controller": {"lam": 1.0}}, "controller.lam[x]", "name\\[i\\]"),
    ],
)
def test_an_axis_naming_a_bad_element_is_refused(data: dict, key: str, message: str) -> None:
    from mfsmc.sweeps.spec import apply

    with pytest.raises(ValueError, match=message):
        apply(data, key, 1.0)


def test_carved_arrays_do_not_overlap_and_start_staggered_in_their_pages() -> None:
    from hypothesis import given
    from hypothesis import strategies as st

    from mfsmc.simulation.grid import carve

    @given(st.lists(st.tuples(st.integers(1, 3000), st.integers(1, 4)), min_size=1, max_size=8))
    def check(dims: list[tuple[int, int]]) -> None:
        arrays = carve([(a, b) for a, b in dims])
        for i, (arr, (a, b)) in enumerate(zip(arrays, dims, strict=True)):
            assert arr.shape == (a, b) and arr.flags.c_contiguous
            arr[...] = i
        for i, arr in enumerate(arrays):
            assert np.all(arr == i)  # nothing written by another array
        starts = [arr.__array_interface__["data"][0] - arrays[0].__array_interface__["data"][0] for arr in arrays]
        assert [(s - starts[0]) % 4096 for s in starts] == [(320 * i) % 4096 for i in range(len(arrays))]

    check()


def test_each_channel_reads_through_its_own_sensor() -> None:
    """Noisy, differentiated measurements per channel: a decoupled plant equals the single runs with those sensors."""
    plant = mfsmc.Plant(order=(2, 2), drift=mck2, gain=[0.5, 0.5])
    ctrl = mfsmc.ModelFreeSMC(order=(2, 2), lam=20.0, eta=0.1, K=0.5)
    refs = [mfsmc.Sine(), mfsmc.Sine(0.5)]
    sensors = [mfsmc.Sensor(noise_std=[1e-6, 0.0, 0.0], seed=s, measured_up_to=1, estimator="filtered", cutoff=100.0)
               for s in (11, 12)]  # fmt: skip
    both = mfsmc.simulate(plant, ctrl, refs, 0.5, TS, sensor=sensors)
    for channel, ref, sensor in zip(both.channels, refs, sensors, strict=True):
        single = mfsmc.simulate(mfsmc.mck_linear(), mfsmc.ModelFreeSMC(2, 20.0, 0.1, K=0.5), ref, 0.5, TS, sensor=sensor)
        np.testing.assert_allclose(channel.x, single.x, rtol=0, atol=1e-12)
        np.testing.assert_allclose(channel.u, single.u, rtol=0, atol=1e-12)
    shared = mfsmc.simulate(plant, ctrl, [mfsmc.Sine()] * 2, 0.5, TS, sensor=sensors[0])
    assert not np.array_equal(shared.channels[0].u, shared.channels[1].u)  # the same reference, independent noise
    again = mfsmc.simulate(plant, ctrl, [mfsmc.Sine()] * 2, 0.5, TS, sensor=sensors[0])
    np.testing.assert_array_equal(shared.u, again.u)  # seeded: the same run twice
    with pytest.raises(ValueError, match="the same estimator"):
        mfsmc.simulate(plant, ctrl, refs, 0.5, TS, sensor=[sensors[0], mfsmc.Sensor(measured_up_to=1, estimator="levant", L=1.0)])


# -- single-channel laws, one on each channel --------------------------------------------------------------------------
PER_CHANNEL = [
    pytest.param(lambda: [mfsmc.PID(kp=300.0, ki=20.0, kd=30.0, order=2), mfsmc.PID(kp=100.0, ki=5.0, order=1)], id="pid"),
    pytest.param(lambda: [mfsmc.TDC(2, lam=20.0, reaching_gain=5.0, input_gain=0.6), mfsmc.TDC(1, lam=20.0, reaching_gain=20.0)],
                 marks=pytest.mark.slow, id="tdc"),
    pytest.param(lambda: [mfsmc.IntelligentPID(2, alpha=0.5, kp=100.0, kd=20.0), mfsmc.IntelligentPID(1, alpha=1.0, kp=20.0, ki=5.0)],
                 marks=pytest.mark.slow, id="ipid"),
]  # fmt: skip


@pytest.mark.parametrize("make", PER_CHANNEL)
def test_per_channel_laws_on_a_decoupled_plant_equal_their_single_runs(make) -> None:  # type: ignore[no-untyped-def]
    plant = mfsmc.Plant(order=(2, 1), drift=mck_and_first, gain=[0.5, 1.0])
    refs = [mfsmc.Sine(), mfsmc.Sine(amplitude=0.5, omega=3.0)]
    laws, singles = make(), [mfsmc.mck_linear(), mfsmc.first_order_linear()]
    ctrl = mfsmc.PerChannel(laws)
    both = mfsmc.simulate(plant, ctrl, refs, 1.0, TS)
    slow = mfsmc.simulate(plant, ctrl, refs, 0.01, TS, compiled=False)
    np.testing.assert_array_equal(slow.u, both.u[: len(slow.u)])
    for channel, law, single_plant, ref in zip(both.channels, laws, singles, refs, strict=True):
        single = mfsmc.simulate(single_plant, law, ref, 1.0, TS)
        np.testing.assert_allclose(channel.x, single.x, rtol=0, atol=1e-12)
        np.testing.assert_allclose(channel.u, single.u, rtol=0, atol=1e-12)
        assert list(channel.terms) == list(single.terms) and "sliding_condition" not in channel.metrics


def test_a_scenario_runs_a_pid_on_each_joint_with_gains_per_channel() -> None:
    import tomllib

    text = ARM_FILE.replace("lam = 20.0\neta = 0.1\ninput_gain = [[0.5, -0.5], [-0.5, 1.5]]",
                            'law = "pid"\nkp = [400.0, 200.0]\nki = 10.0\nkd = [40.0, 20.0]\noutput_limits = [-80.0, 80.0]')  # fmt: skip
    sc = parse_scenario(tomllib.loads(text))
    assert isinstance(sc.controller, mfsmc.PerChannel)
    first, second = sc.controller.channel_laws
    assert (first.kp, second.kp, first.ki, second.ki, second.kd) == (400.0, 200.0, 10.0, 10.0, 20.0)
    assert first.output_limits == second.output_limits == (-80.0, 80.0)
    assert not sc.run().diverged
    with pytest.raises(mfsmc.scenarios.ScenarioError, match="channel 2"):
        parse_scenario(tomllib.loads(text.replace("kp = [400.0, 200.0]", "kp = [400.0, -1.0]")))


def test_per_channel_refuses_laws_of_different_kinds() -> None:
    with pytest.raises(ValueError, match="first law's kind"):
        mfsmc.PerChannel([mfsmc.PID(kp=1.0), mfsmc.TDC(2, lam=1.0)])
    with pytest.raises(TypeError, match="single-channel laws"):
        mfsmc.PerChannel([mfsmc.ModelFreeSMC((2, 2), 20.0, 0.1)])


def _arm_with_every_model() -> mfsmc.MultiChannelResult:
    arm = mfsmc.two_link_arm()
    bbar = arm.B(0.0, np.array([0.0, 0.0, math.pi / 2, 0.0]))
    law = mfsmc.ModelFreeSMC(order=(2, 2), lam=20.0, eta=0.1, input_gain=bbar)
    sensor = mfsmc.Sensor(noise_std=[1e-6, 1e-5, 0.0], seed=2, measured_up_to=1, estimator="filtered", cutoff=200.0)
    return mfsmc.simulate(arm, law, [mfsmc.Sine(0.5), mfsmc.Sine(0.5, offset=math.pi / 2)], 0.2, TS,
                          sensor=[sensor, sensor], actuator=mfsmc.Actuator(limits=(-30.0, 30.0), lag=1e-3),
                          disturbance=[mfsmc.SineDisturbance(0.2, 1.0), None], settle=0.0)  # fmt: skip


def _constant_gain_pid() -> mfsmc.MultiChannelResult:
    plant = mfsmc.Plant(order=(2, 1), drift=mck_and_first, gain=[[0.5, 0.1], [0.0, 1.0]])
    law = mfsmc.PerChannel([mfsmc.PID(300.0, 20.0, 25.0), mfsmc.PID(40.0, 5.0, 0.0, order=1)])
    return mfsmc.simulate(plant, law, [mfsmc.Sine(), mfsmc.Sine(0.3)], 0.3, TS, record_every=3, settle=0.0)


@pytest.mark.parametrize("run", [_arm_with_every_model, _constant_gain_pid], ids=["arm-gain-function", "constant-gain"])
def test_the_first_tier_many_channel_loop_computes_what_the_specialised_one_does_to_the_bit(run) -> None:  # type: ignore[no-untyped-def]
    from mfsmc.simulation import kernels

    with kernels.tier("first"):
        first = run()
    with kernels.tier("specialised"):
        own = run()
    assert first.info["compiled"] and not first.info["specialised"] and own.info["specialised"]
    for name in ("t", "x", "x_d", "u", "u_commanded"):
        np.testing.assert_array_equal(getattr(first, name), getattr(own, name), err_msg=name)
    assert json.dumps(first.metrics, sort_keys=True) == json.dumps(own.metrics, sort_keys=True)


def test_a_many_channel_plant_whose_own_loop_is_on_disk_runs_there_at_once(monkeypatch: pytest.MonkeyPatch) -> None:
    from mfsmc.simulation import kernels

    plant = mfsmc.Plant(order=(2, 2), drift=mck2, gain=coupled_gain)
    law = mfsmc.ModelFreeSMC(order=(2, 2), lam=20.0, eta=0.1, K=0.2, input_gain=[[0.5, 0.1], [0.1, 1.0]])
    refs = [mfsmc.Sine(), mfsmc.Sine(0.3)]
    monkeypatch.setenv("MFSMC_OWN_LOOP_AFTER", "inf")
    with kernels.tier("specialised"):
        assert mfsmc.simulate(plant, law, refs, 0.01, TS).info["specialised"]  # compiled, or loaded, and saved
    key = kernels.channels_key(plant, law)
    monkeypatch.delitem(kernels._MODULES, key)
    for record in (kernels.first_tier._FIRST_TIER, kernels.first_tier._SECONDS):  # what this process knew of it:
        monkeypatch.delitem(record, key, raising=False)  # an earlier test here may have run it on the first tier
    assert kernels._specialised_on_disk(key, "mfsmc_channels")  # as a new process sees it
    assert mfsmc.simulate(plant, law, refs, 0.01, TS).info["specialised"]
