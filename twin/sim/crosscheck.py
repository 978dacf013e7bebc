"""Analytic kinematics against the simulated mechanisms: the numbers `twin check` prints.

Each function measures one property on sampled configurations and returns the worst value;
``tests/test_model_*.py`` assert the same properties with their own samples.
"""

from __future__ import annotations

import mujoco
import numpy as np

from twin._types import FloatArray
from twin.kinematics import DEXTEROUS_HALF_EXTENTS, CrsA465, HapticMaster, exp_so3, log_so3

from .fixtures import hold_motors, lock_here, master_with_held_motors, master_with_locked_stylus
from .master import MasterSim, loop_holding_torques
from .models import MODELS_DIR, element_id, load_model, model_path
from .slave import SlaveSim


def master_forward(n: int = 200, seed: int = 0) -> dict[str, float]:
    """Passive joints opened by 1 mrad, loops re-closed by the solver with the motors held:
    simulated stylus vs ``HapticMaster.forward`` of the simulated motor angles."""
    rng = np.random.default_rng(seed)
    dev = HapticMaster()
    m = master_with_held_motors()
    d = mujoco.MjData(m)
    sim = MasterSim(m, d)
    pos = rot = viol = 0.0
    for T in dev.random_poses(n, rng):
        q = dev.inverse(T)
        sim.set_motor_angles(q)
        hold_motors(m, d, q)
        d.qpos[sim.passive_qpos] += rng.normal(scale=1e-3, size=6)
        for _ in range(200):
            mujoco.mj_step(m, d)
        mujoco.mj_forward(m, d)
        Ta, Ts = dev.forward(sim.motor_angles()), sim.stylus_pose()
        pos = max(pos, float(np.linalg.norm(Ts[:3, 3] - Ta[:3, 3])))
        rot = max(rot, float(np.linalg.norm(log_so3(Ts[:3, :3].T @ Ta[:3, :3]))))
        viol = max(viol, float(sim.closure_violation().max()))
    return dict(position=pos, rotation=rot, violation=viol, samples=n)


def master_jacobian(n: int = 50, seed: int = 1) -> float:
    """Worst |simulated twist - commanded twist| for motor rates J @ twist (unit twists)."""
    rng = np.random.default_rng(seed)
    dev = HapticMaster()
    m = load_model(model_path("haptic6dof"))
    sim = MasterSim(m, mujoco.MjData(m))
    worst = 0.0
    for T in dev.random_poses(n, rng):
        q = dev.inverse(T)
        sim.set_motor_angles(q)
        xi = rng.normal(size=6)
        xi /= np.linalg.norm(xi)
        worst = max(worst, float(np.abs(sim.stylus_twist(dev.jacobian(q) @ xi) - xi).max()))
    return worst


def statics_poses() -> list[FloatArray]:
    """Signs of home (zeros) and of the eight corners of the dexterous box."""
    import itertools

    return [np.zeros(3)] + [np.array(c, float) for c in itertools.product((-1, 1), repeat=3)]


def master_statics(steps: int = 300) -> float:
    """Worst relative error of the wrench felt by a welded stylus for joint_torques(q, w),
    unit forces and moments, at home and at the eight corners of the dexterous box, each
    tilted (10, -15, 20 deg about x, y, z, signed like the corner)."""
    dev = HapticMaster()
    m = master_with_locked_stylus()
    m.opt.gravity[:] = 0.0
    d = mujoco.MjData(m)
    sim = MasterSim(m, d)
    sf = m.sensor_adr[element_id(m, "sensor", "probe_force")]
    st = m.sensor_adr[element_id(m, "sensor", "probe_torque")]
    worst = 0.0
    for s in statics_poses():
        T = dev.home_pose.copy()
        T[:3, 3] += s * DEXTEROUS_HALF_EXTENTS
        T[:3, :3] = exp_so3(s * np.radians([10.0, -15.0, 20.0]))
        q = dev.inverse(T)
        for w in np.eye(6):
            sim.set_motor_angles(q)
            lock_here(m, d)
            tau = dev.joint_torques(q, w)
            for _ in range(steps):
                d.qfrc_applied[sim.motor_dof] = tau
                mujoco.mj_step(m, d)
            R = sim.stylus_pose()[:3, :3]
            felt = np.concatenate([R @ d.sensordata[sf:sf + 3], R @ d.sensordata[st:st + 3]])
            worst = max(worst, float(np.linalg.norm(felt - w)))
    return worst


def master_closure(rest_steps: int = 2000, seconds: float = 4.0) -> dict[str, float]:
    """Loop-closure violation at rest (holding torques, gravity) and on a PD-driven 6-DOF
    path at 0.1 m/s and 60 deg/s peaks."""
    dev = HapticMaster()
    m = load_model(model_path("haptic6dof"))
    d = mujoco.MjData(m)
    sim = MasterSim(m, d)
    sim.set_motor_angles(dev.home)
    d.ctrl[sim.actuators] = loop_holding_torques(m, d)
    rest = 0.0
    for _ in range(rest_steps):
        mujoco.mj_step(m, d)
        rest = max(rest, float(sim.closure_violation().max()))
    dt = m.opt.timestep
    t = np.arange(int(seconds / dt)) * dt
    P = dev.home_pose[:3, 3] + np.array([0.04, 0.03, 0.03]) * np.sin(
        np.outer(t, [2.5, 3.3, 3.3]) + [0, 1, 2])
    rot = np.radians(20.0) * np.sin(np.outer(t, [3.0, 2.4, 2.7]) + [0.5, 1.5, 2.5])
    T = np.zeros((len(t), 4, 4))
    T[:, :3, :3], T[:, :3, 3], T[:, 3, 3] = exp_so3(rot), P, 1.0
    Q = dev.inverse(T)
    Qd = np.gradient(Q, dt, axis=0)
    sim.set_motor_angles(Q[0])
    kp = np.array([30, 8, 8, 30, 8, 8, 0.05])
    kd = np.array([0.5, 0.1, 0.1, 0.5, 0.1, 0.1, 1e-3])
    lo, hi = m.actuator_ctrlrange[sim.actuators].T
    motion = 0.0
    for k in range(len(t)):
        q, qd = d.qpos[sim.motor_qpos], d.qvel[sim.motor_dof]
        d.ctrl[sim.actuators] = np.clip(kp * (Q[k] - q) + kd * (Qd[k] - qd), lo, hi)
        mujoco.mj_step(m, d)
        motion = max(motion, float(sim.closure_violation().max()))
    return dict(rest=rest, motion=motion)


