"""Binding of the simulated master to the analytic frames of ``twin.kinematics.HapticMaster``.

Names are resolved once into index arrays (no look-ups per step).  Angles are those of the
kinematic core: each motor hinge's ``qpos`` is the analytic motor angle A1..A7, and poses are
returned in the master base frame {B} (site ``base``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import mujoco
import numpy as np

from twin._types import ArrayLike, FloatArray, IntArray
from twin.kinematics import HapticMaster

from .master_model import ACTUATORS, MOTOR_JOINTS
from .models import element_id

PASSIVE_JOINTS = ("top_elbow2_joint", "top_elbow1_joint", "bottom_elbow2_joint",
                  "bottom_elbow1_joint", "wrist5_joint", "wrist6_joint")
EQUALITIES = ("top_pin", "bottom_pin", "stylus_ball")

#: Element ids (a list or an int array).
Ids = Sequence[int] | IntArray


def site_pose(data: mujoco.MjData, site: int) -> FloatArray:
    """World pose (4, 4) of a site."""
    T = np.eye(4)
    T[:3, :3] = data.site_xmat[site].reshape(3, 3)
    T[:3, 3] = data.site_xpos[site]
    return T


def equality_violation(model: mujoco.MjModel, data: mujoco.MjData, eq_ids: Ids) -> FloatArray:
    """Norm of the residual of each equality constraint (m for a connect), from efc_pos."""
    n = 3 * len(eq_ids)
    # Fast path (the 1 kHz loop): MuJoCo puts equality rows first, in equality order, and a
    # connect has three; use that layout when it is the one present.
    if data.nefc >= n and data.efc_id[:n].tolist() == np.repeat(eq_ids, 3).tolist() and all(
            t == mujoco.mjtConstraint.mjCNSTR_EQUALITY for t in data.efc_type[:n].tolist()) and all(
            model.eq_type[e] == mujoco.mjtEq.mjEQ_CONNECT for e in eq_ids):
        p = data.efc_pos[:n].tolist()
        return np.array([math.sqrt(p[i] * p[i] + p[i + 1] * p[i + 1] + p[i + 2] * p[i + 2])
                         for i in range(0, n, 3)])
    rows = data.efc_type[: data.nefc] == mujoco.mjtConstraint.mjCNSTR_EQUALITY
    ids = data.efc_id[: data.nefc]
    pos = data.efc_pos[: data.nefc]
    return np.array([math.sqrt(float(np.sum(pos[rows & (ids == e)] ** 2))) for e in eq_ids])


def constraint_jacobian(model: mujoco.MjModel, data: mujoco.MjData, eq_ids: Ids) -> FloatArray:
    """Dense Jacobian (rows, nv) of the given equality constraints (after mj_forward)."""
    rows = np.where((data.efc_type[: data.nefc] == mujoco.mjtConstraint.mjCNSTR_EQUALITY)
                    & np.isin(data.efc_id[: data.nefc], eq_ids))[0]
    if mujoco.mj_isSparse(model):
        J = np.zeros((data.nefc, model.nv))
        mujoco.mju_sparse2dense(J, data.efc_J, data.efc_J_rownnz, data.efc_J_rowadr,
                                data.efc_J_colind)
    else:
        J = data.efc_J.reshape(data.nefc, model.nv)
    return J[rows]


def admissible_basis(model: mujoco.MjModel, data: mujoco.MjData, eq_ids: Ids,
                     tol: float = 1e-9) -> FloatArray:
    """Orthonormal basis (nv, k) of the joint velocities that keep the loops closed."""
    G = constraint_jacobian(model, data, eq_ids)
    _, s, vt = np.linalg.svd(G)
    rank = int(np.sum(s > tol * max(1.0, s[0] if s.size else 1.0)))
    return vt[rank:].T


def loop_holding_torques(model: mujoco.MjModel, data: mujoco.MjData, eq_ids: Ids | None = None,
                         dofs: Ids | None = None) -> FloatArray:
    """Minimum-norm motor torques holding the closed-loop mechanism still against
    ``qfrc_bias`` (gravity at zero velocity): N^T S tau = N^T qfrc_bias, N spanning the
    admissible velocities.  Defaults: the master's three loops and its seven motor dofs."""
    if eq_ids is None:
        eq_ids = [element_id(model, "equality", e) for e in EQUALITIES]
    if dofs is None:
        dofs = [model.jnt_dofadr[element_id(model, "joint", j)] for j in MOTOR_JOINTS]
    mujoco.mj_forward(model, data)
    N = admissible_basis(model, data, eq_ids)
    S = np.zeros((model.nv, len(dofs)))
    S[dofs, np.arange(len(dofs))] = 1.0
    return np.linalg.pinv(N.T @ S) @ (N.T @ data.qfrc_bias)


