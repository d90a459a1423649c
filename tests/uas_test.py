"""The model-free cascade flies RotorPy's quadrotors, against RotorPy's own geometric controller."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

pytest.importorskip("rotorpy")

from mfsmc.cli.main import cli  # noqa: E402
from mfsmc.uas import rotorpy_controller  # noqa: E402
from mfsmc.uas.bench import Case, fly, matrix, vehicle_params  # noqa: E402
from mfsmc.uas.wind import DrydenWind  # noqa: E402

T = 4.0  # s of flight: past the 2 s the errors are taken after


@pytest.mark.parametrize("vehicle", ["crazyflie", pytest.param("hummingbird", marks=pytest.mark.slow)])
def test_gusts_and_an_unknown_payload_below_se3(vehicle: str) -> None:
    ours = fly(Case(vehicle, "hover_step", "gusts", "heavy", "model_free"), T)
    se3 = fly(Case(vehicle, "hover_step", "gusts", "heavy", "se3"), T)
    assert not ours.crashed and ours.rms_position_error < se3.rms_position_error


@pytest.mark.slow
def test_the_boundary_layer_tracks_as_the_sign_with_less_chatter() -> None:
    case = Case("crazyflie", "circle", "none", "nominal", "model_free")
    layer, sign = fly(case, T), fly(case, T, switching="sign")
    assert layer.rms_position_error < 1.2 * sign.rms_position_error
    assert layer.rotor_variation() < 0.5 * sign.rotor_variation()  # type: ignore[operator]


@pytest.mark.parametrize("law", ["tdc", pytest.param("ipid", marks=pytest.mark.slow), pytest.param("pid", marks=pytest.mark.slow)])
def test_every_law_of_the_plug_in_interface_sits_in_the_cascade(law: str) -> None:
    from rotorpy.environments import Environment
    from rotorpy.trajectories.hover_traj import HoverTraj
    from rotorpy.vehicles.multirotor import Multirotor

    params = vehicle_params("hummingbird")
    ctrl = rotorpy_controller(params, law=law)
    assert ctrl.position.channel_laws[0].kind.name == law
    hover = np.sqrt(params["mass"] * 9.81 / 4 / params["k_eta"])
    start = {"x": np.array([0.0, 0.0, 1.0]), "v": np.zeros(3), "q": np.array([0.0, 0.0, 0.0, 1.0]), "w": np.zeros(3),
             "wind": np.zeros(3), "rotor_speeds": np.full(4, hover)}  # fmt: skip
    env = Environment(vehicle=Multirotor(params, initial_state=start), controller=ctrl,
                      trajectory=HoverTraj(x0=np.array([0.3, 0.0, 1.2])), sim_rate=100)  # fmt: skip
    r = env.run(t_final=T, terminate=False, plot=False, animate_bool=False, verbose=False)
    target = np.array([0.3, 0.0, 1.2])
    first, final = (np.linalg.norm(r["state"]["x"][i] - target) for i in (0, -1))
    if law == "pid":  # no estimate of gravity but its integral: on its way
        assert final < 0.5 * first
    else:
        assert final < 0.01


def test_the_laws_read_the_wrench_the_rotor_speeds_give_not_their_own_commands() -> None:
    """The applied wrench from the rotor speeds is the u_{k-1} of the laws' time-delay estimate."""
    params = vehicle_params("crazyflie")
    ctrl = rotorpy_controller(params)
    state = {"x": np.array([0.0, 0.0, 0.1]), "v": np.zeros(3), "q": np.array([0.0, 0.0, 0.0, 1.0]), "w": np.zeros(3),
             "rotor_speeds": np.full(4, 1500.0)}  # fmt: skip
    flat = {"x": np.zeros(3), "x_dot": np.zeros(3), "x_ddot": np.zeros(3), "yaw": 0.0}
    ctrl.update(0.0, state, flat)
    ctrl.update(0.01, state, flat)  # the rotors did not follow the first command: the laws must know it
    thrust, _ = ctrl.applied_wrench(state["rotor_speeds"])
    assert thrust == pytest.approx(4 * params["k_eta"] * 1500.0**2)
    z, terms = ctrl.position.channel_laws[2], ctrl.position.terms[2]
    assert terms.s == pytest.approx(z.lam * 0.1)  # s = ż̃ + λ·z̃, the error is there
    # u_cmd = u_{k-1} − (ṡ + k_s·s + w)/b̄ with u_{k-1} the applied thrust (upright: the world z force)
    assert terms.u_cmd + (terms.sdot + z.reaching_gain * terms.s + terms.w) / z.input_gain == pytest.approx(thrust, rel=1e-12)


