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
metrics) is stored structure-of-arrays in one stack array, the block W: item i
of cell j of a quantity at its offset (``AT_*``, :func:`block_layout`) plus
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
from mfsmc.simulation._rk4 import copy_into, rk4_step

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
# Where each of the block's arrays starts in the block W: item i of cell j of array A at AT_A + i·BLOCK + j
# (block_layout). X: the state; PB, PPB: the law's and the plant's parameters; M: the metrics; BB: the input
# gain; BAND, ETA: a sign law's band and η; CM: the carried memory of each law; UO: the input acting at the
# sample; the actuator's PAB (parameters), SAL (its last command after the limits), TARGET (the command c the
# input relaxes to), U0P (the input applied at the last sample), ULAW (the law's own last output: its u_{k-1}
# when commands are fed back), EH and EF (the lag's decay over h/2 and h).
AT_X = AT_PB = AT_PPB = AT_M = AT_BB = AT_BAND = AT_ETA = AT_CM = AT_UO = 0
AT_PAB = AT_SAL = AT_TARGET = AT_U0P = AT_ULAW = AT_EH = AT_EF = 0
BLOCK_W = 1  # the block's size


def block_layout(order: int, pc: int, pp: int, ncarry: int, block: int) -> dict[str, int]:
    """The offsets ``AT_*`` of the block's arrays in W, one after the other, and its size ``BLOCK_W``.

    Examples
    --------
    >>> at = block_layout(2, 11, 1, 1, 64)
    >>> at["AT_X"], at["AT_PB"], at["AT_M"], at["BLOCK_W"] // 64
    (0, 128, 896, 50)
    """
    items = {"AT_X": order, "AT_PB": pc, "AT_PPB": pp, "AT_M": metric_columns(order), "AT_BB": 1, "AT_BAND": 1,
             "AT_ETA": 1, "AT_CM": ncarry, "AT_UO": 1, "AT_PAB": PA_SIZE, "AT_SAL": 1, "AT_TARGET": 1,
             "AT_U0P": 1, "AT_ULAW": 1, "AT_EH": 1, "AT_EF": 1}  # fmt: skip
    layout, at = {}, 0
    for name, count in items.items():
        layout[name] = at
        at += count * block
    return {**layout, "BLOCK_W": at}


@numba.njit(inline="always")
def _larger(a, b):
    """max(a, b) for the metrics, which never see a NaN (a cell's metrics stop at its first bad sample)."""
    return b if b > a else a  # noqa: FURB136 (written out: the compare the metrics need, no NaN case)


@numba.njit(inline="always")
def _smaller(a, b):
    """min(a, b) for the metrics, as :func:`_larger`."""
    return b if b < a else a  # noqa: FURB136