class MasterSim:
    """The master inside a MuJoCo model, seen in the frames of the kinematic core.

    Args:
        model, data: a compiled model holding the master (alone or in a scene).
        prefix: name prefix of the master's elements in a composed scene ("" alone).
        kinematics: the analytic master whose geometry the model was built from.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, prefix: str = "",
                 kinematics: HapticMaster | None = None) -> None:
        self.model, self.data, self.prefix = model, data, prefix
        self.kin = HapticMaster() if kinematics is None else kinematics
        src = f"master model (prefix {prefix!r})"

        def jid(name: str) -> int:
            return element_id(model, "joint", prefix + name, src)

        self.motor_joints = np.array([jid(j) for j in MOTOR_JOINTS])
        self.motor_qpos = model.jnt_qposadr[self.motor_joints]
        self.motor_dof = model.jnt_dofadr[self.motor_joints]
        self.passive_qpos = model.jnt_qposadr[[jid(j) for j in PASSIVE_JOINTS]]
        self.actuators = np.array([element_id(model, "actuator", prefix + a, src)
                                   for a in ACTUATORS])
        self.eq_ids = np.array([element_id(model, "equality", prefix + e, src)
                                for e in EQUALITIES])
        eqs = [int(e) for e in self.eq_ids]
        self._eq_rows = [e for e in eqs for _ in range(3)] if eqs == list(range(3)) else None
        self.site_base = element_id(model, "site", prefix + "base", src)
        self.site_stylus = element_id(model, "site", prefix + "stylus", src)
        self.site_handle = element_id(model, "site", prefix + "handle", src)
        self.body_stylus = element_id(model, "body", prefix + "stylus", src)

    # -- state --------------------------------------------------------------------------------
    def passive_angles(self, q: ArrayLike) -> FloatArray:
        """Passive joint angles closing all three loops for consistent motor angles ``q``:
        the distal links' relative angles (theta3 of (3.133) and its l4 twin) and the wrist's
        theta5, theta6."""
        kin, fb = self.kin, self.kin.fivebar
        q = np.asarray(q, float)
        out = []
        for qk in (q[0:3], q[3:6]):
            o2, o4 = fb.elbows(qk)
            tip = fb.forward(qk)
            u = np.array([0.0, math.cos(qk[0]), math.sin(qk[0])])
            for elbow, q_sh in ((o2, qk[2]), (o4, qk[1])):
                d = tip - elbow
                out.append(math.atan2(float(d @ u), float(d[0])) - q_sh)
        out.extend(kin.wrist_angles(q)[1:])
        return np.array(out)

    def set_motor_angles(self, q: ArrayLike) -> None:
        """Put the master at motor angles ``q`` (A1..A7, rad) with the loops closed and at
        rest, then run ``mj_forward``."""
        d = self.data
        d.qpos[self.motor_qpos] = q
        d.qpos[self.passive_qpos] = self.passive_angles(q)
        d.qvel[self.model.jnt_dofadr[self.motor_joints]] = 0.0
        d.qvel[:] = 0.0
        mujoco.mj_forward(self.model, d)

    def motor_angles(self) -> FloatArray:
        return self.data.qpos[self.motor_qpos].copy()

    def T_world_base(self) -> FloatArray:
        return site_pose(self.data, self.site_base)

    def stylus_pose(self) -> FloatArray:
        """``T_B_6``: the simulated stylus frame {6} (site ``stylus``) in {B}."""
        Tb = self.T_world_base()
        Ts = site_pose(self.data, self.site_stylus)
        Rb = Tb[:3, :3]
        T = np.eye(4)
        T[:3, :3] = Rb.T @ Ts[:3, :3]
        T[:3, 3] = Rb.T @ (Ts[:3, 3] - Tb[:3, 3])
        return T

    def closure_violation(self) -> FloatArray:
        """Residual (m) of the top pin, bottom pin and stylus ball joint."""
        d = self.data
        # Fast path: the nine connect rows first, in equality order (MuJoCo's layout when the
        # scene has no other equality constraint); else the general search.
        if d.nefc >= 9 and d.efc_id[:9].tolist() == self._eq_rows:
            p = d.efc_pos[:9].tolist()
            return np.array([math.sqrt(p[i] * p[i] + p[i + 1] * p[i + 1] + p[i + 2] * p[i + 2])
                             for i in (0, 3, 6)])
        return equality_violation(self.model, d, self.eq_ids)

    def stylus_twist(self, qdot_motors: ArrayLike) -> FloatArray:
        """[v; w] of O6 in {B} produced by motor rates ``qdot_motors`` with the loops
        closed: the passive rates are the admissible velocity nearest in the motor
        components (exact when the motor rates are admissible, as for J @ twist)."""
        m, d = self.model, self.data
        N = admissible_basis(m, d, self.eq_ids)
        coeff, *_ = np.linalg.lstsq(N[self.motor_dof], qdot_motors, rcond=None)
        qdot = N @ coeff
        jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        mujoco.mj_jacSite(m, d, jacp, jacr, self.site_stylus)
        Rb = self.T_world_base()[:3, :3]
        return np.concatenate([Rb.T @ (jacp @ qdot), Rb.T @ (jacr @ qdot)])
