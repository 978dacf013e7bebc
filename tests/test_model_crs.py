"""The MuJoCo model of the CRS A465 slave arm (models/crs_a465.xml) against the analytic
kinematics (twin.kinematics.CrsA465) and against statics.

What is asserted, and how (see models/crs_a465.md for the model itself):

* The model compiles with no MuJoCo warning; the ``home`` keyframe is within limits.
* Geometry: for sampled q in the joint limits, the ``tool`` site pose and ``mj_jacSite``
  equal ``CrsA465.forward`` / ``CrsA465.jacobian`` to 1e-9 (qpos = Table 5.1 angles, no
  offsets), also with the robot attached to a scene at an arbitrary pose through MjSpec.
* The F/T sensor: MuJoCo's ``force``/``torque`` sensors report the wrench that the parent
  (link_6) exerts on the subtree beyond the site (the tool), in the site frame, torque about
  the site origin.  At rest that is the support of the tool, ``-m_tool g``; with a known
  external force F at the tool point it is ``-(W + F)``, so the tared reading is ``-F`` and
  the tared torque ``-p x F`` (p = tool point from the sensor origin).  Checked twice:
  exactly by statics (qvel = 0 and joint torques that make qacc = 0, so the sensor sees
  no inertial term), and after 2 s of settling under a stiff joint PD with gravity
  compensation, to 1 %.
* 5 s of seeded, smoothed random torques: no MuJoCo warning, finite state, bitwise
  reproducible.
"""

from __future__ import annotations

import contextlib
from pathlib import Path

import mujoco
import numpy as np
import pytest

from twin.kinematics import CrsA465

MODEL = Path(__file__).resolve().parents[1] / "models" / "crs_a465.xml"
ARM = CrsA465()
LO, HI = ARM.joint_limits.T
JOINTS = [f"j{i}_joint" for i in range(1, 7)]
TOL = 1e-9


@contextlib.contextmanager
def mujoco_warnings():
    """Collect every message MuJoCo sends to mju_user_warning inside the block."""
    messages: list[str] = []
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(messages.append)
    try:
        yield messages
    finally:
        mujoco.set_mju_user_warning(previous)


@pytest.fixture(scope="module")
def model():
    return mujoco.MjModel.from_xml_path(str(MODEL))


def sample_q(n, seed):
    """n uniform samples in the limits plus every joint exactly on a limit (random corners)."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(LO, HI, size=(n, 6))
    corners = np.where(rng.integers(0, 2, size=(64, 6)).astype(bool), HI, LO)
    return np.vstack([q, corners])


def statics_torque(m, d, site, force):
    """Joint torques holding the arm at rest with ``force`` (world) applied at ``site``."""
    jacp = np.zeros((3, m.nv))
    mujoco.mj_jacSite(m, d, jacp, None, site)
    return d.qfrc_bias - jacp.T @ force


def apply_at_site(m, d, body, site, force):
    """xfrc_applied acts at the body's centre of mass: add r x F to apply it at the site."""
    r = d.site_xpos[site] - d.xipos[body]
    d.xfrc_applied[body, :3] = force
    d.xfrc_applied[body, 3:] = np.cross(r, force)


# --------------------------------------------------------------------------- compile
def test_compiles_without_warnings_and_names():
    with mujoco_warnings() as messages:
        m = mujoco.MjModel.from_xml_path(str(MODEL))
        d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)
    assert messages == []
    assert all(w.number == 0 for w in d.warning)
    assert m.nq == m.nv == m.nu == 6
    assert [m.joint(i).name for i in range(6)] == JOINTS
    assert [m.actuator(i).name for i in range(6)] == [f"j{i}" for i in range(1, 7)]
    for i in range(6):
        assert m.jnt_type[i] == mujoco.mjtJoint.mjJNT_HINGE
        np.testing.assert_array_equal(m.jnt_axis[i], [0, 0, 1])  # about the body's z
        assert m.body(m.jnt_bodyid[i]).name == f"link_{i + 1}"
        assert m.actuator_trnid[i, 0] == i and m.actuator_gear[i, 0] == 1.0
    assert m.opt.timestep == 0.001
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    # Robot only: one root body under the world, no lights, no floor.
    roots = [b for b in range(1, m.nbody) if m.body_parentid[b] == 0]
    assert [m.body(b).name for b in roots] == ["crs_base"]
    assert m.nlight == 0


