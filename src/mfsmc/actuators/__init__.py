"""Actuator models: limits, rate limit, first-order lag, computation delay."""

from mfsmc.actuators.actuator import Actuator

__all__ = ["Actuator"]
