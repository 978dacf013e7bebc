"""Slave joint PD with gravity compensation, from scratch (the thesis's (5.53) structure).

``tau = Kp (q_d - q) - Kd v + g(q)``: ``q_d`` the pose command through the arm's analytic
inverse kinematics (``twin.kinematics.CrsA465``: the eight solutions, the one nearest the
last target within the joint limits), ``v`` the measured angles' derivative through a
first-order low-pass (backward Euler, 2 ms), ``g`` gravity at the measured angles from a
private MuJoCo model of the arm (models/crs_a465.xml, ``mj_rne`` at zero velocity: the
arm's own mass model, never the simulation's state).  Gains as the built-in PD's design
(docs/teleop.md): Kp = I w^2, Kd = 2 zeta I w on the model's joint inertias at the ready
pose, w = 80 rad/s, zeta = 0.7.  Torques clipped to the model's actuator ranges.
"""

from __future__ import annotations

import mujoco
import numpy as np

from twin.controllers.slave import MODEL_INERTIA
from twin.kinematics import CrsA465
from twin.sim.models import load_model, model_path

DT = 0.001  # s, the twin's control period
TAU_F = 0.002  # s, the derivative's low-pass (the built-in's)
OMEGA, ZETA = 80.0, 0.7  # rad/s and damping ratio of the built-in design


class Controller:
    """``step(t, T_cmd, q, ft) -> tau`` (6,: N m); see the module docstring."""

    def __init__(self) -> None:
        self.arm = CrsA465()
        self.model = load_model(model_path("crs_a465"))
        self.data = mujoco.MjData(self.model)
        self.kp = MODEL_INERTIA * OMEGA**2
        self.kd = 2.0 * ZETA * MODEL_INERTIA * OMEGA
        self.lo, self.hi = self.model.actuator_ctrlrange.T
        self.q_d = self.q_prev = None
        self.v = np.zeros(6)

    def target(self, T_cmd: np.ndarray, q: np.ndarray) -> np.ndarray:
        """The in-limit IK solution nearest the last target (kept if none is reachable)."""
        last = q if self.q_d is None else self.q_d
        sol = self.arm.select(self.arm.inverse(T_cmd), last)
        if np.all(np.isfinite(sol)):
            self.q_d = sol
        elif self.q_d is None:
            self.q_d = q.copy()
        return self.q_d

    def velocity(self, q: np.ndarray) -> np.ndarray:
        if self.q_prev is not None:
            self.v = (TAU_F * self.v + q - self.q_prev) / (TAU_F + DT)
        self.q_prev = q
        return self.v

    def gravity(self, q: np.ndarray) -> np.ndarray:
        d = self.data
        d.qpos[:], d.qvel[:] = q, 0.0
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_comPos(self.model, d)
        out = np.zeros(6)
        mujoco.mj_rne(self.model, d, 0, out)  # flg_acc = 0: the bias, gravity at rest
        return out

    def step(self, t: float, T_cmd: np.ndarray, q: np.ndarray, ft: np.ndarray) -> np.ndarray:
        q_d, v = self.target(T_cmd, q), self.velocity(q)
        tau = self.kp * (q_d - q) - self.kd * v + self.gravity(q)
        return np.clip(tau, self.lo, self.hi)
