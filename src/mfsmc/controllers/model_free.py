"""The model-free sliding mode controller (thesis ch. 3, eq. 40–56)."""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from typing import Annotated, Any, Literal

import numba
import numpy as np
from pydantic import Field

from mfsmc._validation import (
    check_gain_matrix,
    check_limits,
    check_nonnegative,
    check_order,
    check_orders,
    check_positive,
    check_real,
    is_channels,
    per_channel,
)
from mfsmc.controllers import law
from mfsmc.controllers.base import SlidingModeLaw
from mfsmc.controllers.channels import MultiChannelLaw, _pairs
from mfsmc.controllers.registry import c_source, register
from mfsmc.controllers.switching import SuperTwisting, Switching, make_switching
from mfsmc.tables import Pair, Positive, Table

SwitchingName = Literal["sign", "sat", "boundary_layer", "super_twisting"]
NonNegative = Annotated[float, Field(ge=0)]


class ModelFreeTable(Table):
    """``[controller]`` with ``law = "model_free"`` (the default): :class:`ModelFreeSMC`'s arguments.

    For a plant of many channels each key takes one value for all channels or
    a list of one per channel, and ``input_gain`` is B̄.
    """

    law: Literal["model_free"] = "model_free"
    lam: Positive | list[Positive]
    eta: Positive | list[Positive]
    K: float | list[float] | None = None
    switching: SwitchingName | list[SwitchingName] = "sign"
    phi: Positive | list[Positive] | None = None
    k1: Positive | list[Positive] | None = None
    k2: Positive | list[Positive] | None = None
    reaching_gain: NonNegative | list[NonNegative] = 0.0
    input_gain: Positive | list[float] | list[list[float]] = 1.0  # many channels: B̄, a diagonal or an m×m matrix
    u_limits: Pair | list[Pair] | None = None


def _build(t: ModelFreeTable, order: Any, resolve: Callable[..., Callable[..., float]]) -> ModelFreeSMC:
    limits = t.u_limits
    if limits is not None and not is_channels(order):
        limits = (limits[0], limits[1])  # type: ignore[assignment]
    return ModelFreeSMC(order, t.lam, t.eta, K=t.K, switching=t.switching, phi=t.phi, reaching_gain=t.reaching_gain,
                        input_gain=t.input_gain, u_limits=limits, k1=t.k1, k2=t.k2)  # fmt: skip


