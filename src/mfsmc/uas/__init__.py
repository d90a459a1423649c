"""Unmanned aircraft: the model-free law flying RotorPy's quadrotors (``pip install "mfsmc[uas]"``)."""

from mfsmc.uas.cascade import DEFAULTS, LAWS, CascadeController, rotorpy_controller

__all__ = ["DEFAULTS", "LAWS", "CascadeController", "rotorpy_controller"]
