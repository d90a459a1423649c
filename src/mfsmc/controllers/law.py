"""The model-free sliding mode control law, compiled once (thesis ch. 3).

This module holds the *only* implementation of the law. The real-time
controller :class:`mfsmc.ModelFreeSMC` calls :func:`model_free_step` sample by
sample, and the simulation kernel inlines the very same function, so the two
cannot disagree.

A step reads two flat ``float64`` arrays: the parameters ``p`` (layout
``P_*``) and the controller memory ``state`` (layout ``S_*``), which the step
updates in place. Keeping both as plain arrays lets one compiled function
serve every order n, every switching function and every parameter value
without recompiling.

Notation follows the thesis: ``lam`` is λ, ``eta`` η, ``K`` the switching
gain, ``phi`` the boundary-layer width φ, ``s`` the sliding variable and
``sdot`` its derivative.

The steps that take the law's memory are inlined by Numba into the loops
(``inline="always"``), so that the memory stays in registers; the small
helpers they call (:func:`sgn`, :func:`sat`, :func:`surface`,
:func:`switching_term`, :func:`apply_limits`) are compiled once, cached on
disk, and inlined by LLVM instead: a loop copy then spends no compile time
on them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from math import comb
from typing import Any

import numba
import numpy as np

from mfsmc._internals import loop_helper
from mfsmc.controllers.registry import LawKind, Layout

# Switching function codes (see mfsmc.controllers.switching).
SIGN = 0
SAT = 1
BOUNDARY_LAYER = 2
NO_SWITCHING = 3  # w = 0: time-delay control (TDC)
SUPER_TWISTING = 4  # w = k1·|s|^½·sgn(s) + v, v_{k+1} = v_k + Ts·k2·sgn(s) (Levant 1993)

# The sliding mode laws' parameters and memory: the layouts are named, their indices generated.
SMC_PARAMETERS = Layout(("order", "lam", "eta", "K", "k_s", "inv_bbar", "mode", "phi", "u_lo", "u_hi", "k2"))
SMC_MEMORY = Layout((
    "u_prev",  # u_{k-1}: the input actually applied at the last sample
    "phi_next",  # φ to use at the next sample
    "s",  # s at the last sample
    "sdot",  # ṡ from the measurements at the last sample
    "phi",  # φ used at the last sample
    "phidot",  # φ̇ at the last sample
    "w",  # switching term w at the last sample
    "u_cmd",  # commanded u before the actuator limits
    "v",  # the super-twisting integral term v_k
))  # fmt: skip
# The model-free law reads only u_prev, phi_next and v; it writes the others as its record of the sample.
SMC_CARRIED = ("u_prev", "phi_next", "v")

P_ORDER = SMC_PARAMETERS.index("order")
P_LAM = SMC_PARAMETERS.index("lam")
P_ETA = SMC_PARAMETERS.index("eta")
P_K = SMC_PARAMETERS.index("K")
P_KS = SMC_PARAMETERS.index("k_s")  # reaching gain k_s
P_INV_BBAR = SMC_PARAMETERS.index("inv_bbar")  # 1/b̄, the inverse of the input-gain estimate
P_MODE = SMC_PARAMETERS.index("mode")
P_PHI = SMC_PARAMETERS.index("phi")  # fixed layer width (sat) or initial width (boundary layer)
P_ULO = SMC_PARAMETERS.index("u_lo")
P_UHI = SMC_PARAMETERS.index("u_hi")
P_K2 = SMC_PARAMETERS.index("k2")  # the super-twisting gain k2 (its k1 is K)
P_COEF = SMC_PARAMETERS.size  # then n coefficients C(n-1, i)·λ^i, i = 0 … n-1

S_UPREV = SMC_MEMORY.index("u_prev")
S_PHI_NEXT = SMC_MEMORY.index("phi_next")
S_S = SMC_MEMORY.index("s")
S_SDOT = SMC_MEMORY.index("sdot")
S_PHI = SMC_MEMORY.index("phi")
S_PHIDOT = SMC_MEMORY.index("phidot")
S_W = SMC_MEMORY.index("w")
S_UCMD = SMC_MEMORY.index("u_cmd")
S_V = SMC_MEMORY.index("v")
STATE_SIZE = SMC_MEMORY.size



def sliding_mode_kind(**kind: Any) -> LawKind:
    """The descriptor of a sliding mode law over these layouts (name, table, build, … in ``kind``)."""
    return LawKind(memory=SMC_MEMORY, carried=SMC_CARRIED, terms=("phi", "w"), sliding=True, surface_at=P_COEF,
                   parameters=SMC_PARAMETERS, **kind)


# The constant input (open loop).
CONSTANT_MEMORY = Layout(("u_prev", "u_cmd"))
CONSTANT_PARAMETERS = Layout(("u",))
P_U_CONST = CONSTANT_PARAMETERS.index("u")


def surface_coefficients(order: int, lam: float) -> np.ndarray:
    """Coefficients of the sliding surface s = (d/dt + λ)^(n-1) x̃ (eq. 41).

    Parameters
    ----------
    order : int
        Plant order n ≥ 1.
    lam : float
        Surface slope λ > 0.

    Returns
    -------
    numpy.ndarray
        ``c[i] = C(n-1, i)·λ^i`` for i = 0 … n-1, so that
        ``s = Σ c[i]·x̃^(n-1-i)`` and ``ṡ = Σ c[i]·x̃^(n-i)``.

    Examples
    --------
    >>> surface_coefficients(3, 2.0).tolist()
    [1.0, 4.0, 4.0]

    Raises
    ------
    ValueError
        When a coefficient is beyond the floating-point range (a very high order or λ).
    """
    try:
        coef = np.array([comb(order - 1, i) * lam**i for i in range(order)], dtype=np.float64)
    except OverflowError:
        coef = np.array([math.inf])
    if not np.all(np.isfinite(coef)):
        raise ValueError(f"order = {order} with lam = {lam}: the sliding surface's coefficients C(n-1, i)·λ^i "
                         "exceed the floating-point range; lower the order or lam")  # fmt: skip
    return coef


@dataclass(frozen=True)
class SlidingParameters:
    """The gains of a sliding mode law, packed by :meth:`packed` into its parameter array (layout ``P_*``).

    ``mode`` is the switching function's code (``SIGN`` …, ``NO_SWITCHING``);
    ``K`` the switching gain (k₁ under super-twisting, whose k₂ is ``k2``),
    ``reaching_gain`` K_s, ``phi`` the boundary layer's initial width and
    ``u_limits`` the input's limits (None: none).

    Examples
    --------
    >>> p = SlidingParameters(2, 20.0, 2.0, SIGN, eta=0.1, K=0.1).packed()
    >>> float(p[P_INV_BBAR]), float(p[P_ULO]), p[P_COEF:].tolist()
    (0.5, -inf, [1.0, 20.0])
    """

    order: int
    lam: float
    input_gain: float
    mode: int
    eta: float = 0.0
    K: float = 0.0
    reaching_gain: float = 0.0
    phi: float = 0.0
    u_limits: tuple[float, float] | None = None
    k2: float = 0.0

    def packed(self) -> np.ndarray:
        lo, hi = (-math.inf, math.inf) if self.u_limits is None else self.u_limits
        head = np.zeros(P_COEF)
        head[P_ORDER] = self.order
        head[P_LAM] = self.lam
        head[P_ETA] = self.eta
        head[P_K] = self.K
        head[P_KS] = self.reaching_gain
        head[P_INV_BBAR] = 1.0 / self.input_gain
        head[P_MODE] = self.mode
        head[P_PHI] = self.phi
        head[P_ULO] = lo
        head[P_UHI] = hi
        head[P_K2] = self.k2
        return np.concatenate([head, surface_coefficients(self.order, self.lam)])


@numba.njit(cache=True, error_model="numpy")
def sgn(y: float) -> float:
    """Signum with sgn(0) = 0."""
    if y > 0.0:
        return 1.0
    if y < 0.0:
        return -1.0
    return 0.0


@numba.njit(cache=True, error_model="numpy")
def sat(y: float) -> float:
    """Saturation: y for |y| ≤ 1, sgn(y) otherwise (eq. 52)."""
    if y > 1.0:
        return 1.0
    if y < -1.0:
        return -1.0
    return y


@loop_helper
def surface(coef: np.ndarray, at: int, meas: np.ndarray, ref: np.ndarray, n: int) -> tuple[float, float]:
    """s and ṡ from the measured and desired derivatives (eq. 41).

    ``s = Σ_{i=0}^{n-1} C(n-1,i) λ^i x̃^(n-1-i)`` and
    ``ṡ = Σ_{i=0}^{n-1} C(n-1,i) λ^i x̃^(n-i)``, with ``x̃^(j) = meas[j] − ref[j]``
    and the coefficients C(n-1,i) λ^i read from ``coef[at + i]`` (a law's parameter
    array at ``P_COEF``, or :func:`surface_coefficients` itself at 0). The first,
    C(n-1, 0)·λ⁰, is 1 and not read: the highest derivatives enter the sums
    unscaled, a multiplication fewer between the measured x^(n) and the input.
    """
    s = meas[n - 1] - ref[n - 1]
    sdot = meas[n] - ref[n]
    for i in range(1, n):
        c = coef[at + i]
        s += c * (meas[n - 1 - i] - ref[n - 1 - i])
        sdot += c * (meas[n - i] - ref[n - i])
    return s, sdot


@numba.njit(cache=True, error_model="numpy")
def switching_term(
    mode: float, s: float, K: float, lam: float, drive: float, phi: float, dt: float
) -> tuple[float, float, float]:
    """The switching term w(s), its layer rate φ̇ and the next width φ.

    sign:            w = K·sgn(s)                                  (eq. 47)
    none:            w = 0 (time-delay control)
    sat:             w = K·sat(s/φ), φ fixed
    boundary layer:  w = (K − φ̇)·sat(s/φ), φ̇ = −λφ + drive         (eq. 54–56)
                     φ advanced over one sample by the exact solution
                     of φ̇ = −λφ + drive, drive held over the period dt.

    The model-free law drives the layer with η (eq. 55); the model-based law
    of Slotine & Li with its switching gain at the desired state (eq. 38).
    """
    if mode == SIGN:
        return K * sgn(s), 0.0, phi
    if mode == NO_SWITCHING:
        return 0.0, 0.0, phi
    if mode == SAT:
        return K * sat(s / phi), 0.0, phi
    phidot = -lam * phi + drive  # eq. 55
    w = (K - phidot) * sat(s / phi)  # eq. 54
    phi_inf = drive / lam
    phi_next = phi_inf + (phi - phi_inf) * math.exp(-lam * dt)
    return w, phidot, phi_next


@numba.njit(cache=True, error_model="numpy")
def apply_limits(u: float, lo: float, hi: float) -> float:
    """Clip u to the actuator range [lo, hi] (±inf when unlimited)."""
    if u < lo:
        return lo
    if u > hi:
        return hi
    return u


@numba.njit(cache=True, error_model="numpy")
def apply_limits_scalar(u: float, lo: float, hi: float) -> float:
    """:func:`apply_limits` for code run one sample at a time: u itself when both limits are infinite.

    The test reads the limits alone, the same at every sample: a branch the
    processor predicts, so an unlimited law's u_k skips the clip's compare and
    select, which would otherwise sit on the sample's chain of dependent
    operations (about 1 ns of a 31 ns step of the single loop). The clip is
    written out here: calling :func:`apply_limits` instead, LLVM turned the test
    into selects too, and the gain was gone. A vector loop would test every lane
    and pay more than the clip costs (8-10 % of the batched loop); it takes
    :func:`apply_limits`.
    """
    if lo == -math.inf and hi == math.inf:
        return u
    if u < lo:
        return lo
    if u > hi:
        return hi
    return u


@numba.njit(cache=True, error_model="numpy")
def model_free_step(
    p: np.ndarray, state: np.ndarray, meas: np.ndarray, ref: np.ndarray, t: float, dt: float
) -> float:
    """One sample of the model-free law; returns the applied input u_k.

    Parameters
    ----------
    p : numpy.ndarray
        Parameters, layout ``P_*`` (built by :class:`mfsmc.ModelFreeSMC`).
    state : numpy.ndarray
        Controller memory, layout ``S_*``; updated in place.
    meas : numpy.ndarray
        Measured ``x, ẋ, …, x^(n)`` at t_k (length n+1).
    ref : numpy.ndarray
        Desired ``x_d, …, x_d^(n)`` at t_k (length n+1).
    t : float
        Sample time (unused by this law; kept so every law has one signature).
    dt : float
        Sample period, used only to advance the boundary layer.

    Notes
    -----
    With x^(n)_meas = f + b·u_{k-1}, time-delay estimation reads the unknown
    dynamics off the last sample, f̂_k = x^(n)_meas − b̄·u_{k-1} (eq. 40), and
    the law is (eq. 43, 47, 50)

    .. math:: u_k = u_{k-1} - \\frac{1}{\\bar b}\\,[\\dot s + k_s s + w(s)]

    The u_{k-1} used is the input actually applied, after the actuator limits.
    The arithmetic is :func:`model_free_law`'s, with n and the switching
    function read from ``p``.
    """
    return model_free_law(p, state, meas, ref, dt, int(p[P_ORDER]), p[P_MODE])


@numba.njit(cache=True, inline="always", error_model="numpy")
def model_free_law(
    p: np.ndarray, state: np.ndarray, meas: np.ndarray, ref: np.ndarray, dt: float, n: int, mode: float
) -> float:
    """The model-free law (eq. 40–56) for plant order ``n`` and switching function ``mode``.

    The body of :func:`model_free_step`, with the order and the switching
    code as arguments rather than read from ``p``: a caller that passes
    compile-time constants (the loops) gets the surface unrolled and the other
    switching functions compiled away. ``p[P_ORDER]`` and ``p[P_MODE]`` must
    agree with ``n`` and ``mode``. For code run one sample at a time; the
    batched loop's lanes take :func:`model_free_batch_step`, the same numbers.
    """
    u = apply_limits_scalar(model_free_command(p, state, meas, ref, dt, n, mode), p[P_ULO], p[P_UHI])
    state[S_UPREV] = u
    return u


@numba.njit(cache=True, inline="always", error_model="numpy")
def model_free_command(
    p: np.ndarray, state: np.ndarray, meas: np.ndarray, ref: np.ndarray, dt: float, n: int, mode: float
) -> float:
    """The model-free law's command u_k before the actuator limits (eq. 43), also kept in ``state``."""
    correction = sliding_correction(p, state, meas, ref, dt, n, mode)
    u_cmd = state[S_UPREV] - correction * p[P_INV_BBAR]  # eq. 43
    state[S_UCMD] = u_cmd
    return u_cmd


