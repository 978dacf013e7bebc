"""models/haptic6dof.xml against twin.kinematics.HapticMaster: geometry, Jacobian, statics,
loop closure at rest and in motion."""

import mujoco
import numpy as np
import pytest

from twin.kinematics import DEXTEROUS_HALF_EXTENTS, HapticMaster, exp_so3, log_so3
from twin.sim import master_model
from twin.sim.crosscheck import statics_poses
from twin.sim.fixtures import (
    hold_motors,
    lock_here,
    master_with_held_motors,
    master_with_locked_stylus,
)
from twin.sim.master import MasterSim, loop_holding_torques
from twin.sim.models import ModelError, element_id, load_model, model_path

DEV = HapticMaster()




@pytest.fixture()
def sim():
    model = load_model(model_path("haptic6dof"))
    return MasterSim(model, mujoco.MjData(model))


def test_committed_model_is_the_generated_one():
    assert model_path("haptic6dof").read_text() == master_model.build_master_xml(
        cw_mass=tuple(round(c, 4) for c in master_model.counterweights()))


def test_model_structure(sim):
    m = sim.model
    assert [m.actuator(i).name for i in range(m.nu)] == list(master_model.ACTUATORS)
    np.testing.assert_allclose(m.actuator_ctrlrange[:, 1],
                               [1.36, 0.394, 0.394, 1.36, 0.394, 0.394, 0.00324])  # Table 4.2
    np.testing.assert_allclose(m.actuator_gear[:, 0], 1.0)  # direct drive
    assert m.neq == 3 and all(m.eq_type == mujoco.mjtEq.mjEQ_CONNECT)
    np.testing.assert_array_equal(m.key_qpos[0], m.qpos0)  # home keyframe = assembled pose
    # 13 hinges, 3 connects (2 + 2 + 3 independent rows): 6 DOF, 7 motors
    assert m.nv == 13


def test_home_is_closed_and_equals_the_analytic_home(sim):
    mujoco.mj_resetDataKeyframe(sim.model, sim.data, 0)
    mujoco.mj_forward(sim.model, sim.data)
    assert sim.closure_violation().max() < 1e-15
    np.testing.assert_allclose(sim.motor_angles(), DEV.home, atol=1e-15)
    np.testing.assert_allclose(sim.stylus_pose(), DEV.home_pose, atol=1e-15)
    sensors = sim.data.sensordata[:7]  # jointpos A1..A7 read the analytic motor angles
    np.testing.assert_allclose(sensors, DEV.home, atol=1e-15)


def test_stylus_pose_equals_forward_over_the_workspace():
    """>= 200 configurations: the passive joints opened a little, then the loops closed by
    the constraint solver with the motors held (joint equalities), under gravity."""
    rng = np.random.default_rng(0)
    m = master_with_held_motors()
    d = mujoco.MjData(m)
    sim = MasterSim(m, d)
    worst_p = worst_r = 0.0
    for T in DEV.random_poses(200, rng):
        q = DEV.inverse(T)
        sim.set_motor_angles(q)
        hold_motors(m, d, q)
        d.qpos[sim.passive_qpos] += rng.normal(scale=1e-3, size=6)  # open the loops a little
        for _ in range(200):
            mujoco.mj_step(m, d)
        mujoco.mj_forward(m, d)
        assert sim.closure_violation().max() < 1e-7
        Ta = DEV.forward(sim.motor_angles())
        Ts = sim.stylus_pose()
        worst_p = max(worst_p, np.linalg.norm(Ts[:3, 3] - Ta[:3, 3]))
        worst_r = max(worst_r, np.linalg.norm(log_so3(Ts[:3, :3].T @ Ta[:3, :3])))
    assert worst_p <= 1e-6 and worst_r <= 1e-5


def test_motor_rates_give_the_jacobian_twist(sim):
    rng = np.random.default_rng(1)
    for T in DEV.random_poses(50, rng):
        q = DEV.inverse(T)
        sim.set_motor_angles(q)
        xi = rng.normal(size=6)
        np.testing.assert_allclose(sim.stylus_twist(DEV.jacobian(q) @ xi), xi, atol=1e-8)


