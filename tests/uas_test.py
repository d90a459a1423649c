"""Quadrotors with the sensors a vehicle has, against the controllers drone engineers fly."""

from __future__ import annotations

import functools
import json
import sys
import types
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

pytest.importorskip("rotorpy")

from mfsmc.cli.main import cli  # noqa: E402
from mfsmc.uas.bench import Setting, fly_setting  # noqa: E402
from mfsmc.uas.control import CONTROLLERS, ITEMS, Built, Nominal, information_table  # noqa: E402
from mfsmc.uas.control.dispatch import controller_step  # noqa: E402
from mfsmc.uas.control.spec import KINDS  # noqa: E402
from mfsmc.uas.flight import Reference, RotorPyController, fly, fly_rotorpy  # noqa: E402
from mfsmc.uas.metrics import flight_metrics, high_frequency_tv  # noqa: E402
from mfsmc.uas.quadrotor import Quadrotor  # noqa: E402
from mfsmc.uas.scenario import CONDITIONS, Options, gusts, make_trajectory, true_params, vehicle_params  # noqa: E402
from mfsmc.uas.sensing import IDEAL, MOCAP, Sensing, Telemetry  # noqa: E402
from mfsmc.uas.tune import tune  # noqa: E402
from mfsmc.uas.wind import DrydenWind, RotorPyDryden  # noqa: E402

RATE = 100.0


def built(name: str, vehicle: str = "crazyflie", **gains: float) -> Built:
    params = vehicle_params(vehicle)
    return Built.of(CONTROLLERS[name], Nominal(params, RATE, tau_hat=float(params["tau_m"])), **gains)


def test_the_compiled_se3_is_rotorpys_se3control() -> None:
    """RotorPy's gains, no integral: the compiled step gives RotorPy's SE3Control's rotor speeds on random states."""
    from rotorpy.controllers.quadrotor_control import SE3Control
    from scipy.spatial.transform import Rotation

    params = vehicle_params("hummingbird")
    ours, theirs = built("se3_rotorpy", "hummingbird"), SE3Control(params)
    rng = np.random.default_rng(5)
    unclipped = 0
    for _ in range(50):
        q = Rotation.from_rotvec(0.01 * rng.standard_normal(3)).as_quat()
        state = {"x": rng.normal(size=3) * 0.02, "v": rng.normal(size=3) * 0.05, "q": q, "w": 0.02 * rng.normal(size=3)}
        flat = {"x": rng.normal(size=3) * 0.02, "x_dot": rng.normal(size=3) * 0.05, "x_ddot": 0.2 * rng.normal(size=3),
                "yaw": 0.005 * float(rng.normal()), "yaw_dot": 0.01 * float(rng.normal())}  # fmt: skip
        expected = np.clip(theirs.update(0.0, state, flat)["cmd_motor_speeds"], params["rotor_speed_min"],
                           params["rotor_speed_max"])  # fmt: skip
        got = RotorPyController(ours).update(0.0, state, flat)["cmd_motor_speeds"]
        np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-9)
        unclipped += bool(np.all((expected > params["rotor_speed_min"]) & (expected < params["rotor_speed_max"])))
    assert unclipped >= 40  # the check is of the law, not of the limits


def test_the_dispatch_calls_each_controllers_own_step() -> None:
    from mfsmc.uas.control import cascade, indi, px4, se3

    steps = {"cascade": cascade.step, "se3": se3.step, "px4": px4.step, "indi": indi.step}
    meas = np.concatenate([[0.1, -0.2, 1.0], [0.2, 0.0, -0.1], np.eye(3).ravel(), [0.1, 0.2, -0.3]])
    ref = np.array([0.0, 0.0, 1.0, 0.1, 0.0, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0])
    outputs = []
    for name in ("model_free", "se3", "px4", "indi"):
        b = built(name)
        via_dispatch, direct = np.zeros(4), np.zeros(4)
        controller_step(KINDS[b.spec.kind], b.p, b.memory.copy(), 0, meas, ref, np.zeros(4), via_dispatch)
        steps[b.spec.kind](b.p, b.memory.copy(), 0, meas, ref, np.zeros(4), direct)
        np.testing.assert_array_equal(via_dispatch, direct)
        assert np.all(np.isfinite(direct)) and direct.max() > 0
        outputs.append(tuple(direct))
    assert len(set(outputs)) == 4  # four laws, four different commands


