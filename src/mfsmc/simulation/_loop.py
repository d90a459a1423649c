"""Template of the compiled closed loop (SPEC §2).

This file is the one implementation of the sampled closed loop. It is never
compiled as it stands: for each plant drift and control law,
:mod:`mfsmc.simulation.kernels` writes a copy of it into the kernel cache and
binds ``drift``, ``control`` and ``ORDER`` there before the first call, so that
Numba inlines the user's drift and the law into one loop and caches the
machine code on disk, keyed by the copy's file. The pure-Python twin of the
loop runs this same source with Python functions bound.

Per sample k (t_k = k·Ts):

1. the controller reads x(t_k), …, x^(n-1)(t_k) and the highest derivative as
   a sensor reads it, under the input still held: x^(n)_meas = f(t_k, x) + b·u_{k-1};
2. the law returns u_k, held (zero-order hold) over [t_k, t_k+1);
3. recorded: t_k, the state, the highest derivative during the interval
   f(t_k, x) + b·u_k, u_k, s, ṡ (the rate during the interval), φ and w;
4. the plant is integrated over the interval with ``substeps`` classic RK4
   steps under the held input.

The loop stops at the first sample where the state, the highest derivative
or the input is non-finite or beyond ``bound`` in magnitude, and returns the
number of samples recorded.
"""

import numba

from mfsmc._jit import stack_empty
from mfsmc.controllers.law import S_PHI, S_S, S_SDOT, S_W, STATE_SIZE

# Bound in each copy before its first call.
drift = None  # drift(t, x, p) -> f
control = None  # control(p, state, meas, ref, t, dt) -> u
ORDER = 1  # the plant order n, a compile-time constant in each copy


@numba.njit(cache=True, error_model="numpy")
def closed_loop(p_plant, b, p_ctrl, memory, ref, x0, ts, substeps, bound, T, X, U, S, SD, PHI, W):  # noqa: PLR0913
    n = ORDER
    samples = ref.shape[0]
    # Work vectors on the stack, so that they live in registers.
    x = stack_empty(ORDER, 0)
    xt = stack_empty(ORDER, 0)
    k1 = stack_empty(ORDER, 0)
    k2 = stack_empty(ORDER, 0)
    k3 = stack_empty(ORDER, 0)
    k4 = stack_empty(ORDER, 0)
    meas = stack_empty(ORDER, 1)
    ref_k = stack_empty(ORDER, 1)
    state = stack_empty(STATE_SIZE, 0)  # the law's memory, copied back on return
    for i in range(n):
        x[i] = x0[i]
    for i in range(STATE_SIZE):
        state[i] = memory[i]
    h = ts / substeps
    u_hold = 0.0  # u_{-1} = 0
    for k in range(samples):
        t = k * ts
        f0 = drift(t, x, p_plant)
        for i in range(n):
            meas[i] = x[i]
        meas[n] = f0 + b * u_hold  # x^(n)_meas,k under the held input
        for i in range(n + 1):
            ref_k[i] = ref[k, i]
        u = control(p_ctrl, state, meas, ref_k, t, ts)
        hd = f0 + b * u  # x^(n) during [t_k, t_k+1)
        ok = abs(hd) <= bound and abs(u) <= bound
        for i in range(n):
            ok = ok and abs(x[i]) <= bound
        if not ok:
            memory[:] = state
            return k
        T[k] = t
        for i in range(n):
            X[k, i] = x[i]
        X[k, n] = hd
        U[k] = u
        S[k] = state[S_S]
        SD[k] = state[S_SDOT] + (hd - meas[n])  # ṡ under u_k: only x^(n) changed
        PHI[k] = state[S_PHI]
        W[k] = state[S_W]
        u_hold = u
        if k == samples - 1:
            break
        # Classic RK4 over the sample interval, input held (zero-order hold).
        for m in range(substeps):
            tm = t + m * h
            fa = f0 if m == 0 else drift(tm, x, p_plant)
            for i in range(n - 1):
                k1[i] = x[i + 1]
            k1[n - 1] = fa + b * u
            for i in range(n):
                xt[i] = x[i] + 0.5 * h * k1[i]
            for i in range(n - 1):
                k2[i] = xt[i + 1]
            k2[n - 1] = drift(tm + 0.5 * h, xt, p_plant) + b * u
            for i in range(n):
                xt[i] = x[i] + 0.5 * h * k2[i]
            for i in range(n - 1):
                k3[i] = xt[i + 1]
            k3[n - 1] = drift(tm + 0.5 * h, xt, p_plant) + b * u
            for i in range(n):
                xt[i] = x[i] + h * k3[i]
            for i in range(n - 1):
                k4[i] = xt[i + 1]
            k4[n - 1] = drift(tm + h, xt, p_plant) + b * u
            for i in range(n):
                x[i] += (h / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    memory[:] = state
    return samples
