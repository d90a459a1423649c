"""The compiled quadrotor against RotorPy's Multirotor and by hand; the map of where each controller breaks as the
rotors lag."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

pytest.importorskip("rotorpy")

from mfsmc.cli.main import cli  # noqa: E402
from mfsmc.uas.control import CONTROLLERS, Built, Nominal  # noqa: E402
from mfsmc.uas.flight import Reference, fly  # noqa: E402
from mfsmc.uas.lag_map import lag_map, rows  # noqa: E402
from mfsmc.uas.quadrotor import GRAVITY, ROTORS, Quadrotor, derivative  # noqa: E402
from mfsmc.uas.scenario import make_trajectory, vehicle_params  # noqa: E402
from mfsmc.uas.sensing import IDEAL  # noqa: E402

WIND = np.array([1.0, 0.5, 0.0])


def tight_multirotor(params: dict, aero: bool, state: dict | None = None):  # type: ignore[no-untyped-def]
    from rotorpy.vehicles.multirotor import Multirotor

    kwargs = {} if state is None else {"initial_state": state}
    return Multirotor(params, aero=aero, integrator_kwargs={"method": "DOP853", "rtol": 1e-11, "atol": 1e-12}, **kwargs)


def as_dict(s: np.ndarray, wind: np.ndarray = WIND) -> dict[str, np.ndarray]:
    return {"x": s[0:3].copy(), "v": s[3:6].copy(), "q": s[6:10].copy(), "w": s[10:13].copy(), "wind": wind.copy(),
            "rotor_speeds": s[13:].copy()}  # fmt: skip


@pytest.mark.parametrize(("vehicle", "aero"), [("crazyflie", False), ("crazyflie", True), ("hummingbird", True),
                                               pytest.param("hummingbird", False, marks=pytest.mark.slow)])  # fmt: skip
def test_the_compiled_quadrotor_moves_as_rotorpys_multirotor(vehicle: str, aero: bool) -> None:
    """The same rotor-speed commands (seeded, ±3 % about hover, a new one every 10 ms) and the same wind for 2 s:
    RotorPy's Multirotor integrated to 1e-11 and the compiled RK4 (steps of 1 ms or τ_m/4) give the same states."""
    params = vehicle_params(vehicle)
    quad = Quadrotor.from_rotorpy(params, aero=aero)
    rp = tight_multirotor(params, aero)
    s = quad.state(v=(0.3, -0.2, 0.1))
    theirs = as_dict(s)
    rng = np.random.default_rng(7)
    worst = np.zeros(5)
    for _ in range(200):
        cmd = quad.hover_speed() * (1.0 + 0.03 * rng.standard_normal(4))
        theirs = rp.step(theirs, {"cmd_motor_speeds": cmd}, 0.01)
        theirs["wind"] = WIND
        s = quad.step(s, cmd, 0.01, wind=WIND)
        parts = [(0, 3, "x"), (3, 6, "v"), (6, 10, "q"), (10, 13, "w"), (13, 17, "rotor_speeds")]
        worst = np.maximum(worst, [np.abs(s[a:b] - theirs[k]).max() for a, b, k in parts])
    assert np.linalg.norm(s[0:3]) > 0.5  # it went somewhere: the check is not of a vehicle at rest
    # measured: 3e-10 m (Crazyflie), 2e-6 m (Hummingbird, τ_m = 5 ms) in position
    assert worst[0] < 1e-5 and worst[1] < 1e-5 and worst[2] < 1e-6 and worst[3] < 1e-5 and worst[4] < 1e-3