def test_the_information_table_comes_from_each_controllers_declaration() -> None:
    table = information_table()
    lines = table.splitlines()
    assert len(lines) == 2 + len(ITEMS)
    for name in ("model_free", "se3", "px4", "indi"):
        assert CONTROLLERS[name].label in lines[0]
        for item in ITEMS:
            assert CONTROLLERS[name].knows[item] in table
    assert "not used" in CONTROLLERS["se3"].knows["rotor speeds"]  # SE3 reads no rotor speeds
    assert CONTROLLERS["model_free"].reads_rotor_model and CONTROLLERS["indi"].reads_rotor_model
    assert not CONTROLLERS["px4"].reads_rotor_model
    guide = (Path(__file__).parents[1] / "docs" / "guide" / "uas.md").read_text(encoding="utf-8")
    assert table in guide  # the guide's table is this one


def test_motion_capture_noise_is_rotorpys() -> None:
    """σ = density·√(rate/2) on x, v, ω and a body-side attitude perturbation of that size, as RotorPy's
    MotionCapture draws them at this rate; ideal sensing is exactly the truth."""
    n = 20_000
    noise = MOCAP.noise(n, 100.0, np.random.default_rng(1))
    expected = np.sqrt(50.0) * np.array([0.0005, 0.005, 0.0005])
    np.testing.assert_allclose([noise[:, 0:3].std(), noise[:, 3:6].std(), noise[:, 10:13].std()], expected, rtol=0.02)
    angle = 2 * np.arccos(np.clip(np.abs(noise[:, 9]), 0, 1))
    assert np.sqrt(np.mean(angle**2)) == pytest.approx(np.sqrt(3) * np.sqrt(50.0) * 0.0005, rel=0.03)
    ideal = IDEAL.noise(10, 100.0, np.random.default_rng(1))
    assert np.all(ideal[:, :9] == 0) and np.all(ideal[:, 9] == 1) and np.all(ideal[:, 10:] == 0)


def test_rotorpy_drydengust_is_ported_exactly_and_its_sigma_made_the_realised_one(monkeypatch: pytest.MonkeyPatch) -> None:
    """RotorPy's DrydenGust (imported with a stand-in for torch, which its module imports but this class does not
    use) with σ × our scale gives our series to 1e-9; and what it realises is then the σ stated."""
    stub = types.ModuleType("torch")
    stub.tensor = lambda *a, **k: None  # type: ignore[attr-defined]
    stub.Tensor = type("Tensor", (), {})  # type: ignore[attr-defined]  # what SciPy looks for in a loaded torch
    monkeypatch.setitem(sys.modules, "torch", stub)
    monkeypatch.delitem(sys.modules, "rotorpy.wind.dryden_winds", raising=False)
    monkeypatch.delitem(sys.modules, "rotorpy.wind.dryden_utils", raising=False)
    from rotorpy.wind.dryden_winds import DrydenGust

    ours = RotorPyDryden(mean=(1.0, 0.0, 0.0), sigma=(1.0, 1.0, 0.5), dt=0.01, seed=4)
    np.random.seed(4)
    theirs = DrydenGust(dt=0.01, avg_wind=np.array([1.0, 0.0, 0.0]), sig_wind=np.array([1.0, 1.0, 0.5]) * ours.scale)
    series = np.array([theirs.update(0.0, np.zeros(3)) for _ in range(2000)])
    np.testing.assert_allclose(ours.series(2000), series, atol=1e-9)
    assert ours.scale == pytest.approx([30.7, 30.7, 30.7], abs=0.05)  # RotorPy realises 1/30.7 of its σ at 10 ms
    long = RotorPyDryden(sigma=(1.0, 1.0, 0.5), dt=0.01, seed=1).series(400_000)
    np.testing.assert_allclose(long.std(axis=0), [1.0, 1.0, 0.5], rtol=0.15)  # L_u/V = 15 s: 270 correlation times


def test_drydenwind_series_is_its_update_loop() -> None:
    a, b = DrydenWind(mean=(2.0, 0.0, 0.0), seed=3, dt=0.01), DrydenWind(mean=(2.0, 0.0, 0.0), seed=3, dt=0.01)
    loop = np.array([a.update(k * 0.01, np.zeros(3)) for k in range(600)])
    np.testing.assert_allclose(b.series(600), loop, atol=1e-9)


def test_high_frequency_tv_and_saturation_by_hand() -> None:
    ts = 0.01
    t = np.arange(0, 10, ts)
    slow = np.column_stack([500 * np.sin(0.5 * t)])
    assert high_frequency_tv(slow, ts) < 0.01 * np.abs(np.diff(slow[:, 0])).sum() / 10  # slow: next to nothing passes
    alternating = np.where(np.arange(t.size) % 2, 1.0, -1.0)[:, None]
    # a centred moving average of 25 samples of ±1 is ±1/25: the rest, 2·(1 − 1/25) a sample, 100 samples a second
    assert high_frequency_tv(alternating, ts) == pytest.approx(2 * (1 - 1 / 25) * 100, rel=0.01)
    b = built("se3_rotorpy", "hummingbird")
    traj, _ = make_trajectory("circle")
    f = fly(Quadrotor.from_rotorpy(vehicle_params("hummingbird")), b, Reference.sample(traj, 0.01, 3.0), IDEAL)
    m = flight_metrics(f)
    assert m["saturation"] == 0.0 and 0 < m["thrust_margin"] < 1 and m["motor_power"] > 0


