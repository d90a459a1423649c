"""MuJoCo models as plants: the same plant written as a drift gives the same run; the arms MuJoCo's packages ship."""

from __future__ import annotations

import math
import os
import warnings

import numpy as np
import pytest

from mfsmc import (
    PID,
    InverseDynamics,
    ModelFreeSMC,
    PerChannel,
    Plant,
    Sine,
    TDEStabilityWarning,
    propose_input_gain,
    simulate,
    tde_margin,
)

mujoco = pytest.importorskip("mujoco")
from mfsmc import MujocoPlant  # noqa: E402

# 2ẍ + 0.8ẋ + 2x = u, and a pendulum of a point mass 0.5 kg on 0.4 m with friction 0.05, for MuJoCo.
MCK = """<mujoco><option timestep="1e-4" integrator="RK4" gravity="0 0 0"/><worldbody><body>
  <joint name="x" type="slide" axis="1 0 0" stiffness="2" damping="0.8"/>
  <geom type="sphere" size="0.1" mass="2"/></body></worldbody>
  <actuator><motor joint="x" gear="4" ctrlrange="-1 1"/></actuator></mujoco>"""
PENDULUM = """<mujoco><option timestep="1e-4" integrator="RK4" gravity="0 0 -9.81"/><worldbody><body>
  <joint name="q" type="hinge" axis="0 1 0" damping="0.05"/>
  <inertial pos="0 0 -0.4" mass="0.5" diaginertia="1e-6 1e-6 1e-6"/></body></worldbody>
  <actuator><motor joint="q" gear="2"/></actuator></mujoco>"""


def test_a_mujoco_plant_is_the_drift_it_writes() -> None:
    """A slide joint with a spring and a damper, the gear divided out, the torque limit applied."""
    plant = MujocoPlant.from_xml_string(MCK)
    assert plant.order == (2,) and plant.joints == ("x",) and plant.torque_limits == [(-4.0, 4.0)]
    assert plant.input_matrix()[0, 0] == pytest.approx(0.5, rel=1e-12)
    law = ModelFreeSMC((2,), lam=20.0, eta=0.1, input_gain=[0.5], u_limits=plant.torque_limits)
    written = Plant(order=(2,), drift=lambda t, x: (-(0.8 * x[1] + 2.0 * x[0]) / 2.0,), gain=[[0.5]])
    ours = simulate(plant, law, [Sine(2.0)], 2.0, 1e-3)
    theirs = simulate(written, law, [Sine(2.0)], 2.0, 1e-3, substeps=10)  # MuJoCo's RK4 at its 1e-4 s step
    assert np.abs(ours.u).max() == pytest.approx(4.0)  # the limit bites, and the law feeds back what was applied
    np.testing.assert_allclose(ours.x, theirs.x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ours.u, theirs.u, rtol=0, atol=1e-12)