@numba.njit(cache=True, inline="always", error_model="numpy")
def sliding_correction(
    p: np.ndarray, state: np.ndarray, meas: np.ndarray, ref: np.ndarray, dt: float, n: int, mode: float
) -> float:
    """ṡ + k_s·s + w(s) of one channel, the bracket of eq. 43, and its record in ``state``.

    Both forms of the law take it: u_k = u_{k-1} − (1/b̄)·[…] for one channel
    and u_k = u_{k-1} − B̄⁻¹·[…] for many. It writes s, ṡ, φ, φ̇ and w of the
    sample, and the φ (or the super-twisting v) of the next one.
    """
    s, sdot = surface(p, P_COEF, meas, ref, n)  # eq. 41
    phi = state[S_PHI_NEXT]
    if mode == SUPER_TWISTING:  # a second-order sliding mode on the same estimate (Levant 1993)
        v = state[S_V]
        w, phidot, phi_next = p[P_K] * math.sqrt(abs(s)) * sgn(s) + v, 0.0, phi
        state[S_V] = v + dt * p[P_K2] * sgn(s)  # v_{k+1} = v_k + Ts·k2·sgn(s)
    else:
        w, phidot, phi_next = switching_term(mode, s, p[P_K], p[P_LAM], p[P_ETA], phi, dt)  # drive η
    state[S_PHI_NEXT] = phi_next
    state[S_S] = s
    state[S_SDOT] = sdot
    state[S_PHI] = phi
    state[S_PHIDOT] = phidot
    state[S_W] = w
    return sdot + p[P_KS] * s + w


