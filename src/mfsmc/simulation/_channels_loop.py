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

import numba
import numpy as np

from mfsmc._internals import stack_empty
from mfsmc.actuators.steps import PA_FEEDBACK_APPLIED, PA_TAU
from mfsmc.controllers.law import surface
from mfsmc.simulation._rk4 import channel_rates, copy_into, lag_decay, within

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


@numba.njit(inline="always", error_model="numpy")
def highest(f, B, u, d, i):
    """Channel i's highest derivative f_i + Σ_j B_ij·u_j + d_i."""
    acc = f[i]
    for j in range(M):
        acc += B[i][j] * u[j]
    return acc + d


@numba.njit(inline="always", error_model="numpy")
def read(sensing, k, x, highest_i, u_out, noise_row, views):
    """Channel i's sensor and estimator steps at sample k; returns the input fed back.

    ``sensing`` = (ps_i, ss_i, pe_i, se_i), channel i's pieces; ``views`` =
    (i, true_meas, meas, ts): where its measurement goes, and the sample period.
    """
    ps, ss, pe, se = sensing
    i, true_meas, meas, ts = views
    o = OFFSETS[i]
    n = ORDERS[i]
    mo = o + i  # channel i's first entry in meas
    for j in range(n):
        true_meas[mo + j] = x[o + j]
    true_meas[mo + n] = highest_i
    u_fb = sense(ps, ss, k, true_meas[mo : mo + n + 1], u_out, noise_row, meas[mo : mo + n + 1])
    return estimate(pe, se, k, meas[mo : mo + n + 1], u_fb, ts)


@numba.njit(inline="always", error_model="numpy")
def in_bound(bound, x, hd, u0, u_cmd):
    """Whether every |x^(i)|, |x_i^(n_i)|, |u_i| and |u_cmd,i| is within ``bound`` (False for a NaN)."""
    return within(bound, hd, M) and within(bound, u0, M) and within(bound, u_cmd, M) and within(bound, x, NX)


@numba.njit(inline="always", error_model="numpy")
def record(records, k, t, x, hd, u0, u_cmd):
    """Row k of the records: t_k, X with each channel's x_i^(n_i) at t_k⁺, the applied and commanded inputs."""
    T, X, U, UC = records[0], records[1], records[2], records[3]
    T[k] = t
    for i in range(M):
        o = OFFSETS[i]
        n = ORDERS[i]
        for j in range(n):
            X[k, o + i + j] = x[o + j]
        X[k, o + i + n] = hd[i]
        U[k, i] = u0[i]
        UC[k, i] = u_cmd[i]


@numba.njit(inline="always", error_model="numpy")
def record_law(records, k, state, true_meas, ref_k, coef, hd):
    """Row k of each channel's true s and ṡ (a law with a sliding variable, eq. 41) and of its terms."""
    S, SD, TERMS = records[4], records[5], records[6]
    for i in range(M):
        mo = OFFSETS[i] + i
        n = ORDERS[i]
        if SLIDING:
            true_meas[mo + n] = hd[i]
            S[k, i], SD[k, i] = surface(coef[i], 0, true_meas[mo : mo + n + 1], ref_k[mo : mo + n + 1], n)
        for j in range(NTERMS):
            TERMS[k, i, j] = state[i * MEMORY + TERM_SLOTS[j]]