def slave_poses(n: int, rng: np.random.Generator) -> FloatArray:
    arm = CrsA465()
    lo, hi = arm.joint_limits.T
    return lo + (hi - lo) * rng.uniform(0.0, 1.0, (n, 6))


def slave_forward(n: int = 200, seed: int = 2) -> dict[str, float]:
    """Simulated tool site vs ``CrsA465.forward``, and ``mj_jacSite`` vs ``jacobian``."""
    rng = np.random.default_rng(seed)
    arm = CrsA465()
    m = load_model(model_path("crs_a465"))
    sim = SlaveSim(m, mujoco.MjData(m))
    pos = rot = jac = 0.0
    for q in slave_poses(n, rng):
        sim.set_joint_angles(q)
        Ts, Ta = sim.tool_pose(), arm.forward(q)
        pos = max(pos, float(np.linalg.norm(Ts[:3, 3] - Ta[:3, 3])))
        rot = max(rot, float(np.linalg.norm(log_so3(Ts[:3, :3].T @ Ta[:3, :3]))))
        jac = max(jac, float(np.abs(sim.tool_jacobian() - arm.jacobian(q)).max()))
    return dict(position=pos, rotation=rot, jacobian=jac, samples=n)


def ft_sensor(force: tuple[float, float, float] = (3.0, -4.0, 12.0),
              seconds: float = 2.0) -> float:
    """Relative error of the tared F/T reading of a force pushed on the tool point.

    The arm holds its home posture with gravity compensation plus a stiff, near-critically
    damped joint PD (through its actuators, within their ranges); the sensor is tared with
    the tool's weight, then ``force`` (world frame, N) is applied at the tool site.  The
    sensor reads what the arm exerts on the tool, so once settled it equals -force in the
    sensor frame."""
    m = load_model(model_path("crs_a465"))
    d = mujoco.MjData(m)
    sim = SlaveSim(m, d)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    q0 = sim.joint_angles()
    body = m.site_bodyid[sim.site_tool]
    from twin.controllers.slave import MODEL_INERTIA  # the model's joint inertias at home

    kp = np.array([3000.0, 3000.0, 3000.0, 300.0, 300.0, 300.0])  # stiff: ~1 mrad per N m
    kd = 2.0 * np.sqrt(kp * MODEL_INERTIA)  # critical damping
    lo, hi = m.actuator_ctrlrange[sim.actuators].T

    def settle(f_world: FloatArray) -> FloatArray:
        for _ in range(round(seconds / m.opt.timestep)):
            mujoco.mj_forward(m, d)
            d.xfrc_applied[body, :3] = f_world  # xfrc acts at the CoM: add r x F for the site
            d.xfrc_applied[body, 3:] = np.cross(d.site_xpos[sim.site_tool] - d.xipos[body],
                                                f_world)
            u = (d.qfrc_bias[sim.dof_adr] + kp * (q0 - d.qpos[sim.qpos_adr])
                 - kd * d.qvel[sim.dof_adr])
            d.ctrl[sim.actuators] = np.clip(u, lo, hi)
            mujoco.mj_step(m, d)
        mujoco.mj_forward(m, d)
        return sim.ft_reading()[:3]

    tare = settle(np.zeros(3))
    f = np.asarray(force, float)
    reading = settle(f) - tare
    R = d.site_xmat[sim.site_ft].reshape(3, 3)
    return float(np.linalg.norm(reading + R.T @ f) / np.linalg.norm(f))


def model_names() -> list[str]:
    """Every model file of the project (models/*.xml), by name."""
    return sorted(p.stem for p in MODELS_DIR.glob("*.xml"))


def step_model(name: str, seconds: float = 5.0, seed: int = 3) -> int:
    """Compile model ``name`` and step it ``seconds`` from its home keyframe under
    deterministic pseudo-random actuation (a PD about home that saturates at 0.2 rad, plus
    seeded noise of 10 % of each range); returns its MuJoCo warning count (-1 if the state
    went non-finite)."""
    m = load_model(model_path(name))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    rng = np.random.default_rng(seed)
    lo, hi = m.actuator_ctrlrange.T
    jnt = m.actuator_trnid[:, 0]
    qa, va = m.jnt_qposadr[jnt], m.jnt_dofadr[jnt]
    home = d.qpos[qa].copy()
    kp = hi / 0.2
    for _ in range(int(seconds / m.opt.timestep)):
        u = kp * (home - d.qpos[qa]) - 0.05 * kp * d.qvel[va]
        d.ctrl[:] = np.clip(u + 0.1 * rng.uniform(lo, hi), lo, hi)
        mujoco.mj_step(m, d)
    warnings = int(sum(w.number for w in d.warning))
    return warnings if np.all(np.isfinite(d.qpos)) else -1


def scenes_step(seconds: float = 5.0, seed: int = 3) -> dict[str, int]:
    """:func:`step_model` of every model file: ``{name: warning count}``."""
    return {name: step_model(name, seconds, seed) for name in model_names()}