def test_by_hand_hover_thrust_yaw_moment_and_free_fall() -> None:
    quad = Quadrotor.from_rotorpy(vehicle_params("crazyflie"), aero=False)
    v, inertia, inv_inertia, rotors = quad.packed()
    w0, d = 1800.0, 50.0
    speeds = np.array([w0 + d, w0 - d, w0 + d, w0 - d])  # rotors 1 and 3 turn one way: a pure yaw moment
    s = quad.state(rotor_speeds=speeds)
    out = np.zeros_like(s)
    derivative(s, speeds, np.zeros(3), v, inertia, inv_inertia, rotors, out)
    thrust = quad.k_eta * np.sum(speeds**2)
    assert out[5] == pytest.approx(thrust / quad.mass - GRAVITY, rel=1e-12)
    assert out[12] == pytest.approx(8 * quad.k_m * w0 * d / inertia[2, 2], rel=1e-12)  # k_m·Σ±ϖ² = 8·k_m·ϖ0·δ
    assert np.abs(out[10:12]).max() < 1e-9 * abs(out[12])  # no roll or pitch: the thrusts are symmetric
    assert np.all(out[ROTORS:] == 0.0)  # the rotors are at their command
    hover = quad.step(quad.state(x=(0, 0, 1)), [quad.hover_speed()] * 4, 0.5)
    assert np.abs(hover[:13] - quad.state(x=(0, 0, 1))[:13]).max() < 1e-12
    off = quad.replace(tau_m=0.0, speed_limits=(0.0, 2500.0))  # rotors stopped at once: free fall, exact in RK4
    fall = off.step(off.state(x=(0, 0, 5), v=(1.0, 0.0, 0.0)), [0.0] * 4, 0.5)
    assert fall[0] == pytest.approx(0.5, abs=1e-12) and fall[2] == pytest.approx(5 - 0.5 * GRAVITY * 0.25, abs=1e-12)


def test_a_tumbling_body_keeps_its_energy_and_momentum() -> None:
    """Rotors stopped and an asymmetric inertia with products: the torque-free body's kinetic energy and its angular
    momentum's length are invariants; RK4 keeps them to 1e-9 over 2 s."""
    params = {**vehicle_params("hummingbird"), "Ixy": 4e-4, "Iyz": -2e-4, "Ixz": 1e-4, "Iyy": 0.005}
    quad = Quadrotor.from_rotorpy(params, aero=False, tau_m=0.0)
    s = quad.state(w=(3.0, -1.0, 2.0), rotor_speeds=np.zeros(4))
    inertia = quad.inertia

    def invariants(s: np.ndarray) -> tuple[float, float]:
        w = s[10:13]
        return 0.5 * w @ inertia @ w, float(np.linalg.norm(inertia @ w))

    e0, h0 = invariants(s)
    for _ in range(200):
        s = quad.step(s, np.zeros(4), 0.01)
    e1, h1 = invariants(s)
    assert abs(e1 / e0 - 1) < 1e-9 and abs(h1 / h0 - 1) < 1e-9
    assert abs(np.linalg.norm(s[6:10]) - 1.0) < 1e-15


def test_bad_input_names_what_is_wrong() -> None:
    params = vehicle_params("crazyflie")
    with pytest.raises(ValueError, match="quad_params has no"):
        Quadrotor.from_rotorpy({"mass": 1.0})
    with pytest.raises(ValueError, match="unknown override"):
        Quadrotor.from_rotorpy(params, Ixx=1.0)
    with pytest.raises(ValueError, match="tau_m must be"):
        Quadrotor.from_rotorpy(params, tau_m=-0.01)
    with pytest.raises(ValueError, match="inertia"):
        Quadrotor.from_rotorpy({**params, "Ixx": -1.0})
    quad = Quadrotor.from_rotorpy(params)
    with pytest.raises(ValueError, match="command must be 4"):
        quad.step(quad.state(), [1.0, 2.0], 0.01)
    with pytest.raises(ValueError, match="q must be 4"):
        quad.state(q=(0.0, 0.0, 1.0))
    with pytest.raises(ValueError, match="tau_hat must be"):
        Nominal(params, 100.0, tau_hat=0.0)
    with pytest.raises(ValueError, match="has no gain"):
        Built.of(CONTROLLERS["se3"], Nominal(params, 100.0, tau_hat=0.07), kp=1.0)
    traj, _ = make_trajectory("circle")
    ctrl = Built.of(CONTROLLERS["se3"], Nominal(params, 100.0, tau_hat=0.07))
    with pytest.raises(ValueError, match="controller's period"):
        fly(quad, ctrl, Reference.sample(traj, 0.02, 3.0), IDEAL)
    for kwargs, match in [({"vehicle": "x"}, "vehicle must be"), ({"trajectories": ["x"]}, "trajectory must be"),
                          ({"tau_m": [0.01, 0.005]}, "tau_m must increase"), ({"tau_ratio": [0.0]}, "tau_ratio must"),
                          ({"controllers": ["lqr"]}, "controller must be"), ({"t_final": 1.0}, "t_final")]:  # fmt: skip
        with pytest.raises(ValueError, match=match):
            lag_map(**kwargs)  # type: ignore[arg-type]