def test_home_keyframe_is_the_documented_ready_pose(model):
    m, d = model, mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    q = d.qpos.copy()
    assert np.all((q >= LO) & (q <= HI))
    assert ARM.within_limits(q)
    np.testing.assert_allclose(q, [0, np.pi / 2, 0, 0, -np.pi / 2, 0], atol=0)
    np.testing.assert_allclose(ARM.to_robot_angles(q), np.deg2rad([0, 0, -90, 0, -90, 0]),
                               atol=1e-15)
    mujoco.mj_kinematics(m, d)
    np.testing.assert_allclose(d.site("tool").xpos, [ARM.d4, 0, ARM.d1 + ARM.a2 - ARM.d6],
                               atol=TOL)
    np.testing.assert_allclose(d.site("tool").xmat.reshape(3, 3), np.diag([1.0, -1, -1]),
                               atol=TOL)  # x6 forward, tool pointing down


# --------------------------------------------------------------------------- geometry
def test_tool_site_equals_forward_kinematics(model):
    m, d = model, mujoco.MjData(model)
    Q = sample_q(300, seed=11)
    T = ARM.forward(Q)
    tool = m.site("tool").id
    for q, Tq in zip(Q, T, strict=True):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        assert np.abs(d.site_xpos[tool] - Tq[:3, 3]).max() <= TOL
        R = d.site_xmat[tool].reshape(3, 3)
        assert np.abs(R - Tq[:3, :3]).max() <= TOL
        assert rotation_angle(R.T @ Tq[:3, :3]) <= TOL  # rad


def rotation_angle(E):
    """Angle of rotation matrix E, accurate near 0 (atan2 of the skew and symmetric parts)."""
    w = np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])
    return np.arctan2(np.linalg.norm(w) / 2, (np.trace(E) - 1) / 2)


def test_jacobian_equals_analytic(model):
    m, d = model, mujoco.MjData(model)
    tool = m.site("tool").id
    jacp, jacr = np.zeros((3, 6)), np.zeros((3, 6))
    for q in sample_q(250, seed=12):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)  # mj_jacSite needs cdof; after mj_kinematics alone it is zero
        mujoco.mj_jacSite(m, d, jacp, jacr, tool)
        np.testing.assert_allclose(np.vstack([jacp, jacr]), ARM.jacobian(q), rtol=0, atol=TOL)


def test_joint_ranges_are_the_crs_limits_in_table_angles(model):
    m = model
    np.testing.assert_allclose(m.jnt_range, ARM.joint_limits, rtol=0, atol=1e-15)
    assert np.all(m.jnt_limited == 1)
    np.testing.assert_allclose(np.rad2deg(m.jnt_range - ARM.ROBOT_ZERO_OFFSET[:, None]),
                               [[-175, 175], [-90, 90], [-110, 110], [-180, 180], [-105, 105],
                                [-180, 180]], atol=1e-12)


def test_robot_zero_is_upright_and_base_site_is_root_frame(model):
    m, d = model, mujoco.MjData(model)
    base = m.site("base").id
    assert m.body(m.site_bodyid[base]).name == "crs_base"
    np.testing.assert_array_equal(m.site_pos[base], 0)
    np.testing.assert_array_equal(m.site_quat[base], [1, 0, 0, 0])
    d.qpos[:] = ARM.ROBOT_ZERO_OFFSET
    mujoco.mj_kinematics(m, d)
    Rb = d.site_xmat[base].reshape(3, 3)
    p = Rb.T @ (d.site("tool").xpos - d.site_xpos[base])
    np.testing.assert_allclose(p, [0, 0, 1.2152], atol=TOL)
    R = Rb.T @ d.site("tool").xmat.reshape(3, 3)
    np.testing.assert_allclose(R[:, 2], [0, 0, 1], atol=TOL)  # tool axis straight up
    np.testing.assert_allclose(R, ARM.forward(ARM.ROBOT_ZERO_OFFSET)[:3, :3], atol=TOL)


