"""Computed torque with MuJoCo's own inverse dynamics: the model-based yardstick for a MuJoCo arm.

    τ = ID(q, q̇, q̈_r),   q̈_r = q̈_d + k_d·(q̇_d − q̇) + k_p·(q_d − q)

per joint, where ID is ``mujoco.mj_inverse`` on the plant's own model: the
law knows the arm exactly, which the model-free law does not. It runs where
a MuJoCo plant runs (in Python), not in the compiled loops.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

import numpy as np

from mfsmc._validation import check_nonnegative
from mfsmc.controllers.channels import MultiChannelLaw
from mfsmc.controllers.registry import LawKind, Layout


class InverseDynamics(MultiChannelLaw):
    """Computed torque through MuJoCo's inverse dynamics of the plant's model, with PD on the error.

    Parameters
    ----------
    plant : MujocoPlant
        The plant whose model the law inverts (its joints are the channels).
    kp, kd : float
        The PD gains on each joint's error (≥ 0): the error obeys
        ë + k_d·ė + k_p·e = 0 when the model is exact.

    Examples
    --------
    >>> from mfsmc import MujocoPlant
    >>> xml = '''<mujoco><option gravity="0 0 0"/><worldbody><body><joint name="x" type="slide" axis="1 0 0"/>
    ...   <geom type="sphere" size="0.1" mass="2"/></body></worldbody><actuator><motor joint="x"/></actuator></mujoco>'''
    >>> law = InverseDynamics(MujocoPlant.from_xml_string(xml), kp=100.0, kd=20.0)
    >>> law.step(meas=(0.1, 0.0, 0.0), ref=(0.0, 0.0, 1.0)).tolist()   # τ = m·(1 − 100·0.1) = −18
    [-18.0]
    """

    kind = LawKind(name="inverse_dynamics", memory=Layout(("u_prev",)), carried=(), terms=(),
                   description="computed torque with MuJoCo's inverse dynamics (mj_inverse) and PD on the error")  # fmt: skip

    def __init__(self, plant: Any, kp: float, kd: float) -> None:
        from mfsmc.plants.mujoco_plant import MujocoPlant

        if not isinstance(plant, MujocoPlant):
            raise TypeError(f"plant must be an mfsmc.MujocoPlant, got {type(plant).__name__}")
        self.plant = plant
        self.order = plant.order
        self.kp, self.kd = check_nonnegative("kp", kp), check_nonnegative("kd", kd)
        self.u_limits = tuple(plant.torque_limits)  # type: ignore[assignment]
        super().__init__()

    def _parameters(self) -> np.ndarray:
        return np.array([self.kp, self.kd])

    @functools.cached_property
    def compiled_step(self) -> Callable[..., None]:  # type: ignore[override]
        """The step: a Python function over a scratch ``MjData`` of its own."""
        import mujoco

        plant = self.plant
        model, data = plant.model, mujoco.MjData(plant.model)
        qpos, dof, m = plant._qpos, plant._dof, len(plant.joints)
        lo = np.array([-np.inf if lim is None else lim[0] for lim in plant.torque_limits])
        hi = np.array([np.inf if lim is None else lim[1] for lim in plant.torque_limits])

        def step(p: np.ndarray, memory: np.ndarray, meas: np.ndarray, ref: np.ndarray, t: float, dt: float,
                 u: np.ndarray) -> None:  # fmt: skip
            q, qd = meas[0::3], meas[1::3]
            acc = ref[2::3] + p[1] * (ref[1::3] - qd) + p[0] * (ref[0::3] - q)
            data.qpos[:] = model.qpos0
            data.qvel[:] = 0.0
            data.qacc[:] = 0.0
            data.qpos[qpos], data.qvel[dof], data.qacc[dof] = q, qd, acc
            mujoco.mj_inverse(model, data)
            u[:] = np.clip(data.qfrc_inverse[dof], lo, hi)
            memory[:m] = u

        return step

    def kernel_key(self) -> tuple[object, ...]:
        return ("inverse_dynamics", id(self.plant.model))

    def __repr__(self) -> str:
        return f"InverseDynamics({self.plant!r}, kp={self.kp}, kd={self.kd})"
