"""An FMU as a plant: a third-party co-simulation FMU, co-simulated step by step, is the plant written as a drift."""

from __future__ import annotations

import os
import site

import numpy as np
import pytest

from mfsmc import ModelFreeSMC, Plant, Sensor, Sine, simulate

pytest.importorskip("fmpy")
from mfsmc import FMUPlant  # noqa: E402


def oscillator() -> str:
    """crane-fmu's six mass-spring-dampers (m = 1, c = 0.1, k = 1; inputs f[i], outputs x[i], v[i]), a PythonFMU."""
    for root in site.getsitepackages():
        path = os.path.join(root, "examples", "HarmonicOscillator6D.fmu")
        if os.path.isfile(path):
            return path
    pytest.skip("crane-fmu's HarmonicOscillator6D.fmu is not installed")


def test_an_fmu_of_two_channels_is_the_plant_written_as_a_drift() -> None:
    plant = FMUPlant(oscillator(), inputs=["f[0]", "f[1]"], outputs=["x[0]", "v[0]", "x[1]", "v[1]"])
    assert plant.order == (2, 2) and not plant.can_set_state
    law = ModelFreeSMC((2, 2), lam=20.0, eta=0.1, reaching_gain=20.0, input_gain=1.0)
    refs = [Sine(0.5, omega=2.0), Sine(0.2, omega=3.0)]
    ours = simulate(plant, law, refs, 1.0, 1e-3)
    written = Plant(order=(2, 2), drift=lambda t, x: (-0.1 * x[1] - x[0], -0.1 * x[3] - x[2]), gain=[[1.0, 0.0], [0.0, 1.0]])
    # the FMU starts at rest and gives no acceleration: the compiled plant, from rest, with ẍ estimated alike
    theirs = simulate(written, law, refs, 1.0, 1e-3, x0=(0.0,) * 4, sensor=Sensor(measured_up_to=1))
    state = [0, 1, 3, 4]
    np.testing.assert_allclose(ours.x[:, state], theirs.x[:, state], rtol=0, atol=1e-11)
    np.testing.assert_allclose(ours.u, theirs.u, rtol=0, atol=1e-10)
    assert ours.info["highest_derivative"] == "estimated" and max(c[0] for c in ours.metrics["rms_error"]) < 0.01
    directory = plant._dir
    plant.close()
    assert not os.path.exists(directory)  # its unpacked copy is removed; the .fmu is untouched
    assert os.path.isfile(oscillator())


def test_start_values_are_set_before_the_fmu_starts() -> None:
    """(This FMU keeps its own m, c, k whatever is set: what it holds is read back, not its motion.)"""
    plant = FMUPlant(oscillator(), inputs=["f[2]"], outputs=["x[2]", "v[2]"], start_values={"k[2]": 4.0, "m[2]": 2.0})
    plant.reset(None)
    assert plant._fmu.getReal([2, 14]) == [4.0, 2.0]  # k[2], m[2] by their value references
    plant.reset(None)  # a second run starts the same way
    assert plant._fmu.getReal([2, 14]) == [4.0, 2.0]
    with pytest.raises(ValueError, match="has no variable 'stiffness'"):
        FMUPlant(oscillator(), inputs=["f[2]"], outputs=["x[2]", "v[2]"], start_values={"stiffness": 4.0})
    plant.close()


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"inputs": ["f[9]"], "outputs": ["x[0]", "v[0]"]}, "has no input variable 'f\\[9\\]'"),
    ({"inputs": ["x[0]"], "outputs": ["x[0]", "v[0]"]}, "has no input variable 'x\\[0\\]'"),
    ({"inputs": ["f[0]"], "outputs": ["x[0]", "speed"]}, "has no variable 'speed'"),
    ({"inputs": ["f[0]", "f[1]"], "outputs": ["x[0]", "v[0]", "x[1]"]}, "cannot be shared equally"),
    ({"inputs": [], "outputs": ["x[0]"]}, "at least one"),
])  # fmt: skip
def test_variables_the_fmu_does_not_have_are_named(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        FMUPlant(oscillator(), **kwargs)


def test_what_is_not_an_fmu_is_refused(tmp_path) -> None:  # type: ignore[no-untyped-def]
    (tmp_path / "plant.fmu").write_text("not a zip")
    with pytest.raises(ValueError, match="not an FMU FMPy can read"):
        FMUPlant(tmp_path / "plant.fmu", ["u"], ["y"])
    with pytest.raises(ValueError, match="no such FMU file"):
        FMUPlant(tmp_path / "missing.fmu", ["u"], ["y"])
