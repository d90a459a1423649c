"""Template of the compiled closed loop (docs/method.md §2).

This file is the one implementation of the sampled closed loop. It is never
compiled as it stands: for each control law, choice of sensor, estimator and
actuator steps, and plant order, :mod:`mfsmc.simulation.kernels` writes a
copy of it into the kernel cache and binds ``drift``, ``control``,
``sense``, ``estimate``, ``actuate`` and ``ORDER`` there before the first
call, so that Numba inlines them all into one loop and caches the machine
code on disk, keyed by the copy's file. The drift bound is either one that
calls the plant's compiled drift by its address (one copy for every drift),
or, for a drift used long enough, the drift itself (a copy per drift). The
ideal sensor and actuator are identities and cost nothing. The pure-Python
twin of the loop runs this same source with Python functions bound.

Per sample k (t_k = k·Ts):

1. the true sample is x(t_k), …, x^(n-1)(t_k) and the highest derivative
   under the input acting then: f(t_k, x) + b·u(t_k) + d(t_k);
2. the sensor step turns it into what the controller reads (delay, bias,
   noise, quantisation) and the estimator fills the unmeasured derivatives;
   the input they hand back is the one the law takes as u_{k-1} (the input
   that produced the measurement), unless the actuator feeds back commands;
3. the law returns the command u_k; the actuator step turns it into the
   input over [t_k, t_k+1): held (zero-order hold), or relaxing through a lag;
4. recorded: t_k, the state, the highest derivative f + b·u(t_k⁺) + d, the
   applied and the commanded input, the law's terms (the memory slots its
   descriptor names: φ and w for a sliding mode law) and, for a law with a
   sliding variable, the true s and ṡ (the rate during the interval);
5. the plant is integrated over the interval with ``substeps`` classic RK4
   steps, the input and the disturbance read at every stage time.

The loop stops at the first sample where the state, the highest derivative
or the input is non-finite or beyond ``bound`` in magnitude, and returns the
number of samples recorded.

A run may be split into pieces of consecutive samples: a call computes the
samples k0 … k0 + len(ref) - 1 of a run whose last sample is ``last``, with
the piece's rows of the reference, noise and disturbance tables. It takes the
state at its first sample in ``x0`` and the input acting then in ``carry[0]``,
and leaves there the state and input at the first sample of the next piece;
the memories of the law, sensor and actuator carry over in place. One call
over the whole run (k0 = 0) is the plain loop.
"""

import numba

from mfsmc._internals import stack_empty
from mfsmc.actuators.steps import PA_FEEDBACK_APPLIED, PA_TAU
from mfsmc.controllers.law import surface
from mfsmc.simulation._rk4 import copy_into, in_bound, lag_decay, rk4_interval

# Bound in each copy before its first call.
drift = None  # drift(t, x, p) -> f
control = None  # control(p, memory, meas, ref, t, dt, n, variant) -> u: the law's step, the order compiled in
sense = None  # sense(ps, ss, k, true_meas, u_fb, noise_row, out) -> u_fb
estimate = None  # estimate(pe, se, k, meas, u_fb, ts) -> u_fb
actuate = None  # actuate(pa, sa, k, u_cmd, u_out, ts) -> (u0, c)
ORDER = 1  # the plant order n, a compile-time constant in each copy
record_terms = None  # record_terms(memory, TERMS, k): the law's terms into row k (kernels.term_recorder)
MEMORY = 1  # the size of the law's memory; slot 0 is u_{k-1}
PARAMETERS = 1  # the size of the law's parameter array, copied to the stack (0: too large to copy; read in place)
SLIDING = False  # whether the law has a sliding variable: then s and ṡ are recorded


@numba.njit(inline="always", error_model="numpy")
def record(records, k, t, x, hd, u0, u_cmd):
    """Row k of the records: t_k, the state with x^(n) at t_k⁺, the applied and the commanded input."""
    T, X, U, UC = records[0], records[1], records[2], records[3]
    T[k] = t
    copy_into(x, X[k], ORDER)
    X[k, ORDER] = hd
    U[k] = u0
    UC[k] = u_cmd


