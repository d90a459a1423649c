"""What the closed-loop templates share: classic RK4 over a sample interval, an input's lag, small copies.

The RK4 steps call the plant's drift, so each loop copy inlines them (Numba's
``inline="always"``) with its own drift. The helpers that call nothing of a
copy's (:func:`channel_rates`, :func:`copy_into`, :func:`lag_decay`,
:func:`within`, :func:`in_bound`) are loop helpers instead
(:func:`mfsmc._internals.loop_helper`): compiled apart, once whatever sizes a
loop passes, and cached on disk; a copy links them and LLVM inlines them into
its machine code, so the run time is the same, but a new drift's loop does not
retype and re-lower their bodies at every call site (measured: the single
loop's compile 2.2 s → 1.75 s, the two-link arm's 7.4 s → 6.0 s). From Python
they are the functions as written.

The plant is the chain of integrators x^(i)' = x^(i+1), x^(n)' = f(t, x) + b·u + d,
advanced from the state at a sample. The arguments come grouped as the loops
hold them, each a tuple unpacked where it is read (inlined, the grouping costs
nothing at run time):

- ``model`` = (p_plant, n, b): the drift's parameters, the order and the input gain;
- ``inputs`` = (u0, c, e_half, e_full): the input starts at u0 and relaxes towards
  c, u = c + (u0 − c)·e^{−τ}, with e_half and e_full its decay over h/2 and h
  (0 for a held input);
- ``stages`` = (xt, k1, k2, k3, k4): the caller's work vectors.
"""

import math

import numba

from mfsmc._internals import loop_helper


@numba.njit(inline="always", error_model="numpy")
def rk4_interval(drift, model, x, interval, inputs, forcing, stages):
    """Advance x over [t, t + substeps·h] in ``substeps`` RK4 steps; returns the input at the end.

    ``interval`` = (t, h, substeps); ``forcing`` = (f0, dist, j0): f at the
    start, already known, and the disturbance read from ``dist`` on the
    half-step grid from index j0 (an empty ``dist``: none).
    """
    t, h, substeps = interval
    f0, dist, j0 = forcing
    p_plant = model[0]
    u0, c, e_half, e_full = inputs
    has_dist = dist.shape[0] > 0
    um = u0
    for m in range(substeps):
        tm = t + m * h
        j = j0 + 2 * m
        da = dist[j] if has_dist else 0.0
        dh = dist[j + 1] if has_dist else 0.0
        de = dist[j + 2] if has_dist else 0.0
        fa = f0 if m == 0 else drift(tm, x, p_plant)
        um = rk4_step(drift, model, x, (tm, h), (um, c, e_half, e_full), (fa, da, dh, de), stages)
    return um


@numba.njit(inline="always", error_model="numpy")
def rk4_step(drift, model, x, step, inputs, forcing, stages):
    """One classic RK4 step of length h from t; returns the input at t + h.

    ``step`` = (t, h); ``forcing`` = (fa, da, dh, de): f(t, x), already known,
    and the disturbance at t, t + h/2 and t + h.
    """
    p_plant, n, b = model
    t, h = step
    u0, c, e_half, e_full = inputs
    fa, da, dh, de = forcing
    xt, k1, k2, k3, k4 = stages
    uh = c + (u0 - c) * e_half
    ue = c + (u0 - c) * e_full
    for i in range(n - 1):
        k1[i] = x[i + 1]
    k1[n - 1] = fa + (b * u0 + da)  # the input's share first: off the state's chain of dependent operations
    for i in range(n):
        xt[i] = x[i] + 0.5 * h * k1[i]
    for i in range(n - 1):
        k2[i] = xt[i + 1]
    gh = b * uh + dh
    k2[n - 1] = drift(t + 0.5 * h, xt, p_plant) + gh
    for i in range(n):
        xt[i] = x[i] + 0.5 * h * k2[i]
    for i in range(n - 1):
        k3[i] = xt[i + 1]
    k3[n - 1] = drift(t + 0.5 * h, xt, p_plant) + gh
    for i in range(n):
        xt[i] = x[i] + h * k3[i]
    for i in range(n - 1):
        k4[i] = xt[i + 1]
    k4[n - 1] = drift(t + h, xt, p_plant) + (b * ue + de)
    for i in range(n):
        x[i] += (h / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    return ue


@loop_helper
def channel_rates(f, B, x, u, d, layout, out):  # type: ignore[no-untyped-def]
    """Ẋ of a plant of m channels: out[o+j] = x[o+j+1] (j < n_i − 1), out[o+n_i−1] = f_i + Σ_j B_ij·u_j + d_i.

    ``layout`` = (offsets, orders, m): where each channel starts in X, its order, the number of channels.
    """
    offs, orders, m = layout
    for i in range(m):
        o = offs[i]
        n = orders[i]
        for j in range(n - 1):
            out[o + j] = x[o + j + 1]
        acc = f[i]
        for j in range(m):
            acc += B[i][j] * u[j]
        out[o + n - 1] = acc + d[i]


@loop_helper
def copy_into(source, target, size):
    """target[:size] = source[:size], written out so that the compiler keeps small vectors in registers."""
    for i in range(size):
        target[i] = source[i]


@loop_helper
def lag_decay(tau, h):
    """The decay (e^{−h/2τ}, e^{−h/τ}) of an input relaxing with time constant τ over h/2 and h (0: held)."""
    e_half = math.exp(-0.5 * h / tau) if tau > 0.0 else 0.0
    return e_half, e_half * e_half


@loop_helper
def within(bound, x, size):
    """Whether |x[i]| ≤ ``bound`` for every i < size (False for a NaN)."""
    ok = True
    for i in range(size):
        ok = ok and abs(x[i]) <= bound
    return ok


@loop_helper
def in_bound(bound, x, n, hd, u0, u_cmd):
    """Whether |x^(i)|, |x^(n)|, |u| and |u_cmd| are all within ``bound`` (False for a NaN)."""
    return abs(hd) <= bound and abs(u0) <= bound and abs(u_cmd) <= bound and within(bound, x, n)
