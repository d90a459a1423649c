"""Template of the batched closed loop: many cells at once, the metrics computed as it goes.

The same sampled loop as ``_loop.py`` with the ideal sensor and actuator, run
for many cells (plant parameters, gains, laws' parameters, initial states)
that share a plant drift, a reference and a time grid. Nothing is recorded:
each cell keeps running maxima, minima and sums of its errors and input, so
memory grows with the number of cells, not with cells × steps. Cells run in
blocks of ``BLOCK`` in lockstep; blocks run in parallel threads.

Like ``_loop.py`` it is copied per drift and law into the kernel cache, with
``drift``, ``control``, ``ORDER`` and the block sizes bound before compiling.
It calls the same law, the same surface (``law.surface``) and the same RK4
interval (``_rk4.rk4_interval``) as ``_loop.py``, so each cell's metrics equal
those of ``simulate`` for it.

Output columns per cell: diverged, the sample it diverged at, then
per derivative order j = 0 … n: max |x̃^(j)| after settling, over the whole
run, Σ x̃², Σ |x̃| after settling, min and max x̃ after settling; then max |u|,
Σ|Δu|, the samples where the sliding condition held, the samples after
settling, the samples recorded.
"""

import numba

from mfsmc._jit import stack_empty
from mfsmc.controllers.law import S_PHI, S_UPREV, STATE_SIZE, surface
from mfsmc.simulation._rk4 import rk4_interval

drift = None  # drift(t, x, p) -> f
control = None  # control(p, state, meas, ref, t, dt) -> u
ORDER = 1
BLOCK = 8  # cells in lockstep
BLOCK_X = 8  # BLOCK · ORDER
BLOCK_S = 64  # BLOCK · STATE_SIZE
PC = 11  # parameters of the law per cell
BLOCK_P = 88  # BLOCK · PC
PP = 1  # parameters of the plant per cell (at least 1)
BLOCK_PP = 8  # BLOCK · PP


@numba.njit(cache=True, error_model="numpy", parallel=True)
def batch_loop(P_plant, B, P_ctrl, memory, coef, ref, X0, ts, substeps, bound, k_settle, band, eta, is_sign, dist, OUT):  # noqa: PLR0913
    n = ORDER
    cells = X0.shape[0]
    samples = ref.shape[0]
    blocks = (cells + BLOCK - 1) // BLOCK
    for blk in numba.prange(blocks):
        c0 = blk * BLOCK
        width = min(BLOCK, cells - c0)
        x = stack_empty(BLOCK_X, 0)
        st = stack_empty(BLOCK_S, 0)
        pc = stack_empty(BLOCK_P, 0)
        pp = stack_empty(BLOCK_PP, 0)
        u_out = stack_empty(BLOCK, 0)
        alive = stack_empty(BLOCK, 0)
        xt = stack_empty(ORDER, 0)
        k1 = stack_empty(ORDER, 0)
        k2 = stack_empty(ORDER, 0)
        k3 = stack_empty(ORDER, 0)
        k4 = stack_empty(ORDER, 0)  # stage vectors, reused cell after cell
        meas = stack_empty(ORDER, 1)
        ref_k = stack_empty(ORDER, 1)
        for j in range(width):
            c = c0 + j
            for i in range(n):
                x[j * n + i] = X0[c, i]
            for i in range(STATE_SIZE):
                st[j * STATE_SIZE + i] = memory[c, i]
            for i in range(PC):
                pc[j * PC + i] = P_ctrl[c, i]
            for i in range(PP):
                pp[j * PP + i] = P_plant[c, i]
            u_out[j] = 0.0
            alive[j] = 1.0
        h = ts / substeps
        for k in range(samples):
            t = k * ts
            for i in range(n + 1):
                ref_k[i] = ref[k, i]
            after = k >= k_settle
            for j in range(width):
                if alive[j] == 0.0:
                    continue
                c = c0 + j
                b = B[c]
                xs = x[j * n : j * n + n]
                state = st[j * STATE_SIZE : j * STATE_SIZE + STATE_SIZE]
                p_plant = pp[j * PP : j * PP + PP]
                f0 = drift(t, xs, p_plant)
                for i in range(n):
                    meas[i] = xs[i]
                meas[n] = f0 + b * u_out[j] + 0.0
                state[S_UPREV] = u_out[j]
                u = control(pc[j * PC : j * PC + PC], state, meas, ref_k, t, ts)
                hd = f0 + b * u + 0.0
                ok = abs(hd) <= bound and abs(u) <= bound
                for i in range(n):
                    ok = ok and abs(xs[i]) <= bound
                if not ok:
                    alive[j] = 0.0
                    OUT[c, 0] = 1.0
                    OUT[c, 1] = k
                    continue
                meas[n] = hd
                s, sd = surface(coef[c], 0, meas, ref_k, n)  # the true s, and ṡ during the interval (eq. 41)
                # streamed metrics (columns: see the module docstring)
                base = 2
                for i in range(n + 1):
                    e = (xs[i] if i < n else hd) - ref_k[i]
                    a = abs(e)
                    col = base + 6 * i
                    if a > OUT[c, col + 1]:
                        OUT[c, col + 1] = a
                    if after:
                        if a > OUT[c, col]:
                            OUT[c, col] = a
                        OUT[c, col + 2] += e * e
                        OUT[c, col + 3] += a
                        if e < OUT[c, col + 4]:
                            OUT[c, col + 4] = e
                        if e > OUT[c, col + 5]:
                            OUT[c, col + 5] = e
                tail = base + 6 * (n + 1)
                au = abs(u)
                if au > OUT[c, tail]:
                    OUT[c, tail] = au
                if k > 0:
                    OUT[c, tail + 1] += abs(u - u_out[j])
                if is_sign[c] > 0.0:
                    held = abs(s) <= band[c] or s * sd <= -eta[c] * abs(s)
                else:
                    held = abs(s) <= state[S_PHI]  # |s| ≤ φ
                if held:
                    OUT[c, tail + 2] += 1.0
                if after:
                    OUT[c, tail + 3] += 1.0
                OUT[c, tail + 4] += 1.0
                if k == samples - 1:
                    continue
                rk4_interval(drift, xs, p_plant, t, h, substeps, n, b, u, u, 0.0, 0.0, dist, 0, f0, xt, k1, k2, k3, k4)
                u_out[j] = u