@numba.njit(inline="always")
def _settle(W, lanes):
    """At settling, for each order: max |x̃| before it from the running extrema so far, which restart.

    max |x̃| over the samples before settling is max(max x̃, −min x̃) over them, exactly; the
    extrema then run over the samples after it, as the output columns mean.
    """
    for j in range(lanes):
        for i in range(ORDER + 1):
            col = AT_M + (1 + 5 * i) * BLOCK + j
            W[col] = _larger(W[col], _larger(W[col + 4 * BLOCK], -W[col + 3 * BLOCK]))
            W[col + 3 * BLOCK] = math.inf
            W[col + 4 * BLOCK] = -math.inf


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

    Each block runs here, sample by sample, its cells the innermost loop, and
    stops when all have diverged. The shape is for the compile's sake: Numba
    inlines a helper by copying its body, with all that was inlined into it,
    into the caller (a cost that grows faster than the body), so the sample's
    steps are helpers called from this loop, one level deep, not from a helper
    of their own; :func:`_control` and :func:`_substep` take the drift and the
    law's step as arguments, not as the copy's globals, so those bodies are
    copied once, into this loop; and the block is one array, not a tuple of
    sixteen (measured: the first compile 9.5 s → 5.6–5.9 s).
    """
    count = cells[4].shape[0]
    ref, dist = shared
    ts, substeps, bound = grid
    samples = ref.shape[0]
    has_dist = dist.shape[0] > 0
    h = ts / substeps
    for blk in range((count + BLOCK - 1) // BLOCK):
        c0 = blk * BLOCK
        lanes = min(BLOCK, count - c0)  # the cells of this block
        W = stack_empty(BLOCK_W, 0)
        stages = (stack_empty(ORDER, 0), stack_empty(ORDER, 0), stack_empty(ORDER, 0), stack_empty(ORDER, 0),
                  stack_empty(ORDER, 0))  # fmt: skip
        one = (stack_empty(ORDER, 0), stack_empty(PC, 0), stack_empty(PP, 0), stack_empty(MEMORY, 0),
               stack_empty(PA_SIZE, 0), stack_empty(SA_RING, 1), stack_empty(ORDER, 1), stack_empty(ORDER, 1), stages)
        _load(W, one, cells, metrics, (c0, lanes), OUT)
        xs, pp, meas, ref_k = one[0], one[2], one[6], one[7]
        after = False
        for k in range(samples):
            copy_into(ref[k], ref_k, ORDER + 1)
            after = k >= metrics[0]
            if k == metrics[0]:
                _settle(W, lanes)
            j0 = 2 * substeps * k  # the disturbance at t_k, t_k + h/2, t_k + h (none past the last sample)
            forcing = (dist[j0] if has_dist else 0.0, dist[j0 + 1] if has_dist and k < samples - 1 else 0.0,
                       dist[j0 + 2] if has_dist and k < samples - 1 else 0.0)  # fmt: skip
            alive = 0
            for j in range(lanes):  # cell j at sample k: the sample and law, the actuator, the metrics, an RK4 step
                f0, u_cmd = _control(drift, law_step, W, one, j, (k * ts, ts), forcing[0])
                u, c, eh, ef, u_last = _actuate(W, one, j, k, u_cmd, W[AT_UO + j], ts)
                hd = f0 + (W[AT_BB + j] * u + forcing[0])  # x^(n) at t_k⁺
                ok = (abs(hd) <= bound) & (abs(u) <= bound) & (abs(u_cmd) <= bound)
                for i in range(ORDER):
                    ok = ok & (abs(xs[i]) <= bound)
                live = (W[AT_M + j] == k) & ok  # recorded: every sample so far was, and this one is in bound
                W[AT_M + j] += 1.0 if live else 0.0
                meas[ORDER] = hd
                _stream(W, one, j, (live, after, k > 0), (u, u_last))
                # the first RK4 step of the interval (after the last sample too: never read)
                W[AT_UO + j] = rk4_step(drift, (pp, ORDER, W[AT_BB + j]), xs, (k * ts, h), (u, c, eh, ef),
                                        (f0, forcing[0], forcing[1], forcing[2]), stages)  # fmt: skip
                for i in range(ORDER):
                    W[AT_X + i * BLOCK + j] = xs[i]
                alive += live
            if alive == 0 or k == samples - 1:
                break
            for m in range(1, substeps):  # the other RK4 steps of the interval
                jm = j0 + 2 * m
                forcing = (dist[jm] if has_dist else 0.0, dist[jm + 1] if has_dist else 0.0,
                           dist[jm + 2] if has_dist else 0.0)  # fmt: skip
                for j in range(lanes):
                    _substep(drift, W, one, j, k * ts + m * h, h, forcing)
        if not after:  # the block stopped before settling
            _settle(W, lanes)
        for j in range(lanes):
            for i in range(NCOL):
                OUT[c0 + j, i] = W[AT_M + i * BLOCK + j]


# One cell's values, gathered for the law, the drift and the RK4 step (``one``): xs, p, pp, st (the law's memory),
# pa, sa (the actuator's memory, without a delay line), meas, ref_k and the RK4 stages.


@numba.njit(cache=True, error_model="numpy")
def _load(W, one, cells, metrics, span, OUT):
    """Cells c0 … c0 + lanes − 1 (``span``) into the block W: their values, metrics so far and memories.

    Called once a block, not inlined: compiled apart, it costs the loop nothing, and copying it into
    the loop would cost the compile.
    """
    P_plant, B, P_ctrl, MEM0, X0, P_act, decay = cells
    _, band, eta = metrics
    st, sa = one[3], one[5]
    c0, lanes = span
    for j in range(lanes):
        c = c0 + j
        for i in range(ORDER):
            W[AT_X + i * BLOCK + j] = X0[c, i]
        for i in range(PC):
            W[AT_PB + i * BLOCK + j] = P_ctrl[c, i]
        for i in range(PP):
            W[AT_PPB + i * BLOCK + j] = P_plant[c, i]
        for i in range(NCOL):
            W[AT_M + i * BLOCK + j] = OUT[c, i]
        W[AT_BB + j], W[AT_BAND + j], W[AT_ETA + j] = B[c], band[c], eta[c]
        copy_into(MEM0[c], st, MEMORY)
        store_carried(st, W, j)
        W[AT_UO + j] = 0.0  # u_{-1} = 0
        if ACTUATED:
            for i in range(PA_SIZE):
                W[AT_PAB + i * BLOCK + j] = P_act[c, i]
            W[AT_SAL + j], W[AT_U0P + j], W[AT_ULAW + j] = 0.0, 0.0, 0.0
            W[AT_EH + j], W[AT_EF + j] = decay[c, 0], decay[c, 1]
    for i in range(MEMORY):
        st[i] = 0.0
    for i in range(SA_RING + 1):
        sa[i] = 0.0


@numba.njit(inline="always", error_model="numpy")
def _control(drift, law_step, W, one, j, at, d0):
    """Cell j's values gathered, its sample at t (``at`` = (t, ts)) and the law's command: returns (f0, u_cmd).

    As in ``_loop.py``: the law reads x^(n) under the input acting, and takes as u_{k-1} the input
    that produced the measurement (with an actuator feeding back commands: its own last output).
    """
    xs, p, pp, st, meas, ref_k = one[0], one[1], one[2], one[3], one[6], one[7]
    t, ts = at
    for i in range(ORDER):
        xs[i] = W[AT_X + i * BLOCK + j]
    for i in range(PC):
        p[i] = W[AT_PB + i * BLOCK + j]
    for i in range(PP):
        pp[i] = W[AT_PPB + i * BLOCK + j]
    u_prev = W[AT_UO + j]
    f0 = drift(t, xs, pp)
    copy_into(xs, meas, ORDER)
    meas[ORDER] = f0 + (W[AT_BB + j] * u_prev + d0)
    st[0] = u_prev  # u_{k-1}: the input that produced the measurement
    if ACTUATED:
        st[0] = u_prev if W[AT_PAB + PA_FEEDBACK_APPLIED * BLOCK + j] > 0.0 else W[AT_ULAW + j]
    load_carried(st, W, j)
    u_cmd = law_step(p, st, meas, ref_k, t, ts, ORDER, VARIANT)
    store_carried(st, W, j)
    return f0, u_cmd


@numba.njit(inline="always", error_model="numpy")
def _actuate(W, one, j, k, u_cmd, u_prev, ts):
    """Cell j's actuator on the command: (u, c, e_half, e_full, the input applied at the last sample).

    Without ``ACTUATED`` the command is applied as it is, held.
    """
    if not ACTUATED:
        return u_cmd, u_cmd, 0.0, 0.0, u_prev
    pa, sa = one[4], one[5]
    W[AT_ULAW + j] = one[3][0]
    for i in range(PA_SIZE):
        pa[i] = W[AT_PAB + i * BLOCK + j]
    sa[SA_LAST] = W[AT_SAL + j]
    u, c = actuate_with_delay(pa, sa, k, u_cmd, u_prev, ts, 0)
    W[AT_SAL + j] = sa[SA_LAST]
    W[AT_TARGET + j] = c
    u_last = W[AT_U0P + j]
    W[AT_U0P + j] = u
    return u, c, W[AT_EH + j], W[AT_EF + j], u_last


@numba.njit(inline="always", error_model="numpy")
def _stream(W, one, j, flags, inputs):
    """Cell j's sample into its metrics (columns: see the module docstring); ``flags`` = (live, after, k > 0).

    Running extrema by _larger/_smaller (a compare and a masked store each), not np.fmax/np.fmin,
    whose NaN handling adds compares and blends (the loop took 20-25 % longer with them on an
    AVX-512 machine). The extrema run over every sample recorded; at settling, _settle takes
    max |x̃| before it from them and restarts them (four columns streamed a sample for each
    derivative, not five).
    """
    p, st, meas, ref_k = one[1], one[3], one[6], one[7]
    live, after, later = flags
    u, u_last = inputs
    rec = live & after
    for i in range(ORDER + 1):
        e = meas[i] - ref_k[i]
        a = abs(e)
        col = AT_M + (1 + 5 * i) * BLOCK + j
        W[col + BLOCK] += e * e if rec else 0.0
        W[col + 2 * BLOCK] += a if rec else 0.0
        W[col + 3 * BLOCK] = _smaller(W[col + 3 * BLOCK], e if live else math.inf)
        W[col + 4 * BLOCK] = _larger(W[col + 4 * BLOCK], e if live else -math.inf)
    col = AT_M + (NCOL - 3) * BLOCK + j
    W[col] = _larger(W[col], abs(u) if live else 0.0)
    W[col + BLOCK] += abs(u - u_last) if live & later else 0.0
    if SLIDING:
        s, sd = surface(p, SURFACE_AT, meas, ref_k, ORDER)  # the true s, and ṡ during the interval (eq. 41)
        if SIGN_BAND:
            held = (abs(s) <= W[AT_BAND + j]) | (s * sd <= -W[AT_ETA + j] * abs(s))
        else:
            held = abs(s) <= st[PHI_SLOT]  # |s| ≤ φ
        W[col + 2 * BLOCK] += 1.0 if live & held else 0.0


@numba.njit(inline="always", error_model="numpy")
def _substep(drift, W, one, j, tm, h, forcing):
    """A further RK4 step of cell j's interval, from tm (``forcing``: the disturbance at tm, tm + h/2, tm + h)."""
    xs, pp, stages = one[0], one[2], one[8]
    for i in range(ORDER):
        xs[i] = W[AT_X + i * BLOCK + j]
    for i in range(PP):
        pp[i] = W[AT_PPB + i * BLOCK + j]
    u = W[AT_UO + j]
    c, eh, ef = u, 0.0, 0.0
    if ACTUATED:
        c, eh, ef = W[AT_TARGET + j], W[AT_EH + j], W[AT_EF + j]
    fa = drift(tm, xs, pp)
    W[AT_UO + j] = rk4_step(drift, (pp, ORDER, W[AT_BB + j]), xs, (tm, h), (u, c, eh, ef),
                            (fa, forcing[0], forcing[1], forcing[2]), stages)  # fmt: skip
    for i in range(ORDER):
        W[AT_X + i * BLOCK + j] = xs[i]