def test_the_lag_map_has_the_vehicle_as_built_on_its_grid_and_se3_ignores_tau_hat() -> None:
    """The Crazyflie's own 72 ms joins the τ_m axis; SE3Control reads no τ̂, so its cells are the same along the
    ratio axis; a cell where a seed crashed has failed."""
    ds = lag_map("crazyflie", trajectories=["circle"], tau_m=[0.02, 0.2], tau_ratio=[0.5, 1.0], controllers=["se3", "indi"],
                 seeds=2, t_final=4.0)  # fmt: skip
    assert ds["tau_m"].values.tolist() == [0.02, 0.072, 0.2]
    se3 = ds["rms_position_error"].sel(controller="se3").values
    np.testing.assert_array_equal(se3[..., 0, :], se3[..., 1, :])
    crashed = ds["crashed"].values.any(axis=-1)
    assert np.all(ds["failed"].values[crashed])
    doc = rows(ds)
    assert len(doc["cells"]) == 2 * 3 * 2 and doc["nominal_tau_m"] == 0.072


def test_the_lag_maps_bbar_axis_tells_every_controller_a_wrong_mass_and_inertia() -> None:
    """b̄/b = 1/4 breaks time-delay estimation's condition 0 < b/b̄ < 2 and a seed crashes; b̄/b = 4 keeps it but
    corrects a quarter as much each sample: it tracks, with a larger error than the truth gives."""
    ds = lag_map("hummingbird", trajectories=["circle"], tau_m=[0.005], tau_ratio=[1.0], controllers=["model_free"],
                 seeds=2, t_final=4.0, bbar_scale=[0.25, 1.0, 4.0])  # fmt: skip
    failed = ds["failed"].values.ravel().tolist()
    rms = np.median(ds["rms_position_error"].values.reshape(3, 2), axis=1)
    assert failed[:2] == [True, False] and ds["crashed"].values.reshape(3, 2)[0].any()
    assert rms[2] > 3 * rms[1]


def test_mfsmc_uas_map_writes_the_map_and_refuses_bad_input(tmp_path: Path) -> None:
    out = tmp_path / "map"
    args = ["uas-map", "--vehicle", "hummingbird", "--trajectories", "circle", "--controllers", "se3", "--tau-m", "0.005",
            "--tau-ratio", "1", "--seeds", "1", "--budget", "2", "--t-final", "3", "--jobs", "1", "--out", str(out), "--json"]  # fmt: skip
    r = CliRunner().invoke(cli, args)
    assert r.exit_code == 0, r.output
    doc = json.loads(r.output.strip().splitlines()[-1])
    assert len(doc["cells"]) == 1 and doc["cells"][0]["controller"] == "se3"
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == ["lag_map.json", "lag_map.nc",
                                                                                   "lag_map.png"]  # fmt: skip
    assert json.loads((out / "lag_map.json").read_text())["cells"] == doc["cells"]
    for bad in (["--tau-m", "0:1:2"], ["--tau-ratio", "1:2"], ["--controllers", "rotors"], ["--tau-m", "-1"],
                ["--vehicle", "blimp"], ["--seeds", "0"], ["--bbar-scale", "0"]):  # fmt: skip
        fresh = tmp_path / "bad"
        r = CliRunner().invoke(cli, ["uas-map", *bad, "--out", str(fresh)])
        assert r.exit_code == 2 and "Traceback" not in r.output and not fresh.exists(), (bad, r.output)
