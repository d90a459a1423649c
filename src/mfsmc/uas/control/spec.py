"""A quadrotor controller as the flights and the tuning see it: a compiled step, how its arrays are built
from the nominal vehicle and its gains, the ranges its gains are tuned in, and what it knows."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from mfsmc.uas.control.common import Nominal

KINDS = {"cascade": 0, "se3": 1, "px4": 2, "indi": 3}  # the steps :func:`mfsmc.uas.control.dispatch.controller_step` calls
# What a controller may know of the vehicle, the rows of the information table.
ITEMS = ("state", "mass", "inertia", "k_eta", "k_m", "geometry", "tau_m", "rotor speeds")


@dataclass(frozen=True)
class Spec:
    """One controller of :mod:`mfsmc.uas.control`.

    Attributes
    ----------
    name, label : str
        Its name on the command line, and in tables.
    kind : str
        Its step's kind (``KINDS``): the compiled flight calls
        ``controller_step(KINDS[kind], p, mem, k, meas, ref, telemetry, command)``.
    defaults : callable
        ``defaults(nominal) -> dict``: its gains before tuning, from the nominal vehicle.
    ranges : callable
        ``ranges(nominal) -> dict[str, (low, high)]``: the gains tuned and their ranges, searched on a log scale
        (the others stay at their defaults).
    pack : callable
        ``pack(nominal, gains) -> (p, mem)``: its parameters and its memory at k = 0.
    knows : dict
        What it reads of the vehicle (keys of ``ITEMS``), and from where: the information table's column.
    reads_rotor_model : bool
        Whether it keeps a rotor model with its own τ̂ (or reads ESC telemetry instead).
    """

    name: str
    label: str
    kind: str
    defaults: Callable[[Nominal], dict[str, float]]
    ranges: Callable[[Nominal], dict[str, tuple[float, float]]]
    pack: Callable[[Nominal, Mapping[str, float]], tuple[np.ndarray, np.ndarray]]
    knows: dict[str, str] = field(default_factory=dict)
    reads_rotor_model: bool = False

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"{self.name}: kind must be one of {tuple(KINDS)}, got {self.kind!r}")
        unknown = set(self.knows) - set(ITEMS)
        if unknown or set(ITEMS) - set(self.knows):
            raise ValueError(f"{self.name}: knows must say something of each of {ITEMS}, got {sorted(self.knows)}")

    def gains(self, nominal: Nominal, **overrides: float) -> dict[str, float]:
        """Its gains: the defaults with ``overrides`` (each checked: a known name, a finite number)."""
        gains = self.defaults(nominal)
        unknown = sorted(set(overrides) - set(gains))
        if unknown:
            raise ValueError(f"{self.name} has no gain(s) {unknown}; its gains are {sorted(gains)}")
        for key, value in overrides.items():
            if not (isinstance(value, int | float) and math.isfinite(value)):
                raise ValueError(f"{self.name}'s {key} must be a finite number, got {value!r}")
            gains[key] = float(value)
        return gains


@dataclass(frozen=True)
class Built:
    """A controller ready to fly: its spec, the nominal vehicle and gains it was built with, and its arrays."""

    spec: Spec
    nominal: Nominal
    gains: dict[str, float]
    p: np.ndarray
    memory: np.ndarray

    @classmethod
    def of(cls, spec: Spec, nominal: Nominal, **gains: float) -> Built:
        g = spec.gains(nominal, **gains)
        p, mem = spec.pack(nominal, g)
        return cls(spec, nominal, g, p, mem)
