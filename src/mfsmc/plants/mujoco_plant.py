"""MuJoCo models as plants: the actuated joints are the channels, the joint torques the inputs.

:class:`MujocoPlant` is a :class:`~mfsmc.plants.simulator.SimulatorPlant`:
channel i is joint i's angle (or position, for a slide joint) with order 2,
X = (q_1, q̇_1, q_2, q̇_2, …), and u_i is the torque (force) on it — the
actuator's gear is divided out, ctrl = u/gear, so the law sees the joint
itself. MuJoCo steps the model at its own timestep within each sample, the
controls held, and gives q̈ under any input (``mj_forward``): the highest
derivatives are exact.

A MuJoCo motor clips its control to its ``ctrlrange``: give the law
``u_limits=plant.torque_limits`` so that the u_{k−1} it feeds back is the
torque applied. :meth:`MujocoPlant.input_matrix` is B(q) = M(q)⁻¹ over the
channels, for :func:`mfsmc.tde_margin` and :func:`mfsmc.propose_input_gain`.
"""

from __future__ import annotations

import copy
import os
from collections.abc import Sequence
from typing import Any

import numpy as np

from mfsmc._optional import require
from mfsmc.plants.simulator import SimulatorPlant


class MujocoPlant(SimulatorPlant):
    """A MuJoCo model's actuated hinge and slide joints as the channels of a plant.

    Parameters
    ----------
    model : str, path or mujoco.MjModel
        An MJCF file, or a model (copied: the plant's changes stay its own).
    joints : sequence of str, optional
        The joints to control, by name; each must be driven by one motor
        actuator (default: every joint a motor drives, in actuator order).
    timestep : float, optional
        MuJoCo's integration step (default the model's); each sample of the
        loop must be a whole number of them.
    integrator : {"Euler", "RK4", "implicit", "implicitfast"}, optional
        MuJoCo's integrator (default the model's).
    contacts : bool
        False disables contacts (an arm tracking in free space).
    gravity : bool
        False switches gravity off.

    Examples
    --------
    >>> from mfsmc import ModelFreeSMC, Sine, simulate
    >>> xml = '''<mujoco><option timestep="1e-4" integrator="RK4" gravity="0 0 0"/><worldbody><body>
    ...   <joint name="x" type="slide" axis="1 0 0" stiffness="2" damping="0.8"/>
    ...   <geom type="sphere" size="0.1" mass="2"/></body></worldbody>
    ...   <actuator><motor joint="x" gear="1"/></actuator></mujoco>'''
    >>> plant = MujocoPlant.from_xml_string(xml)          # 2ẍ + 0.8ẋ + 2x = u, written for MuJoCo
    >>> plant.order, plant.joints, round(float(plant.input_matrix()[0, 0]), 6)
    ((2,), ('x',), 0.5)
    >>> r = simulate(plant, ModelFreeSMC((2,), lam=20.0, eta=0.1, input_gain=[0.5]), [Sine()], 1.0, 1e-3)
    >>> r.metrics["max_abs_error"][0][0] < 1e-5
    True
    """

    def __init__(self, model: Any, joints: Sequence[str] | None = None, *, timestep: float | None = None,
                 integrator: str | None = None, contacts: bool = True, gravity: bool = True) -> None:  # fmt: skip
        mj = require("mujoco", "mujoco", "MujocoPlant")
        self._mj = mj
        if isinstance(model, mj.MjModel):
            source = "model"
            model = copy.copy(model)  # the plant's settings stay its own
        elif isinstance(model, str | os.PathLike):
            source = os.fspath(model)
            if not os.path.isfile(source):
                raise ValueError(f"model: no such MJCF file {source!r}")
            model = mj.MjModel.from_xml_path(source)
        else:
            raise TypeError(f"model must be an MJCF path or a mujoco.MjModel, got {type(model).__name__}")
        self.model = model
        self.name = f"mujoco {os.path.basename(source)}" if source != "model" else "mujoco model"
        if timestep is not None:
            if not (isinstance(timestep, int | float) and 0 < timestep < np.inf):
                raise ValueError(f"timestep must be a number > 0, got {timestep!r}")
            model.opt.timestep = float(timestep)
        if integrator is not None:
            names = {"Euler": mj.mjtIntegrator.mjINT_EULER, "RK4": mj.mjtIntegrator.mjINT_RK4,
                     "implicit": mj.mjtIntegrator.mjINT_IMPLICIT, "implicitfast": mj.mjtIntegrator.mjINT_IMPLICITFAST}  # fmt: skip
            if integrator not in names:
                raise ValueError(f"integrator must be one of {sorted(names)}, got {integrator!r}")
            model.opt.integrator = names[integrator]
        if not contacts:
            model.opt.disableflags |= mj.mjtDisableBit.mjDSBL_CONTACT
        if not gravity:
            model.opt.gravity[:] = 0.0
        self._channels(joints)
        self.data = mj.MjData(model)
        self._scratch = mj.MjData(model)
        self._M = np.zeros((model.nv, model.nv))

    @classmethod
    def from_xml_string(cls, xml: str, joints: Sequence[str] | None = None, **options: Any) -> MujocoPlant:
        """The plant of an MJCF document given as a string."""
        mj = require("mujoco", "mujoco", "MujocoPlant")
        return cls(mj.MjModel.from_xml_string(xml), joints, **options)

    def _channels(self, joints: Sequence[str] | None) -> None:
        mj, m = self._mj, self.model
        driven: dict[int, int] = {}  # joint id → its motor actuator
        motor = (int(mj.mjtTrn.mjTRN_JOINT), int(mj.mjtDyn.mjDYN_NONE), int(mj.mjtGain.mjGAIN_FIXED),
                 int(mj.mjtBias.mjBIAS_NONE))  # a motor: torque = gear·ctrl, no dynamics, no bias
        one_dof = (int(mj.mjtJoint.mjJNT_HINGE), int(mj.mjtJoint.mjJNT_SLIDE))
        for a in range(m.nu):
            kind = (int(m.actuator_trntype[a]), int(m.actuator_dyntype[a]), int(m.actuator_gaintype[a]),
                    int(m.actuator_biastype[a]))  # fmt: skip
            j = int(m.actuator_trnid[a, 0])
            if kind == motor and int(m.jnt_type[j]) in one_dof and j not in driven:
                driven[j] = a
        name_of = {j: mj.mj_id2name(m, mj.mjtObj.mjOBJ_JOINT, j) or f"joint{j}" for j in range(m.njnt)}
        if joints is None:
            chosen = list(driven)
            if not chosen:
                raise ValueError(f"{self.name}: no hinge or slide joint is driven by a motor actuator, so there is "
                                 "nothing to control (a plant's inputs are joint torques)")  # fmt: skip
        else:
            ids = {v: k for k, v in name_of.items()}
            chosen = []
            for name in joints:
                if name not in ids:
                    raise ValueError(f"joints: no joint {name!r} in the model; it has {sorted(ids)}")
                if ids[name] not in driven:
                    raise ValueError(f"joints: joint {name!r} is not a hinge or slide joint driven by a motor actuator")
                chosen.append(ids[name])
            if not chosen:
                raise ValueError("joints must name at least one joint")
        self.joints = tuple(name_of[j] for j in chosen)
        self._ids = chosen
        self._qpos = np.array([m.jnt_qposadr[j] for j in chosen])
        self._dof = np.array([m.jnt_dofadr[j] for j in chosen])
        self._act = np.array([driven[j] for j in chosen])
        self._gear = np.array([m.actuator_gear[a, 0] for a in self._act])
        self.order = (2,) * len(chosen)
        lo, hi = m.actuator_ctrlrange[self._act, 0] * self._gear, m.actuator_ctrlrange[self._act, 1] * self._gear
        limited = np.array([bool(m.actuator_ctrllimited[a]) or (m.actuator_ctrlrange[a, 0] < m.actuator_ctrlrange[a, 1])
                            for a in self._act])  # fmt: skip
        self.torque_limits = [(float(min(a, b)), float(max(a, b))) if on else None for a, b, on in zip(lo, hi, limited)]

    def joint_range(self, joint: str) -> tuple[float, float, bool]:
        """A channel's joint range (lo, hi) and whether the model limits it to that range."""
        if joint not in self.joints:
            raise ValueError(f"joint must be one of the channels' joints {self.joints}, got {joint!r}")
        j = self._ids[self.joints.index(joint)]
        lo, hi = self.model.jnt_range[j]
        return float(lo), float(hi), bool(self.model.jnt_limited[j])

    @property
    def timestep(self) -> float:
        """MuJoCo's integration step (s)."""
        return float(self.model.opt.timestep)

    def _set_ctrl(self, d: Any, u: np.ndarray) -> None:
        d.ctrl[:] = 0.0
        d.ctrl[self._act] = u / self._gear

    # -- the simulator protocol -----------------------------------------------------------
    def reset(self, x0: np.ndarray | None) -> None:
        mj, d = self._mj, self.data
        mj.mj_resetData(self.model, d)
        if x0 is not None:
            d.qpos[self._qpos] = x0[0::2]
            d.qvel[self._dof] = x0[1::2]
        mj.mj_forward(self.model, d)

    def advance(self, u: np.ndarray, ts: float) -> None:
        steps = ts / self.timestep
        count = round(steps)
        if count < 1 or abs(steps - count) > 1e-9 * steps:
            raise ValueError(f"ts = {ts} must be a whole number of MuJoCo's timestep {self.timestep} "
                             "(MujocoPlant(..., timestep=…) sets it)")  # fmt: skip
        self._set_ctrl(self.data, u)
        for _ in range(count):
            self._mj.mj_step(self.model, self.data)

    def measure(self) -> np.ndarray:
        x = np.empty(2 * len(self.joints))
        x[0::2] = self.data.qpos[self._qpos]
        x[1::2] = self.data.qvel[self._dof]
        return x

    def highest(self, u: np.ndarray) -> np.ndarray:
        """q̈ of the channels now, under the torques u (MuJoCo's forward dynamics; the state is not advanced)."""
        self._set_ctrl(self.data, u)
        self._mj.mj_forward(self.model, self.data)
        return self.data.qacc[self._dof].copy()

    def input_matrix(self, x: Sequence[float] | None = None) -> np.ndarray:
        """B = ∂q̈/∂τ over the channels, M(q)⁻¹'s rows and columns of their joints, at X = ``x`` (default now)."""
        mj, d = self._mj, self._scratch
        mj.mj_resetData(self.model, d)
        d.qpos[:] = self.data.qpos
        if x is not None:
            d.qpos[self._qpos] = np.asarray(x, dtype=np.float64)[0::2]
        mj.mj_forward(self.model, d)
        mj.mj_fullM(self.model, d, self._M)
        return np.linalg.inv(self._M)[np.ix_(self._dof, self._dof)]

    def input_matrices(self, around: Sequence[float], spread: float, count: int = 40, seed: int = 1) -> np.ndarray:
        """B at ``count`` joint positions drawn uniformly within ±``spread`` of ``around`` (one per channel), seeded:
        the samples of B where a run will go, for :func:`mfsmc.propose_input_gain` and :func:`mfsmc.tde_margin`."""
        center = np.asarray(around, dtype=np.float64)
        if center.shape != (self.channels,) or not np.all(np.isfinite(center)):
            raise ValueError(f"around must be {self.channels} finite joint positions, got {around!r}")
        rng = np.random.default_rng(seed)
        out = np.empty((count, self.channels, self.channels))
        for k in range(count):
            x = np.zeros(2 * self.channels)
            x[0::2] = center + rng.uniform(-spread, spread, self.channels)
            out[k] = self.input_matrix(x)
        return out

    def __repr__(self) -> str:
        return f"MujocoPlant({self.name!r}, joints={self.joints}, timestep={self.timestep:g})"
