"""Gravity models for the controllers, computed from the robots' mass model, never from the
simulation state.

A controller may know its robot's mass model, as a real one does from identification or
CAD; it must not read the simulator's state.  These models evaluate gravity torques at the
angles the controller *measured*, on a private ``MjData`` of the scene's own ``MjModel`` (no
second model): the measured angles go into its ``qpos``, ``qvel`` stays zero, and
``mj_kinematics`` + ``mj_comPos`` + ``mj_rne`` give the generalised gravity forces (the bias
``qfrc_bias`` at zero velocity).  The kernels call MuJoCo's C functions (twin.sim._mjc), so
the compiled loop and the Python classes share them.

Kernels:

* ``slave_gravity(fn, gsd, q, tau)``: ``gsd`` = (model address, scratch data address,
  scratch qpos view, slave qpos addresses (6,), slave dof addresses (6,), result (nv,));
  writes the six joint torques (N m) holding the arm (tool included) at ``q``.
* ``master_gravity(fn, mgd, geom, q, tau)``: the master's seven motor torques (N m) holding
  its closed loops still at consistent motor angles ``q`` (A1..A7): the passive angles
  closing the loops come from the analytic kinematics, the bias forces ``g`` from
  ``mj_rne`` and the three connects' Jacobian ``G`` (over the master's 13 dofs) from
  ``mj_jac`` at their anchors; with ``N`` an orthonormal basis of G's null space (the
  admissible rates, by SVD) and ``S`` the motor columns, ``N^T S tau = N^T g``, solved in
  the minimum-norm sense by the pseudo-inverse (at home the passive columns alone are rank
  deficient, so no smaller solve serves).  The operator's hand body, if any, is taken out
  of the mass model for the evaluation: the counterbalance models the device alone.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from twin._jit import njit
from twin._types import ArrayLike, FloatArray
from twin.kinematics._master_kernels import fivebar_elbows, fivebar_forward, master_wrist_angles

from ._mjc import F_COMPOS, F_JAC, F_KINEMATICS, F_RNE, MJ, ccall
from .master import MasterSim
from .models import load_model, model_path
from .slave import SlaveSim


@njit
def slave_gravity(fn, gsd, q, tau):
    m_addr, d_addr, qpos, q_adr, dof_adr, res = gsd
    for i in range(6):
        qpos[q_adr[i]] = q[i]
    ccall(fn[F_KINEMATICS], (m_addr, d_addr))
    ccall(fn[F_COMPOS], (m_addr, d_addr))
    ccall(fn[F_RNE], (m_addr, d_addr, 0, res.ctypes.data))  # flg_acc = 0: bias forces
    for i in range(6):
        tau[i] = res[dof_adr[i]]


@njit
def master_passive_angles(geom, q, out):
    """Passive angles (6,) closing the loops at motor angles q: the distal links' relative
    angles of the top and bottom five-bars (elbow2 on l2, elbow1 on l5), then the wrist's
    theta5, theta6 (twin.sim.master.PASSIVE_JOINTS order)."""
    o2, o4, tip, w = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    u, d = np.zeros(3), np.empty(3)
    for k in range(2):
        qk = np.ascontiguousarray(q[3 * k:3 * k + 3])
        fivebar_elbows(geom, qk, o2, o4)
        fivebar_forward(geom, qk, tip)
        u[1], u[2] = math.cos(qk[0]), math.sin(qk[0])
        for j in range(2):
            e, q_sh = (o2, qk[2]) if j == 0 else (o4, qk[1])
            for i in range(3):
                d[i] = tip[i] - e[i]
            out[2 * k + j] = math.atan2(np.dot(d, u), d[0]) - q_sh
    master_wrist_angles(geom, q, w)
    out[4] = w[1]
    out[5] = w[2]


@njit
def master_gravity(fn, mgd, geom, q, tau):
    (m_addr, d_addr, qpos, xpos, xmat, m_qpos, p_qpos, dofs, motor_col, eq_body, eq_data,
     hand, body_mass, body_inertia, res, jac1, jac2, point, G, passive) = mgd
    master_passive_angles(geom, q, passive)
    for i in range(7):
        qpos[m_qpos[i]] = q[i]
    for i in range(6):
        qpos[p_qpos[i]] = passive[i]
    mass, inertia = 0.0, np.zeros(3)
    if hand >= 0:
        mass = body_mass[hand]
        inertia[:] = body_inertia[hand]
        body_mass[hand] = 0.0
        body_inertia[hand, :] = 0.0
    ccall(fn[F_KINEMATICS], (m_addr, d_addr))
    ccall(fn[F_COMPOS], (m_addr, d_addr))
    ccall(fn[F_RNE], (m_addr, d_addr, 0, res.ctypes.data))
    if hand >= 0:
        body_mass[hand] = mass
        body_inertia[hand, :] = inertia
    nv = res.size
    for e in range(eq_body.shape[0]):
        for side in range(2):
            b = eq_body[e, side]
            for i in range(3):
                point[i] = (xpos[b, i] + xmat[b, 3 * i] * eq_data[e, 3 * side]
                            + xmat[b, 3 * i + 1] * eq_data[e, 3 * side + 1]
                            + xmat[b, 3 * i + 2] * eq_data[e, 3 * side + 2])
            jac = jac1 if side == 0 else jac2
            ccall(fn[F_JAC], (m_addr, d_addr, jac.ctypes.data, 0, point.ctypes.data, b))
        for i in range(3):
            for c in range(dofs.size):
                G[3 * e + i, c] = jac1[i * nv + dofs[c]] - jac2[i * nv + dofs[c]]
    for v in G.flat:  # a non-finite reading: no counterbalance (numba's SVD would raise)
        if not math.isfinite(v):
            tau[:] = math.nan
            return
    for c in range(dofs.size):
        if not math.isfinite(res[dofs[c]]):
            tau[:] = math.nan
            return
    # N: orthonormal basis of the admissible rates (null space of G), as admissible_basis()
    _, sv, vt = np.linalg.svd(G)
    top = sv[0] if sv.size and sv[0] > 1.0 else 1.0
    rank = 0
    for v in sv:
        if v > 1e-9 * top:
            rank += 1
    N = np.ascontiguousarray(vt[rank:].T)
    NtS = np.ascontiguousarray(N[motor_col])  # = N^T S transposed: rows the motor dofs
    g = np.empty(dofs.size)
    for c in range(dofs.size):
        g[c] = res[dofs[c]]
    out = np.dot(np.linalg.pinv(np.ascontiguousarray(NtS.T)), np.dot(N.T, g))
    for i in range(7):
        tau[i] = out[i]


class SlaveGravity:
    """Joint torques (N m) holding the CRS A465 (tool included) against gravity at q.

    Args:
        model: the model holding the arm (default: models/crs_a465.xml alone); pass the
            scene's model to use its own mass model.
        prefix: the arm's name prefix in ``model``.
    """

    def __init__(self, model: mujoco.MjModel | None = None, prefix: str = "") -> None:
        self.model = load_model(model_path("crs_a465")) if model is None else model
        self.data = mujoco.MjData(self.model)
        self.sim = SlaveSim(self.model, self.data, prefix)
        self.fn = np.array(MJ.table(), dtype=np.uint64)
        self.kernel_data = (np.uint64(self.model._address), np.uint64(self.data._address),
                            self.data.qpos, np.ascontiguousarray(self.sim.qpos_adr),
                            np.ascontiguousarray(self.sim.dof_adr), np.zeros(self.model.nv))

    def __call__(self, q: ArrayLike) -> FloatArray:
        tau = np.empty(6)
        slave_gravity(self.fn, self.kernel_data, np.ascontiguousarray(q, dtype=float), tau)
        return tau


class MasterGravity:
    """Minimum-norm motor torques (N m) holding the master's closed loops against gravity
    at consistent motor angles q: the active counterbalance of §6.2.2 (of the device alone:
    the operator's arm carries the hand).

    Args:
        model: the model holding the master (default: models/haptic6dof.xml alone); pass
            the scene's model to use its own mass model.
        prefix: the master's name prefix in ``model``.
    """

    def __init__(self, model: mujoco.MjModel | None = None, prefix: str = "") -> None:
        self.model = load_model(model_path("haptic6dof")) if model is None else model
        self.data = mujoco.MjData(self.model)
        self.sim = sim = MasterSim(self.model, self.data, prefix)
        m, d = self.model, self.data
        i64 = np.int64
        hand = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "operator_hand")
        eq = np.asarray(sim.eq_ids, dtype=i64)
        passive_joints = [int(np.where(m.jnt_qposadr == a)[0][0]) for a in sim.passive_qpos]
        p_dof = m.jnt_dofadr[passive_joints]
        dofs = np.sort(np.r_[sim.motor_dof, p_dof]).astype(i64)  # the master's 13 dofs
        motor_col = np.array([int(np.where(dofs == v)[0][0]) for v in sim.motor_dof], i64)
        self.fn = np.array(MJ.table(), dtype=np.uint64)
        self.kernel_data = (
            np.uint64(m._address), np.uint64(d._address), d.qpos, d.xpos, d.xmat,
            np.ascontiguousarray(sim.motor_qpos, dtype=i64),
            np.ascontiguousarray(sim.passive_qpos, dtype=i64), dofs, motor_col,
            np.ascontiguousarray(np.stack([m.eq_obj1id[eq], m.eq_obj2id[eq]], 1), dtype=i64),
            np.ascontiguousarray(m.eq_data[eq, :6]), int(hand), m.body_mass, m.body_inertia,
            np.zeros(m.nv), np.zeros(3 * m.nv), np.zeros(3 * m.nv), np.zeros(3),
            np.zeros((3 * len(eq), len(dofs))), np.zeros(6))
        self.geometry = sim.kin.kernel_geometry

    def __call__(self, q: ArrayLike) -> FloatArray:
        tau = np.empty(7)
        master_gravity(self.fn, self.kernel_data, self.geometry,
                       np.ascontiguousarray(q, dtype=float), tau)
        return tau
