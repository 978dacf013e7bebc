"""Gravity models for the controllers, computed from the robots' mass model, never from the
simulation state.

A controller may know its robot's mass model, as a real one does from identification or
CAD; it must not read the simulator's state.  These models evaluate gravity torques at the
angles the controller *measured*, from the scene's own ``MjModel`` (no second model): its
bodies' frames, hinges, masses and centres of mass.

Kernels:

* ``slave_gravity(fn, gsd, q, tau)``: the six joint torques (N m) holding the arm (tool
  included) at ``q``, the bias ``qfrc_bias`` at zero velocity, by the arm's own chain
  (``gsd`` from ``_chain``: its 8 bodies copied out of the model, placed as
  ``mj_kinematics`` places them, then the gravity moment of each hinge's subtree; within
  2e-15 of ``mj_rne`` on the scene, measured; the test allows 1e-13).  ``fn`` is unused,
  kept so that both gravity kernels are called alike.  0.47 us against 4.6 us for ``mj_kinematics``
  + ``mj_comPos`` + ``mj_rne`` on a private MjData, which place every body of the scene.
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
    """The torques (N m) holding the arm's six hinges at ``q`` against gravity: the
    generalised gravity force of the arm's bodies, negated (``qfrc_bias`` at zero velocity,
    as ``mj_rne`` gives it), from the scene's own mass model (``SlaveGravity`` copies the
    bodies' frames, hinges, masses and centres of mass out of the MjModel).  The arm's
    bodies only: MuJoCo's kinematics would place every body of the scene (25) for the six
    the arm has.  Per body k, parent first: ``R_k = R_parent Rl_k``, ``p_k = p_parent +
    R_parent pos_k``; a hinge turns the body about its axis through its anchor by
    ``q - qpos0`` (as mj_kinematics does); then ``tau_j = -a_j . ((S_j - M_j x_j) x g)``
    with ``M_j``, ``S_j`` the mass and the first moment of the bodies the hinge carries,
    ``x_j`` its anchor and ``a_j`` its axis in the world (test: against mj_rne)."""
    (parent, Rl, pos, jnt, jaxis, jpos, qpos0, mass, ipos, R0, p0, g, R, p, com, anchor,
     axis, M, S) = gsd
    nb = parent.size
    for k in range(nb):
        par = parent[k]
        for i in range(3):
            for c in range(3):
                acc = 0.0
                for e in range(3):
                    acc += (R0[i, e] if par < 0 else R[par, i, e]) * Rl[k, e, c]
                R[k, i, c] = acc
            acc = p0[i] if par < 0 else p[par, i]
            for e in range(3):
                acc += (R0[i, e] if par < 0 else R[par, i, e]) * pos[k, e]
            p[k, i] = acc
        j = jnt[k]
        if j >= 0:
            # world anchor and axis, then the body turned about the local axis by the angle
            x, y, z = jaxis[k, 0], jaxis[k, 1], jaxis[k, 2]
            for i in range(3):
                anchor[j, i] = p[k, i] + R[k, i, 0] * jpos[k, 0] + R[k, i, 1] * jpos[k, 1] \
                    + R[k, i, 2] * jpos[k, 2]
                axis[j, i] = R[k, i, 0] * x + R[k, i, 1] * y + R[k, i, 2] * z
            th = q[j] - qpos0[j]
            cth, sth = math.cos(th), math.sin(th)
            v = 1.0 - cth
            # Rodrigues: the hinge's rotation in the body's own frame
            r00, r01, r02 = cth + x * x * v, x * y * v - z * sth, x * z * v + y * sth
            r10, r11, r12 = y * x * v + z * sth, cth + y * y * v, y * z * v - x * sth
            r20, r21, r22 = z * x * v - y * sth, z * y * v + x * sth, cth + z * z * v
            for i in range(3):
                a0, a1, a2 = R[k, i, 0], R[k, i, 1], R[k, i, 2]
                R[k, i, 0] = a0 * r00 + a1 * r10 + a2 * r20
                R[k, i, 1] = a0 * r01 + a1 * r11 + a2 * r21
                R[k, i, 2] = a0 * r02 + a1 * r12 + a2 * r22
            for i in range(3):
                p[k, i] = anchor[j, i] - (R[k, i, 0] * jpos[k, 0] + R[k, i, 1] * jpos[k, 1]
                                          + R[k, i, 2] * jpos[k, 2])
        for i in range(3):
            com[k, i] = p[k, i] + R[k, i, 0] * ipos[k, 0] + R[k, i, 1] * ipos[k, 1] \
                + R[k, i, 2] * ipos[k, 2]
    # the bodies each body carries (itself and its subtree), children last
    for k in range(nb):
        M[k] = mass[k]
        for i in range(3):
            S[k, i] = mass[k] * com[k, i]
    for k in range(nb - 1, -1, -1):
        par = parent[k]
        if par >= 0:
            M[par] += M[k]
            for i in range(3):
                S[par, i] += S[k, i]
    for k in range(nb):
        j = jnt[k]
        if j < 0:
            continue
        r0 = S[k, 0] - M[k] * anchor[j, 0]
        r1 = S[k, 1] - M[k] * anchor[j, 1]
        r2 = S[k, 2] - M[k] * anchor[j, 2]
        c0 = r1 * g[2] - r2 * g[1]
        c1 = r2 * g[0] - r0 * g[2]
        c2 = r0 * g[1] - r1 * g[0]
        tau[j] = -(axis[j, 0] * c0 + axis[j, 1] * c1 + axis[j, 2] * c2)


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
        self.model = m = load_model(model_path("crs_a465")) if model is None else model
        self.data = d = mujoco.MjData(m)
        self.sim = SlaveSim(m, d, prefix)
        self.fn = np.array(MJ.table(), dtype=np.uint64)
        self.kernel_data = _chain(m, d, self.sim)

    def __call__(self, q: ArrayLike) -> FloatArray:
        tau = np.empty(6)
        slave_gravity(self.fn, self.kernel_data, np.ascontiguousarray(q, dtype=float), tau)
        return tau


def _chain(m: mujoco.MjModel, d: mujoco.MjData, sim: SlaveSim) -> tuple:
    """The arm's bodies out of the model, for ``slave_gravity``: those under the first
    hinge's body, parents first, each with its parent's index among them (-1: the base,
    fixed in the world, whose frame ``mj_kinematics`` gives once), its frame in the
    parent's, its hinge (the arm joint's index 0-5, or -1), mass and centre of mass.  A
    copy, taken now: a model whose masses or frames change afterwards needs a new one."""
    jids = [int(np.where(m.jnt_qposadr == a)[0][0]) for a in sim.qpos_adr]
    for j in jids:
        if m.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
            raise ValueError(f"slave joint {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j)}"
                             ": the gravity model takes hinges only")
    first = int(m.jnt_bodyid[jids[0]])
    base = int(m.body_parentid[first])
    bodies = [b for b in range(m.nbody) if _under(m, b, first)]
    up, fixed = base, True  # the base and what holds it: no joint, no mocap (it never moves)
    while up > 0:
        fixed = fixed and m.body_jntnum[up] == 0 and m.body_mocapid[up] < 0
        up = int(m.body_parentid[up])
    if (any(m.body_jntnum[b] > 1 or (m.body_jntnum[b] == 1 and m.body_jntadr[b] not in jids)
            for b in bodies) or any(m.body_gravcomp[b] != 0 for b in bodies)
            or any(int(m.jnt_bodyid[j]) not in bodies for j in jids) or not fixed):
        raise ValueError("the slave's bodies: a fixed base, the six arm hinges on the chain "
                         "under the first, one each at most, no other joint, no gravcomp "
                         "(the gravity model assumes them)")
    gravity = np.zeros(3) if m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_GRAVITY \
        else m.opt.gravity.copy()
    mujoco.mj_kinematics(m, d)
    index = {b: i for i, b in enumerate(bodies)}
    nb = len(bodies)
    Rl = np.empty((nb, 3, 3))
    for i, b in enumerate(bodies):
        r = np.empty(9)
        mujoco.mju_quat2Mat(r, m.body_quat[b])
        Rl[i] = r.reshape(3, 3)
    jnt = np.array([jids.index(int(m.body_jntadr[b])) if m.body_jntnum[b] else -1
                    for b in bodies], dtype=np.int64)
    jaxis = np.array([m.jnt_axis[m.body_jntadr[b]] if m.body_jntnum[b] else np.zeros(3)
                      for b in bodies])
    jpos = np.array([m.jnt_pos[m.body_jntadr[b]] if m.body_jntnum[b] else np.zeros(3)
                     for b in bodies])
    qpos0 = np.array([m.qpos0[a] for a in sim.qpos_adr])
    f64 = np.float64
    return (np.array([index.get(int(m.body_parentid[b]), -1) for b in bodies], np.int64),
            Rl, np.ascontiguousarray(m.body_pos[bodies], f64), jnt, jaxis, jpos, qpos0,
            np.ascontiguousarray(m.body_mass[bodies], f64),
            np.ascontiguousarray(m.body_ipos[bodies], f64),
            d.xmat[base].reshape(3, 3).copy(), d.xpos[base].copy(), gravity,
            np.zeros((nb, 3, 3)), np.zeros((nb, 3)), np.zeros((nb, 3)), np.zeros((6, 3)),
            np.zeros((6, 3)), np.zeros(nb), np.zeros((nb, 3)))


def _under(m: mujoco.MjModel, b: int, top: int) -> bool:
    while b > 0:
        if b == top:
            return True
        b = int(m.body_parentid[b])
    return False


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
