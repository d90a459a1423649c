"""Template of the batched closed loop: many cells at once, the metrics computed as it goes.

The same sampled loop as ``_loop.py`` with the ideal sensor and the ideal
actuator or an actuator without delay, run for many cells (plant parameters, gains, laws' parameters, initial states)
that share a plant drift, a reference, a disturbance, a time grid and a
law (its compiled step and variant: for a sliding mode law, the switching function). Nothing is recorded: each cell keeps running maxima,
minima and sums of its errors and input, so memory grows with the number of
cells, not with cells × steps.

Layout, for speed. Cells run in blocks of ``BLOCK``; the loop releases the
GIL, and the caller runs spans of cells on threads. Within a block every
per-cell quantity (state, the law's parameters and the memory it carries,
metrics) is stored structure-of-arrays on the stack, item i of cell j at
``i·BLOCK + j``, and the loop over the cells of a block is the innermost
loop: per sample, one pass samples, runs the law, streams the metrics and
takes the first RK4 step for every cell; further RK4 steps of the interval
(``substeps`` > 1) take one pass each. A cell's values are gathered into
small stack vectors, the law, the drift and the RK4 step run on them, and the
results are scattered back. With the order n, the switching function and the
sizes compile-time constants, the compiler keeps those vectors in registers
and runs four cells per AVX2 instruction. Nothing in the pass branches on a
cell: a diverged cell keeps being computed but its metrics stop changing
(selects, not stores under a condition), and a block stops when all its cells
have diverged.

Like ``_loop.py`` it is copied per drift, law, variant and sizes into the
kernel cache, with ``drift``, ``law_step``, ``ORDER``, ``VARIANT``, the law's
memory layout and the sizes bound before compiling. The law's memory slots
that its step reads (its descriptor's ``carried``) are kept per cell between
samples, the others are only written. It calls the same law step (or its
``batch_step``, the same arithmetic with the order and variant compiled in),
the same surface (``law.surface``) and the same RK4 step (``_rk4.rk4_step``)
as ``_loop.py``, on the same numbers in the same order, so each cell's
metrics equal those of ``simulate`` for it.

Output columns per cell (``OUT[c]``, see ``metric_columns``): the samples
recorded (fewer than the samples of the run: it diverged at the next one);
per derivative order j = 0 … n: max |x̃^(j)| before settling, then after
settling Σ x̃², Σ |x̃|, min x̃ and max x̃; then max |u|, Σ|Δu| and the
samples where the sliding condition held (a law with a sliding variable only).
"""

import math

import numba

from mfsmc._internals import stack_empty
from mfsmc.actuators.steps import PA_FEEDBACK_APPLIED, SA_LAST, SA_RING, actuate_with_delay
from mfsmc.controllers.law import surface
from mfsmc.simulation._rk4 import rk4_step

# Bound in each copy before its first call (the values here are placeholders).
drift = None  # drift(t, x, p) -> f
law_step = None  # law_step(p, memory, meas, ref, t, dt, n, variant) -> u
ORDER = 1  # plant order n
VARIANT = 0  # the law's variant code of every cell (a sliding law's switching function), compiled in
MEMORY = 1  # the size of the law's memory (slot 0: u_{k-1})
load_carried = None  # load_carried(memory, CM, j): the slots besides 0 the step reads, from cell j's store
store_carried = None  # store_carried(memory, CM, j): and back (kernels.carried_movers: constant slots)
NCARRY = 1  # max(1, the number of those slots)
SLIDING = False  # whether the law has a sliding variable (its surface at SURFACE_AT of its parameters)
SURFACE_AT = 0
SIGN_BAND = False  # whether its sliding condition counts the quasi-sliding band (a sign law) or |s| ≤ φ
PHI_SLOT = 0  # the memory slot of φ (a sliding law)
ACTUATED = False  # whether the cells have an actuator (limits, rate limit, lag; no delay)
PA_SIZE = 6  # parameters of the actuator per cell (layout actuators.steps.PA_*)
BLOCK = 64  # cells per block
PC = 11  # parameters of the law per cell
PP = 1  # parameters of the plant per cell (at least 1)
NCOL = 14  # output columns, metric_columns(ORDER)
# Sizes of the block arrays, products of the above.
BLOCK_X = 64  # BLOCK · ORDER
BLOCK_P = 704  # BLOCK · PC
BLOCK_PP = 64  # BLOCK · PP
BLOCK_M = 896  # BLOCK · NCOL
BLOCK_A = 384  # BLOCK · PA_SIZE
BLOCK_C = 64  # BLOCK · NCARRY


