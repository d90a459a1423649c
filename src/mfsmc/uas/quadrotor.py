"""A compiled quadrotor: RotorPy's multirotor model, integrated by fixed-step RK4 in Numba.

The model is the one RotorPy's ``Multirotor`` integrates (``rotorpy.vehicles.multirotor``), for
any number of rotors:

* rigid body, world position x and velocity v, attitude quaternion q = (i, j, k, w) (SciPy's
  order) with q̇ = ½·G(q)ᵀ·ω, body rates ω with I·ω̇ = M − ω × I·ω, v̇ = g + R·F/m;
* rotor k at r_k in the body frame turning at ϖ_k gives thrust k_η·ϖ_k² along the body z axis
  and the yaw moment ±k_m·ϖ_k²; each rotor follows its command through the first-order lag
  ϖ̇_k = (ϖ_cmd,k − ϖ_k)/τ_m, the command and the speed both within [ϖ_min, ϖ_max];
* with ``aero``: parasitic drag −|v_b|·diag(c_D)·v_b, rotor drag (H-force)
  −ϖ_k·diag(k_d, k_d, k_z)·a_k, translational lift k_h·(a_k,x² + a_k,y²) and the flapping moment
  −k_flap·ϖ_k·(a_k × e_3), where v_b = Rᵀ(v − wind) is the airspeed in the body frame and
  a_k = v_b + ω × r_k the airspeed at rotor k.

A sample holds the rotor-speed command and the wind; the state moves by ``substeps`` RK4 steps
and the quaternion is renormalised and the rotor speeds clipped after it, as RotorPy does
after its ``solve_ivp``. RotorPy's ground contact and motor noise are not modelled.

State layout (length 13 + rotors): x (0:3), v (3:6), q (6:10), ω (10:13), ϖ (13:).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numba
import numpy as np

from mfsmc.controllers.registry import Layout
from mfsmc.uas.geometry import GRAVITY

VEHICLE = Layout(("mass", "k_eta", "k_m", "tau_m", "speed_min", "speed_max", "c_dx", "c_dy", "c_dz", "k_d", "k_z",
                  "k_h", "k_flap", "aero"))  # fmt: skip
V_MASS, V_KETA, V_KM, V_TAU, V_WMIN, V_WMAX, V_CDX, V_CDY, V_CDZ, V_KD, V_KZ, V_KH, V_KFLAP, V_AERO = range(VEHICLE.size)
X, V, Q, W, ROTORS = 0, 3, 6, 10, 13  # where each part of the state starts
MAX_STEP = 2.5e-3  # s: the longest RK4 step
REQUIRED = ("mass", "Ixx", "Iyy", "Izz", "num_rotors", "rotor_pos", "rotor_directions", "k_eta", "k_m", "tau_m",
            "rotor_speed_min", "rotor_speed_max")  # fmt: skip


@dataclass(frozen=True)
class Quadrotor:
    """A multirotor's parameters, and its motion under held rotor-speed commands (compiled).

    Build it from RotorPy's parameter dictionaries with :meth:`from_rotorpy`.

    Attributes
    ----------
    mass : float
        kg.
    inertia : numpy.ndarray
        (3, 3) inertia about the centre of mass, body frame (kg·m²).
    rotor_positions : numpy.ndarray
        (rotors, 3): each rotor's hub in the body frame (m), in the order of ``rotor_pos``'s keys.
    rotor_directions : numpy.ndarray
        (rotors,): +1 or −1, the sign of each rotor's yaw moment.
    k_eta, k_m : float
        Thrust (N/(rad/s)²) and yaw-moment (N·m/(rad/s)²) coefficients.
    tau_m : float
        The rotors' time constant (s); 0 makes them follow their command at once.
    speed_limits : tuple of float
        (ϖ_min, ϖ_max), rad/s.
    drag : numpy.ndarray
        (c_Dx, c_Dy, c_Dz, k_d, k_z, k_h, k_flap): the aerodynamic coefficients.
    aero : bool
        Whether the aerodynamic forces act (RotorPy's ``Multirotor(aero=…)``).
    """

    mass: float
    inertia: np.ndarray
    rotor_positions: np.ndarray
    rotor_directions: np.ndarray
    k_eta: float
    k_m: float
    tau_m: float
    speed_limits: tuple[float, float]
    drag: np.ndarray = field(default_factory=lambda: np.zeros(7))
    aero: bool = True

    @classmethod
    def from_rotorpy(cls, quad_params: Mapping[str, Any], aero: bool = True, **overrides: float) -> Quadrotor:
        """The vehicle of RotorPy's ``quad_params`` (``rotorpy.vehicles.crazyflie_params.quad_params`` …).

        ``overrides`` replace ``mass`` or ``tau_m`` (an unknown payload, another motor).

        Examples
        --------
        >>> from rotorpy.vehicles.crazyflie_params import quad_params
        >>> cf = Quadrotor.from_rotorpy(quad_params)
        >>> cf.mass, cf.tau_m, cf.rotor_positions.shape, round(cf.hover_speed(), 1)
        (0.03, 0.072, (4, 3), 1788.6)
        >>> Quadrotor.from_rotorpy(quad_params, tau_m=0.01).tau_m
        0.01
        """
        missing = [k for k in REQUIRED if k not in quad_params]
        if missing:
            raise ValueError(f"quad_params has no {missing}: give RotorPy's vehicle parameters")
        unknown = sorted(set(overrides) - {"mass", "tau_m"})
        if unknown:
            raise ValueError(f"unknown override(s) {unknown}; mass and tau_m can be overridden")
        p = {**quad_params, **overrides}
        inertia = np.array([[p["Ixx"], p.get("Ixy", 0.0), p.get("Ixz", 0.0)],
                            [p.get("Ixy", 0.0), p["Iyy"], p.get("Iyz", 0.0)],
                            [p.get("Ixz", 0.0), p.get("Iyz", 0.0), p["Izz"]]], dtype=np.float64)  # fmt: skip
        rotors = np.array([np.asarray(p["rotor_pos"][k], dtype=np.float64) for k in p["rotor_pos"]])
        directions = np.asarray(p["rotor_directions"], dtype=np.float64)
        drag = np.array([p.get(k, 0.0) for k in ("c_Dx", "c_Dy", "c_Dz", "k_d", "k_z", "k_h", "k_flap")], dtype=np.float64)
        vehicle = cls(float(p["mass"]), inertia, rotors, directions, float(p["k_eta"]), float(p["k_m"]),
                      float(p["tau_m"]), (float(p["rotor_speed_min"]), float(p["rotor_speed_max"])), drag, bool(aero))  # fmt: skip
        vehicle.check()
        return vehicle

    def check(self) -> None:
        """Raise ``ValueError`` naming the first parameter that makes no vehicle."""
        n = self.rotor_positions.shape[0]
        if self.rotor_positions.shape != (n, 3) or n < 1:
            raise ValueError(f"rotor_positions must be (rotors, 3), got {self.rotor_positions.shape}")
        if self.rotor_directions.shape != (n,) or not np.all(np.abs(self.rotor_directions) == 1.0):
            raise ValueError(f"rotor_directions must be {n} values of +1 or -1, got {self.rotor_directions}")
        for name in ("mass", "k_eta"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {value}")
        if not (math.isfinite(self.tau_m) and self.tau_m >= 0):
            raise ValueError(f"tau_m must be a finite number >= 0, got {self.tau_m}")
        lo, hi = self.speed_limits
        if not (0 <= lo < hi < math.inf):
            raise ValueError(f"the rotor speed limits must be 0 <= min < max < inf, got {self.speed_limits}")
        if not (np.all(np.isfinite(self.inertia)) and np.allclose(self.inertia, self.inertia.T)
                and np.all(np.linalg.eigvalsh(self.inertia) > 0)):  # fmt: skip
            raise ValueError("the inertia must be a finite symmetric positive definite 3×3 matrix")

    def replace(self, **changes: Any) -> Quadrotor:
        """A copy with some parameters changed (checked)."""
        vehicle = replace(self, **changes)
        vehicle.check()
        return vehicle

    @property
    def rotors(self) -> int:
        return int(self.rotor_positions.shape[0])

    def hover_speed(self) -> float:
        """The rotor speed that holds the vehicle's weight, every rotor alike (rad/s)."""
        return math.sqrt(self.mass * GRAVITY / (self.rotors * self.k_eta))

    def packed(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The arrays the compiled functions read: (layout ``VEHICLE``, inertia, its inverse, rotors)."""
        v = np.zeros(VEHICLE.size)
        v[[V_MASS, V_KETA, V_KM, V_TAU, V_WMIN, V_WMAX]] = (self.mass, self.k_eta, self.k_m, self.tau_m,
                                                             *self.speed_limits)  # fmt: skip
        v[V_CDX : V_KFLAP + 1] = self.drag
        v[V_AERO] = 1.0 if self.aero else 0.0
        rotors = np.column_stack([self.rotor_positions, self.rotor_directions])
        return v, np.ascontiguousarray(self.inertia), np.linalg.inv(self.inertia), np.ascontiguousarray(rotors)

    def state(self, x: Any = (0.0, 0.0, 0.0), v: Any = (0.0, 0.0, 0.0), q: Any = (0.0, 0.0, 0.0, 1.0),
              w: Any = (0.0, 0.0, 0.0), rotor_speeds: Any = None) -> np.ndarray:  # fmt: skip
        """A state vector (layout in the module docstring); the rotors at hover speed unless given."""
        rotors = np.full(self.rotors, self.hover_speed()) if rotor_speeds is None else rotor_speeds
        parts = [np.asarray(a, dtype=np.float64).ravel() for a in (x, v, q, w, rotors)]
        for name, part, size in zip(("x", "v", "q", "w", "rotor_speeds"), parts, (3, 3, 4, 3, self.rotors), strict=True):
            if part.shape != (size,) or not np.all(np.isfinite(part)):
                raise ValueError(f"{name} must be {size} finite numbers, got {part.tolist()}")
        s = np.concatenate(parts)
        s[Q : Q + 4] /= np.linalg.norm(s[Q : Q + 4])
        return s

    def step(self, state: np.ndarray, command: Any, dt: float, wind: Any = (0.0, 0.0, 0.0),
             substeps: int | None = None) -> np.ndarray:  # fmt: skip
        """The state ``dt`` later under the rotor-speed ``command`` and the ``wind`` held (a new array).

        ``substeps`` RK4 steps (default :meth:`substeps`).

        Examples
        --------
        >>> from rotorpy.vehicles.hummingbird_params import quad_params
        >>> hb = Quadrotor.from_rotorpy(quad_params)
        >>> s = hb.step(hb.state(), [hb.hover_speed()] * 4, 0.01)   # hovering: nothing moves
        >>> float(abs(s[:13] - hb.state()[:13]).max()) < 1e-12
        True
        """
        s = np.array(state, dtype=np.float64)
        cmd = np.asarray(command, dtype=np.float64)
        if s.shape != (ROTORS + self.rotors,):
            raise ValueError(f"state must have {ROTORS + self.rotors} values, got shape {s.shape}")
        if cmd.shape != (self.rotors,) or not np.all(np.isfinite(cmd)):
            raise ValueError(f"command must be {self.rotors} finite rotor speeds, got {cmd.tolist()}")
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a finite number > 0, got {dt}")
        v, inertia, inv_inertia, rotors = self.packed()
        scratch = np.zeros((6, s.size))
        advance(s, cmd, np.asarray(wind, dtype=np.float64), dt, self.substeps(dt) if substeps is None else int(substeps),
                v, inertia, inv_inertia, rotors, scratch)  # fmt: skip
        return s

    def substeps(self, dt: float) -> int:
        """RK4 steps per sample: steps of at most ``MAX_STEP`` (2.5 ms) and a quarter of τ_m."""
        h = MAX_STEP if self.tau_m <= 0 else min(MAX_STEP, 0.25 * self.tau_m)
        return max(1, math.ceil(dt / h - 1e-9))


@numba.njit(cache=True, error_model="numpy")
def derivative(s: np.ndarray, cmd: np.ndarray, wind: np.ndarray, v: np.ndarray, inertia: np.ndarray,
               inv_inertia: np.ndarray, rotors: np.ndarray, out: np.ndarray) -> None:  # fmt: skip
    """ṡ at s under the rotor-speed command and wind held, into ``out`` (the model of the module docstring)."""
    qi, qj, qk, qw = s[Q], s[Q + 1], s[Q + 2], s[Q + 3]
    # R from the unit quaternion (SciPy's from_quat(...).as_matrix(), normalised there)
    nq = math.sqrt(qi * qi + qj * qj + qk * qk + qw * qw)
    qi, qj, qk, qw = qi / nq, qj / nq, qk / nq, qw / nq
    r00, r01, r02 = 1 - 2 * (qj * qj + qk * qk), 2 * (qi * qj - qk * qw), 2 * (qi * qk + qj * qw)
    r10, r11, r12 = 2 * (qi * qj + qk * qw), 1 - 2 * (qi * qi + qk * qk), 2 * (qj * qk - qi * qw)
    r20, r21, r22 = 2 * (qi * qk - qj * qw), 2 * (qj * qk + qi * qw), 1 - 2 * (qi * qi + qj * qj)
    wx, wy, wz = s[W], s[W + 1], s[W + 2]
    ax, ay, az = s[V] - wind[0], s[V + 1] - wind[1], s[V + 2] - wind[2]
    bx = r00 * ax + r10 * ay + r20 * az  # the airspeed in the body frame, Rᵀ(v − wind)
    by = r01 * ax + r11 * ay + r21 * az
    bz = r02 * ax + r12 * ay + r22 * az
    aero = v[V_AERO] != 0.0
    fx, fy, fz = 0.0, 0.0, 0.0
    mx, my, mz = 0.0, 0.0, 0.0
    if aero:
        speed = math.sqrt(bx * bx + by * by + bz * bz)
        fx, fy, fz = -speed * v[V_CDX] * bx, -speed * v[V_CDY] * by, -speed * v[V_CDZ] * bz
    for k in range(rotors.shape[0]):
        rx, ry, rz, direction = rotors[k, 0], rotors[k, 1], rotors[k, 2], rotors[k, 3]
        om = s[ROTORS + k]
        tx, ty, tz = 0.0, 0.0, v[V_KETA] * om * om
        if aero:
            lx = bx + wy * rz - wz * ry  # the airspeed at the rotor, v_b + ω × r_k
            ly = by + wz * rx - wx * rz
            lz = bz + wx * ry - wy * rx
            tz += v[V_KH] * (lx * lx + ly * ly)
            tx -= om * v[V_KD] * lx
            ty -= om * v[V_KD] * ly
            tz -= om * v[V_KZ] * lz
            mx -= v[V_KFLAP] * om * ly
            my += v[V_KFLAP] * om * lx
        fx, fy, fz = fx + tx, fy + ty, fz + tz
        mx += ry * tz - rz * ty  # r_k × (T_k + H_k)
        my += rz * tx - rx * tz
        mz += rx * ty - ry * tx + direction * v[V_KM] * om * om
    m = v[V_MASS]
    out[X], out[X + 1], out[X + 2] = s[V], s[V + 1], s[V + 2]
    out[V] = (r00 * fx + r01 * fy + r02 * fz) / m
    out[V + 1] = (r10 * fx + r11 * fy + r12 * fz) / m
    out[V + 2] = (r20 * fx + r21 * fy + r22 * fz) / m - GRAVITY
    qi, qj, qk, qw = s[Q], s[Q + 1], s[Q + 2], s[Q + 3]  # q̇ = ½·Gᵀω on the quaternion as integrated (RotorPy's)
    out[Q] = 0.5 * (qw * wx - qk * wy + qj * wz)
    out[Q + 1] = 0.5 * (qk * wx + qw * wy - qi * wz)
    out[Q + 2] = 0.5 * (-qj * wx + qi * wy + qw * wz)
    out[Q + 3] = 0.5 * (-qi * wx - qj * wy - qk * wz)
    hx = inertia[0, 0] * wx + inertia[0, 1] * wy + inertia[0, 2] * wz  # I·ω
    hy = inertia[1, 0] * wx + inertia[1, 1] * wy + inertia[1, 2] * wz
    hz = inertia[2, 0] * wx + inertia[2, 1] * wy + inertia[2, 2] * wz
    ex, ey, ez = mx - (wy * hz - wz * hy), my - (wz * hx - wx * hz), mz - (wx * hy - wy * hx)
    for i in range(3):
        out[W + i] = inv_inertia[i, 0] * ex + inv_inertia[i, 1] * ey + inv_inertia[i, 2] * ez
    tau = v[V_TAU]
    for k in range(rotors.shape[0]):
        out[ROTORS + k] = 0.0 if tau <= 0.0 else (cmd[k] - s[ROTORS + k]) / tau


@numba.njit(cache=True, error_model="numpy")
def advance(s: np.ndarray, command: np.ndarray, wind: np.ndarray, dt: float, substeps: int, v: np.ndarray,
            inertia: np.ndarray, inv_inertia: np.ndarray, rotors: np.ndarray, scratch: np.ndarray) -> None:  # fmt: skip
    """Move the state ``s`` in place over ``dt`` under the command and wind held: ``substeps`` RK4 steps, then
    the quaternion renormalised and the rotor speeds clipped. ``scratch`` is (6, len(s)) of working space."""
    lo, hi = v[V_WMIN], v[V_WMAX]
    cmd = scratch[5, : rotors.shape[0]]
    for k in range(rotors.shape[0]):
        cmd[k] = min(max(command[k], lo), hi)
    if v[V_TAU] <= 0.0:  # no lag: the rotors are at their command
        for k in range(rotors.shape[0]):
            s[ROTORS + k] = cmd[k]
    h = dt / substeps
    k1, k2, k3, k4, st = scratch[0], scratch[1], scratch[2], scratch[3], scratch[4]
    n = s.shape[0]
    for _ in range(substeps):
        derivative(s, cmd, wind, v, inertia, inv_inertia, rotors, k1)
        for i in range(n):
            st[i] = s[i] + 0.5 * h * k1[i]
        derivative(st, cmd, wind, v, inertia, inv_inertia, rotors, k2)
        for i in range(n):
            st[i] = s[i] + 0.5 * h * k2[i]
        derivative(st, cmd, wind, v, inertia, inv_inertia, rotors, k3)
        for i in range(n):
            st[i] = s[i] + h * k3[i]
        derivative(st, cmd, wind, v, inertia, inv_inertia, rotors, k4)
        for i in range(n):
            s[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    norm = math.sqrt(s[Q] ** 2 + s[Q + 1] ** 2 + s[Q + 2] ** 2 + s[Q + 3] ** 2)
    for i in range(4):
        s[Q + i] /= norm
    for k in range(rotors.shape[0]):
        s[ROTORS + k] = min(max(s[ROTORS + k], lo), hi)