@register
class ModelFreeSMC(SlidingModeLaw):
    """Model-free sliding mode controller for an nth-order single-input plant.

    It needs no model of the plant, only its order n and measurements of
    x, ẋ, …, x^(n). The unknown dynamics are read off the last sample
    (time-delay estimation) and a switching term drives s to zero.

    Parameters
    ----------
    order : int or sequence of int
        Plant order n ≥ 1. A sequence (n_1, …, n_m) makes the law over m
        channels, u_k = u_{k-1} − B̄⁻¹·[ṡ + K_s·s + w(s)]: every other
        parameter is then one value for all channels or a list of one per
        channel, and ``input_gain`` is B̄, a scalar, a list (a diagonal) or an
        invertible m×m matrix.
    lam : float
        Slope λ > 0 of the sliding surface s = (d/dt + λ)^(n-1) x̃.
    eta : float
        η > 0 of the sliding condition s·ṡ ≤ −η|s|.
    K : float, optional
        Switching gain, K ≥ η (the proof needs it). Default η.
    switching : {"sign", "sat", "boundary_layer", "super_twisting"} or switching object
        ``"sign"``: K·sgn(s). ``"sat"``: K·sat(s/φ) with the fixed width
        ``phi``. ``"boundary_layer"``: (K − φ̇)·sat(s/φ), φ̇ = −λφ + η,
        φ(0) = ``phi`` or η/λ. ``"super_twisting"``: k1·|s|^½·sgn(s) + v,
        v_{k+1} = v_k + Ts·k2·sgn(s) (Levant), with ``k1`` and ``k2``.
    phi : float, optional
        Layer width (``"sat"``, required) or initial width (``"boundary_layer"``).
    reaching_gain : float, optional
        k_s ≥ 0, the gain of the k_s·s term. The thesis uses k_s = λ in its
        first-order laws and 0 in its second-order ones.
    input_gain : float, optional
        b̄ > 0, the estimate of the plant's input gain b. TDE is stable for
        0 < b/b̄ < 2.
    u_limits : (float, float), optional
        Actuator limits (lo, hi), lo < hi. The u_{k-1} the law uses is the
        input actually applied, so the estimate does not wind up.
    k1, k2 : float, optional
        The super-twisting gains (``switching="super_twisting"`` only).

    Notes
    -----
    With x̃ = x − x_d and the measured ṡ = Σ C(n-1,i) λ^i x̃^(n-i) (eq. 41),

    .. math:: u_k = u_{k-1} - \\frac{1}{\\bar b}\\,[\\dot s + k_s s + w(s)]

    (eq. 43, 47). With b̄ = 1 and k_s = λ this is the thesis's eq. 43 literally.
    V = s²/2 gives V̇ = −K|s| ≤ −η|s| under the model-free form (eq. 44–50).

    Examples
    --------
    >>> ctrl = ModelFreeSMC(order=1, lam=20.0, eta=0.1, reaching_gain=20.0)
    >>> ctrl.step(meas=(0.1, 0.0), ref=(0.0, 0.0))   # s = 0.1, ṡ = 0
    -2.1
    >>> round(ctrl.terms.s, 12), ctrl.terms.w
    (0.1, 0.1)
    >>> ctrl.reset(); ctrl.u
    0.0
    """

    kind = law.sliding_mode_kind(
        name="model_free",
        table=ModelFreeTable,
        build=_build,
        batch_step=law.model_free_batch_step,
        loop_step=law.model_free_loop_step,
        channels=True,
        description="the model-free sliding mode law: time-delay estimation and a switching term (eq. 40-56)",
        c_source=c_source("model_free.c"),
    )

    def __new__(cls, order: Any = 1, *args: Any, **kwargs: Any) -> Any:
        """A tuple ``order`` (one order per channel) makes the many-channel law."""
        if cls is ModelFreeSMC and is_channels(order):
            return MultiChannelModelFreeSMC(order, *args, **kwargs)
        return super().__new__(cls)

    def __init__(
        self,
        order: int,
        lam: float,
        eta: float,
        K: float | None = None,
        switching: str | Switching = "sign",
        phi: float | None = None,
        reaching_gain: float = 0.0,
        input_gain: float = 1.0,
        u_limits: tuple[float, float] | None = None,
        k1: float | None = None,
        k2: float | None = None,
    ) -> None:
        self.order = check_order(order)
        self.lam = check_positive("lam", lam)
        self.eta = check_positive("eta", eta)
        self.K = self.eta if K is None else check_real("K", K)
        if self.K < self.eta:
            raise ValueError(f"K must be >= eta = {self.eta} (the proof needs K >= eta), got {self.K}")
        self.switching = make_switching(switching, phi, k1, k2)
        self.reaching_gain = check_nonnegative("reaching_gain", reaching_gain)
        self.input_gain = check_positive("input_gain", input_gain)
        self.u_limits = None if u_limits is None else check_limits("u_limits", u_limits)
        super().__init__()

    def _parameters(self) -> np.ndarray:
        sw = self.switching
        gain, k2 = (sw.k1, sw.k2) if isinstance(sw, SuperTwisting) else (self.K, 0.0)
        return law.SlidingParameters(self.order, self.lam, self.input_gain, sw.code, self.eta, gain, self.reaching_gain,
                                     sw.initial_phi(self.lam, self.eta), self.u_limits, k2).packed()  # fmt: skip

    @property
    def compiled_step(self) -> Callable[..., float]:
        return law.model_free_step

    def kernel_key(self) -> tuple[object, ...]:
        return ("model_free", law.model_free_step)

    @property
    def carried_slots(self) -> tuple[int, ...]:
        """u_{k-1} and the next φ; and v only under super-twisting (the other switching functions never read it)."""
        slots = self.kind.carried_slots
        return slots if isinstance(self.switching, SuperTwisting) else tuple(i for i in slots if i != law.S_V)

    def quasi_sliding_gain(self, w: np.ndarray) -> float:
        sw = self.switching
        return sw.k1 if isinstance(sw, SuperTwisting) else self.K

    def __repr__(self) -> str:
        sw = self.switching
        phi = getattr(sw, "phi", getattr(sw, "phi0", None))
        return (
            f"ModelFreeSMC(order={self.order}, lam={self.lam}, eta={self.eta}, K={self.K}, "
            f"switching={sw.name!r}, phi={phi}, reaching_gain={self.reaching_gain}, "
            f"input_gain={self.input_gain}, u_limits={self.u_limits})"
        )


