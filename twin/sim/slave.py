"""Binding of the simulated CRS A465 to the frames of ``twin.kinematics.CrsA465``.

``qpos`` of the six joints is theta1..theta6 of Table 5.1; poses are returned in the DH base
frame {0} (site ``base``); the F/T sensor is read in its own site frame, as a real one is.
"""

from __future__ import annotations

import mujoco
import numpy as np

from twin._types import ArrayLike, FloatArray
from twin.kinematics import CrsA465

from .master import site_pose
from .models import element_id

JOINTS = tuple(f"j{i}_joint" for i in range(1, 7))
ACTUATORS = tuple(f"j{i}" for i in range(1, 7))


class SlaveSim:
    """The CRS A465 inside a MuJoCo model, seen in the frames of the kinematic core.

    Args:
        model, data: a compiled model holding the arm (alone or in a scene).
        prefix: name prefix of the arm's elements in a composed scene ("" alone).
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, prefix: str = "",
                 kinematics: CrsA465 | None = None) -> None:
        self.model, self.data, self.prefix = model, data, prefix
        self.kin = CrsA465() if kinematics is None else kinematics
        src = f"slave model (prefix {prefix!r})"
        self.joints = np.array([element_id(model, "joint", prefix + j, src) for j in JOINTS])
        self.qpos_adr = model.jnt_qposadr[self.joints]
        self.dof_adr = model.jnt_dofadr[self.joints]
        self.actuators = np.array([element_id(model, "actuator", prefix + a, src)
                                   for a in ACTUATORS])
        self.site_base = element_id(model, "site", prefix + "base", src)
        self.site_tool = element_id(model, "site", prefix + "tool", src)
        self.site_ft = element_id(model, "site", prefix + "ft_sensor", src)
        f = element_id(model, "sensor", prefix + "ft_force", src)
        t = element_id(model, "sensor", prefix + "ft_torque", src)
        self.ft_force_adr = slice(model.sensor_adr[f], model.sensor_adr[f] + 3)
        self.ft_torque_adr = slice(model.sensor_adr[t], model.sensor_adr[t] + 3)

    def set_joint_angles(self, q: ArrayLike) -> None:
        """Joints at ``q`` (Table 5.1 angles, rad), at rest; runs ``mj_forward``."""
        self.data.qpos[self.qpos_adr] = q
        self.data.qvel[self.dof_adr] = 0.0
        mujoco.mj_forward(self.model, self.data)

    def joint_angles(self) -> FloatArray:
        return self.data.qpos[self.qpos_adr].copy()

    def T_world_base(self) -> FloatArray:
        return site_pose(self.data, self.site_base)

    def _in_base(self, T_world: FloatArray) -> FloatArray:
        Tb = self.T_world_base()
        R = Tb[:3, :3]
        T = np.eye(4)
        T[:3, :3] = R.T @ T_world[:3, :3]
        T[:3, 3] = R.T @ (T_world[:3, 3] - Tb[:3, 3])
        return T

    def tool_pose(self) -> FloatArray:
        """``T_0_6``: the simulated tool point (site ``tool``) in the DH base frame {0}."""
        return self._in_base(site_pose(self.data, self.site_tool))

    def ft_reading(self) -> FloatArray:
        """Raw [force; torque] of the wrist sensor in its site frame (N, N m): what the arm
        exerts on the sensor's child subtree (tool weight and inertia included)."""
        d = self.data
        return np.concatenate([d.sensordata[self.ft_force_adr], d.sensordata[self.ft_torque_adr]])

    def tool_jacobian(self) -> FloatArray:
        """[jacp; jacr] (6, 6) of the tool site over the six joints, in {0}."""
        m, d = self.model, self.data
        jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        mujoco.mj_jacSite(m, d, jacp, jacr, self.site_tool)
        R = self.T_world_base()[:3, :3]
        return np.vstack([R.T @ jacp[:, self.dof_adr], R.T @ jacr[:, self.dof_adr]])