@numba.njit(inline="always")
def _larger(a, b):
    """max(a, b) for the metrics, which never see a NaN (a cell's metrics stop at its first bad sample)."""
    return b if b > a else a  # noqa: FURB136 (written out: the compare the metrics need, no NaN case)


@numba.njit(inline="always")
def _smaller(a, b):
    """min(a, b) for the metrics, as :func:`_larger`."""
    return b if b < a else a  # noqa: FURB136


@numba.njit(inline="always")
def _settle(M, lanes):
    """At settling, for each order: max |x̃| before it from the running extrema so far, which restart.

    max |x̃| over the samples before settling is max(max x̃, −min x̃) over them, exactly; the
    extrema then run over the samples after it, as the output columns mean.
    """
    for j in range(lanes):
        for i in range(ORDER + 1):
            col = (1 + 5 * i) * BLOCK + j
            M[col] = _larger(M[col], _larger(M[col + 4 * BLOCK], -M[col + 3 * BLOCK]))
            M[col + 3 * BLOCK] = math.inf
            M[col + 4 * BLOCK] = -math.inf


def metric_columns(order: int) -> int:
    """The number of output columns per cell for plant order n."""
    return 1 + 5 * (order + 1) + 3


@numba.njit(cache=True, error_model="numpy", nogil=True)
def batch_loop(cells, shared, grid, metrics, OUT):
    """Run every cell; ``OUT`` (cells × NCOL, initialised by the caller) receives the metrics.

    ``cells`` = (P_plant, B, P_ctrl, MEM0, X0, P_act, decay), a row per cell:
    the plant's parameters and input gain, the law's parameters, its memory at
    k = 0 (the slots in ``CARRIED`` are read), the initial state and, with
    ``ACTUATED``, the actuator's parameters and its lag's decay over h/2 and h
    (0 for no lag; else both unused). ``shared`` = (ref, dist): the reference
    and the disturbance every cell shares on the half-step grid (as in
    ``_loop.py``; empty: none). ``grid`` = (ts, substeps, bound);
    ``metrics`` = (k_settle, band, eta): the settling sample, and a sign law's
    quasi-sliding band 2·K·Ts and η per cell.

    One function, its steps marked 1–4, not helpers: Numba inlines a helper by
    copying its IR, with all that was inlined into it, into the caller, at a
    cost that grows faster than the body, and this loop is compiled for every
    drift, law and variant of a sweep. Split into helpers of at most 60 lines
    (over a tuple of the block's arrays, or over one array with offsets, one
    level deep or nested), its first call took 6.0–6.7 s (9.5 s nested) against
    5.0–5.5 s as one function, with the same run time.
    """
    P_plant, B, P_ctrl, MEM0, X0, P_act, decay = cells
    ref, dist = shared
    ts, substeps, bound = grid
    k_settle, band, eta = metrics
    count = X0.shape[0]
    samples = ref.shape[0]
    blocks = (count + BLOCK - 1) // BLOCK
    has_dist = dist.shape[0] > 0
    for blk in range(blocks):
        c0 = blk * BLOCK
        # The block, structure-of-arrays: item i of cell j at i·BLOCK + j.
        X = stack_empty(BLOCK_X, 0)
        PB = stack_empty(BLOCK_P, 0)
        PPB = stack_empty(BLOCK_PP, 0)
        M = stack_empty(BLOCK_M, 0)
        BB = stack_empty(BLOCK, 0)
        BAND = stack_empty(BLOCK, 0)
        ETA = stack_empty(BLOCK, 0)
        CM = stack_empty(BLOCK_C, 0)  # the carried memory of each law
        UO = stack_empty(BLOCK, 0)  # the input acting at the sample
        PAB = stack_empty(BLOCK_A, 0)  # the actuator: its parameters,
        SAL = stack_empty(BLOCK, 0)  # its last command after the limits,
        TARGET = stack_empty(BLOCK, 0)  # the command c the input relaxes to,
        U0P = stack_empty(BLOCK, 0)  # the input applied at the last sample,
        ULAW = stack_empty(BLOCK, 0)  # the law's own last output (its u_{k-1} when commands are fed back),
        EH = stack_empty(BLOCK, 0)  # and the lag's decay over h/2
        EF = stack_empty(BLOCK, 0)  # and over h
        # One cell's values, gathered for the law, the drift and the RK4 step.
        xs = stack_empty(ORDER, 0)
        p = stack_empty(PC, 0)
        pp = stack_empty(PP, 0)
        st = stack_empty(MEMORY, 0)
        pa = stack_empty(PA_SIZE, 0)
        sa = stack_empty(SA_RING, 1)  # the actuator's memory, without a delay line
        meas = stack_empty(ORDER, 1)
        ref_k = stack_empty(ORDER, 1)
        stages = (stack_empty(ORDER, 0), stack_empty(ORDER, 0), stack_empty(ORDER, 0), stack_empty(ORDER, 0),
                  stack_empty(ORDER, 0))  # xt, k1 … k4  # fmt: skip
        lanes = min(BLOCK, count - c0)  # the cells of this block
        for j in range(lanes):
            c = c0 + j
            for i in range(ORDER):
                X[i * BLOCK + j] = X0[c, i]
            for i in range(PC):
                PB[i * BLOCK + j] = P_ctrl[c, i]
            for i in range(PP):
                PPB[i * BLOCK + j] = P_plant[c, i]
            for i in range(NCOL):
                M[i * BLOCK + j] = OUT[c, i]
            BB[j] = B[c]
            BAND[j] = band[c]
            ETA[j] = eta[c]
            for i in range(MEMORY):
                st[i] = MEM0[c, i]
            store_carried(st, CM, j)
            UO[j] = 0.0  # u_{-1} = 0
            if ACTUATED:
                for i in range(PA_SIZE):
                    PAB[i * BLOCK + j] = P_act[c, i]
                SAL[j] = 0.0
                U0P[j] = 0.0
                ULAW[j] = 0.0
                EH[j] = decay[c, 0]
                EF[j] = decay[c, 1]
        for i in range(MEMORY):
            st[i] = 0.0
        for i in range(SA_RING + 1):
            sa[i] = 0.0
        h = ts / substeps
        after = False
        for k in range(samples):
            t = k * ts
            for i in range(ORDER + 1):
                ref_k[i] = ref[k, i]
            after = k >= k_settle
            if k == k_settle:
                _settle(M, lanes)
            alive = 0
            j0 = 2 * substeps * k  # the disturbance at t_k, t_k + h/2, t_k + h (none past the last sample)
            d0 = dist[j0] if has_dist else 0.0
            dh = dist[j0 + 1] if has_dist and k < samples - 1 else 0.0
            de = dist[j0 + 2] if has_dist and k < samples - 1 else 0.0
            for j in range(lanes):
                for i in range(ORDER):
                    xs[i] = X[i * BLOCK + j]
                for i in range(PC):
                    p[i] = PB[i * BLOCK + j]
                for i in range(PP):
                    pp[i] = PPB[i * BLOCK + j]
                b = BB[j]
                u_prev = UO[j]
                # 1. the sample, and the law (as in _loop.py)
                f0 = drift(t, xs, pp)
                for i in range(ORDER):
                    meas[i] = xs[i]
                meas[ORDER] = f0 + (b * u_prev + d0)
                st[0] = u_prev  # u_{k-1}: the input that produced the measurement
                if ACTUATED:
                    st[0] = u_prev if PAB[PA_FEEDBACK_APPLIED * BLOCK + j] > 0.0 else ULAW[j]
                load_carried(st, CM, j)
                u_cmd = law_step(p, st, meas, ref_k, t, ts, ORDER, VARIANT)
                store_carried(st, CM, j)
                # 2. the actuator (as in _loop.py): the input starts at u and relaxes to c
                u, c, eh, ef, u_last = u_cmd, u_cmd, 0.0, 0.0, u_prev
                if ACTUATED:
                    ULAW[j] = st[0]
                    for i in range(PA_SIZE):
                        pa[i] = PAB[i * BLOCK + j]
                    sa[SA_LAST] = SAL[j]
                    u, c = actuate_with_delay(pa, sa, k, u_cmd, u_prev, ts, 0)
                    SAL[j] = sa[SA_LAST]
                    TARGET[j] = c
                    eh, ef, u_last = EH[j], EF[j], U0P[j]
                    U0P[j] = u
                hd = f0 + (b * u + d0)  # x^(n) at t_k⁺
                ok = (abs(hd) <= bound) & (abs(u) <= bound) & (abs(u_cmd) <= bound)
                for i in range(ORDER):
                    ok = ok & (abs(xs[i]) <= bound)
                live = (M[j] == k) & ok  # recorded: every sample so far was, and this one is in bound
                alive += live
                M[j] += 1.0 if live else 0.0
                # 3. the metrics (columns: see the module docstring)
                meas[ORDER] = hd
                rec = live & after
                # Running extrema by _larger/_smaller (a compare and a masked store each), not
                # np.fmax/np.fmin, whose NaN handling adds compares and blends (the loop took 20-25 %
                # longer with them on an AVX-512 machine). The extrema run over every sample recorded;
                # at settling, _settle takes max |x̃| before it from them and restarts them (four
                # columns streamed a sample for each derivative, not five).
                for i in range(ORDER + 1):
                    e = meas[i] - ref_k[i]
                    a = abs(e)
                    col = (1 + 5 * i) * BLOCK + j
                    M[col + BLOCK] += e * e if rec else 0.0
                    M[col + 2 * BLOCK] += a if rec else 0.0
                    M[col + 3 * BLOCK] = _smaller(M[col + 3 * BLOCK], e if live else math.inf)
                    M[col + 4 * BLOCK] = _larger(M[col + 4 * BLOCK], e if live else -math.inf)
                col = (NCOL - 3) * BLOCK + j
                M[col] = _larger(M[col], abs(u) if live else 0.0)
                M[col + BLOCK] += abs(u - u_last) if live & (k > 0) else 0.0
                if SLIDING:
                    s, sd = surface(p, SURFACE_AT, meas, ref_k, ORDER)  # the true s, and ṡ during the interval (eq. 41)
                    if SIGN_BAND:
                        held = (abs(s) <= BAND[j]) | (s * sd <= -ETA[j] * abs(s))
                    else:
                        held = abs(s) <= st[PHI_SLOT]  # |s| ≤ φ
                    M[col + 2 * BLOCK] += 1.0 if live & held else 0.0
                # 4. the first RK4 step of the interval (after the last sample too: never read)
                UO[j] = rk4_step(drift, (pp, ORDER, b), xs, (t, h), (u, c, eh, ef), (f0, d0, dh, de), stages)
                for i in range(ORDER):
                    X[i * BLOCK + j] = xs[i]
            if alive == 0 or k == samples - 1:
                break
            for m in range(1, substeps):  # the other RK4 steps of the interval
                tm = t + m * h
                jm = j0 + 2 * m
                da = dist[jm] if has_dist else 0.0
                dh = dist[jm + 1] if has_dist else 0.0
                de = dist[jm + 2] if has_dist else 0.0
                for j in range(lanes):
                    for i in range(ORDER):
                        xs[i] = X[i * BLOCK + j]
                    for i in range(PP):
                        pp[i] = PPB[i * BLOCK + j]
                    u = UO[j]
                    c, eh, ef = u, 0.0, 0.0
                    if ACTUATED:
                        c, eh, ef = TARGET[j], EH[j], EF[j]
                    fa = drift(tm, xs, pp)
                    UO[j] = rk4_step(drift, (pp, ORDER, BB[j]), xs, (tm, h), (u, c, eh, ef), (fa, da, dh, de), stages)
                    for i in range(ORDER):
                        X[i * BLOCK + j] = xs[i]
        if not after:  # the block stopped before settling
            _settle(M, lanes)
        for j in range(lanes):
            for i in range(NCOL):
                OUT[c0 + j, i] = M[i * BLOCK + j]
