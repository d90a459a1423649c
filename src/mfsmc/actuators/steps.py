"""The compiled actuator steps the closed loop binds.

An actuator step takes the law's command at t_k and the actuator's output
u_out at t_k, and returns the input the plant gets over [t_k, t_{k+1}) as
``(u0, c)``: the input starts at u0 and relaxes towards c as
c + (u0 − c)·e^{−(t−t_k)/τ} (a first-order lag; with no lag u0 = c and the
input is held). Its memory ``sa`` carries the last command and the commands
still in the computation delay.
"""

from __future__ import annotations

import numba

# Actuator parameters: [lo, hi, rate limit (per s, inf = none), tau (s, 0 = none), delay D, feedback applied (1/0)]
PA_LO = 0
PA_HI = 1
PA_RATE = 2
PA_TAU = 3
PA_DELAY = 4
PA_FEEDBACK_APPLIED = 5
# Memory: [last command after limits, delay ring …]; the output itself lives in the loop.
SA_LAST = 0
SA_RING = 1


@numba.njit(cache=True, inline="always", error_model="numpy")
def ideal_actuate(pa, sa, k, u_cmd, u_out, ts):  # type: ignore[no-untyped-def]
    """The plant gets the command, held: no limits, no lag, no delay."""
    return u_cmd, u_cmd


@numba.njit(cache=True, inline="always", error_model="numpy")
def actuator_actuate(pa, sa, k, u_cmd, u_out, ts):  # type: ignore[no-untyped-def]
    """Computation delay of D samples, magnitude limits, rate limit, then a first-order lag."""
    return actuate_with_delay(pa, sa, k, u_cmd, u_out, ts, int(pa[PA_DELAY]))


@numba.njit(cache=True, inline="always", error_model="numpy")
def actuate_with_delay(pa, sa, k, u_cmd, u_out, ts, delay):  # type: ignore[no-untyped-def]
    """:func:`actuator_actuate` with the delay D as an argument (a compile-time 0 compiles the delay line away)."""
    if delay > 0:
        slot = SA_RING + k % delay
        c = sa[slot]  # the command computed D samples ago (0 before the first D)
        sa[slot] = u_cmd
    else:
        c = u_cmd
    if c < pa[PA_LO]:
        c = pa[PA_LO]
    elif c > pa[PA_HI]:
        c = pa[PA_HI]
    step = pa[PA_RATE] * ts  # |Δc| ≤ rate·Ts per sample
    last = sa[SA_LAST]
    if c > last + step:
        c = last + step
    elif c < last - step:
        c = last - step
    sa[SA_LAST] = c
    if pa[PA_TAU] > 0.0:
        return u_out, c  # the lag's output is continuous: it starts where it was
    return c, c