def test_a_hinge_under_gravity_is_the_pendulum_it_writes() -> None:
    plant = MujocoPlant.from_xml_string(PENDULUM)
    inertia = 0.5 * 0.4**2 + 1e-6

    def drift(t, x):  # type: ignore[no-untyped-def]
        return ((-0.5 * 9.81 * 0.4 * math.sin(x[0]) - 0.05 * x[1]) / inertia,)

    written = Plant(order=(2,), drift=drift, gain=[[1.0 / inertia]])
    law = ModelFreeSMC((2,), lam=15.0, eta=0.1, input_gain=[1.0 / inertia])
    ours = simulate(plant, law, [Sine(1.0, omega=3.0)], 2.0, 1e-3)
    theirs = simulate(written, law, [Sine(1.0, omega=3.0)], 2.0, 1e-3, substeps=10)
    np.testing.assert_allclose(ours.x, theirs.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(ours.u, theirs.u, rtol=0, atol=1e-9)


def reacher() -> MujocoPlant:
    import dm_control

    return MujocoPlant(os.path.join(os.path.dirname(dm_control.__file__), "suite", "reacher.xml"), timestep=1e-3,
                       integrator="RK4")  # fmt: skip


REFS = [Sine(0.5, omega=2.0), Sine(0.5, omega=2.0, offset=math.pi / 2)]


def sampled_gains(plant: MujocoPlant, refs: list[Sine]) -> np.ndarray:
    """B = M(q)⁻¹ at states around the reference's start, where the run will go."""
    return plant.input_matrices([r.table(1e-3, 1, 2)[0, 0] for r in refs], spread=0.6)


def test_the_reacher_needs_a_coupled_input_gain_and_the_helper_finds_it() -> None:
    """dm_control's reacher couples its joints: b̄ = 1/M_ii breaks ρ(I − B·B̄⁻¹) < 1 and the run fails, warned;
    propose_input_gain's B̄ tracks to micro-radians."""
    plant = reacher()
    gains = sampled_gains(plant, REFS)
    decentral = np.diag(1.0 / np.diag(np.linalg.inv(plant.input_matrix(np.array([0.0, 0.0, math.pi / 2, 0.0])))))
    assert tde_margin(gains, input_gain=decentral).spectral_radius > 1.0
    proposed = propose_input_gain(gains, "full")
    assert proposed.spectral_radius < 0.5
    limits = plant.torque_limits
    assert limits == [(-0.05, 0.05)] * 2
    with pytest.warns(TDEStabilityWarning):
        bad = simulate(plant, ModelFreeSMC((2, 2), lam=10.0, eta=0.1, input_gain=decentral, u_limits=limits), REFS, 4.0,
                       1e-3)  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("error", TDEStabilityWarning)
        good = simulate(plant, ModelFreeSMC((2, 2), lam=10.0, eta=0.1, input_gain=proposed.input_gain, u_limits=limits),
                        REFS, 4.0, 1e-3)  # fmt: skip
    assert max(c[0] for c in good.metrics["rms_error"]) < 1e-4
    assert min(c[0] for c in bad.metrics["rms_error"]) > 0.1


def test_the_reacher_against_a_pd_and_computed_torque() -> None:
    plant = reacher()
    pd = PerChannel([PID(0.5, 0.0, 0.05, output_limits=lim) for lim in plant.torque_limits])
    ct = InverseDynamics(plant, kp=100.0, kd=20.0)
    rms = {name: max(c[0] for c in simulate(plant, law, REFS, 4.0, 1e-3).metrics["rms_error"])
           for name, law in (("pd", pd), ("computed torque", ct))}  # fmt: skip
    assert rms["computed torque"] < 1e-3 < rms["pd"] < 0.05  # the exact model beats the PD by an order or more


def test_inverse_dynamics_inverts_the_model() -> None:
    """Its torque, applied, gives the commanded acceleration (MuJoCo's forward dynamics of its inverse)."""
    plant = reacher()
    law = InverseDynamics(plant, kp=0.0, kd=0.0)
    plant.reset(np.array([0.3, 0.5, -0.4, 0.2]))
    meas = [0.3, 0.5, 0.0, -0.4, 0.2, 0.0]
    tau = law.step(meas, ref=[0.3, 0.5, 1e-3, -0.4, 0.2, -2e-3])
    np.testing.assert_allclose(plant.highest(tau), [1e-3, -2e-3], rtol=0, atol=1e-12)


@pytest.mark.slow
def test_the_pusher_s_seven_joints() -> None:
    """Gymnasium's Pusher, contacts off, from mid-range: the helper's diagonal B̄ tracks its seven joints."""
    import gymnasium

    path = os.path.join(os.path.dirname(gymnasium.__file__), "envs", "mujoco", "assets", "pusher_v5.xml")
    plant = MujocoPlant(path, timestep=1e-3, integrator="RK4", contacts=False)
    assert plant.channels == 7
    mid = [(lo + hi) / 2 if limited else 0.0 for lo, hi, limited in
           (plant.joint_range(name) for name in plant.joints)]  # fmt: skip
    refs = [Sine(0.2, omega=1.5, offset=c) for c in mid]
    bbar = propose_input_gain(sampled_gains(plant, refs), "diagonal").input_gain  # (a full 7×7 search takes a minute)
    r = simulate(plant, ModelFreeSMC((2,) * 7, lam=10.0, eta=0.1, input_gain=bbar, u_limits=plant.torque_limits), refs,
                 1.0, 1e-3)  # fmt: skip
    assert not r.diverged and max(c[0] for c in r.metrics["rms_error"]) < 1e-4


@pytest.mark.parametrize(("xml", "kwargs", "message"), [
    ("<mujoco><worldbody><body><joint type='hinge'/><geom size='0.1'/></body></worldbody></mujoco>", {},
     "no hinge or slide joint is driven by a motor"),
    (MCK, {"joints": ["y"]}, "no joint 'y'"),
    (MCK, {"integrator": "leapfrog"}, "integrator must be one of"),
])  # fmt: skip
def test_bad_models_are_named(xml: str, kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        MujocoPlant.from_xml_string(xml, **kwargs)


def test_a_sample_must_be_whole_mujoco_steps() -> None:
    plant = MujocoPlant.from_xml_string(MCK)
    with pytest.raises(ValueError, match="whole number of MuJoCo's timestep"):
        simulate(plant, ModelFreeSMC((2,), lam=20.0, eta=0.1, input_gain=[0.5]), [Sine()], 0.1, 2.5e-4 * 1.5)
    with pytest.raises(ValueError, match="no such MJCF file"):
        MujocoPlant("no-such-model.xml")


@pytest.mark.slow
def test_the_arms_example_runs() -> None:
    """examples/mujoco_arms.py, whose table the README quotes, over a short horizon."""
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "examples" / "mujoco_arms.py"
    out = subprocess.run([sys.executable, str(script), "--t-final", "0.2"], check=True, capture_output=True, text=True,
                         timeout=300).stdout.splitlines()  # fmt: skip
    rows = [line for line in out if line.startswith("| reacher") or line.startswith("| Pusher")]
    assert len(rows) == 8 and not any("diverged" in row for row in rows)


def test_the_simulators_computed_torque_cannot_be_exported(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """Its step asks the physics engine for the model at every sample: no C form; one clear error, nothing written."""
    from mfsmc.deploy import export_c

    law = InverseDynamics(reacher(), kp=100.0, kd=20.0)
    with pytest.raises(ValueError, match="has no C form"):
        export_c(law, tmp_path / "c", 1e-3, target="cortex-m4f")
    assert not (tmp_path / "c").exists()
