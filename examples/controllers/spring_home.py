"""Master renderer: the slave's wrench as the built-in renders it, plus a virtual spring
pulling the stylus to its home pose, and the active counterbalance.

counts -> angles (the encoders' own resolution, ``twin.hardware.EncoderBank.master``) ->
stylus pose (the analytic kinematics, ``twin.kinematics.HapticMaster.forward``) ->
``w = s * wrench + [-k (p - p_home) - c v; 0]`` at the stylus in {B} -> motor torques
``J^+T w`` (``joint_torques``) + gravity (``twin.sim.gravity.MasterGravity`` on a private
model of the device) -> the whole vector scaled within what each motor can deliver ->
currents ``tau / Kt`` (A).  ``v`` is the stylus speed, differenced and 5 ms low-passed.
"""

from __future__ import annotations

import numpy as np

from twin.controllers.master import limit_by_scaling
from twin.hardware import DriveBank, EncoderBank, MotorBank
from twin.kinematics import HapticMaster
from twin.sim.gravity import MasterGravity

DT = 0.001  # s, the twin's control period
FORCE_SCALE = 1.5 / 65.0  # the built-in's rendering of the 65 N sensor range (§6.2.2)
K_SPRING = 60.0  # N/m: 1.2 N at 20 mm, within the 1.5 N rendering range (our choice)
C_DAMP = 2.0  # N s/m: damps the spring with the 0.3 kg hand (our choice, an estimate)
TAU_V = 0.005  # s, the speed's low-pass (an estimate)


class Controller:
    """``step(t, counts, wrench) -> currents`` (7,: A); see the module docstring."""

    def __init__(self) -> None:
        self.enc, self.kin, self.grav = EncoderBank.master(), HapticMaster(), MasterGravity()
        motors = MotorBank.master()
        self.kt = motors.kt
        self.limit = np.minimum(motors.stall_torque, motors.kt * DriveBank.master().max_current)
        self.p_home = self.kin.home_pose[:3, 3].copy()
        self.p_prev, self.v = None, np.zeros(3)

    def step(self, t: float, counts: np.ndarray, wrench: np.ndarray) -> np.ndarray:
        if not np.all(np.isfinite(counts)):
            return np.zeros(7)  # no reading: nothing to render (the watchdog trips anyway)
        q = self.enc.decode(counts)
        p = self.kin.forward(q)[:3, 3]
        if self.p_prev is not None:
            self.v = (TAU_V * self.v + p - self.p_prev) / (TAU_V + DT)
        self.p_prev = p
        w = FORCE_SCALE * wrench
        w[:3] += -K_SPRING * (p - self.p_home) - C_DAMP * self.v
        tau, _ = limit_by_scaling(self.kin.joint_torques(q, w) + self.grav(q), self.limit)
        return tau / self.kt
