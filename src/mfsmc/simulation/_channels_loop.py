"""Template of the compiled closed loop of a plant of m channels (docs/method.md §2 and §5).

The loop of :mod:`mfsmc.simulation._loop`, sample for sample, over m
channels: the state X is flat, channel by channel, and each channel's
measurement (x_i, …, x_i^(n_i)) sits in ``meas`` after the one before.
It is copied and bound per plant and law as that loop is (by
:func:`mfsmc.simulation.kernels.channels_kernel`), with ``drift``,
``gain``, ``control``, ``sense``, ``estimate``, ``actuate`` and the sizes
``NX`` (Σ n_i), ``M`` (m) and ``MEMORY`` (one channel's memory).

Per sample k (t_k = k·Ts):

1. the true sample is X(t_k) and each channel's highest derivative under the
   inputs acting then: f_i(t_k, X) + Σ_j B_ij·u_j(t_k) + d_i(t_k);
2. each channel's sensor and estimator steps turn its part of the sample into
   what the law reads, and hand back the input the law takes as u_{k-1};
3. the law writes the m commands; each channel's actuator step turns its
   command into the input over [t_k, t_k+1);
4. recorded: t_k, X with each channel's highest derivative at t_k⁺, the
   applied and commanded inputs, each channel's terms and, for a law with a
   sliding variable, each channel's true s and ṡ;
5. the plant is integrated over the interval with ``substeps`` RK4 steps.

It stops at the first sample where a value is non-finite or beyond ``bound``
and returns the number of samples recorded; a run may be split into pieces
as the single-channel loop's may.
"""

import math

import numba
import numpy as np

from mfsmc._internals import stack_empty
from mfsmc.actuators.steps import PA_FEEDBACK_APPLIED, PA_TAU
from mfsmc.controllers.law import surface
from mfsmc.simulation._rk4 import rk4_channels

# Bound in each copy before its first call.
drift = None  # drift(t, X, p) -> m values f_i
gain = None  # gain(t, X, p, bmat) -> m rows of m values B_ij
control = None  # control(p, memory, meas, ref, t, dt, u) writes the m commands into u
sense = None  # sense(ps, ss, k, true_meas, u_fb, noise_row, out) -> u_fb, one channel
estimate = None  # estimate(pe, se, k, meas, u_fb, ts) -> u_fb, one channel
actuate = None  # actuate(pa, sa, k, u_cmd, u_out, ts) -> (u0, c), one channel
NX = 1  # Σ n_i, the length of X
M = 1  # the number of channels m
MEMORY = 1  # one channel's memory size; channel c's block starts at c·MEMORY, its slot 0 is u_{k-1}
LAW_MEMORY = 1  # M·MEMORY, the law's whole memory
SLIDING = False  # whether the law has a sliding variable: then s and ṡ are recorded per channel
NTERMS = 1  # len(TERM_SLOTS)
TERM_SLOTS = (0,)  # the memory slots of the law's terms, within a channel's block
ORDERS = (1,)  # (n_1, …, n_m)
OFFSETS = (0,)  # where each channel starts in X