def test_dryden_gusts_have_their_sigma_and_correlation_time() -> None:
    wind = DrydenWind(mean=(2.0, 0.0, 0.0), sigma=(1.0, 0.8, 0.5), length=(2.0, 2.0, 1.0), seed=3, dt=0.01)
    g = np.array([wind.update(k * 0.01, np.zeros(3)) for k in range(100_000)])  # 1000 correlation times of u
    np.testing.assert_allclose(g.std(axis=0), [1.0, 0.8, 0.5], rtol=0.05)
    u = g[:, 0] - g[:, 0].mean()
    spectrum = np.fft.rfft(u, 2 * len(u))
    ac = np.fft.irfft(spectrum * np.conj(spectrum))[: len(u)]
    lag = np.argmax(ac / ac[0] < np.exp(-1.0)) * 0.01
    assert lag == pytest.approx(2.0 / 2.0, rel=0.1)  # L/V
    again = DrydenWind(mean=(2.0, 0.0, 0.0), sigma=(1.0, 0.8, 0.5), length=(2.0, 2.0, 1.0), seed=3, dt=0.01)
    assert np.array_equal(again.update(1.0, np.zeros(3)), g[100])  # seeded: the same gusts
    assert np.array_equal(wind.update(1.0, np.zeros(3)), g[100])  # going back in time starts it again


def test_mfsmc_uas_quick_flies_both_vehicles_within_the_targets(tmp_path: Path) -> None:
    """The circle in calm air within 1.5× SE3Control's RMS error, in gusts below it, on both vehicles, through
    RotorPy itself; the JSON and the report."""
    out = tmp_path / "uas"
    done = CliRunner().invoke(cli, ["uas", "--quick", "--json", "--out", str(out), "--t-final", "4", "--jobs", "2"])
    assert done.exit_code == 0, done.output
    doc = json.loads(done.output.strip().splitlines()[-1])
    assert len(doc["runs"]) == 8 and set(doc["runs"][0]) == {"vehicle", "trajectory", "wind", "payload", "controller",
                                                             "rms_position_error", "max_position_error", "crashed",
                                                             "rotor_variation"}  # fmt: skip
    assert not any(r["crashed"] for r in doc["runs"])
    rms = {(r["vehicle"], r["wind"], r["controller"]): r["rms_position_error"] for r in doc["runs"]}
    for vehicle in ("crazyflie", "hummingbird"):
        assert rms[vehicle, "none", "model_free"] < 1.5 * rms[vehicle, "none", "se3"]
        assert rms[vehicle, "none", "model_free"] < 0.01  # metres
        assert rms[vehicle, "gusts", "model_free"] < rms[vehicle, "gusts", "se3"]
    assert {p.name for p in out.iterdir()} >= {"report.html", "report.md", "uas.json", "figures"}
    assert len(list((out / "figures").glob("*.png"))) == 4 and "SE3Control" in (out / "report.md").read_text()


def test_the_matrix_and_bad_input() -> None:
    assert len(matrix()) == 2 * 4 * 3 * 2 * 2
    with pytest.raises(ValueError, match="vehicle must be one of"):
        matrix(["blimp"])
    with pytest.raises(ValueError, match="law must be one of"):
        rotorpy_controller(vehicle_params("crazyflie"), law="lqr")
    with pytest.raises(ValueError, match="unknown option"):
        rotorpy_controller(vehicle_params("crazyflie"), lam=3.0)
    with pytest.raises(ValueError, match="quad_params has no 'tau_m'"):
        rotorpy_controller({k: v for k, v in vehicle_params("crazyflie").items() if k != "tau_m"})
    bad = CliRunner().invoke(cli, ["uas", "--vehicles", "blimp", "--out", "x"])
    assert bad.exit_code == 2 and bad.output.startswith("mfsmc: error: vehicle must be one of")