@pytest.mark.parametrize("where", range(9), ids=["home"] + [f"corner{k}" for k in range(8)])
def test_statics_welded_stylus_feels_the_commanded_wrench(where):
    """Motor torques joint_torques(q, w) on a stylus welded to the world: the probe's F/T
    sensor reads w (each unit force and moment) to 1 %."""
    model = master_with_locked_stylus()
    model.opt.gravity[:] = 0.0
    data = mujoco.MjData(model)
    sim = MasterSim(model, data)
    s = statics_poses()[where]  # home, then the eight corners of the box, each tilted
    T = DEV.home_pose.copy()
    T[:3, 3] += s * DEXTEROUS_HALF_EXTENTS
    T[:3, :3] = exp_so3(s * np.radians([10.0, -15.0, 20.0]))
    q = DEV.inverse(T)
    sf = model.sensor_adr[element_id(model, "sensor", "probe_force")]
    st = model.sensor_adr[element_id(model, "sensor", "probe_torque")]
    for w in np.eye(6):
        sim.set_motor_angles(q)
        lock_here(model, data)
        tau = DEV.joint_torques(q, w)
        for _ in range(300):
            data.qfrc_applied[sim.motor_dof] = tau
            mujoco.mj_step(model, data)
        R = sim.stylus_pose()[:3, :3]  # probe axes = {6}
        felt = np.concatenate([R @ data.sensordata[sf:sf + 3], R @ data.sensordata[st:st + 3]])
        assert np.linalg.norm(felt - w) <= 0.01 * np.linalg.norm(w), (w, felt)


def test_closure_violation_at_rest_below_1e_7(sim):
    m, d = sim.model, sim.data
    sim.set_motor_angles(DEV.home)
    d.ctrl[sim.actuators] = loop_holding_torques(m, d)
    worst = 0.0
    for _ in range(2000):
        mujoco.mj_step(m, d)
        worst = max(worst, sim.closure_violation().max())
    assert worst < 1e-7


def test_closure_violation_in_motion_below_1e_5(sim):
    """A PD-driven 6-DOF path through the dexterous box at human speed (0.1 m/s, 60 deg/s
    peaks), motor torques within the stall limits."""
    m, d = sim.model, sim.data
    dt = m.opt.timestep
    t = np.arange(int(4.0 / dt)) * dt
    amp, om = np.array([0.04, 0.03, 0.03]), np.array([2.5, 3.3, 3.3])
    P = DEV.home_pose[:3, 3] + amp * np.sin(np.outer(t, om) + [0, 1, 2])
    rot = np.radians(20.0) * np.sin(np.outer(t, [3.0, 2.4, 2.7]) + [0.5, 1.5, 2.5])
    T = np.zeros((len(t), 4, 4))
    T[:, :3, :3], T[:, :3, 3], T[:, 3, 3] = exp_so3(rot), P, 1.0
    Q = DEV.inverse(T)
    Qd = np.gradient(Q, dt, axis=0)
    assert np.abs(np.gradient(P, dt, axis=0)).max() == pytest.approx(0.1, rel=1e-3)
    sim.set_motor_angles(Q[0])
    kp = np.array([30, 8, 8, 30, 8, 8, 0.05])
    kd = np.array([0.5, 0.1, 0.1, 0.5, 0.1, 0.1, 1e-3])
    lo, hi = m.actuator_ctrlrange[sim.actuators].T
    worst = track = 0.0
    for k in range(len(t)):
        q, qd = d.qpos[sim.motor_qpos], d.qvel[sim.motor_dof]
        d.ctrl[sim.actuators] = np.clip(kp * (Q[k] - q) + kd * (Qd[k] - qd), lo, hi)
        mujoco.mj_step(m, d)
        worst = max(worst, sim.closure_violation().max())
        track = max(track, np.abs(q - Q[k]).max())
    assert worst < 1e-5
    assert track < 0.05  # the path was really followed
    assert not any(w.number for w in d.warning)


def test_gravity_is_nearly_balanced_at_home(sim):
    """The lead counterweights leave the waists holding no gravity torque at home."""
    sim.set_motor_angles(DEV.home)
    tau = loop_holding_torques(sim.model, sim.data)
    assert np.abs(tau).max() < 1e-4  # N m, against 1.36 N m stall
    q = DEV.home.copy()
    q[[0, 3]] += np.radians(20.0)  # tilt both five-bars: gravity now loads the waists
    sim.set_motor_angles(q)
    assert np.abs(loop_holding_torques(sim.model, sim.data)[[0, 3]]).max() > 1e-3


def test_bad_model_file_and_missing_element(tmp_path):
    bad = tmp_path / "broken.xml"
    bad.write_text("<mujoco><worldbody><body><geom type='nosuch'/></body></worldbody></mujoco>")
    with pytest.raises(ModelError, match=r"broken\.xml: does not compile: .*nosuch"):
        load_model(bad)
    with pytest.raises(ModelError, match=r"nosuch\.xml: no such model file"):
        model_path("nosuch")
    model = load_model(model_path("haptic6dof"))
    with pytest.raises(ModelError, match=r"master model \(prefix 'm/'\): has no joint named"):
        MasterSim(model, mujoco.MjData(model), prefix="m/")


def test_a_misspelt_element_suggests_the_nearest_names():
    m = load_model(model_path("haptic6dof"))
    with pytest.raises(ModelError, match=r"has no joint named 'top_wiast_joint'; did you "
                                         r"mean 'top_waist_joint'"):
        element_id(m, "joint", "top_wiast_joint")
