"""Laws over many channels (MIMO): m inputs, m outputs, channel i of relative degree n_i.

A many-channel law keeps one block of its kind's memory per channel and one
step ``step(p, memory, meas, ref, t, dt, u)`` that writes the m inputs. Its
``meas`` and ``ref`` hold each channel's (x_i, ẋ_i, …, x_i^(n_i)) one after
the other, as the plant's state X holds (x_i, …, x_i^(n_i−1)).

The model-free law over m channels (docs/method.md §5; its class,
:class:`~mfsmc.controllers.model_free.MultiChannelModelFreeSMC`, lives beside
the single-channel law) is

    u_k = u_{k−1} − B̄⁻¹·[ṡ + K_s·s + w(s)]

with each channel's bracket exactly the single-channel law's, and B̄ the
m×m estimate of the plant's input matrix. Time-delay estimation is stable
while the spectral radius ρ(I − B·B̄⁻¹) < 1 (:func:`mfsmc.tde_margin`).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence

import numba
import numpy as np

from mfsmc._jit import inline_step
from mfsmc._validation import per_channel
from mfsmc.controllers.base import SampledLaw, Terms


class MultiChannelLaw(SampledLaw):
    """Base of the laws over m channels: ``order`` is the tuple (n_1, …, n_m).

    A subclass sets ``kind`` (the memory layout of *one* channel) and
    ``order``, and defines :meth:`_parameters`, :attr:`compiled_step` (writing
    the m inputs into its last argument), :meth:`kernel_key` and
    :meth:`_initial_channel`.
    """

    order: tuple[int, ...]  # type: ignore[assignment]

    def __init__(self) -> None:
        self._buffers(sum(n + 1 for n in self.order))
        self._u = np.zeros(self.channels)
        self._p = self._parameters()
        self._state = self.initial_state()
        self._needs = self._needs_dt()
        self._freeze()

    @property
    def channels(self) -> int:
        """The number of channels m."""
        return len(self.order)

    @property
    def loop_step(self) -> Callable[..., None]:
        """The step a compiled loop inlines: :attr:`compiled_step`, or the same arithmetic with this law's sizes
        compiled in (a law may specialise it, as the single-channel laws' ``batch_step``)."""
        return self.compiled_step

    def _initial_channel(self, c: int, memory: np.ndarray) -> None:
        """Set channel c's memory block at k = 0 beyond zeros."""

    def initial_state(self) -> np.ndarray:
        """The memory at k = 0: one block of the kind's layout per channel."""
        size = self.kind.memory.size
        memory = np.zeros(size * self.channels)
        for c in range(self.channels):
            self._initial_channel(c, memory[c * size : (c + 1) * size])
        return memory

    @property
    def coefficients(self) -> np.ndarray:
        """Each channel's sliding-surface coefficients, one row per channel padded with zeros (m, max n_i)."""
        return np.zeros((self.channels, 0))

    def step(self, meas: Sequence[float], ref: Sequence[float], t: float = 0.0,  # type: ignore[override]
             dt: float | None = None) -> np.ndarray:  # fmt: skip
        """Run the law for one sample and return the m inputs to apply.

        Parameters
        ----------
        meas, ref : sequence of float
            The measured and desired (x_i, …, x_i^(n_i)) of every channel, one
            channel after the other (length Σ (n_i + 1)).
        t, dt : float, optional
            As :meth:`SampledLaw.step`.
        """
        dt = self._take(meas, ref, dt)
        self._call(self._p, self._state, self._meas, self._ref, float(t), dt, self._u)
        return self._u.copy()

    def _load(self, name: str, values: Sequence[float], buffer: np.ndarray) -> None:
        if len(buffer) != getattr(values, "__len__", lambda: -1)():
            widths = " + ".join(str(n + 1) for n in self.order)
            raise ValueError(f"{name} must hold every channel's (x_i, …, x_i^(n_i)), length {widths} = {len(buffer)}, "
                             f"got {values!r}")  # fmt: skip
        super()._load(name, values, buffer)

    @property
    def terms(self) -> tuple[Terms, ...]:  # type: ignore[override]
        """Each channel's memory at the last sample, by name."""
        size = self.kind.memory.size
        return tuple(Terms(self.kind.memory.names, self._state[c * size : (c + 1) * size]) for c in range(self.channels))

    @property
    def u(self) -> np.ndarray:  # type: ignore[override]
        """The inputs applied at the last sample."""
        return self._state[:: self.kind.memory.size].copy()

    def set_applied(self, u: Sequence[float]) -> None:  # type: ignore[override]
        """:meth:`SampledLaw.set_applied` for the m inputs (u_1, …, u_m)."""
        values = np.asarray(u, dtype=np.float64).ravel()
        if values.shape != (self.channels,) or not np.all(np.isfinite(values)):
            raise ValueError(f"u must be {self.channels} finite numbers, one per channel, got {u!r}")
        self._state[:: self.kind.memory.size] = values


def _pairs(name: str, value: object, m: int) -> list[object]:
    """Actuator limits per channel: None, one pair (lo, hi) for all, or a list of m pairs (or None)."""
    if value is None:
        return [None] * m
    if isinstance(value, Sequence | np.ndarray) and len(value) == 2 and all(
        isinstance(v, int | float) and not isinstance(v, bool) for v in value
    ):
        return [value] * m
    return per_channel(name, value, m)


class PerChannel(MultiChannelLaw):
    """Single-channel laws of one kind, one on each channel, each reading only its own channel.

    The decentralised form of a law written for one channel — a PID or an
    intelligent PID per joint, time-delay control with a diagonal B̄. Its
    step runs each channel's law, the very compiled step of the law alone,
    on that channel's measurement, parameters and memory.

    Parameters
    ----------
    laws : sequence of SampledLaw
        One single-channel law per channel, all of one kind and compiled step
        (e.g. ``[PID(10, 1, 2), PID(20, 1, 3)]``); channel i's order is laws[i]'s.

    Examples
    --------
    >>> from mfsmc import PID
    >>> ctrl = PerChannel([PID(kp=2.0, order=1), PID(kp=3.0, order=1)])
    >>> ctrl.order, ctrl.step(meas=(0.1, 0.0, -0.2, 0.0), ref=(0.0,) * 4).tolist()   # u_i = −kp_i·x̃_i
    ((1, 1), [-0.2, 0.6000000000000001])
    """

    def __init__(self, laws: Sequence[SampledLaw]) -> None:
        laws = list(laws)
        if not laws or not all(isinstance(one, SampledLaw) and not isinstance(one, MultiChannelLaw) for one in laws):
            raise TypeError("laws must be a non-empty list of single-channel laws (one per channel)")
        first = laws[0]
        for i, one in enumerate(laws[1:], start=1):
            if type(one) is not type(first) or one.compiled_step is not first.compiled_step:
                raise ValueError(f"laws[{i}] must be of the first law's kind and compiled step ({type(first).__name__})")
        object.__setattr__(self, "kind", first.kind)
        self.channel_laws: tuple[SampledLaw, ...] = tuple(laws)
        self.order = tuple(one.order for one in laws)
        self.u_limits = tuple(one.u_limits for one in laws)  # type: ignore[assignment]
        super().__init__()

    @property
    def _stride(self) -> int:
        return max(law.parameters.size for law in self.channel_laws)

    def _parameters(self) -> np.ndarray:
        stride = self._stride
        return np.concatenate([np.pad(law.parameters, (0, stride - law.parameters.size)) for law in self.channel_laws])

    def _initial_channel(self, c: int, memory: np.ndarray) -> None:
        memory[:] = self.channel_laws[c].initial_state()

    @property
    def compiled_step(self) -> Callable[..., None]:
        return _channelwise(self.channel_laws[0].compiled_step, self.channels, self._stride, self.kind.memory.size,
                            self.order)  # fmt: skip

    def kernel_key(self) -> tuple[object, ...]:
        return ("per_channel", tuple(law.kernel_key() for law in self.channel_laws), self._stride, self.order)

    @property
    def coefficients(self) -> np.ndarray:
        width = max(self.order)
        return np.array([np.pad(law.coefficients, (0, width - law.coefficients.size)) for law in self.channel_laws])

    def _needs_dt(self) -> str:
        return next((law._needs_dt() for law in self.channel_laws if law._needs_dt()), "")

    def __repr__(self) -> str:
        return f"PerChannel([{', '.join(map(repr, self.channel_laws))}])"


def _channelwise(step: Callable[..., float], m: int, stride: int, size: int, orders: tuple[int, ...]) -> Callable[..., None]:
    """A many-channel step that runs the single-channel ``step`` on each channel's block."""
    return _channelwise_of(inline_step(step), m, stride, size, orders)


@functools.cache
def _channelwise_of(inner: Callable[..., float], m: int, stride: int, size: int,
                    orders: tuple[int, ...]) -> Callable[..., None]:  # fmt: skip
    @numba.njit(error_model="numpy", inline="always")
    def per_channel_step(p, memory, meas, ref, t, dt, u):  # type: ignore[no-untyped-def]
        o = 0
        for c in range(m):
            n = orders[c]
            u[c] = inner(p[c * stride : (c + 1) * stride], memory[c * size : (c + 1) * size], meas[o : o + n + 1],
                         ref[o : o + n + 1], t, dt)  # fmt: skip
            o += n + 1

    return per_channel_step  # type: ignore[no-any-return]