def test_attached_at_arbitrary_pose_keeps_kinematics_relative_to_base():
    """A scene places the robot via MjSpec attach: FK holds relative to the `base` site."""
    scene = mujoco.MjSpec()
    # The scene owns the physics options; MuJoCo 4 warns on an attach whose child options
    # differ from the parent's, so a scene sets the robot's (1 ms, implicitfast).
    scene.option.timestep = 0.001
    scene.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    quat = np.array([0.9, 0.1, -0.3, 0.2])
    frame = scene.worldbody.add_frame(pos=[0.4, -0.2, 0.75], quat=quat / np.linalg.norm(quat))
    robot = mujoco.MjSpec.from_file(str(MODEL))
    frame.attach_body(robot.body("crs_base"), "slave/", "")
    with mujoco_warnings() as messages:
        m = scene.compile()
    assert messages == []
    d = mujoco.MjData(m)
    base, tool = m.site("slave/base").id, m.site("slave/tool").id
    root = m.body("slave/crs_base").id
    for q in sample_q(50, seed=13):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        np.testing.assert_allclose(d.site_xpos[base], d.xpos[root], atol=1e-12)
        np.testing.assert_allclose(d.site_xmat[base], d.xmat[root], atol=1e-12)
        Rb = d.site_xmat[base].reshape(3, 3)
        T = ARM.forward(q)
        np.testing.assert_allclose(Rb.T @ (d.site_xpos[tool] - d.site_xpos[base]), T[:3, 3],
                                   atol=TOL)
        np.testing.assert_allclose(Rb.T @ d.site_xmat[tool].reshape(3, 3), T[:3, :3], atol=TOL)


def test_flange_sensor_frame_and_tool_tip(model):
    """ft_sensor: 0.0762 beyond the wrist centre on z6, axes of {6}; tip ball ends at {6}."""
    m, d = model, mujoco.MjData(model)
    ft, tip = m.site("ft_sensor").id, m.geom("tool_tip").id
    sensor_body = m.body("ft_sensor_body").id
    assert m.body_jntnum[sensor_body] == 0 and m.body_mass[sensor_body] == 0
    assert m.body_subtreemass[sensor_body] == m.body_mass[m.body("tool").id]
    assert m.body_parentid[sensor_body] == m.body("link_6").id
    for q in sample_q(50, seed=14):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        T = ARM.forward(q)
        z6 = T[:3, 2]
        wrist_centre = T[:3, 3] - ARM.d6 * z6
        np.testing.assert_allclose(d.site_xpos[ft], wrist_centre + 0.0762 * z6, atol=TOL)
        np.testing.assert_allclose(d.site_xmat[ft].reshape(3, 3), T[:3, :3], atol=TOL)
        surface = d.geom_xpos[tip] + m.geom_size[tip, 0] * z6
        np.testing.assert_allclose(surface, T[:3, 3], atol=TOL)


# --------------------------------------------------------------------------- physics data
def test_masses_speed_limits_and_encoder_sensors(model):
    m, d = model, mujoco.MjData(model)
    robot = sum(m.body(f"link_{i}").mass[0] for i in range(1, 7)) + m.body("crs_base").mass[0]
    assert abs(robot - 31.0) < 0.5  # whole arm incl. base column, about 31 kg
    assert 0.3 <= m.body("tool").mass[0] <= 0.5
    for i in range(1, 7):
        speed = m.numeric(f"j{i}_max_speed").data
        np.testing.assert_allclose(speed, np.deg2rad(180.0 if i <= 3 else 171.0), rtol=1e-15)
    np.testing.assert_array_equal(m.actuator_ctrlrange, m.actuator_forcerange)
    d.qpos[:] = sample_q(1, seed=15)[0]
    mujoco.mj_forward(m, d)
    np.testing.assert_array_equal([d.sensor(f"j{i}_pos").data[0] for i in range(1, 7)], d.qpos)


def test_torque_ranges_hold_gravity_with_margin(model):
    """Arm + tool needs at most half of each range; with a 2 kg load at the tool point, 75 %."""
    m, d = model, mujoco.MjData(model)
    limit = m.actuator_ctrlrange[:, 1]
    worst, worst_loaded = np.zeros(6), np.zeros(6)
    load = np.array([0.0, 0.0, 2.0 * -m.opt.gravity[2]])
    for q in sample_q(1000, seed=16):
        d.qpos[:] = q
        d.qvel[:] = 0
        mujoco.mj_forward(m, d)
        worst = np.maximum(worst, np.abs(d.qfrc_bias))
        worst_loaded = np.maximum(worst_loaded, np.abs(d.qfrc_bias + ARM.jacobian(q)[:3].T @ load))
    assert np.all(worst <= 0.5 * limit), worst / limit
    assert np.all(worst_loaded <= 0.75 * limit), worst_loaded / limit
    assert worst[1] > 35.0  # J2 really carries the outstretched arm (about 40 N m)