@numba.njit(inline="always", error_model="numpy")
def rk4_channels(drift, gain, plant, x, span, inputs, stages):
    """:func:`~mfsmc.simulation._rk4.rk4_interval` for the m channels; the inputs ``u`` become those at the end.

    ``drift`` and ``gain`` come as arguments, not as the copy's globals: so the
    inliner meets their calls once this body is in the loop, not before
    (inlining a body that already holds four drifts and four gains costs the
    arm's loop seconds of compile time). ``plant`` = (p_plant, bmat); ``span``
    = (t, h, substeps, f0, B0, dist, j0): the interval, the drift and input
    matrix at its start, already known, and one row of the half-step grid per
    channel (no columns: none) from column j0; ``inputs`` = (u, c, e_half,
    e_full): the inputs start at u and relax towards c, channel by channel;
    ``stages`` = (xt, k1, k2, k3, k4, ut, dv).
    """
    p_plant, bmat = plant
    t, h, substeps, f0, B0, dist, j0 = span
    u, c, e_half, e_full = inputs
    xt, k1, k2, k3, k4, ut, dv = stages
    layout = (OFFSETS, ORDERS, M)
    has_dist = dist.shape[1] > 0
    for s in range(substeps):
        tm = t + s * h
        j = j0 + 2 * s
        fa = f0 if s == 0 else drift(tm, x, p_plant)
        Ba = B0 if s == 0 else gain(tm, x, p_plant, bmat)
        for i in range(M):
            dv[i] = dist[i, j] if has_dist else 0.0
        channel_rates(fa, Ba, x, u, dv, layout, k1)
        for i in range(NX):
            xt[i] = x[i] + 0.5 * h * k1[i]
        for i in range(M):
            ut[i] = c[i] + (u[i] - c[i]) * e_half[i]
            dv[i] = dist[i, j + 1] if has_dist else 0.0
        th = tm + 0.5 * h
        channel_rates(drift(th, xt, p_plant), gain(th, xt, p_plant, bmat), xt, ut, dv, layout, k2)
        for i in range(NX):
            xt[i] = x[i] + 0.5 * h * k2[i]
        channel_rates(drift(th, xt, p_plant), gain(th, xt, p_plant, bmat), xt, ut, dv, layout, k3)
        for i in range(NX):
            xt[i] = x[i] + h * k3[i]
        for i in range(M):
            ut[i] = c[i] + (u[i] - c[i]) * e_full[i]
            dv[i] = dist[i, j + 2] if has_dist else 0.0
        channel_rates(drift(tm + h, xt, p_plant), gain(tm + h, xt, p_plant, bmat), xt, ut, dv, layout, k4)
        for i in range(NX):
            x[i] += (h / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        for i in range(M):
            u[i] = ut[i]


@numba.njit(cache=True, error_model="numpy")
def closed_loop(plant, law, sensing, actuation, grid, piece, records):
    """Samples k0 … k0 + len(ref) − 1 of the run, recorded into ``records``; returns the samples recorded.

    The arguments are grouped as those of ``_loop.py``'s loop: ``plant`` =
    (p_plant, bmat); ``law`` = (p_ctrl, memory, coef); ``sensing`` = (ps, ss,
    pe, se) and ``actuation`` = (pa, sa), a row per channel; ``grid`` = (ts,
    substeps, bound, last); ``piece`` = (k0, ref, noise, dist, x0, carry);
    ``records`` = (T, X, U, UC, S, SD, TERMS).
    """
    p_plant, bmat = plant
    p_ctrl, memory, coef = law
    ps, ss, pe, se = sensing
    pa, sa = actuation
    ts, substeps, bound, last = grid
    k0, ref, noise, dist, x0, carry = piece
    x = stack_empty(NX, 0)
    stages = (stack_empty(NX, 0), stack_empty(NX, 0), stack_empty(NX, 0), stack_empty(NX, 0), stack_empty(NX, 0),
              stack_empty(M, 0), stack_empty(M, 0))  # xt, k1 … k4, ut, dv  # fmt: skip
    true_meas, meas, ref_k = stack_empty(NX, M), stack_empty(NX, M), stack_empty(NX, M)
    u_out, u_cmd, u0, c, hd = stack_empty(M, 0), stack_empty(M, 0), stack_empty(M, 0), stack_empty(M, 0), stack_empty(M, 0)
    e_half, e_full = stack_empty(M, 0), stack_empty(M, 0)
    state = stack_empty(LAW_MEMORY, 0)
    copy_into(x0, x, NX)
    copy_into(memory, state, LAW_MEMORY)
    copy_into(carry, u_out, M)  # the inputs acting at t_k
    h = ts / substeps
    for i in range(M):
        e_half[i], e_full[i] = lag_decay(pa[i, PA_TAU], h)
    has_dist = dist.shape[1] > 0
    for k in range(ref.shape[0]):
        kg = k0 + k
        t = kg * ts
        f0 = drift(t, x, p_plant)
        B0 = gain(t, x, p_plant, bmat)
        for i in range(M):
            d0 = dist[i, 2 * substeps * k] if has_dist else 0.0
            u_fb = read((ps[i], ss[i], pe[i], se[i]), kg, x, highest(f0, B0, u_out, d0, i), u_out[i], noise[k, i],
                        (i, true_meas, meas, ts))  # fmt: skip
            if pa[i, PA_FEEDBACK_APPLIED] > 0.0:
                state[i * MEMORY] = u_fb  # u_{k-1}: the input that produced the measurement
        copy_into(ref[k], ref_k, NX + M)
        control(p_ctrl, state, meas, ref_k, t, ts, u_cmd)
        for i in range(M):
            u0[i], c[i] = actuate(pa[i], sa[i], kg, u_cmd[i], u_out[i], ts)
        for i in range(M):
            hd[i] = highest(f0, B0, u0, dist[i, 2 * substeps * k] if has_dist else 0.0, i)  # x_i^(n_i) at t_k⁺
        record(records, k, t, x, hd, u0, u_cmd)
        if not in_bound(bound, x, hd, u0, u_cmd):  # the failing sample's values in its row, for the caller to tell why
            copy_into(state, memory, LAW_MEMORY)
            return k
        record_law(records, k, state, true_meas, ref_k, coef, hd)
        if kg == last:
            break
        copy_into(u0, u_out, M)
        rk4_channels(drift, gain, plant, x, (t, h, substeps, f0, B0, dist, 2 * substeps * k), (u_out, c, e_half, e_full),
                     stages)  # fmt: skip
    copy_into(state, memory, LAW_MEMORY)
    copy_into(x, x0, NX)
    copy_into(u_out, carry, M)
    return ref.shape[0]


SPAN = 4096  # samples per call of closed_loop in batch_cells: the scratch records of one piece stay in cache


@numba.njit(cache=True, error_model="numpy", nogil=True)
def batch_cells(cells, shared, grid, metrics, OUT):
    """Run many cells of this plant and law through :func:`closed_loop`, keeping only their metrics.

    ``cells`` = (P_plant, bmat, P_ctrl, MEM0, X0, PA, SA): cell c has its own
    plant parameters ``P_plant[c]``, constant input matrix ``bmat[c]``, law
    parameters ``P_ctrl[c]`` and memory ``MEM0[c]``, initial state ``X0[c]``
    and actuator ``PA[c]``, ``SA[c]`` (one row per channel); ``shared`` =
    (coef, ref, dist): the surface coefficients, the reference (the whole
    run's table) and the disturbance; ``grid`` = (ts, substeps, bound);
    ``metrics`` = (k_settle, band, eta, sign_band, phi_term), what the
    sliding condition is checked against. Each runs in pieces of ``SPAN``
    samples into scratch records whose metrics are streamed into
    ``OUT[c, i]`` for channel i (columns as ``_batch.py``'s, with channel
    i's order): the same loop, sample for sample, as ``simulate``.
    """
    P_plant, bmat, P_ctrl, MEM0, X0, PA, SA = cells
    coef, ref, dist = shared
    ts, substeps, bound = grid
    samples = ref.shape[0]
    span = min(SPAN, samples)
    records = (np.empty(span), np.empty((span, NX + M)), np.empty((span, M)), np.empty((span, M)), np.empty((span, M)),
               np.empty((span, M)), np.empty((span, M, NTERMS)))  # fmt: skip
    ideal = (np.zeros((M, 1)), np.zeros((M, 1)), np.zeros((M, 1)), np.zeros((M, 1)))  # ps, ss, pe, se
    noise = np.zeros((span, M, 1))
    x = np.empty(NX)
    carry = np.empty(M)
    memory = np.empty(MEM0.shape[1])
    u_last = np.empty(M)
    for c in range(X0.shape[0]):
        copy_into(X0[c], x, NX)
        carry[:] = 0.0
        copy_into(MEM0[c], memory, LAW_MEMORY)
        for k0 in range(0, samples, span):
            rows = min(span, samples - k0)
            piece = (k0, ref[k0 : k0 + rows], noise[:rows], dist[:, 2 * substeps * k0 :], x, carry)
            rows_of = (records[0][:rows], records[1][:rows], records[2][:rows], records[3][:rows], records[4][:rows],
                       records[5][:rows], records[6][:rows])  # fmt: skip
            got = closed_loop((P_plant[c], bmat[c]), (P_ctrl[c], memory, coef), ideal, (PA[c], SA[c]),
                              (ts, substeps, bound, samples - 1), piece, rows_of)  # fmt: skip
            stream_metrics((c, k0, got), records, ref, metrics, u_last, OUT)
            for i in range(M):
                OUT[c, i, 0] += got
            if got < rows:
                break


@numba.njit(inline="always", error_model="numpy")
def stream_metrics(rows, records, ref, metrics, u_last, OUT):
    """The metrics of cell c's samples k0 … k0 + got − 1 (``rows`` = (c, k0, got), in ``records``) into ``OUT[c]``."""
    c, k0, got = rows
    _, X, U, _, S, SD, TERMS = records
    k_settle, band, eta, sign_band, phi_term = metrics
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