@pytest.mark.parametrize("name", ["model_free", "se3", "px4", "indi"])
def test_a_compiled_flight_is_a_rotorpy_flight(name: str) -> None:
    """Each controller in RotorPy's Environment (its Multirotor integrated to 1e-11, the same motion-capture noise
    samples through use_mocap, the same gusts) and in the compiled loop: the same flight."""
    params = vehicle_params("crazyflie")
    b = built(name, **tuned(name, "crazyflie"))
    traj, start = make_trajectory("lissajous")
    ref = Reference.sample(traj, 0.01, 2.5)
    wind = gusts("gusts", 3, 0.01, ref.t.size)
    compiled = fly(Quadrotor.from_rotorpy(params), b, ref, MOCAP, seed=2, wind=wind)
    theirs = fly_rotorpy(params, b, traj, ref.t[-1], MOCAP, seed=2, wind=wind, tight=True)
    assert not compiled.crashed and theirs.x.shape == compiled.x.shape
    assert np.abs(theirs.x - compiled.x).max() < 1e-6
    assert np.abs(theirs.command - compiled.command).max() < 1e-3


def test_the_cascade_without_rotor_speeds_flies_the_crazyflie_under_rotorpys_own_mocap() -> None:
    """RotorPy's own MotionCapture (its global draws, seeded), RotorPy's own loop, no rotor speeds read: the tuned
    model-free cascade holds the circle and its rotor commands are at a limit less than 5 % of the time."""
    from rotorpy.environments import Environment
    from rotorpy.vehicles.multirotor import Multirotor

    params = vehicle_params("crazyflie")
    b = built("model_free", **tuned("model_free", "crazyflie"))
    traj, start = make_trajectory("circle")
    quad = Quadrotor.from_rotorpy(params)
    s = quad.state(x=start, v=traj.update(0.0)["x_dot"])
    state = {"x": s[0:3], "v": s[3:6], "q": s[6:10], "w": s[10:13], "wind": np.zeros(3), "rotor_speeds": s[13:]}
    np.random.seed(11)
    env = Environment(vehicle=Multirotor(params, initial_state=state), controller=RotorPyController(b), trajectory=traj,
                      sim_rate=100)  # fmt: skip
    r = env.run(t_final=6.0, use_mocap=True, terminate=False, plot=False, animate_bool=False, verbose=False)
    t, x = np.asarray(r["time"]), np.asarray(r["state"]["x"])
    command = np.asarray(r["control"]["cmd_motor_speeds"])
    after = t >= 2.0
    error = np.linalg.norm(x - np.asarray(r["flat"]["x"]), axis=1)[after]
    at_limit = np.mean((command[after] <= params["rotor_speed_min"]) | (command[after] >= params["rotor_speed_max"]))
    assert np.sqrt(np.mean(error**2)) < 0.03 and at_limit < 0.05


@functools.lru_cache
def tuned(name: str, vehicle: str) -> dict[str, float]:
    """The controller's gains as `mfsmc uas` tunes them, with a small budget (the tests' own tuning)."""
    return tune(CONTROLLERS[name], vehicle, budget=BUDGET).gains


BUDGET = 96  # the default


@pytest.mark.parametrize("name", ["px4", "indi"])
@pytest.mark.parametrize("trajectory", ["hover_step", "circle"])
def test_the_baselines_hover_and_track_a_circle(name: str, trajectory: str) -> None:
    """PX4-style cascade and INDI, tuned as `mfsmc uas` tunes them for the Hummingbird, under motion-capture noise in
    gusts: within the guide's documented errors, the hover step within 30 mm RMS after 2 s, the circle within 50 mm
    (measured, 20 seeds of 30 s: 8–25 mm and 9–45 mm)."""
    gains = tuned(name, "hummingbird")
    runs = fly_setting(Setting("hummingbird", trajectory, "gusts"), name, gains, [0, 1])
    for run in runs:
        m = run.metrics
        assert not m["crashed"] and m["rms_position_error"] < (0.03 if trajectory == "hover_step" else 0.05), m


