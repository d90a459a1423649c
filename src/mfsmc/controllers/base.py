"""What every sampled sliding mode law in mfsmc shares: the real-time step.

A law is a compiled function ``step(p, state, meas, ref, t, dt) -> u`` over a
parameter array and a memory array (:mod:`mfsmc.controllers.law`). A
:class:`SampledLaw` object owns one parameter array and one memory array, and
runs that same compiled function for real-time use; the simulator takes the
function and arrays from it and inlines the function in its loop.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np

from mfsmc.controllers import law
from mfsmc.controllers.switching import Switching


class LawTerms(NamedTuple):
    """The law's internals at the last sample, for introspection and plots."""

    s: float
    """Sliding variable s (eq. 41)."""
    sdot: float
    """ṡ computed from the measurements."""
    phi: float
    """Layer width φ used (0 for the sign law)."""
    phidot: float
    """Layer rate φ̇ (non-zero only for a moving boundary layer)."""
    switching: float
    """The switching term w: K·sgn(s), K·sat(s/φ) or (K − φ̇)·sat(s/φ)."""
    u_commanded: float
    """The law's output before the actuator limits."""
    u: float
    """The input applied, after the limits."""


class SampledLaw(ABC):
    """Base of the sampled laws: real-time stepping over a compiled step function."""

    order: int
    lam: float
    eta: float
    switching: Switching
    u_limits: tuple[float, float] | None
    band_follows_w: bool = False  # whether quasi_sliding_gain reads max |w| (else it is fixed before the run)

    def __init__(self) -> None:
        n = self.order
        self._meas = np.zeros(n + 1)
        self._ref = np.zeros(n + 1)
        self._p = self._parameters()
        self._state = self.initial_state()

    # -- what a law defines ------------------------------------------------
    @abstractmethod
    def _parameters(self) -> np.ndarray:
        """The flat parameter array read by :meth:`compiled_step`."""

    @property
    @abstractmethod
    def compiled_step(self) -> Callable[..., float]:
        """The compiled step ``(p, state, meas, ref, t, dt) -> u``."""

    @abstractmethod
    def kernel_key(self) -> tuple[object, ...]:
        """What identifies the compiled step, for caching compiled loops."""

    @abstractmethod
    def quasi_sliding_gain(self, w: np.ndarray) -> float:
        """The switching gain that sets the width 2·gain·Ts of the quasi-sliding band.

        ``w`` is the run's switching term; a law may use it only through
        max |w| (so a run streamed in pieces can pass that alone).
        """

    # -- shared machinery ------------------------------------------------------
    @property
    def parameters(self) -> np.ndarray:
        """A read-only copy of the parameter array (layout in :mod:`mfsmc.controllers.law`)."""
        p = self._p.copy()
        p.flags.writeable = False
        return p

    @property
    def coefficients(self) -> np.ndarray:
        """The sliding surface's C(n-1, i)·λ^i, i = 0 … n-1 (eq. 41)."""
        return law.surface_coefficients(self.order, self.lam)

    def initial_state(self) -> np.ndarray:
        """The controller memory at k = 0: u_{-1} = 0 and φ(0)."""
        state = np.zeros(law.STATE_SIZE)
        state[law.S_PHI_NEXT] = self.switching.initial_phi(self.lam, self.eta)
        state[law.S_PHI] = state[law.S_PHI_NEXT]
        return state

    def reset(self) -> None:
        """Clear the memory: the next step behaves exactly like the first."""
        self._state[:] = self.initial_state()

    def step(self, meas: Sequence[float], ref: Sequence[float], t: float = 0.0, dt: float | None = None) -> float:
        """Run the law for one sample and return the input to apply.

        Parameters
        ----------
        meas : sequence of float
            The measured ``(x, ẋ, …, x^(n))`` at this sample (length n+1).
            The highest derivative is read under the input still held from the
            last sample.
        ref : sequence of float
            The desired ``(x_d, ẋ_d, …, x_d^(n))`` (length n+1).
        t : float, optional
            Sample time, for laws whose model depends on time.
        dt : float, optional
            Time since the last sample. Required by the boundary layer, whose
            width φ evolves in time; other laws ignore it.

        Returns
        -------
        float
            The input u_k, within ``u_limits`` when they are set. It is held
            until the next call.
        """
        self._load("meas", meas, self._meas)
        self._load("ref", ref, self._ref)
        if dt is None:
            if self.switching.name == "boundary_layer":
                raise ValueError("dt is required by switching='boundary_layer' (the time since the last sample, > 0)")
            dt = 0.0
        elif not (isinstance(dt, int | float) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a finite number > 0, got {dt!r}")
        return self.compiled_step(self._p, self._state, self._meas, self._ref, float(t), float(dt))

    def _load(self, name: str, values: Sequence[float], buffer: np.ndarray) -> None:
        size = buffer.shape[0]
        try:
            length = len(values)
        except TypeError:
            raise TypeError(f"{name} must be a sequence of {size} numbers (x … x^(n)), got {values!r}") from None
        if length != size:
            raise ValueError(f"{name} must have length order + 1 = {size}, got {length}")
        for i in range(size):
            try:
                v = float(values[i])
            except (TypeError, ValueError):
                raise TypeError(f"{name}[{i}] must be a number, got {values[i]!r}") from None
            if not math.isfinite(v):
                raise ValueError(f"{name}[{i}] must be finite, got {v}")
            buffer[i] = v

    @property
    def terms(self) -> LawTerms:
        """The law's terms at the last sample (all 0 before the first step)."""
        st = self._state
        return LawTerms(
            s=float(st[law.S_S]),
            sdot=float(st[law.S_SDOT]),
            phi=float(st[law.S_PHI]),
            phidot=float(st[law.S_PHIDOT]),
            switching=float(st[law.S_W]),
            u_commanded=float(st[law.S_UCMD]),
            u=float(st[law.S_UPREV]),
        )

    @property
    def s(self) -> float:
        """s at the last sample."""
        return float(self._state[law.S_S])

    @property
    def sdot(self) -> float:
        """ṡ at the last sample, from the measurements."""
        return float(self._state[law.S_SDOT])

    @property
    def phi(self) -> float:
        """Layer width φ used at the last sample."""
        return float(self._state[law.S_PHI])

    @property
    def u(self) -> float:
        """The input applied at the last sample, u_{k-1} of the next one."""
        return float(self._state[law.S_UPREV])