# --------------------------------------------------------------------------- F/T sensor
POSES = [
    [0, np.pi / 2, 0, 0, -np.pi / 2, 0],  # home
    [0.3, 1.37, 0.4, 0.5, -1.27, 0.7],
    [-1.2, 0.6, 1.9, -2.0, 0.9, -2.5],
]
FORCES = [np.array([12.0, -7.0, 9.0]), np.array([0.0, 0.0, -20.0]), np.array([-5.0, 15.0, 0.0])]


@pytest.mark.parametrize("q", POSES)
def test_ft_sensor_statics_exact(model, q):
    """Zero velocity, torques with qacc = 0: the sensor reading is pure statics.

    Untared it is the support of the tool (-weight, in the sensor frame); tared, a force F
    applied at the tool point reads -F and the torque -p x F (the arm's reaction on the tool).
    """
    m, d = model, mujoco.MjData(model)
    body, site, ft = m.body("tool").id, m.site("tool").id, m.site("ft_sensor").id
    weight = m.body_subtreemass[m.body("ft_sensor_body").id] * m.opt.gravity  # world, N
    d.qpos[:] = q
    mujoco.mj_forward(m, d)
    d.ctrl[:] = statics_torque(m, d, site, np.zeros(3))
    mujoco.mj_forward(m, d)
    assert np.abs(d.qacc).max() < 1e-9 and d.ncon == 0
    R = d.site_xmat[ft].reshape(3, 3)
    f0, t0 = d.sensor("ft_force").data.copy(), d.sensor("ft_torque").data.copy()
    np.testing.assert_allclose(np.linalg.norm(f0), m.body("tool").mass[0] * 9.81, rtol=1e-9)
    np.testing.assert_allclose(f0, -R.T @ weight, atol=1e-9)
    p = R.T @ (d.site_xpos[site] - d.site_xpos[ft])  # tool point from the sensor, sensor frame
    np.testing.assert_allclose(p, [0, 0, ARM.d6 - 0.0762], atol=1e-12)
    for F in FORCES:
        apply_at_site(m, d, body, site, F)
        d.ctrl[:] = statics_torque(m, d, site, F)
        assert np.all(np.abs(d.ctrl) <= m.actuator_ctrlrange[:, 1])
        mujoco.mj_forward(m, d)
        assert np.abs(d.qacc).max() < 1e-9
        Fs = R.T @ F
        np.testing.assert_allclose(d.sensor("ft_force").data - f0, -Fs, atol=1e-9)
        np.testing.assert_allclose(d.sensor("ft_torque").data - t0, -np.cross(p, Fs), atol=1e-9)


def test_ft_sensor_after_settling_under_pd_hold(model):
    """Dynamic check: stiff joint PD + gravity compensation (qfrc_bias each step), 2 s to
    settle, tare, apply F at the tool point, 2 s to settle again: tared reading = -F to 1 %.

    The residual error is the tare's: the PD yields a few mrad under F, which turns the tool's
    weight in the sensor frame (here about 0.3 %).
    """
    m, d = model, mujoco.MjData(model)
    body, site, ft = m.body("tool").id, m.site("tool").id, m.site("ft_sensor").id
    q_hold = np.array(POSES[1])
    kp = np.array([3000.0, 3000.0, 3000.0, 300.0, 300.0, 300.0])
    kd = 2.0 * np.sqrt(kp * np.array([2.0, 2.0, 0.5, 0.03, 0.03, 0.025]))  # ~critical
    d.qpos[:] = q_hold + 0.05  # start off the hold pose: the first settle is dynamic too

    def settle(F, seconds=2.0):
        for _ in range(round(seconds / m.opt.timestep)):
            mujoco.mj_forward(m, d)
            apply_at_site(m, d, body, site, F)
            d.ctrl[:] = np.clip(d.qfrc_bias + kp * (q_hold - d.qpos) - kd * d.qvel,
                                *m.actuator_ctrlrange.T)
            mujoco.mj_step(m, d)
        mujoco.mj_forward(m, d)
        assert np.abs(d.qvel).max() < 1e-6 and d.ncon == 0
        return d.sensor("ft_force").data.copy(), d.sensor("ft_torque").data.copy()

    f0, t0 = settle(np.zeros(3))
    tool_weight = m.body("tool").mass[0] * 9.81
    np.testing.assert_allclose(np.linalg.norm(f0), tool_weight, rtol=0.01)
    for F in FORCES:
        f1, t1 = settle(F)
        R = d.site_xmat[ft].reshape(3, 3)
        Fs = R.T @ F
        p = R.T @ (d.site_xpos[site] - d.site_xpos[ft])
        assert np.linalg.norm(f1 - f0 + Fs) <= 0.01 * np.linalg.norm(F)
        # 1 % of the torque scale |p| |F| (the torque of F square to the tool axis)
        scale = np.linalg.norm(p) * np.linalg.norm(F)
        assert np.linalg.norm(t1 - t0 + np.cross(p, Fs)) <= 0.01 * scale