@numba.njit(cache=True, inline="always", error_model="numpy")
def model_free_loop_step(
    p: np.ndarray, state: np.ndarray, meas: np.ndarray, ref: np.ndarray, t: float, dt: float, n: int, mode: float
) -> float:
    """:func:`model_free_law` in the loops' signature, for the single loop: the order compiled in."""
    return model_free_law(p, state, meas, ref, dt, n, mode)


@numba.njit(cache=True, inline="always", error_model="numpy")
def model_free_batch_step(
    p: np.ndarray, state: np.ndarray, meas: np.ndarray, ref: np.ndarray, t: float, dt: float, n: int, mode: int
) -> float:
    """:func:`model_free_law` for the batched loop's lanes: the order and the switching code compiled in.

    The same numbers; its limits are clipped without a test for the unlimited
    case (:func:`apply_limits`), which every vector lane would pay for.
    """
    u = apply_limits(model_free_command(p, state, meas, ref, dt, n, mode), p[P_ULO], p[P_UHI])
    state[S_UPREV] = u
    return u


@numba.njit(cache=True, error_model="numpy")
def constant_step(
    p: np.ndarray, state: np.ndarray, meas: np.ndarray, ref: np.ndarray, t: float, dt: float
) -> float:
    """An open-loop "law" that holds u = p[P_U_CONST]: the plant's free response under a fixed input."""
    u = p[P_U_CONST]
    state[0] = u  # CONSTANT_MEMORY: u_prev, u_cmd
    state[1] = u
    return u