@numba.njit(cache=True, error_model="numpy")
def closed_loop(p_plant, bmat, p_ctrl, memory, coef, ref, x0, ts, substeps, bound,  # noqa: PLR0913
                ps, ss, noise, pe, se, pa, sa, dist, k0, last, carry,
                T, X, U, UC, S, SD, TERMS):  # fmt: skip
    samples = ref.shape[0]
    x = stack_empty(NX, 0)
    xt = stack_empty(NX, 0)
    k1 = stack_empty(NX, 0)
    k2 = stack_empty(NX, 0)
    k3 = stack_empty(NX, 0)
    k4 = stack_empty(NX, 0)
    true_meas = stack_empty(NX, M)
    meas = stack_empty(NX, M)
    ref_k = stack_empty(NX, M)
    u_out = stack_empty(M, 0)  # the inputs acting at t_k
    u_cmd = stack_empty(M, 0)
    u0 = stack_empty(M, 0)
    c = stack_empty(M, 0)
    ut = stack_empty(M, 0)
    dv = stack_empty(M, 0)
    e_half = stack_empty(M, 0)
    e_full = stack_empty(M, 0)
    hd = stack_empty(M, 0)
    state = stack_empty(LAW_MEMORY, 0)
    for i in range(NX):
        x[i] = x0[i]
    for i in range(LAW_MEMORY):
        state[i] = memory[i]
    h = ts / substeps
    for i in range(M):
        u_out[i] = carry[i]
        tau = pa[i, PA_TAU]
        e_half[i] = math.exp(-0.5 * h / tau) if tau > 0.0 else 0.0
        e_full[i] = e_half[i] * e_half[i]
    has_dist = dist.shape[1] > 0
    for k in range(samples):
        kg = k0 + k
        t = kg * ts
        f0 = drift(t, x, p_plant)
        B0 = gain(t, x, p_plant, bmat)
        for i in range(M):
            o = OFFSETS[i]
            n = ORDERS[i]
            mo = o + i  # channel i's first entry in meas
            for j in range(n):
                true_meas[mo + j] = x[o + j]
            acc = f0[i]
            for j in range(M):
                acc += B0[i][j] * u_out[j]
            true_meas[mo + n] = acc + (dist[i, 2 * substeps * k] if has_dist else 0.0)
            u_fb = sense(ps[i], ss[i], kg, true_meas[mo : mo + n + 1], u_out[i], noise[k, i], meas[mo : mo + n + 1])
            u_fb = estimate(pe[i], se[i], kg, meas[mo : mo + n + 1], u_fb, ts)
            if pa[i, PA_FEEDBACK_APPLIED] > 0.0:
                state[i * MEMORY] = u_fb  # u_{k-1}: the input that produced the measurement
        for i in range(NX + M):
            ref_k[i] = ref[k, i]
        control(p_ctrl, state, meas, ref_k, t, ts, u_cmd)
        ok = True
        for i in range(M):
            u0[i], c[i] = actuate(pa[i], sa[i], kg, u_cmd[i], u_out[i], ts)
        for i in range(M):
            acc = f0[i]
            for j in range(M):
                acc += B0[i][j] * u0[j]
            hd[i] = acc + (dist[i, 2 * substeps * k] if has_dist else 0.0)  # x_i^(n_i) at t_k⁺
            ok = ok and abs(hd[i]) <= bound and abs(u0[i]) <= bound and abs(u_cmd[i]) <= bound
        for i in range(NX):
            ok = ok and abs(x[i]) <= bound
        if not ok:  # the failing sample's values in its row, for the caller to tell why (not a recorded sample)
            T[k] = t
            for i in range(M):
                o = OFFSETS[i]
                for j in range(ORDERS[i]):
                    X[k, o + i + j] = x[o + j]
                X[k, o + i + ORDERS[i]] = hd[i]
                U[k, i] = u0[i]
                UC[k, i] = u_cmd[i]
            for i in range(LAW_MEMORY):
                memory[i] = state[i]
            return k
        T[k] = t
        for i in range(M):
            o = OFFSETS[i]
            n = ORDERS[i]
            mo = o + i
            for j in range(n):
                X[k, mo + j] = x[o + j]
            X[k, mo + n] = hd[i]
            U[k, i] = u0[i]
            UC[k, i] = u_cmd[i]
            if SLIDING:
                true_meas[mo + n] = hd[i]
                s, sd = surface(coef[i], 0, true_meas[mo : mo + n + 1], ref_k[mo : mo + n + 1], n)  # eq. 41
                S[k, i] = s
                SD[k, i] = sd
            for j in range(NTERMS):
                TERMS[k, i, j] = state[i * MEMORY + TERM_SLOTS[j]]
        if kg == last:
            break
        for i in range(M):
            u_out[i] = u0[i]
        rk4_channels(drift, gain, x, p_plant, bmat, t, h, substeps, OFFSETS, ORDERS, M, NX, u_out, c, e_half, e_full,
                     dist, 2 * substeps * k, f0, B0, ut, dv, xt, k1, k2, k3, k4)  # fmt: skip
    for i in range(LAW_MEMORY):
        memory[i] = state[i]
    for i in range(NX):
        x0[i] = x[i]
    for i in range(M):
        carry[i] = u_out[i]
    return samples