@numba.njit(cache=True, error_model="numpy")
def closed_loop(plant, law, sensing, actuation, grid, piece, records):
    """Samples k0 … k0 + len(ref) − 1 of the run, recorded into ``records``; returns the samples recorded.

    ``plant`` = (p_plant, b); ``law`` = (p_ctrl, variant, memory, coef): the
    law's parameters, variant, memory (changed in place) and surface
    coefficients; ``sensing`` = (ps, ss, pe, se); ``actuation`` = (pa, sa);
    ``grid`` = (ts, substeps, bound, last); ``piece`` = (k0, ref, noise,
    dist, x0, carry); ``records`` = (T, X, U, UC, S, SD, TERMS).
    """
    p_plant, b = plant
    p_ctrl, variant, memory, coef = law
    ps, ss, pe, se = sensing
    pa, sa = actuation
    ts, substeps, bound, last = grid
    k0, ref, noise, dist, x0, carry = piece
    n = ORDER
    # Work vectors on the stack, so that they live in registers.
    x = stack_empty(ORDER, 0)
    stages = (stack_empty(ORDER, 0), stack_empty(ORDER, 0), stack_empty(ORDER, 0), stack_empty(ORDER, 0),
              stack_empty(ORDER, 0))  # fmt: skip
    true_meas = stack_empty(ORDER, 1)
    meas = stack_empty(ORDER, 1)
    ref_k = stack_empty(ORDER, 1)
    state = stack_empty(MEMORY, 0)  # the law's memory, copied back on return
    # The law's parameters, copied: an array of the caller's handed to the law's inlined step is reference-counted
    # at each sample where the law's branches defeat Numba's pruning of the counts (with a sensor: three increments
    # and three decrements a sample, each an atomic operation behind a call); a copy on the stack has no count.
    params = stack_empty(PARAMETERS, 0) if PARAMETERS > 0 else p_ctrl
    copy_into(x0, x, n)
    copy_into(memory, state, MEMORY)
    copy_into(p_ctrl, params, PARAMETERS)
    h = ts / substeps
    e_half, e_full = lag_decay(pa[PA_TAU], h)
    feedback_applied = pa[PA_FEEDBACK_APPLIED] > 0.0
    has_dist = dist.shape[0] > 0
    u_out = carry[0]  # the input acting at t_k; u_{-1} = 0 at the start of a run
    samples = ref.shape[0]
    for k in range(samples):
        kg = k0 + k  # the sample's index in the run
        t = kg * ts
        f0 = drift(t, x, p_plant)
        d0 = dist[2 * substeps * k] if has_dist else 0.0
        copy_into(x, true_meas, n)
        true_meas[n] = f0 + (b * u_out + d0)  # x^(n) as a sensor reads it, under the input acting
        u_fb = sense(ps, ss, kg, true_meas, u_out, noise[k], meas)  # what the law reads into meas
        u_fb = estimate(pe, se, kg, meas, u_fb, ts)
        if feedback_applied:
            state[0] = u_fb  # u_{k-1}: the input that produced the measurement
        copy_into(ref[k], ref_k, n + 1)
        u_cmd = control(params, state, meas, ref_k, t, ts, ORDER, variant)  # the surface unrolled, meas in registers
        u0, c = actuate(pa, sa, kg, u_cmd, u_out, ts)
        hd = f0 + (b * u0 + d0)  # x^(n) at t_k⁺
        record(records, k, t, x, hd, u0, u_cmd)
        if not in_bound(bound, x, n, hd, u0, u_cmd):  # row k holds the failing sample, for the caller to tell why
            copy_into(state, memory, MEMORY)
            return k
        if SLIDING:
            true_meas[n] = hd
            records[4][k], records[5][k] = surface(coef, 0, true_meas, ref_k, n)  # the true s, ṡ during the interval (eq. 41)
        record_terms(state, records[6], k)
        if kg == last:
            break
        # Classic RK4 over the sample interval; input and disturbance at each stage time.
        u_out = rk4_interval(drift, (p_plant, ORDER, b), x, (t, h, substeps), (u0, c, e_half, e_full),
                             (f0, dist, 2 * substeps * k), stages)  # fmt: skip
    copy_into(state, memory, MEMORY)
    copy_into(x, x0, n)
    carry[0] = u_out
    return samples