# --------------------------------------------------------------------------- stepping
def random_actuation(m, seed, seconds=5.0):
    """Seeded random torque targets every 50 ms, first-order smoothed, within ctrlrange."""
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    rng = np.random.default_rng(seed)
    hi = m.actuator_ctrlrange[:, 1]
    u, target = np.zeros(m.nu), np.zeros(m.nu)
    n = round(seconds / m.opt.timestep)
    qpos = np.empty((n, m.nq))
    for k in range(n):
        if k % 50 == 0:
            target = rng.uniform(-1.0, 1.0, m.nu) * hi
        u += 0.02 * (target - u)
        d.ctrl[:] = u
        mujoco.mj_step(m, d)
        qpos[k] = d.qpos
    return d, qpos


def test_random_actuation_is_warning_free_finite_and_deterministic(model):
    m = model
    with mujoco_warnings() as messages:
        d1, q1 = random_actuation(m, seed=2024)
        d2, q2 = random_actuation(m, seed=2024)
    assert messages == []
    for d in (d1, d2):
        assert [w.number for w in d.warning] == [0] * len(d.warning)
        assert np.all(np.abs(d.ctrl) <= m.actuator_ctrlrange[:, 1])
    assert np.all(np.isfinite(q1))
    np.testing.assert_array_equal(q1, q2)
    # It really moved (about a radian or more on most joints), so the test exercised something.
    assert np.ptp(q1, axis=0).max() > 1.0


@pytest.mark.parametrize("where", ["scene", "alone", "perturbed"])
def test_the_gravity_model_is_mj_rne_at_zero_velocity(where):
    """The slave's gravity feed-forward (twin.sim.gravity.slave_gravity: the arm's own chain
    of bodies out of the model) against MuJoCo's bias forces at rest, mj_rne, on the whole
    scene (the arm under a prefix, beside the master), on the arm's file alone, and on the
    arm with what the CRS model does not exercise (every hinge axis z, anchors at the body
    origins, no ref, the base at the origin): a tilted, offset base, tilted unit hinge axes,
    offset anchors and refs, at random angles over the full turn: the same mass model to
    rounding."""
    from twin.sim.gravity import SlaveGravity
    from twin.sim.models import load_model, model_path
    from twin.sim.scene import Scene
    from twin.sim.slave import SlaveSim

    rng = np.random.default_rng(4)
    if where == "scene":
        scene = Scene.load(hand_mass=0.3)
        m, sim = scene.model, scene.slave
        g = SlaveGravity(m, prefix=sim.prefix)
    elif where == "alone":
        g = SlaveGravity()
        m, sim = g.model, g.sim
    else:
        m = load_model(model_path("crs_a465"))
        sim = SlaveSim(m, mujoco.MjData(m), "")
        base = m.body("crs_base").id
        m.body_pos[base] = [0.3, -0.2, 0.1]
        quat = rng.normal(size=4)
        m.body_quat[base] = quat / np.linalg.norm(quat)
        for a in sim.qpos_adr:
            j = int(np.where(m.jnt_qposadr == a)[0][0])
            axis = rng.normal(size=3)
            m.jnt_axis[j] = axis / np.linalg.norm(axis)
            m.jnt_pos[j] = rng.normal(size=3) * 0.05
            m.qpos0[a] = rng.uniform(-1.0, 1.0)
        g = SlaveGravity(m)
    d = mujoco.MjData(m)
    res = np.zeros(m.nv)
    for _ in range(50):
        q = rng.uniform(-np.pi, np.pi, 6)
        d.qpos[:] = m.qpos0
        d.qpos[sim.qpos_adr] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_rne(m, d, 0, res)
        want = res[sim.dof_adr]
        assert np.abs(want).max() > 1.0  # the arm's weight on its joints: N m
        np.testing.assert_allclose(g(q), want, rtol=0, atol=1e-13 * np.abs(want).max())