SPAN = 4096  # samples per call of closed_loop in batch_cells: the scratch records of one piece stay in cache


@numba.njit(cache=True, error_model="numpy", nogil=True)
def batch_cells(P_plant, bmat, P_ctrl, MEM0, coef, ref, X0, ts, substeps, bound,  # noqa: PLR0913
                PA, SA, dist, k_settle, band, eta, sign_band, phi_term, OUT):  # fmt: skip
    """Run many cells of this plant and law through :func:`closed_loop`, keeping only their metrics.

    Cell c has its own plant parameters ``P_plant[c]``, constant input matrix
    ``bmat[c]``, law parameters ``P_ctrl[c]`` and memory ``MEM0[c]``, initial
    state ``X0[c]`` and actuator ``PA[c]``, ``SA[c]`` (one row per channel);
    the reference (the whole run's table) and the disturbance are shared. Each
    runs in pieces of ``SPAN`` samples into scratch records whose metrics are
    streamed into ``OUT[c, i]`` for channel i (columns as ``_batch.py``'s, with
    channel i's order): the same loop, sample for sample, as ``simulate``.
    """
    cells = X0.shape[0]
    samples = ref.shape[0]
    span = min(SPAN, samples)
    T = np.empty(span)
    X = np.empty((span, NX + M))
    U = np.empty((span, M))
    UC = np.empty((span, M))
    S = np.empty((span, M))
    SD = np.empty((span, M))
    TERMS = np.empty((span, M, NTERMS))
    ps = np.zeros((M, 1))
    pe = np.zeros((M, 1))
    ss = np.zeros((M, 1))
    se = np.zeros((M, 1))
    noise = np.zeros((span, M, 1))
    x = np.empty(NX)
    carry = np.empty(M)
    memory = np.empty(MEM0.shape[1])
    u_last = np.empty(M)
    for c in range(cells):
        for i in range(NX):
            x[i] = X0[c, i]
        for i in range(M):
            carry[i] = 0.0
        for i in range(LAW_MEMORY):
            memory[i] = MEM0[c, i]
        for k0 in range(0, samples, span):
            rows = min(span, samples - k0)
            got = closed_loop(P_plant[c], bmat[c], P_ctrl[c], memory, coef, ref[k0 : k0 + rows], x,
                              ts, substeps, bound, ps, ss, noise[:rows], pe, se, PA[c], SA[c], dist[:, 2 * substeps * k0 :],
                              k0, samples - 1, carry, T[:rows], X[:rows], U[:rows], UC[:rows], S[:rows], SD[:rows],
                              TERMS[:rows])  # fmt: skip
            for k in range(got):
                kg = k0 + k
                after = kg >= k_settle
                for i in range(M):
                    o = OFFSETS[i] + i
                    n = ORDERS[i]
                    for j in range(n + 1):
                        e = X[k, o + j] - ref[kg, o + j]
                        a = abs(e)
                        col = 1 + 5 * j
                        if after:
                            OUT[c, i, col + 1] += e * e
                            OUT[c, i, col + 2] += a
                            OUT[c, i, col + 3] = min(OUT[c, i, col + 3], e)
                            OUT[c, i, col + 4] = max(OUT[c, i, col + 4], e)
                        else:
                            OUT[c, i, col] = max(OUT[c, i, col], a)
                    tail = 1 + 5 * (n + 1)
                    u = U[k, i]
                    OUT[c, i, tail] = max(OUT[c, i, tail], abs(u))
                    if kg > 0:
                        OUT[c, i, tail + 1] += abs(u - u_last[i])
                    u_last[i] = u
                    if SLIDING:
                        s = S[k, i]
                        if sign_band[c, i]:
                            held = abs(s) <= band[c, i] or s * SD[k, i] <= -eta[c, i] * abs(s)
                        else:
                            held = abs(s) <= TERMS[k, i, phi_term]
                        OUT[c, i, tail + 2] += 1.0 if held else 0.0
            for i in range(M):
                OUT[c, i, 0] += got
            if got < rows:
                break
