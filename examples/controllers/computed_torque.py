"""Slave computed-torque tracking (thesis §7.2: "tracking control instead of the single
joint PD"), on the arm's own model.

``tau = M(q) (Kp (q_d - q) + Kd (v_d - v)) + h(q, v) + b v``: the joint target ``q_d`` and
its rate ``v_d`` from the pose command (analytic IK, as ``joint_pd``; the rate by a
differenced, 5 ms low-passed target: an estimate, enough to smooth the 1 ms steps of a
quantised master), the measured rate ``v`` as ``joint_pd``'s; the mass matrix ``M``, the
Coriolis and gravity terms ``h`` (``mj_rne``) and the joints' viscous damping ``b`` from a
private MuJoCo model of the arm (models/crs_a465.xml), never the simulation's state.  The
decoupled error then obeys ``e'' + Kd e' + Kp e = 0`` per joint: Kp = w^2, Kd = 2 zeta w
with the built-in's w = 80 rad/s, zeta = 0.7 (1/s^2, 1/s).  No target acceleration is fed
forward (a second difference of 1 ms set-points is noise).
"""

from __future__ import annotations

import mujoco
import numpy as np

from .joint_pd import DT, OMEGA, ZETA
from .joint_pd import Controller as JointPD

TAU_V = 0.005  # s, the target rate's low-pass (an estimate, see above)


class Controller(JointPD):
    """``step(t, T_cmd, q, ft) -> tau`` (6,: N m); see the module docstring."""

    def __init__(self) -> None:
        super().__init__()
        self.q_d_prev, self.v_d = None, np.zeros(6)
        self.M = np.zeros((6, 6))

    def step(self, t: float, T_cmd: np.ndarray, q: np.ndarray, ft: np.ndarray) -> np.ndarray:
        q_d, v = self.target(T_cmd, q).copy(), self.velocity(q)
        if self.q_d_prev is not None:
            self.v_d = (TAU_V * self.v_d + q_d - self.q_d_prev) / (TAU_V + DT)
        self.q_d_prev = q_d
        m, d = self.model, self.data
        d.qpos[:], d.qvel[:] = q, v
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_makeM(m, d)  # the joint-space inertia, armature included
        mujoco.mj_fullM(m, d, self.M)
        mujoco.mj_comVel(m, d)  # the bodies' velocities, for the Coriolis terms
        h = np.zeros(6)
        mujoco.mj_rne(m, d, 0, h)  # Coriolis, centrifugal and gravity at (q, v)
        a = OMEGA**2 * (q_d - q) + 2.0 * ZETA * OMEGA * (self.v_d - v)
        tau = self.M @ a + h + m.dof_damping * v
        return np.clip(tau, self.lo, self.hi)
