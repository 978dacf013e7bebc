"""The simulated operator: a hand (mass-spring-damper) pulling the stylus along a script.

The hand's mass rides on the stylus (a jointless body ``hand`` added at the ``handle`` site
when the scene is composed with ``hand_mass > 0``); its grip is a spring-damper between the
scripted hand pose and the handle, applied to the stylus body each physics step.  The
operator therefore feels the rendered force through the physics: the motors' torques move
the stylus, which stretches the grip.

Impedance values are estimates in the range reported for a human hand-arm holding a stylus
or pen-like handle: translational stiffness 100-1000 N/m and damping 2-20 N s/m, effective
hand mass 0.2-1 kg (e.g. Hogan, "Controlling impedance at the man/machine interface", 1989;
Kuchenbecker, Park and Niemeyer, "Characterizing the human wrist for improved haptic
interaction", 2003, report wrist stiffness of order 0.1-1 N m/rad).  Defaults: 400 N/m,
8 N s/m, 0.5 N m/rad, 0.02 N m s/rad, 0.3 kg.

Kernel ``operator_apply(fn, m_addr, d_addr, prm, ints, site_xpos, site_xmat, xipos, xfrc,
body_mass, body_inertia, active, T_hand, twist, sc, wrench_B)``: the grip wrench of one tick
into ``xfrc_applied`` of the stylus body (after kinematics are current).  ``prm`` = [K, D,
K_rot, D_rot, hand mass, gravity (3)]; ``ints`` = [stylus body, hand body (-1: none), master
base site, stylus site, tool body, tool site, slave base site, handle site] (the loop's
index array); ``sc`` = (vel (6,), quat (4,), rotvec (3,), R_goal R^T (9,)) scratch.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from twin._jit import njit
from twin._types import FloatArray, IntArray
from twin.kinematics._mat3 import mat3_mul, mat3_mul_bt, mat3_vec, mat3t_vec, mat_view

from ._mjc import F_MAT2QUAT, F_OBJECT_VELOCITY, F_QUAT2VEL, MJ, ccall
from .master import MasterSim

_MJOBJ_SITE = 6  # mujoco.mjtObj.mjOBJ_SITE


@dataclass
class Grip:
    stiffness: float = 400.0  # N/m
    damping: float = 8.0  # N s/m
    rot_stiffness: float = 0.5  # N m/rad
    rot_damping: float = 0.02  # N m s/rad
    hand_mass: float = 0.3  # kg

    def validate(self) -> None:
        for name in ("stiffness", "damping", "rot_stiffness", "rot_damping", "hand_mass"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"{name}: must be a finite value >= 0, got {v}")


#: A script: t (s) -> (T_B_hand (4, 4) in the master base frame, twist [v; w] in {B}), or
#: None when the hand is off the stylus.
Script = Callable[[float], tuple[FloatArray, FloatArray] | None]


def operator_scratch() -> tuple:
    """The work arrays of :func:`operator_apply`, allocated once (not each tick): the
    handle's velocity (6), a quaternion (4), a rotation vector (3), R_goal R^T (9), R_goal
    (3, 3) and five 3-vectors (goal position, hand velocity and rate, grip force and
    moment)."""
    return (np.zeros(6), np.zeros(4), np.zeros(3), np.zeros(9), np.zeros((3, 3)),
            np.zeros((5, 3)))


@njit
def operator_apply(fn, m_addr, d_addr, prm, ints, site_xpos, site_xmat, xipos, xfrc,
                   body_mass, body_inertia, active, T_hand, twist, sc, wrench_B):
    # Products written out (twin.kinematics._mat3), associated as in the class doc's equations.
    body, hand, sb, handle = ints[0], ints[1], ints[2], ints[7]
    for i in range(6):
        xfrc[body, i] = 0.0
    if not active:  # the hand has left the stylus: its mass goes with it
        wrench_B[:] = 0.0
        if hand >= 0 and body_mass[hand] > 0:
            body_mass[hand] = 0.0
            body_inertia[hand, :] = 0.0
        return
    vel, quat, rv, RR, R_goal, v3 = sc
    p_goal, v_hand, w_hand, f, m = v3[0], v3[1], v3[2], v3[3], v3[4]
    ccall(fn[F_OBJECT_VELOCITY], (m_addr, d_addr, _MJOBJ_SITE, handle, vel.ctypes.data, 0))
    Rb = mat_view(site_xmat[sb], 0, 3, 3)  # {B} in the world
    R = mat_view(site_xmat[handle], 0, 3, 3)
    p = site_xpos[handle]
    mat3_vec(Rb, T_hand[:3, 3], p_goal)
    for i in range(3):
        p_goal[i] += site_xpos[sb, i]
    mat3_mul(Rb, T_hand, R_goal)  # (T_hand's rotation block)
    mat3_vec(Rb, twist[:3], v_hand)
    mat3_vec(Rb, twist[3:], w_hand)
    for i in range(3):
        # The arm carries the hand's own weight; the grip spring only transmits the rest.
        f[i] = (prm[0] * (p_goal[i] - p[i]) + prm[1] * (v_hand[i] - vel[3 + i])
                - prm[4] * prm[5 + i])
    # rotation vector of R_goal R^T (MuJoCo's C routines)
    mat3_mul_bt(R_goal, R, mat_view(RR, 0, 3, 3))
    ccall(fn[F_MAT2QUAT], (quat.ctypes.data, RR.ctypes.data))
    ccall(fn[F_QUAT2VEL], (rv.ctypes.data, quat.ctypes.data, 1.0))
    for i in range(3):
        m[i] = prm[2] * rv[i] + prm[3] * (w_hand[i] - vel[i])
    r0 = p[0] - xipos[body, 0]
    r1 = p[1] - xipos[body, 1]
    r2 = p[2] - xipos[body, 2]
    for i in range(3):
        xfrc[body, i] = f[i]
    xfrc[body, 3] = m[0] + (r1 * f[2] - r2 * f[1])
    xfrc[body, 4] = m[1] + (r2 * f[0] - r0 * f[2])
    xfrc[body, 5] = m[2] + (r0 * f[1] - r1 * f[0])
    mat3t_vec(Rb, f, wrench_B[:3])
    mat3t_vec(Rb, m, wrench_B[3:])


class Operator:
    """Applies the grip wrench of a scripted hand to the master's stylus."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, master: MasterSim,
                 script: Script, grip: Grip | None = None) -> None:
        self.model, self.data, self.master = model, data, master
        self.grip = Grip() if grip is None else grip
        self.grip.validate()
        self.script = script
        self.body = master.body_stylus
        self.hand_body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "operator_hand")
        #: The kernel's work arrays (:func:`operator_scratch`), shared with the loop.
        self.kernel_scratch = operator_scratch()
        self.fn = np.array(MJ.table(), dtype=np.uint64)
        self.wrench_B = np.zeros(6)  # the last grip wrench on the stylus, in {B} (N, N m)

    def kernel_params(self) -> FloatArray:
        g = self.grip
        return np.concatenate([[g.stiffness, g.damping, g.rot_stiffness, g.rot_damping,
                                g.hand_mass], np.asarray(self.model.opt.gravity, float)])

    def kernel_ints(self) -> IntArray:
        """The index array of the kernel (the loop's layout, see the module docstring)."""
        ms = self.master
        return np.array([self.body, self.hand_body, ms.site_base, ms.site_stylus, -1, -1, -1,
                         ms.site_handle], dtype=np.int64)

    def apply(self, t: float) -> None:
        """Set ``xfrc_applied`` of the stylus for time ``t`` (after kinematics are current)."""
        m, d = self.model, self.data
        target = self.script(t)
        T_hand, twist = (np.eye(4), np.zeros(6)) if target is None else target
        operator_apply(self.fn, np.uint64(m._address), np.uint64(d._address),
                       self.kernel_params(), self.kernel_ints(), d.site_xpos, d.site_xmat,
                       d.xipos, d.xfrc_applied, m.body_mass, m.body_inertia,
                       target is not None, np.ascontiguousarray(T_hand, dtype=float),
                       np.ascontiguousarray(twist, dtype=float), self.kernel_scratch, self.wrench_B)
