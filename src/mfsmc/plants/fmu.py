"""An FMU as a plant: an FMI 2 or FMI 3 co-simulation FMU, exported from Modelica, Simulink or elsewhere,
co-simulated one sample at a time through FMPy.

:class:`FMUPlant` is a :class:`~mfsmc.plants.simulator.SimulatorPlant`: each
channel's input is one of the FMU's inputs, held over the sample
(``doStep`` of Ts), and its X = (x_i, …, x_i^(n_i−1)) some of its outputs.
An FMU starts where its start values put it (``can_set_state`` is False:
``simulate``'s ``x0`` is not taken; give ``start_values``), and it does not
give the highest derivatives under an input it has not been stepped with, so
mfsmc's estimators supply them.
"""

from __future__ import annotations

import os
import shutil
import weakref
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from mfsmc._optional import require
from mfsmc._validation import check_orders
from mfsmc.plants.simulator import SimulatorPlant


class FMUPlant(SimulatorPlant):
    """An FMI 2 or 3 co-simulation FMU as a plant of m channels.

    Parameters
    ----------
    path : str or path
        The ``.fmu`` file.
    inputs : sequence of str
        The FMU's input variables, one per channel: u_i.
    outputs : sequence of str
        Its variables that give X, channel by channel: (x_1, ẋ_1, …, x_2, …).
    order : int or sequence of int, optional
        The channels' orders (default: the outputs shared equally among the inputs).
    start_values : mapping of str to float, optional
        Values set before initialisation (parameters, start states).

    Examples
    --------
    See ``docs/deploy.md``: an oscillator FMU from the ``crane-fmu`` package, tracked by the model-free law.
    """

    can_set_state = False

    def __init__(self, path: str | os.PathLike[str], inputs: Sequence[str], outputs: Sequence[str], order: Any = None,
                 start_values: Mapping[str, float] | None = None) -> None:  # fmt: skip
        fmpy = require("fmpy", "fmu", "FMUPlant")
        path = os.fspath(path)
        if not os.path.isfile(path):
            raise ValueError(f"path: no such FMU file {path!r}")
        try:
            md = fmpy.read_model_description(path)
        except Exception as err:  # noqa: BLE001 - FMPy raises what the archive gives it
            raise ValueError(f"path: {path!r} is not an FMU FMPy can read ({err})") from None
        if md.coSimulation is None:
            raise ValueError(f"{os.path.basename(path)} has no co-simulation interface (FMI model exchange only)")
        if md.fmiVersion.split(".")[0] not in ("2", "3"):
            raise ValueError(f"{os.path.basename(path)} is FMI {md.fmiVersion}; FMI 2 and 3 are supported")
        self.fmi3 = md.fmiVersion.startswith("3")
        self.name = f"fmu {md.modelName}"
        variables = {v.name: v for v in md.modelVariables}
        inputs, outputs = list(inputs), list(outputs)
        if not inputs:
            raise ValueError("inputs must name at least one of the FMU's input variables (one per channel)")
        self._vr_in = [self._reference(variables, name, "inputs", md, want="input") for name in inputs]
        self._vr_out = [self._reference(variables, name, "outputs", md) for name in outputs]
        m = len(inputs)
        if order is None:
            if len(outputs) % m or not outputs:
                raise ValueError(f"{len(outputs)} outputs cannot be shared equally among {m} inputs: give order")
            order = len(outputs) // m if m == 1 else (len(outputs) // m,) * m
        orders = (order,) if isinstance(order, int) else check_orders(order)
        if len(orders) != m or sum(orders) != len(outputs):
            raise ValueError(f"order {order!r} needs {len(orders)} inputs and {sum(orders)} outputs; "
                             f"got {m} inputs and {len(outputs)} outputs")  # fmt: skip
        self.order = order if isinstance(order, int) else orders
        self.inputs, self.outputs = tuple(inputs), tuple(outputs)
        self._start = {self._reference(variables, k, "start_values", md): float(v) for k, v in (start_values or {}).items()}
        self._dir = fmpy.extract(path)
        if self.fmi3:
            from fmpy.fmi3 import FMU3Slave as Slave
        else:
            from fmpy.fmi2 import FMU2Slave as Slave
        self._fmu = Slave(guid=md.guid, unzipDirectory=self._dir, modelIdentifier=md.coSimulation.modelIdentifier,
                          instanceName="mfsmc")  # fmt: skip
        self._fmu.instantiate()
        self._started = False
        self._t = 0.0
        self._close = weakref.finalize(self, _release, self._fmu, self._dir)

    @staticmethod
    def _reference(variables: dict[str, Any], name: str, what: str, md: Any, want: str | None = None) -> int:
        v = variables.get(name)
        if v is None or (want is not None and v.causality != want):
            kinds = {c: [n for n, x in variables.items() if x.causality == c] for c in ("input", "output")}
            role = " input variable" if want == "input" else " variable"
            raise ValueError(f"{what}: {md.modelName} has no{role} {name!r}; its inputs are {kinds['input']}, "
                             f"its outputs {kinds['output']}")  # fmt: skip
        return int(v.valueReference)

    def _set(self, refs: list[int], values: Sequence[float]) -> None:
        (self._fmu.setFloat64 if self.fmi3 else self._fmu.setReal)(refs, [float(v) for v in values])

    # -- the simulator protocol -----------------------------------------------------------
    def reset(self, x0: np.ndarray | None) -> None:
        fmu = self._fmu
        if self._started:
            fmu.reset()
        if self._start:
            self._set(list(self._start), list(self._start.values()))
        if self.fmi3:
            fmu.enterInitializationMode(startTime=0.0)
        else:
            fmu.setupExperiment(startTime=0.0)
            fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        self._started, self._t = True, 0.0

    def advance(self, u: np.ndarray, ts: float) -> None:
        self._set(self._vr_in, u)
        self._fmu.doStep(currentCommunicationPoint=self._t, communicationStepSize=ts)
        self._t += ts

    def measure(self) -> np.ndarray:
        get = self._fmu.getFloat64 if self.fmi3 else self._fmu.getReal
        return np.array(get(self._vr_out), dtype=np.float64)

    def close(self) -> None:
        """End the FMU's instance and remove the files it was unpacked to (also done when the plant is collected)."""
        self._close()

    def __repr__(self) -> str:
        return f"FMUPlant({self.name!r}, inputs={list(self.inputs)}, outputs={list(self.outputs)}, order={self.order!r})"


def _release(fmu: Any, directory: str) -> None:
    try:
        fmu.terminate()
    except Exception:  # noqa: BLE001, S110 - an instance never initialised cannot terminate; it is freed all the same
        pass
    try:
        fmu.freeInstance()
    finally:
        shutil.rmtree(directory, ignore_errors=True)  # FMPy's own temporary unpacking, never the user's files
