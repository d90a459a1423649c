"""What a quadrotor controller measures: RotorPy's motion-capture noise, and rotor-speed telemetry.

The state reaches the controller through the noise model of RotorPy's ``MotionCapture``
(``rotorpy.sensors.external_mocap``, with the densities RotorPy's ``Environment`` gives it): at
a sample rate f_s, each of x, v and ω gets white Gaussian noise of standard deviation
density·√(f_s/2), and the attitude is perturbed on the body side by the rotation nearest to
I + [δφ]×, δφ of the same form (what SciPy's ``Rotation.from_matrix`` makes of it, as RotorPy does,
here in closed form). The noise of a
flight is drawn at once from a seeded generator, so the compiled flight and RotorPy's loop can be
handed the very same samples (:class:`SampledMocap`). "Ideal" sensing (the true state) is
:data:`IDEAL`.

Rotor-speed telemetry, an option (ESC telemetry): the true speeds with Gaussian noise, rounded
to a quantum, reported at a rate at most the control rate and held in between.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

ROTORPY_DENSITIES = (0.0005, 0.005, 0.0005, 0.0005)  # position, velocity, attitude, body rates, per √Hz


@dataclass(frozen=True)
class Telemetry:
    """Rotor-speed telemetry: noise σ (rad/s), quantum (rad/s; 0 for none) and report rate (Hz)."""

    sigma: float = 10.0
    quantum: float = 1.0
    rate: float = 100.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.sigma) and self.sigma >= 0):
            raise ValueError(f"telemetry sigma must be a finite number >= 0 (rad/s), got {self.sigma!r}")
        if not (math.isfinite(self.quantum) and self.quantum >= 0):
            raise ValueError(f"telemetry quantum must be a finite number >= 0 (rad/s), got {self.quantum!r}")
        if not (math.isfinite(self.rate) and self.rate > 0):
            raise ValueError(f"telemetry rate must be a finite number > 0 (Hz), got {self.rate!r}")

    def every(self, control_rate: float) -> int:
        """Samples between two reports at the control rate; a rate above the control rate is refused."""
        if self.rate > control_rate * (1 + 1e-9):
            raise ValueError(f"the telemetry rate ({self.rate:g} Hz) cannot exceed the control rate ({control_rate:g} Hz)")
        return max(1, round(control_rate / self.rate))


@dataclass(frozen=True)
class Sensing:
    """How the controller measures the vehicle.

    Attributes
    ----------
    densities : 4 floats
        Noise densities of position (m/√Hz), velocity (m/s/√Hz), attitude (rad/√Hz) and body
        rates (rad/s/√Hz): RotorPy's ``Environment`` defaults; all zero is ideal sensing.
    telemetry : Telemetry, optional
        Rotor-speed telemetry, for controllers built to read it.
    """

    densities: tuple[float, float, float, float] = ROTORPY_DENSITIES
    telemetry: Telemetry | None = None

    def __post_init__(self) -> None:
        if len(self.densities) != 4 or not all(math.isfinite(d) and d >= 0 for d in self.densities):
            raise ValueError(f"the noise densities must be 4 finite numbers >= 0, got {self.densities!r}")

    @property
    def ideal(self) -> bool:
        return not any(self.densities)

    def noise(self, n: int, rate: float, rng: np.random.Generator) -> np.ndarray:
        """(n, 13): δx (0:3), δv (3:6), the attitude perturbation as a quaternion (i, j, k, w) (6:10), δω (10:13)."""
        out = np.zeros((n, 13))
        out[:, 9] = 1.0
        if self.ideal:
            return out
        scale = math.sqrt(rate / 2.0)
        pos, vel, att, w = self.densities
        out[:, 0:3] = scale * rng.normal(scale=pos, size=(n, 3))
        out[:, 3:6] = scale * rng.normal(scale=vel, size=(n, 3))
        phi = scale * rng.normal(scale=att, size=(n, 3))
        out[:, 10:13] = scale * rng.normal(scale=w, size=(n, 3))
        out[:, 6:10] = nearest_rotation(phi)
        return out

    def telemetry_noise(self, n: int, rotors: int, rng: np.random.Generator) -> np.ndarray:
        """(n, rotors): the telemetry's noise (zeros without telemetry)."""
        if self.telemetry is None or self.telemetry.sigma == 0:
            return np.zeros((n, rotors))
        return rng.normal(scale=self.telemetry.sigma, size=(n, rotors))


def nearest_rotation(phi: np.ndarray) -> np.ndarray:
    """(n, 4): the quaternions (i, j, k, w) of the rotations nearest to I + [δφ]× (what SciPy's ``from_matrix``
    makes of that matrix, as RotorPy perturbs its attitude), in closed form: about δφ by atan |δφ|.

    In the plane normal to δφ, I + [δφ]× is √(1 + |δφ|²) times a rotation by atan |δφ|, and along δφ it is
    the identity, so its polar factor is that rotation.

    Examples
    --------
    >>> from scipy.spatial.transform import Rotation
    >>> phi = np.array([[0.3, -0.2, 0.1]])
    >>> hat = np.array([[0.0, -0.1, -0.2], [0.1, 0.0, -0.3], [0.2, 0.3, 0.0]])
    >>> bool(np.allclose(nearest_rotation(phi), Rotation.from_matrix(np.eye(3) + hat).as_quat(), atol=1e-12))
    True
    """
    theta = np.linalg.norm(phi, axis=1, keepdims=True)
    half = 0.5 * np.arctan(theta)
    axis = np.divide(phi, theta, out=np.zeros_like(phi), where=theta > 0)
    return np.hstack([axis * np.sin(half), np.cos(half)])


IDEAL = Sensing(densities=(0.0, 0.0, 0.0, 0.0))
MOCAP = Sensing()


class SampledMocap:
    """RotorPy's ``MotionCapture`` interface handing out given noise samples: the k-th measurement gets row k.

    For RotorPy's ``Environment(mocap=…)`` with ``run(use_mocap=True)``, so that a RotorPy flight and a
    compiled one see the same noise.
    """

    with_artifacts = False

    def __init__(self, noise: np.ndarray) -> None:
        self.noise, self.calls = noise, 0

    def measurement(self, state: dict[str, Any], with_noise: bool = False, with_artifacts: bool = False) -> dict[str, Any]:
        from scipy.spatial.transform import Rotation

        row = self.noise[min(self.calls, self.noise.shape[0] - 1)]
        self.calls += 1
        q = (Rotation.from_quat(state["q"]) * Rotation.from_quat(row[6:10])).as_quat()
        return {"x": state["x"] + row[0:3], "v": state["v"] + row[3:6], "q": q, "w": state["w"] + row[10:13]}
