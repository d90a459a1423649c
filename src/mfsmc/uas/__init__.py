"""Unmanned aircraft: the model-free cascade and the controllers drone engineers fly, on RotorPy's quadrotors
(``pip install "mfsmc[uas]"``)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from mfsmc.uas.control import CONTROLLERS, Built, Nominal, information_table
from mfsmc.uas.flight import RotorPyController, fly


def rotorpy_controller(quad_params: Mapping[str, Any], controller: str = "model_free", rate: float = 100.0,
                       tau_hat: float | None = None, **gains: float) -> RotorPyController:  # fmt: skip
    """A controller of :mod:`mfsmc.uas.control` for RotorPy's ``Environment`` (``update(t, state, flat_output)``).

    Parameters
    ----------
    quad_params : mapping
        The vehicle the controller is told of (RotorPy's parameters).
    controller : str
        A name of :data:`mfsmc.uas.control.CONTROLLERS`.
    rate : float
        The rate (Hz) RotorPy calls it at: ``Environment(sim_rate=…)``.
    tau_hat : float, optional
        The controller's estimate of the rotors' time constant (s); default ``quad_params["tau_m"]``.
    **gains : float
        Overrides of the controller's default gains.

    Examples
    --------
    >>> from rotorpy.vehicles.crazyflie_params import quad_params
    >>> ctrl = rotorpy_controller(quad_params, "indi", tau_hat=0.05)
    >>> ctrl.controller.nominal.tau_hat, ctrl.controller.spec.label
    (0.05, 'INDI')
    """
    from mfsmc.uas.control import controller as spec_of

    tau = float(quad_params["tau_m"]) if tau_hat is None else tau_hat
    if not (isinstance(tau, int | float) and 0 < tau < math.inf):
        raise ValueError(f"tau_hat must be a number of seconds > 0, got {tau!r}")
    return RotorPyController(Built.of(spec_of(controller), Nominal(quad_params, rate, tau_hat=float(tau)), **gains))


__all__ = ["CONTROLLERS", "Built", "Nominal", "RotorPyController", "fly", "information_table", "rotorpy_controller"]