class MultiChannelModelFreeSMC(MultiChannelLaw):
    """The model-free law over m channels; made by ``ModelFreeSMC(order=(n_1, …, n_m), …)``.

    Every parameter but ``input_gain`` is a value for all channels or a list
    of one per channel; ``input_gain`` is B̄: a scalar (b̄·I), a list (a
    diagonal) or an invertible m×m matrix. Each channel is checked as
    :class:`ModelFreeSMC` checks one.

    Examples
    --------
    >>> ctrl = ModelFreeSMC(order=(1, 1), lam=20.0, eta=0.1, reaching_gain=20.0, input_gain=[[2.0, 1.0], [0.0, 1.0]])
    >>> ctrl.step(meas=(0.1, 0.0, 0.0, 0.0), ref=(0.0, 0.0, 0.0, 0.0)).tolist()  # brackets (2.1, 0); B̄⁻¹ mixes them
    [-1.05, 0.0]
    >>> ctrl.channels, ctrl.lam
    (2, (20.0, 20.0))
    """

    kind = ModelFreeSMC.kind

    def __init__(
        self,
        order: Sequence[int],
        lam: float | Sequence[float],
        eta: float | Sequence[float],
        K: float | Sequence[float] | None = None,
        switching: str | Switching | Sequence[str | Switching] = "sign",
        phi: float | Sequence[float] | None = None,
        reaching_gain: float | Sequence[float] = 0.0,
        input_gain: Any = 1.0,
        u_limits: Any = None,
        k1: float | Sequence[float] | None = None,
        k2: float | Sequence[float] | None = None,
    ) -> None:
        self.order = check_orders(order)
        m = len(self.order)
        args = {"lam": lam, "eta": eta, "K": K, "switching": switching, "phi": phi, "reaching_gain": reaching_gain,
                "k1": k1, "k2": k2}  # fmt: skip
        per = {name: per_channel(name, value, m) for name, value in args.items() if name != "switching"}
        per["switching"] = [switching] * m if isinstance(switching, str | Switching) else per_channel("switching", switching, m)
        per["u_limits"] = _pairs("u_limits", u_limits, m)
        laws = []
        for c, n in enumerate(self.order):
            try:
                laws.append(ModelFreeSMC(n, **{name: values[c] for name, values in per.items()}))
            except (TypeError, ValueError) as err:
                raise type(err)(f"channel {c + 1}: {err}") from None
        self.channel_laws: tuple[ModelFreeSMC, ...] = tuple(laws)
        self.input_gain = check_gain_matrix("input_gain", input_gain, m, invertible=True)
        self.lam = tuple(c.lam for c in laws)
        self.eta = tuple(c.eta for c in laws)
        self.K = tuple(c.K for c in laws)
        self.switching = tuple(c.switching for c in laws)
        self.reaching_gain = tuple(c.reaching_gain for c in laws)
        self.u_limits = tuple(c.u_limits for c in laws)  # type: ignore[assignment]
        super().__init__()

    def _parameters(self) -> np.ndarray:
        blocks = [c.parameters for c in self.channel_laws]  # each with b̄ = 1: B̄⁻¹ follows them
        return law.pack_vector_parameters(blocks, np.linalg.inv(self.input_gain))

    @property
    def compiled_step(self) -> Callable[..., None]:
        return law.model_free_vector_step

    def kernel_key(self) -> tuple[object, ...]:
        return ("model_free_vector", law.model_free_vector_step, self.order, int(self._p[law.V_STRIDE]))

    @property
    def loop_step(self) -> Callable[..., None]:
        return _sized_step(self.channels, int(self._p[law.V_STRIDE]), self.order)

    def _initial_channel(self, c: int, memory: np.ndarray) -> None:
        memory[:] = self.channel_laws[c].initial_state()

    @property
    def coefficients(self) -> np.ndarray:
        width = max(self.order)
        return np.array([np.pad(c.coefficients, (0, width - c.order)) for c in self.channel_laws])

    def _needs_dt(self) -> str:
        return next((c._needs_dt() for c in self.channel_laws if c._needs_dt()), "")

    def quasi_sliding_gain(self, w: np.ndarray) -> float:
        raise TypeError("a many-channel law has one band per channel: channel_laws[i].quasi_sliding_gain")

    def __repr__(self) -> str:
        names = tuple(sw.name for sw in self.switching)
        sw = names[0] if len(set(names)) == 1 else names
        ks = self.K if not any(isinstance(s, SuperTwisting) for s in self.switching) else "super_twisting"
        return (f"ModelFreeSMC(order={self.order}, lam={self.lam}, eta={self.eta}, K={ks}, switching={sw!r}, "
                f"reaching_gain={self.reaching_gain}, input_gain={self.input_gain.tolist()}, "
                f"u_limits={self.u_limits})")  # fmt: skip


@functools.cache
def _sized_step(m: int, stride: int, orders: tuple[int, ...]) -> Callable[..., None]:
    """:func:`~mfsmc.controllers.law.model_free_vector_step` with m, the block stride and the orders compiled in."""
    body = law.model_free_vector_law

    @numba.njit(error_model="numpy", inline="always")
    def step(p, state, meas, ref, t, dt, u):  # type: ignore[no-untyped-def]
        body(p, state, meas, ref, dt, u, (m, stride, orders))

    return step  # type: ignore[no-any-return]