# The many-channel form: u_k = u_{k-1} − B̄⁻¹·[ṡ + K_s·s + w(s)], one bracket per channel (docs/method.md §5).
# Parameters: [m, stride, block_0, …, block_{m-1}, B̄⁻¹ row by row]; block c holds channel c's
# SMC_PARAMETERS and surface coefficients, padded to the stride. Memory: m blocks of SMC_MEMORY.
V_CHANNELS = 0
V_STRIDE = 1
V_BLOCKS = 2


def pack_vector_parameters(blocks: list[np.ndarray], inv_bbar: np.ndarray) -> np.ndarray:
    """The parameter array of the many-channel law from its channels' blocks and B̄⁻¹.

    Examples
    --------
    >>> b0 = SlidingParameters(1, 2.0, 1.0, SIGN, eta=0.1, K=0.1).packed()
    >>> b1 = SlidingParameters(2, 3.0, 1.0, SIGN, eta=0.1, K=0.1).packed()
    >>> p = pack_vector_parameters([b0, b1], np.eye(2))
    >>> int(p[V_CHANNELS]), int(p[V_STRIDE]), p.size == 2 + 2 * (P_COEF + 2) + 4
    (2, 13, True)
    """
    m = len(blocks)
    stride = max(b.size for b in blocks)
    head = np.array([float(m), float(stride)])
    padded = [np.concatenate([b, np.zeros(stride - b.size)]) for b in blocks]
    return np.concatenate([head, *padded, np.ascontiguousarray(inv_bbar, dtype=np.float64).ravel()])


