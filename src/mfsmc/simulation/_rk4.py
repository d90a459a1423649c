"""Classic RK4 over one sample interval, shared by the closed-loop templates."""

import numba


@numba.njit(inline="always", error_model="numpy")
def rk4_interval(drift, x, p_plant, t, h, substeps, n, b, u0, c, e_half, e_full, dist, j0, f0, xt, k1, k2, k3, k4):
    """Advance x over [t, t + substeps·h] in ``substeps`` RK4 steps; returns the input at the end.

    The plant is the chain of integrators x^(i)' = x^(i+1), x^(n)' = f(t, x) + b·u + d,
    with the input starting at u0 and relaxing towards c (u = c + (u0 − c)·e^{−τ}, with
    e_half and e_full its decay over h/2 and h; 0 for a held input), and the disturbance
    read from ``dist`` on the half-step grid from index j0 (an empty ``dist``: none).
    ``f0`` is f at the start, already known. The stage vectors are the caller's.
    """
    has_dist = dist.shape[0] > 0
    um = u0
    for m in range(substeps):
        tm = t + m * h
        j = j0 + 2 * m
        da = dist[j] if has_dist else 0.0
        dh = dist[j + 1] if has_dist else 0.0
        de = dist[j + 2] if has_dist else 0.0
        fa = f0 if m == 0 else drift(tm, x, p_plant)
        um = rk4_step(drift, x, p_plant, tm, h, n, b, um, c, e_half, e_full, da, dh, de, fa, xt, k1, k2, k3, k4)
    return um


@numba.njit(inline="always", error_model="numpy")
def rk4_step(drift, x, p_plant, t, h, n, b, u0, c, e_half, e_full, da, dh, de, fa, xt, k1, k2, k3, k4):
    """One classic RK4 step of length h from t; returns the input at t + h.

    As :func:`rk4_interval` for one step, with the disturbance at t, t + h/2 and
    t + h given (``da``, ``dh``, ``de``) and ``fa`` = f(t, x) already known.
    """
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


@numba.njit(inline="always", error_model="numpy")
def channel_rates(f, B, x, u, d, offs, orders, m, out):  # type: ignore[no-untyped-def]
    """Ẋ of a plant of m channels: out[o+j] = x[o+j+1] (j < n_i − 1), out[o+n_i−1] = f_i + Σ_j B_ij·u_j + d_i."""
    for i in range(m):
        o = offs[i]
        n = orders[i]
        for j in range(n - 1):
            out[o + j] = x[o + j + 1]
        acc = f[i]
        for j in range(m):
            acc += B[i][j] * u[j]
        out[o + n - 1] = acc + d[i]


@numba.njit(inline="always", error_model="numpy")
def rk4_channels(drift, gain, x, p_plant, bmat, t, h, substeps, offs, orders, m, nx, u, c, e_half, e_full,  # noqa: PLR0913
                 dist, j0, f0, B0, ut, dv, xt, k1, k2, k3, k4):  # fmt: skip
    """:func:`rk4_interval` for a plant of m channels; ``u`` (the inputs at t) becomes the inputs at the end.

    The inputs start at u and relax towards c, channel by channel (``e_half`` and
    ``e_full`` per channel); ``dist`` holds one row of the half-step grid per
    channel (no columns: none). ``f0`` and ``B0`` are the drift and input matrix
    at the start, already known; ``ut`` and ``dv`` are work vectors of m.
    """
    has_dist = dist.shape[1] > 0
    for s in range(substeps):
        tm = t + s * h
        j = j0 + 2 * s
        fa = f0 if s == 0 else drift(tm, x, p_plant)
        Ba = B0 if s == 0 else gain(tm, x, p_plant, bmat)
        for i in range(m):
            dv[i] = dist[i, j] if has_dist else 0.0
        channel_rates(fa, Ba, x, u, dv, offs, orders, m, k1)
        for i in range(nx):
            xt[i] = x[i] + 0.5 * h * k1[i]
        for i in range(m):
            ut[i] = c[i] + (u[i] - c[i]) * e_half[i]
            dv[i] = dist[i, j + 1] if has_dist else 0.0
        th = tm + 0.5 * h
        channel_rates(drift(th, xt, p_plant), gain(th, xt, p_plant, bmat), xt, ut, dv, offs, orders, m, k2)
        for i in range(nx):
            xt[i] = x[i] + 0.5 * h * k2[i]
        channel_rates(drift(th, xt, p_plant), gain(th, xt, p_plant, bmat), xt, ut, dv, offs, orders, m, k3)
        for i in range(nx):
            xt[i] = x[i] + h * k3[i]
        for i in range(m):
            ut[i] = c[i] + (u[i] - c[i]) * e_full[i]
            dv[i] = dist[i, j + 2] if has_dist else 0.0
        channel_rates(drift(tm + h, xt, p_plant), gain(tm + h, xt, p_plant, bmat), xt, ut, dv, offs, orders, m, k4)
        for i in range(nx):
            x[i] += (h / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        for i in range(m):
            u[i] = ut[i]