def test_telemetry_is_read_only_by_controllers_with_a_rotor_model() -> None:
    params = vehicle_params("crazyflie")
    nominal = Nominal(params, RATE, tau_hat=0.072, telemetry=True)
    b = Built.of(CONTROLLERS["model_free"], nominal, **tuned("model_free", "crazyflie"))
    traj, _ = make_trajectory("circle")
    ref = Reference.sample(traj, 0.01, 4.0)
    quad = Quadrotor.from_rotorpy(params)
    with pytest.raises(ValueError, match="Telemetry"):
        fly(quad, b, ref, MOCAP)
    f = fly(quad, b, ref, Sensing(telemetry=Telemetry(sigma=20.0, quantum=5.0, rate=50.0)), seed=1)
    assert not f.crashed and flight_metrics(f)["rms_position_error"] < 0.05
    with pytest.raises(ValueError, match="cannot exceed the control rate"):
        Telemetry(rate=200.0).every(100.0)
    with pytest.raises(ValueError, match="telemetry sigma"):
        Telemetry(sigma=-1.0)
    with pytest.raises(ValueError, match="RotorPy hands"):
        RotorPyController(b)


def test_the_true_vehicle_differs_from_the_nominal_as_the_condition_says() -> None:
    params = vehicle_params("hummingbird")
    p = true_params(params, CONDITIONS["com_offset"])
    arm = np.linalg.norm(params["rotor_pos"]["r1"][:2])
    shift = np.asarray(params["rotor_pos"]["r1"]) - np.asarray(p["rotor_pos"]["r1"])
    assert np.linalg.norm(shift) == pytest.approx(0.1 * arm) and p["mass"] == params["mass"]
    heavy = true_params(params, CONDITIONS["heavy"])
    assert heavy["mass"] == pytest.approx(1.3 * params["mass"]) and heavy["k_eta"] == params["k_eta"]
    assert true_params(params, CONDITIONS["inertia_minus"])["Izz"] == pytest.approx(0.7 * params["Izz"])
    nominal = Options().nominal(params, CONDITIONS["tau_double"], True)
    assert nominal.tau_hat == pytest.approx(2 * params["tau_m"])


def test_bad_input_is_refused_in_one_line_and_nothing_is_written(tmp_path: Path) -> None:
    bad = [["--vehicles", "blimp"], ["--trajectories", "loop"], ["--controllers", "lqr"], ["--conditions", "storm"],
           ["--tau-hat", "0"], ["--tau-hat", "-0.01"], ["--noise", "-1"], ["--telemetry", "10,1,500"],
           ["--telemetry", "-1,1,50"], ["--telemetry", "10,1"], ["--seeds", "0"], ["--budget", "x"], ["--t-final", "1"]]  # fmt: skip
    for args in bad:
        out = tmp_path / "bad"
        r = CliRunner().invoke(cli, ["uas", *args, "--out", str(out)])
        assert r.exit_code == 2 and "Traceback" not in r.output and not out.exists(), (args, r.output)
        assert len(r.output.strip().splitlines()) == 1, (args, r.output)


def test_mfsmc_uas_writes_its_report(tmp_path: Path) -> None:
    out = tmp_path / "uas"
    r = CliRunner().invoke(cli, ["uas", "--quick", "--vehicles", "hummingbird", "--controllers", "model_free,se3",
                                 "--seeds", "2", "--budget", "2", "--t-final", "3", "--jobs", "1", "--out", str(out),
                                 "--json"])  # fmt: skip
    assert r.exit_code == 0, r.output
    doc = json.loads(r.output.strip().splitlines()[-1])
    assert {c["controller"] for c in doc["cells"]} == {"model_free", "se3"} and all(c["seeds"] == 2 for c in doc["cells"])
    assert {t["controller"] for t in doc["tuning"]} == {"model_free", "se3"}
    full = json.loads((out / "uas.json").read_text())
    assert len(full["runs"]) == 2 * 2 * 2 and full["cells"] == doc["cells"] and "rotorpy" not in full
    report = (out / "report.md").read_text()
    assert "What each controller knows" in report and CONTROLLERS["se3"].knows["mass"] in report


@pytest.mark.slow
def test_mfsmc_uas_rotorpy_flies_the_subset_in_rotorpy_itself(tmp_path: Path) -> None:
    out = tmp_path / "uas"
    r = CliRunner().invoke(cli, ["uas", "--quick", "--vehicles", "hummingbird", "--controllers", "model_free,se3",
                                 "--seeds", "2", "--budget", "24", "--t-final", "4", "--jobs", "1", "--rotorpy", "--out", str(out)])  # fmt: skip
    assert r.exit_code == 0, r.output
    agreement = json.loads((out / "uas.json").read_text())["rotorpy"]  # the circle in gusts in RotorPy itself
    assert [(a["vehicle"], a["controller"]) for a in agreement] == [("hummingbird", "model_free"), ("hummingbird", "se3")]
    for a in agreement:  # RotorPy's default integrator: the same flight to well within a millimetre
        assert a["largest_distance"] < 1e-3 and a["rotorpy_rms_position_error"] == pytest.approx(
            a["compiled_rms_position_error"], rel=0.05)
    assert "RotorPy itself" in (out / "report.md").read_text()
