"""What a flight measured: tracking, attitude, and what the rotors were asked to do.

Over t ≥ ``SETTLE`` (2 s; the hover step starts 0.87 m off):

* ``rms_position_error``, ``max_position_error`` (m): the distance to the reference;
* ``rms_tilt_error``, ``max_tilt_error`` (degrees): the angle between the body z axis and the thrust
  direction the reference needs, ẍ_d + g e3 (what any controller must fly); ``rms_yaw_error`` (degrees);
* ``saturation``: the fraction of rotor commands at a rotor limit;
* ``hf_tv`` (rad/s per s): the high-frequency total variation of the commands — each rotor's command
  with its ``HF_WINDOW`` (0.25 s) centred moving average removed, its total variation per second, the
  mean over rotors: what an ESC and a motor feel of the controller's noise;
* ``motor_power`` (W): the mean of Σ k_m·ϖ³, the power the rotors absorb (the vehicle's k_m);
* ``thrust_margin``: 1 − the largest collective thrust the rotors gave over the most they can give;
* ``failed``: crashed, or an RMS position error above ``TOLERANCE`` (0.1 m): a run that does not track.

A crashed flight has ``None`` for every measure but ``crashed``, ``failed`` and ``flown`` (s).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mfsmc.uas.flight import Flight
from mfsmc.uas.geometry import GRAVITY

SETTLE = 2.0  # s
TOLERANCE = 0.1  # m of RMS position error: above it, a run has failed
HF_WINDOW = 0.25  # s
MEASURES = ("rms_position_error", "max_position_error", "rms_tilt_error", "max_tilt_error", "rms_yaw_error",
            "saturation", "hf_tv", "motor_power", "thrust_margin")  # fmt: skip


def high_frequency_tv(command: np.ndarray, ts: float, window: float = HF_WINDOW) -> float:
    """The commands' total variation per second once their centred moving average of ``window`` s is removed,
    the mean over columns.

    Examples
    --------
    >>> t = np.arange(0, 10, 0.01)
    >>> round(high_frequency_tv(np.column_stack([np.sin(0.5 * t)]), 0.01), 2)   # slow: next to nothing passes
    0.0
    >>> alternating = np.where(np.arange(t.size) % 2, 1.0, -1.0)   # ±1 each sample; its 25-sample mean is ±1/25
    >>> round(high_frequency_tv(np.column_stack([alternating]), 0.01))   # 2·(1 − 1/25) a sample, 100 a second
    192
    """
    from scipy.ndimage import uniform_filter1d

    if command.shape[0] < 2:
        return 0.0
    size = max(1, round(window / ts)) | 1  # odd: centred
    high = command - uniform_filter1d(command, size=size, axis=0, mode="nearest")
    return float(np.abs(np.diff(high, axis=0)).sum(axis=0).mean() / ((command.shape[0] - 1) * ts))


def flight_metrics(flight: Flight) -> dict[str, Any]:
    """The measures of the module docstring, as a dict (floats, or ``None`` for a crashed flight)."""
    t, ref = flight.t, flight.reference
    out: dict[str, Any] = {"crashed": bool(flight.crashed), "flown": float(t[-1]) if t.size else 0.0}
    after = t >= SETTLE
    if flight.crashed or after.sum() < 2:
        return {**out, **dict.fromkeys(MEASURES), "failed": True}
    n = t.size
    ts = float(t[1] - t[0])
    error = np.linalg.norm(flight.x - ref.x[:n], axis=1)[after]
    q = flight.q[after]
    qi, qj, qk, qw = q.T
    body_z = np.column_stack([2 * (qi * qk + qj * qw), 2 * (qj * qk - qi * qw), 1 - 2 * (qi * qi + qj * qj)])
    need = ref.x_ddot[:n][after] + np.array([0.0, 0.0, GRAVITY])
    need /= np.linalg.norm(need, axis=1, keepdims=True)
    tilt = np.degrees(np.arccos(np.clip(np.sum(body_z * need, axis=1), -1.0, 1.0)))
    yaw = np.arctan2(2 * (qi * qj + qk * qw), 1 - 2 * (qj * qj + qk * qk))
    yaw_error = np.degrees(np.angle(np.exp(1j * (yaw - ref.yaw[:n][after]))))
    vehicle = flight.vehicle
    lo, hi = vehicle.speed_limits
    command = flight.command[after]
    edge = 1e-9 * hi
    speeds = flight.rotor_speeds[after]
    most = vehicle.rotors * vehicle.k_eta * hi * hi
    rms = float(np.sqrt(np.mean(error**2)))
    return {**out, "rms_position_error": rms, "max_position_error": float(error.max()),
            "rms_tilt_error": float(np.sqrt(np.mean(tilt**2))), "max_tilt_error": float(tilt.max()),
            "rms_yaw_error": float(np.sqrt(np.mean(yaw_error**2))),
            "saturation": float(np.mean((command <= lo + edge) | (command >= hi - edge))),
            "hf_tv": high_frequency_tv(command, ts), "motor_power": float(np.mean(np.sum(vehicle.k_m * speeds**3, axis=1))),
            "thrust_margin": float(1.0 - np.max(np.sum(vehicle.k_eta * speeds**2, axis=1)) / most),
            "failed": bool(rms > TOLERANCE or not math.isfinite(rms))}  # fmt: skip