@numba.njit(cache=True, error_model="numpy")
def model_free_vector_step(
    p: np.ndarray, state: np.ndarray, meas: np.ndarray, ref: np.ndarray, t: float, dt: float, u: np.ndarray
) -> None:
    """One sample of the many-channel model-free law; writes the m inputs u_k into ``u``.

    ``meas`` and ``ref`` hold each channel's (x_i, …, x_i^(n_i)) one after
    the other. Each channel's bracket is :func:`sliding_correction`, the same
    arithmetic as the single-channel law; then

    .. math:: u_k = u_{k-1} - \\bar B^{-1}\\,[\\dot s + K_s s + w(s)]

    and each input is clipped to its channel's limits (the u_{k-1} fed back is
    the input applied). With one channel this is :func:`model_free_law` exactly.
    """
    m = int(p[V_CHANNELS])
    stride = int(p[V_STRIDE])
    orders = np.empty(m, dtype=np.int64)
    for c in range(m):
        orders[c] = int(p[V_BLOCKS + c * stride + P_ORDER])
    model_free_vector_law(p, state, meas, ref, dt, u, (m, stride, orders))


@numba.njit(cache=True, inline="always", error_model="numpy")
def model_free_vector_law(
    p: np.ndarray, state: np.ndarray, meas: np.ndarray, ref: np.ndarray, dt: float, u: np.ndarray, layout: Any
) -> None:
    """The body of :func:`model_free_vector_step` with ``layout`` = (m, the block stride, the orders) an argument.

    A loop that passes them as compile-time constants (the orders a tuple)
    gets the channel loops and each surface unrolled. They must agree with
    ``p[V_CHANNELS]``, ``p[V_STRIDE]`` and each block's ``P_ORDER``.
    """
    m, stride, orders = layout
    size = STATE_SIZE
    o = 0
    for c in range(m):  # the brackets, held in u until the inputs are mixed
        at = V_BLOCKS + c * stride
        n = orders[c]
        u[c] = sliding_correction(p[at : at + stride], state[c * size : (c + 1) * size], meas[o : o + n + 1],
                                  ref[o : o + n + 1], dt, n, p[at + P_MODE])  # fmt: skip
        o += n + 1
    inv = V_BLOCKS + m * stride
    for j in range(m):  # u_cmd = u_{k-1} − B̄⁻¹·bracket
        acc = p[inv + j * m] * u[0]
        for i in range(1, m):
            acc += p[inv + j * m + i] * u[i]
        state[j * size + S_UCMD] = state[j * size + S_UPREV] - acc
    for j in range(m):
        at = V_BLOCKS + j * stride
        uj = apply_limits(state[j * size + S_UCMD], p[at + P_ULO], p[at + P_UHI])
        state[j * size + S_UPREV] = uj
        u[j] = uj
