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


DO_STEP = """
    Model* m = (Model*)instance;
    const int substeps = 10;
    const double h = communicationStepSize / substeps;
    int j;
    for (j = 0; j < substeps; j++) { /* RK4 on m*x'' + c*x' + k*x = u, the input held */
        double x = m->y0, v = m->y1, u = m->u0;
        double a1 = (u - m->p1 * v - m->p2 * x) / m->p0;
        double x2 = x + 0.5 * h * v, v2 = v + 0.5 * h * a1, a2 = (u - m->p1 * v2 - m->p2 * x2) / m->p0;
        double x3 = x + 0.5 * h * v2, v3 = v + 0.5 * h * a2, a3 = (u - m->p1 * v3 - m->p2 * x3) / m->p0;
        double x4 = x + h * v3, v4 = v + h * a3, a4 = (u - m->p1 * v4 - m->p2 * x4) / m->p0;
        m->y0 = x + (h / 6.0) * (v + 2.0 * v2 + 2.0 * v3 + v4);
        m->y1 = v + (h / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4);
    }
    m->time = currentCommunicationPoint + communicationStepSize;
    return fmi3OK;
}
"""


@pytest.fixture(scope="module")
def fmi3_mck(tmp_path_factory: pytest.TempPathFactory) -> str:
    """An FMI 3 co-simulation FMU of 2ẍ + 0.8ẋ + 2x = u, built offline from FMPy's template and compiled with gcc."""
    import shutil
    import subprocess
    import zipfile
    from pathlib import Path

    import fmpy
    import jinja2
    from fmpy.template import generate_model_description

    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("needs gcc to build the FMI 3 FMU")
    md = generate_model_description(n_parameters=3, n_inputs=1, n_outputs=2)
    md.modelName = md.coSimulation.modelIdentifier = "mck"
    for v, start in zip([v for v in md.modelVariables if v.name in ("p0", "p1", "p2")], ("2", "0.8", "2"), strict=True):
        v.start = start  # m, c, k
    templates = Path(fmpy.__file__).parent / "templates"
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(templates), trim_blocks=True)
    source = env.get_template("model.c").render(modelDescription=md, fmpyVersion=fmpy.__version__)
    head, tail = source.split("fmi3Status fmi3DoStep(", 1)
    signature, rest = tail.split(") {", 1)
    source = head + "fmi3Status fmi3DoStep(" + signature + ") {" + DO_STEP
    source += rest.split("\n}\n", 1)[1]  # the template's empty body replaced
    root = tmp_path_factory.mktemp("fmi3")
    (root / "model.c").write_text(source)
    binaries = root / "unzipped" / "binaries" / "x86_64-linux"
    binaries.mkdir(parents=True)
    subprocess.run([gcc, "-shared", "-fPIC", "-O2", "-I", str(Path(fmpy.__file__).parent / "c-code"), str(root / "model.c"),
                    "-o", str(binaries / "mck.so")], check=True, capture_output=True, text=True)  # fmt: skip
    (root / "unzipped" / "modelDescription.xml").write_text(env.get_template("modelDescription.xml").render(modelDescription=md))
    path = root / "mck.fmu"
    with zipfile.ZipFile(path, "w") as z:
        for f in (root / "unzipped").rglob("*"):
            if f.is_file():
                z.write(f, f.relative_to(root / "unzipped").as_posix())
    return str(path)


def test_an_fmi3_fmu_is_the_plant_written_as_a_drift(fmi3_mck: str) -> None:
    from mfsmc import mck_linear

    plant = FMUPlant(fmi3_mck, inputs=["u0"], outputs=["y0", "y1"])
    assert plant.fmi3 and plant.order == 2
    law = ModelFreeSMC(2, lam=20.0, eta=0.1, reaching_gain=20.0, input_gain=0.5)
    ours = simulate(plant, law, Sine(), 1.0, 1e-3)
    theirs = simulate(mck_linear(), law, Sine(), 1.0, 1e-3, x0=(0.0, 0.0), substeps=10, sensor=Sensor(measured_up_to=1))
    assert np.ptp(ours.x[:, 0]) > 1.0  # it moves: the step the test wrote into the FMU integrates
    np.testing.assert_allclose(ours.x[:, :2], theirs.x[:, :2], rtol=0, atol=1e-12)
    np.testing.assert_allclose(ours.u, theirs.u, rtol=0, atol=1e-11)
    again = simulate(plant, law, Sine(), 1.0, 1e-3)  # reset: the second run is the first
    np.testing.assert_array_equal(again.u, ours.u)
    plant.close()
