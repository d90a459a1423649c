"""The compiled sensor and estimator steps the closed loop binds (one function per piece).

A sensor step turns the true sample (x, …, x^(n-1), x^(n)) and the input that
was acting when it was taken into what the controller reads: delayed,
biased, noisy, quantised. An estimator step then fills the channels above
``measured_up_to`` from the history of the highest measured one, and may
filter the input the law feeds back so that the time-delay estimate stays
consistent (f̂ = x^(n)_meas − b̄·u must pair a measurement with the input
that produced it).

Parameter layouts (``ps`` for the sensor, ``pe`` for an estimator) are built
by :class:`mfsmc.Sensor`; the memories (``ss``, ``se``) likewise.
"""

from __future__ import annotations

import math

import numba
import numpy as np

# Sensor parameters: [delay D, measured_up_to m, bias_0 … bias_n, q_0 … q_n]
PS_DELAY = 0
PS_MEASURED = 1
PS_BIAS = 2


@numba.njit(cache=True, inline="always", error_model="numpy")
def ideal_sense(ps, ss, k, true_meas, u_fb, noise, out):  # type: ignore[no-untyped-def]
    """An exact sensor: the controller reads the true sample."""
    for i in range(true_meas.shape[0]):
        out[i] = true_meas[i]
    return u_fb


@numba.njit(cache=True, inline="always", error_model="numpy")
def sensor_sense(ps, ss, k, true_meas, u_fb, noise, out):  # type: ignore[no-untyped-def]
    """Delay by D samples, then add bias and noise and quantise each measured channel.

    ``noise`` is this sample's row of the noise table, one value per channel.

    ``ss`` is a ring of D + 1 rows of (x … x^(n), u): the controller at t_k reads
    the row of t_{k−D} (of t_0 while k < D) and gets back the input that was
    acting when that row was taken.
    """
    n1 = true_meas.shape[0]
    delay = int(ps[PS_DELAY])
    width = n1 + 1
    base = (k % (delay + 1)) * width
    for i in range(n1):
        ss[base + i] = true_meas[i]
    ss[base + n1] = u_fb
    src = (max(k - delay, 0) % (delay + 1)) * width
    for i in range(n1):
        v = ss[src + i] + ps[PS_BIAS + i] + noise[i]
        q = ps[PS_BIAS + n1 + i]
        if q > 0.0:
            v = q * math.floor(v / q + 0.5)
        out[i] = v
    return ss[src + n1]


@numba.njit(cache=True, inline="always", error_model="numpy")
def no_estimate(pe, se, k, meas, u_fb, ts):  # type: ignore[no-untyped-def]
    """Every channel is measured: nothing to estimate."""
    return u_fb


# Estimator parameters: [measured_up_to m, alpha (filter gain per sample, 0 = none)]
PE_MEASURED = 0
PE_ALPHA = 1


@numba.njit(cache=True, inline="always", error_model="numpy")
def difference_estimate(pe, se, k, meas, u_fb, ts):  # type: ignore[no-untyped-def]
    """Channels above m by backward differences, each from the one below; optionally low-pass filtered.

    ``se`` holds the last raw value of channels m … n−1, then the filter
    outputs of channels m+1 … n, then the filtered input. With alpha > 0 the
    highest channel is filtered even when measured, and the input fed back to
    the law goes through the same filter, so TDE pairs like with like.
    """
    n1 = meas.shape[0]
    n = n1 - 1
    m = int(pe[PE_MEASURED])
    alpha = pe[PE_ALPHA]
    for j in range(m, n):
        raw = meas[j]
        meas[j + 1] = (raw - se[j - m]) / ts  # x^(j+1) ≈ (x^(j)_k − x^(j)_{k−1}) / Ts
        se[j - m] = raw
    if alpha > 0.0:
        off = n - m
        lo = m + 1 if m < n else n
        for j in range(lo, n1):
            y = se[off + j - lo] + alpha * (meas[j] - se[off + j - lo])  # y_k = y_{k−1} + α(v_k − y_{k−1})
            se[off + j - lo] = y
            meas[j] = y
        fb = off + n1 - lo
        se[fb] = se[fb] + alpha * (u_fb - se[fb])
        return se[fb]
    return u_fb


# Levant parameters: [measured_up_to m, L, λ_0 … λ_r]
PL_MEASURED = 0
PL_L = 1
PL_LAMBDA = 2


@numba.njit(cache=True, inline="always", error_model="numpy")
def levant_update(pl, z, f, ts, r):  # type: ignore[no-untyped-def]
    """One Euler step of Levant's recursive robust exact differentiator of order r on the sample f.

    v_0 = −λ_r L^{1/(r+1)} |z_0 − f|^{r/(r+1)} sgn(z_0 − f) + z_1,
    v_i = −λ_{r−i} L^{1/(r+1−i)} |z_i − v_{i−1}|^{(r−i)/(r−i+1)} sgn(z_i − v_{i−1}) + z_{i+1},
    ż_r = −λ_0 L sgn(z_r − v_{r−1})   (Levant 2003, eq. 6); z_i estimates f^(i).
    """
    L = pl[PL_L]
    prev = f
    for i in range(r + 1):
        e = z[i] - prev
        if i < r:
            p = r - i
            v = -pl[PL_LAMBDA + p] * L ** (1.0 / (p + 1)) * abs(e) ** (p / (p + 1.0)) * np.sign(e) + z[i + 1]
        else:
            v = -pl[PL_LAMBDA] * L * np.sign(e)
        z[i] += ts * v
        prev = v


@numba.njit(cache=True, inline="always", error_model="numpy")
def levant_estimate(pe, se, k, meas, u_fb, ts):  # type: ignore[no-untyped-def]
    """Channels above m from Levant's differentiator run on channel m."""
    n = meas.shape[0] - 1
    m = int(pe[PL_MEASURED])
    r = n - m
    levant_update(pe, se, meas[m], ts, r)
    for i in range(1, r + 1):
        meas[m + i] = se[i]
    return u_fb


@numba.njit(cache=True)
def levant_run(pl: np.ndarray, z: np.ndarray, signal: np.ndarray, ts: float, out: np.ndarray) -> None:
    """Run the differentiator over a sampled signal; out[k, i] is the estimate of f^(i) after sample k."""
    r = z.shape[0] - 1
    for k in range(signal.shape[0]):
        levant_update(pl, z, signal[k], ts, r)
        for i in range(r + 1):
            out[k, i] = z[i]
