"""The model-based sliding mode law of Slotine & Li (thesis ch. 2.2, eq. 33–39).

The comparison the thesis measures its model-free law against: it needs an
estimate f̂ of the plant's dynamics and a bound F on the estimation error.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import Literal

import numba
import numpy as np

from mfsmc._jit import fingerprint, jit_copy
from mfsmc._validation import check_limits, check_order, check_positive
from mfsmc.controllers import law
from mfsmc.controllers.base import SlidingModeLaw
from mfsmc.controllers.registry import register
from mfsmc.controllers.switching import Switching, make_switching
from mfsmc.tables import Pair, Positive, Table

Model = Callable[[float, np.ndarray], float]


@functools.lru_cache(maxsize=64)
def make_slotine_step(fhat: Model, bound: Model) -> Callable[..., float]:
    """Compile the Slotine & Li step for a given model f̂ and bound F (memoised per pair).

    Parameters
    ----------
    fhat, bound : callable
        ``fhat(t, x)`` and ``bound(t, x)`` with ``x = (x, …, x^(n-1))``.

    Returns
    -------
    callable
        A Numba function ``step(p, state, meas, ref, t, dt) -> u`` with the
        signature of :func:`mfsmc.controllers.law.model_free_step`.
    """
    fhat_c = jit_copy(fhat)  # with the helpers they call
    bound_c = jit_copy(bound)
    sgn_sat_layer = law.switching_term
    surface = law.surface
    limits = law.apply_limits

    @numba.njit(error_model="numpy")
    def slotine_step(p, state, meas, ref, t, dt):  # type: ignore[no-untyped-def]
        n = int(p[law.P_ORDER])
        s, sdot = surface(p, law.P_COEF, meas, ref, n)  # eq. 41
        x = meas[:n]
        eta = p[law.P_ETA]
        k = bound_c(t, x) + eta  # eq. 33: k = F + η
        drive = bound_c(t, ref[:n]) + eta  # eq. 38: k(x_d)
        phi = state[law.S_PHI_NEXT]
        w, phidot, phi_next = sgn_sat_layer(p[law.P_MODE], s, k, p[law.P_LAM], drive, phi, dt)
        # û = −f̂ + x_d^(n) − Σ_{i≥1} C(n-1,i) λ^i x̃^(n-i)       (eq. 32)
        equivalent = -fhat_c(t, x) + ref[n]
        for i in range(1, n):
            equivalent -= p[law.P_COEF + i] * (meas[n - i] - ref[n - i])
        u_cmd = (equivalent - w) * p[law.P_INV_BBAR]  # eq. 33, 37
        u = limits(u_cmd, p[law.P_ULO], p[law.P_UHI])
        state[law.S_UPREV] = u
        state[law.S_PHI_NEXT] = phi_next
        state[law.S_S] = s
        state[law.S_SDOT] = sdot
        state[law.S_PHI] = phi
        state[law.S_PHIDOT] = phidot
        state[law.S_W] = w
        state[law.S_UCMD] = u_cmd
        return u

    return slotine_step


class SlotineTable(Table):
    """``[controller]`` with ``law = "slotine"``: the model ``model = "slotine-li"``, or ``fhat`` and ``bound``."""

    law: Literal["slotine"]
    lam: Positive
    eta: Positive
    switching: Literal["sign", "sat", "boundary_layer"] = "sign"
    phi: Positive | None = None
    input_gain: Positive = 1.0
    u_limits: Pair | None = None
    model: Literal["slotine-li"] | None = None
    fhat: str | None = None
    bound: str | None = None


def _build(t: SlotineTable, order: int, resolve: Callable[..., Model]) -> SlotineSMC:
    if t.model == "slotine-li":
        if t.fhat is not None or t.bound is not None:
            raise ValueError("give either model or fhat and bound, not both")
        fhat, bound = slotine_fhat, slotine_bound
    elif t.fhat is not None and t.bound is not None:
        fhat, bound = resolve(t.fhat, "controller.fhat"), resolve(t.bound, "controller.bound")
    else:
        raise ValueError("law = 'slotine' needs model = 'slotine-li', or fhat and bound ('module:name')")
    limits = None if t.u_limits is None else (t.u_limits[0], t.u_limits[1])
    return SlotineSMC(order, fhat, bound, t.lam, t.eta, switching=t.switching, phi=t.phi, input_gain=t.input_gain,
                      u_limits=limits)  # fmt: skip


@register
class SlotineSMC(SlidingModeLaw):
    """Model-based sliding mode controller of Slotine & Li (Applied Nonlinear Control, §7.1).

    Parameters
    ----------
    order : int
        Plant order n ≥ 1.
    fhat : callable
        ``fhat(t, x)``, the model's estimate of the drift x^(n) − b·u, with
        ``x = (x, …, x^(n-1))``.
    bound : callable
        ``bound(t, x)``, F ≥ |f − f̂|, the bound on the model error.
    lam : float
        Surface slope λ > 0.
    eta : float
        η > 0; the switching gain is k = F + η.
    switching : {"sign", "sat", "boundary_layer"} or switching object
        ``"boundary_layer"`` is eq. 37–39: (k − φ̇)·sat(s/φ) with
        φ̇ = −λφ + k(x_d), φ(0) = ``phi`` or η/λ.
    phi : float, optional
        Layer width for ``"sat"`` (required) or initial width for ``"boundary_layer"``.
    input_gain : float, optional
        The model's input gain b̂ > 0 (the thesis's example has b = 1).
    u_limits : (float, float), optional
        Actuator limits.

    Notes
    -----
    .. math:: u = \\frac{1}{\\hat b}\\Big[-\\hat f + x_d^{(n)}
              - \\sum_{i=1}^{n-1} \\binom{n-1}{i}\\lambda^i \\tilde x^{(n-i)} - k\\,\\mathrm{sgn}(s)\\Big]

    For n = 2 this is u = −f̂ + ẍ_d − λ·dx̃/dt − k·sgn(s) (eq. 33). The law
    reads x … x^(n-1) only, never the highest derivative.

    Examples
    --------
    >>> ctrl = slotine_li_example()
    >>> round(ctrl.step(meas=(0.0, 0.0, 0.0), ref=(0.0, 1.0, 0.0)), 6)   # x̃' = −1, s = −1
    20.1
    """

    kind = law.sliding_mode_kind(
        name="slotine",
        table=SlotineTable,
        build=_build,
        description="the model-based sliding mode law of Slotine & Li, with a model f̂ and a bound F (eq. 33-39)",
    )

    def __init__(
        self,
        order: int,
        fhat: Model,
        bound: Model,
        lam: float,
        eta: float,
        switching: str | Switching = "sign",
        phi: float | None = None,
        input_gain: float = 1.0,
        u_limits: tuple[float, float] | None = None,
    ) -> None:
        self.order = check_order(order)
        for name, fn in (("fhat", fhat), ("bound", bound)):
            if not callable(fn):
                raise TypeError(f"{name} must be a function (t, x) -> float, got {fn!r}")
        self.fhat = fhat
        self.bound = bound
        self.lam = check_positive("lam", lam)
        self.eta = check_positive("eta", eta)
        self.switching = make_switching(switching, phi)
        self.input_gain = check_positive("input_gain", input_gain)
        self.u_limits = None if u_limits is None else check_limits("u_limits", u_limits)
        self._compiled = make_slotine_step(fhat, bound)  # compiled at its first call
        super().__init__()

    def _parameters(self) -> np.ndarray:
        sw = self.switching
        # K and k_s are unused: the switching gain is k = F + η, evaluated at each sample.
        return law.SlidingParameters(self.order, self.lam, self.input_gain, sw.code, eta=self.eta,
                                     phi=sw.initial_phi(self.lam, self.eta), u_limits=self.u_limits).packed()  # fmt: skip

    @property
    def compiled_step(self) -> Callable[..., float]:
        return self._compiled

    def kernel_key(self) -> tuple[object, ...]:
        return ("slotine", make_slotine_step, fingerprint(self.fhat, self.bound))

    band_follows_w = True

    def quasi_sliding_gain(self, w: np.ndarray) -> float:
        return float(np.max(np.abs(w))) if w.size else 0.0

    def __repr__(self) -> str:
        return (
            f"SlotineSMC(order={self.order}, fhat={getattr(self.fhat, '__name__', self.fhat)}, "
            f"bound={getattr(self.bound, '__name__', self.bound)}, lam={self.lam}, eta={self.eta}, "
            f"switching={self.switching.name!r}, input_gain={self.input_gain}, u_limits={self.u_limits})"
        )


def slotine_fhat(t: float, x: np.ndarray) -> float:
    """f̂ = −1.5·ẋ²·cos 3x, the model of Slotine & Li's example 7.2 (thesis eq. 33)."""
    return -1.5 * x[1] * x[1] * math.cos(3.0 * x[0])


def slotine_bound(t: float, x: np.ndarray) -> float:
    """F = 0.5·ẋ²·|cos 3x|, the bound on |f − f̂| for 1 ≤ a(t) ≤ 2."""
    return 0.5 * x[1] * x[1] * abs(math.cos(3.0 * x[0]))


def slotine_li_example(
    lam: float = 20.0, eta: float = 0.1, switching: str | Switching = "sign", phi: float | None = None
) -> SlotineSMC:
    """The thesis's model-based comparison law for ẍ = −a(t)ẋ²cos 3x + u.

    Examples
    --------
    >>> slotine_li_example(switching="boundary_layer").switching.name
    'boundary_layer'
    """
    return SlotineSMC(2, slotine_fhat, slotine_bound, lam=lam, eta=eta, switching=switching, phi=phi)
