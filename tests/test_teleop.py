"""Controllers, safety and the coupled loop: force rendering, (5.53), smoothing, the map,
the watchdog, determinism, interrupted runs, scenario validation."""

import json
import math

import mujoco
import numpy as np
import pytest

from twin import cli, scenarios
from twin.controllers.mapping import Q_READY, TeleopMap
from twin.controllers.master import MasterConfig, MasterController, limit_by_scaling
from twin.controllers.slave import SigmoidSmoother, SlaveConfig, SlaveController, design_gains
from twin.hardware import EncoderBank
from twin.kinematics import CrsA465, HapticMaster, exp_so3
from twin.log import read_run
from twin.log.ticks import TELEOP_LAYOUT
from twin.teleop.loop import BLOCK_TICKS, LoopConfig, Push, TeleopLoop
from twin.teleop.run import run_scenario
from twin.teleop.safety import Watchdog

DEV = HapticMaster()


# -- master force rendering ----------------------------------------------------------------
def test_rendered_wrench_is_the_scaled_slave_wrench():
    enc = EncoderBank.master()
    limit = np.full(7, 10.0)  # generous: nothing limits
    ctrl = MasterController(enc, limit, MasterConfig(force_scale=0.1, moment_scale=0.05))
    w_B = np.array([3.0, -2.0, 5.0, 0.2, -0.1, 0.3])
    out = ctrl.step(enc.read(DEV.home), w_B)
    assert out.valid and out.limit_scale == 1.0
    expect = np.concatenate([0.1 * w_B[:3], 0.05 * w_B[3:]])
    np.testing.assert_allclose(out.wrench_cmd, expect, rtol=1e-12)
    J = DEV.jacobian(out.q)
    np.testing.assert_allclose(J.T @ out.tau, expect, atol=1e-12)  # J^T tau = w


def test_torque_limits_scale_the_whole_vector_and_keep_the_direction():
    enc = EncoderBank.master()
    limit = np.array([0.58, 0.095, 0.095, 0.58, 0.095, 0.095, 0.0015])
    ctrl = MasterController(enc, limit, MasterConfig(force_scale=1.0, moment_scale=1.0))
    w = np.array([5.0, 8.0, 20.0, 0.3, 0.2, 0.1])  # far beyond what the motors can make
    out = ctrl.step(enc.read(DEV.home), w)
    assert 0 < out.limit_scale < 1
    assert np.all(np.abs(out.tau) <= limit * (1 + 1e-12))
    assert np.isclose(np.max(np.abs(out.tau) / limit), 1.0)  # the binding motor at its limit
    rendered = DEV.jacobian(out.q).T @ out.tau
    np.testing.assert_allclose(rendered / np.linalg.norm(rendered), w / np.linalg.norm(w),
                               atol=1e-9)  # same direction, unlike per-motor clipping
    clipped = np.clip(DEV.joint_torques(out.q, w), -limit, limit)  # per-motor clipping ...
    other = DEV.jacobian(out.q).T @ clipped
    assert np.linalg.norm(other / np.linalg.norm(other) - w / np.linalg.norm(w)) > 0.05
    t2, f = limit_by_scaling(np.array([1.0, -4.0]), np.array([2.0, 2.0]))  # ... turns it
    np.testing.assert_allclose(t2, [0.5, -2.0])
    assert f == 0.5


def test_gravity_comp_is_served_first_and_the_logged_wrench_is_the_rendered_one():
    enc = EncoderBank.master()
    limit = np.array([0.58, 0.095, 0.095, 0.58, 0.095, 0.095, 0.0015])
    tau_g = np.array([0.3, 0.02, -0.02, 0.3, 0.01, -0.01, 0.0])
    ctrl = MasterController(enc, limit, MasterConfig(force_scale=1.0, gravity_comp=True),
                            gravity=lambda q: tau_g)
    w = np.array([2.0, 3.0, 6.0, 0.0, 0.0, 0.0])
    out = ctrl.step(enc.read(DEV.home), w)
    assert out.limit_scale < 1 and np.all(np.abs(out.tau) <= limit * (1 + 1e-12))
    rendered = DEV.jacobian(out.q).T @ (out.tau - tau_g)
    np.testing.assert_allclose(rendered, out.wrench_cmd, atol=1e-12)
    np.testing.assert_allclose(out.wrench_cmd, w * out.limit_scale, rtol=1e-12)


@pytest.mark.parametrize("grav", [False, True])
def test_the_loops_work_space_changes_no_value(grav):
    """``map_pose`` and ``master_render`` with the work space the loop gives them (used
    before, holding garbage) give the bits they give allocating their own, at a torque
    limit that binds; a work space of the wrong size is refused, not written past."""
    from twin.controllers.mapping import map_pose
    from twin.controllers.master import master_render

    tm = TeleopMap()
    T = DEV.forward(DEV.home + np.array([0.1, -0.05, 0.08, -0.1, 0.04, 0.02, 0.3]))
    args = (tm.R_map, tm.T_master_home, tm.T_slave_ready, 0.5, T)
    own, given, work = np.empty((4, 4)), np.empty((4, 4)), np.full((4, 3, 3), np.nan)
    map_pose(*args, own)
    map_pose(*args, given, work)
    assert np.array_equal(own, given)
    assert np.isfinite(work[:3]).all() and np.isfinite(work[3, 0]).all()  # it was used
    with pytest.raises(ValueError, match="work must be of shape"):
        map_pose(*args, given, np.zeros((3, 3, 3)))
    geom, q = DEV.kernel_geometry, DEV.home.copy()
    prm = np.array([1.0, 1.0, 1.0, 1.0 if grav else 0.0])
    limit = np.array([0.58, 0.095, 0.095, 0.58, 0.095, 0.095, 0.0015])
    tau_g = np.array([0.3, 0.02, -0.02, 0.3, 0.01, -0.01, 0.0])
    w = np.array([5.0, 8.0, 20.0, 0.3, 0.2, 0.1])
    outs = []
    room_given = np.full(7, np.nan)
    for room in (None, room_given):
        w_out, tau = np.empty(6), np.empty(7)
        ok, factor = (master_render(geom, prm, q, True, w, tau_g, limit, w_out, tau)
                      if room is None else
                      master_render(geom, prm, q, True, w, tau_g, limit, w_out, tau, room))
        outs.append((ok, factor, w_out, tau))
    assert outs[0][0] and 0.0 < outs[0][1] < 1.0  # the limit binds
    assert outs[0][:2] == outs[1][:2]
    assert np.array_equal(outs[0][2], outs[1][2]) and np.array_equal(outs[0][3], outs[1][3])
    assert np.isfinite(room_given).all()  # it was used
    with pytest.raises(ValueError, match="room must hold"):
        master_render(geom, prm, q, True, w, tau_g, limit, np.empty(6), np.empty(7),
                      np.empty(6))


def test_a_reading_that_does_not_close_is_rejected():
    enc = EncoderBank.master()
    ctrl = MasterController(enc, np.ones(7))
    q = DEV.home.copy()
    q[0] += math.radians(3.0)  # top waist off by 3 deg: ~9 mm along the stylus
    out = ctrl.step(enc.read(q), np.array([1.0, 0, 0, 0, 0, 0]))
    assert not out.valid and np.all(out.tau == 0.0) and abs(out.residual) > 3e-3


# -- slave control ---------------------------------------------------------------------------
def test_pd_553_discrete_form():
    """tau = Kp (theta_d - theta) - Kd v, v the backward-Euler filtered derivative of the
    measured angle: on a ramp of slope r, v -> r with time constant tau_f."""
    dt = 0.001
    cfg = SlaveConfig(gravity_ff=False, tau_f=0.005)
    ctrl = SlaveController(dt, cfg, q0=Q_READY)
    kp, kd = design_gains(cfg.omega, cfg.zeta)
    r = 0.2
    for k in range(200):
        theta = Q_READY + r * k * dt
        tau = ctrl.torques(theta, k * dt)
    v = ctrl.velocity_estimate
    np.testing.assert_allclose(v, r, rtol=1e-9)  # error r (tau_f / (tau_f + dt))^199
    expect = np.clip(kp * (Q_READY - theta) - kd * v, -cfg.torque_limit, cfg.torque_limit)
    np.testing.assert_allclose(tau, expect, rtol=1e-12)


def test_gain_design_inertias_are_the_models():
    """MODEL_INERTIA (the gain design) is the model's joint inertia at the ready pose."""
    from twin.controllers.slave import MODEL_INERTIA
    from twin.sim.models import load_model, model_path

    m = load_model(model_path("crs_a465"))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    np.testing.assert_allclose(np.diag(M), MODEL_INERTIA, rtol=1e-3)


def test_sigmoid_blend():
    s = SigmoidSmoother(duration=0.2)
    assert s.blend(0.0) == 0.0 and s.blend(1.0) == 1.0 and np.isclose(s.blend(0.5), 0.5)
    xs = np.linspace(0, 1, 101)
    assert np.all(np.diff([s.blend(x) for x in xs]) >= 0)
    a, b = np.zeros(6), np.ones(6)
    assert np.array_equal(s(a, 0.0), a)
    np.testing.assert_allclose(s(b, 0.0), a)  # a step starts a blend from the old set-point
    np.testing.assert_allclose(s(b, 0.1), 0.5 * b)
    np.testing.assert_allclose(s(b, 0.2), b)


def test_sigmoid_lag_stays_bounded_on_a_ramp_at_1_khz_commands():
    """Set-points every 1 ms on a 1 rad/s ramp: the reference trails by at most about two
    blend durations and does not drift away (a restart on every set-point would)."""
    s = SigmoidSmoother(duration=0.2)
    t = np.arange(0, 5.0, 0.001)
    ref = np.array([s(np.full(6, ti), ti)[0] for ti in t])
    lag = t - ref
    assert lag.max() <= 2 * 0.2 + 1e-9
    assert lag[-1000:].max() - lag[-1000:].min() < 0.25  # periodic, not growing
    assert np.all(np.diff(ref) >= -1e-12)  # monotone, no overshoot


def test_slave_keeps_the_branch_and_holds_when_unreachable():
    arm = CrsA465()
    ctrl = SlaveController(0.001, SlaveConfig(gravity_ff=False), q0=Q_READY,
                           command_period=0.1)  # set-points 0.1 s apart: 0.05 rad is slow
    T = arm.forward(Q_READY + 0.05)
    assert ctrl.set_target(T)
    np.testing.assert_allclose(ctrl.q_cmd, Q_READY + 0.05, atol=1e-9)
    far = T.copy()
    far[:3, 3] = [3.0, 0.0, 0.5]
    assert not ctrl.set_target(far) and ctrl.unreachable
    np.testing.assert_allclose(ctrl.q_cmd, Q_READY + 0.05, atol=1e-9)  # held


def test_slave_commands_respect_the_joint_speed_limits():
    arm = CrsA465()
    ctrl = SlaveController(0.001, SlaveConfig(gravity_ff=False), q0=Q_READY)
    jump = Q_READY + np.array([0.3, 0.0, 0.0, 0.0, 0.0, 0.1])  # a 0.3 rad step in 1 ms
    assert ctrl.set_target(arm.forward(jump)) and ctrl.speed_limited
    step = ctrl.q_cmd - Q_READY
    np.testing.assert_allclose(np.max(np.abs(step) / (ctrl.cfg.max_speed * 0.001)), 1.0)
    np.testing.assert_allclose(step / np.linalg.norm(step), (jump - Q_READY) / np.linalg.norm(
        jump - Q_READY), atol=1e-9)  # along the same joint-space direction
    for _ in range(200):
        ctrl.set_target(arm.forward(jump))
    np.testing.assert_allclose(ctrl.q_cmd, jump, atol=1e-9)
    assert not ctrl.speed_limited


def test_map_home_to_ready_and_back():
    tm = TeleopMap(scale=2.0)
    T = tm.master_to_slave(DEV.home_pose)
    np.testing.assert_allclose(T, CrsA465().forward(Q_READY), atol=1e-15)
    Tm = DEV.home_pose.copy()
    Tm[:3, :3] = exp_so3([0.1, -0.2, 0.3])
    Tm[:3, 3] += [0.01, 0.02, -0.03]
    np.testing.assert_allclose(tm.slave_to_master_pose(tm.master_to_slave(Tm)), Tm, atol=1e-14)
    push_away = DEV.home_pose.copy()
    push_away[2, 3] -= 0.01  # stylus away from the operator (-k) ...
    d = tm.master_to_slave(push_away)[:3, 3] - T[:3, 3]
    np.testing.assert_allclose(d, [0.02, 0, 0], atol=1e-15)  # ... tool away from the base
    with pytest.raises(ValueError, match="scale"):
        TeleopMap(scale=-1.0)


# -- safety ----------------------------------------------------------------------------------
def test_watchdog_trips_on_missed_tick_and_nan_and_rearms():
    wd = Watchdog(rearm_ticks=3)
    assert wd.check(True, np.ones(3))
    assert not wd.check(False)
    assert wd.tripped and wd.trips == 1 and "missed tick" in wd.pop_events()[0][1]
    assert not wd.check(True, np.array([np.nan]))  # still tripped, no new trip counted
    assert wd.trips == 1
    assert [wd.check(True, np.ones(1)) for _ in range(3)] == [False, False, True]
    assert not wd.tripped and "re-armed" in wd.pop_events()[-1][1]


# -- the coupled loop ------------------------------------------------------------------------
def _hold_script(T):
    return lambda t: (T, np.zeros(6))


def test_nan_reading_trips_the_watchdog_and_never_reaches_an_actuator():
    cfg = LoopConfig(duration=0.3, master=MasterConfig(force_scale=0.5))
    loop = TeleopLoop(cfg, _hold_script(DEV.home_pose))
    loop.inject("ft_nan", 0.2, 0.21)  # a sensor fault between 0.2 and 0.21 s
    tripped_at = None
    for _ in range(300):
        loop.tick()
        assert np.all(np.isfinite(loop.data.ctrl))
        if loop.watchdog.tripped and tripped_at is None:
            tripped_at = loop.data.time
            assert np.all(loop.data.ctrl[loop.master_sim.actuators] == 0.0)
    assert tripped_at is not None and 0.2 <= tripped_at < 0.22
    assert loop.stats["watchdog_trips"] == 1


def test_watchdog_zeroes_master_torques_when_a_command_is_not_finite():
    loop = TeleopLoop(LoopConfig(duration=0.3, master=MasterConfig(force_scale=0.5)),
                      _hold_script(DEV.home_pose))
    loop.inject("master_tau_nan", 0.1505, 0.16)
    saw_trip = False
    for _ in range(300):
        loop.tick()
        ms = loop.master_sim
        assert np.all(np.isfinite(loop.data.ctrl))
        if loop.watchdog.tripped:
            saw_trip = True
            assert np.all(loop.data.ctrl[ms.actuators] == 0.0)
    assert saw_trip and loop.stats["watchdog_trips"] == 1


def test_controller_fault_is_a_missed_tick(tmp_path):
    loop = TeleopLoop(LoopConfig(duration=0.3, master=MasterConfig(force_scale=0.5)),
                      _hold_script(DEV.home_pose))
    loop.inject("missed_tick", 0.1, 0.102)  # e.g. a controller that raised
    for _ in range(300):
        loop.tick()
        assert np.all(np.isfinite(loop.data.ctrl))
        if 0.1 <= loop.data.time - 0.001 < 0.102:
            assert loop.watchdog.tripped
            assert np.all(loop.data.ctrl[loop.master_sim.actuators] == 0.0)
    assert loop.stats["watchdog_trips"] == 1 and not loop.watchdog.tripped  # re-armed


def test_a_time_only_script_evaluated_ahead_gives_the_inputs_of_each_block():
    """The same free-motion script with and without ``time_only``: blocks of every size
    (7, 13, 50, 1, 49, then across the 1000-tick chunk, then one tick at a time) give the
    same rows bit for bit (but the controller's wall-clock time)."""

    class PerBlock:  # the script's batch, without the promise: evaluated block by block
        def __init__(self, script):
            self.batch = script.batch

        def __call__(self, t):
            return None

    p = scenarios.parameters("free-motion", duration=1.5)
    sizes = [7, 13, 50, 1, 49] + [50] * 20 + [1] * 30
    out = []
    for wrap in (False, True):
        cfg, script, push = scenarios.get("free-motion").build(p)
        assert script.time_only
        loop = TeleopLoop(cfg, PerBlock(script) if wrap else script, push)
        out.append(np.concatenate([loop.run(k).copy() for k in sizes]))
        assert (loop._ahead is None) == wrap  # the wrapped one never evaluated ahead
    keep = np.arange(TELEOP_LAYOUT.width) != TELEOP_LAYOUT.column("/loop/timing",
                                                                  "controller_s")
    assert np.array_equal(out[0][:, keep].view(np.uint64), out[1][:, keep].view(np.uint64))


@pytest.mark.parametrize("clock", ["tsc", "clock_gettime"])
def test_a_deadline_shorter_than_any_tick_is_missed_on_either_clock(clock):
    """The controllers' time is taken on the tick clock (the TSC where it is invariant, else
    clock_gettime): a 1 ns budget is missed by every tick's real work, so the watchdog trips
    at the first tick and stays tripped; a 1 s budget is met by every tick."""
    import twin.teleop.kernel as K

    for deadline, trips in ((1e-9, 1), (1.0, 0)):
        loop = TeleopLoop(LoopConfig(duration=0.05, deadline=deadline),
                          _hold_script(DEV.home_pose))
        if clock == "clock_gettime":
            loop._lp[K.LP_CLOCK_S] = 0.0
        elif loop._lp[K.LP_CLOCK_S] == 0.0:
            pytest.skip("no invariant TSC here (the loop reads clock_gettime)")
        loop.run(50)
        assert loop.stats["watchdog_trips"] == trips
        assert loop.watchdog.tripped == bool(trips)
        ct = loop.stats["controller_time"]
        assert np.all((ct > 0) & (ct < 1.0))  # seconds, measured


def test_the_tsc_counts_seconds_as_the_os_clock_does():
    import time

    from twin.sim._mjc import cycle_seconds, read_cycles

    s = cycle_seconds()
    if s == 0.0:
        pytest.skip("no invariant TSC here (the loop reads clock_gettime)")
    assert 1e-10 < s < 1e-8  # a 0.1-10 GHz counter

    def read():  # the read bracketed most tightly by two of the OS clock's, of 5
        best = None
        for _ in range(5):
            p0, c, p1 = time.perf_counter(), read_cycles(), time.perf_counter()
            if best is None or p1 - p0 < best[0]:
                best = (p1 - p0, c, (p0 + p1) / 2)
        return best[1], best[2]

    (c0, p0) = read()
    time.sleep(0.2)
    (c1, p1) = read()
    assert (c1 - c0) * s == pytest.approx(p1 - p0, rel=5e-3)


def test_a_run_that_raises_is_reported_as_error(tmp_path, monkeypatch):
    real_step = TeleopLoop.step

    def step(self, n, log=None):  # a block at a time: the raise comes after tick 50
        if self.tick_index >= 50:
            raise RuntimeError("boom")
        return real_step(self, min(n, BLOCK_TICKS), log)

    monkeypatch.setattr(TeleopLoop, "step", step)
    with pytest.raises(RuntimeError):
        run_scenario("idle", scenarios.parameters("idle", duration=0.2), tmp_path,
                     progress=False)
    assert json.loads((tmp_path / "idle.summary.json").read_text())["status"] == "error"
    assert read_run(tmp_path / "idle.mcap").metadata["run_end"]["status"] == "error"


def test_free_motion_scenario_keeps_the_loops_closed_and_tracks(tmp_path):
    """The scenario itself (not a test path): closure < 1e-5 m, the slave follows the mapped
    master within a few mm, no watchdog trip, no MuJoCo warning."""
    s = run_scenario("free-motion", scenarios.parameters("free-motion", duration=2.5),
                     tmp_path, progress=False)
    assert s["closure_violation_max_m"] < 1e-5
    assert s["watchdog_trips"] == 0 and s["mujoco_warnings"] == 0
    run = read_run(s["log"], topics=["/slave/pose", "/slave/pose_cmd"])
    a = run.series("/slave/pose")["pose.position"]
    c = run.series("/slave/pose_cmd")["pose.position"]
    err = np.linalg.norm(a - c, axis=1)
    assert np.sqrt(np.mean(err[500:] ** 2)) < 3e-3  # after the first 0.5 s


@pytest.mark.parametrize("name", sorted(scenarios.SCENARIOS))
def test_same_seed_same_log_every_topic(tmp_path, name):
    """Every scenario, every topic of the log: the same seed gives the same values bit for
    bit, another seed other F/T noise."""
    p = scenarios.parameters(name, duration=0.3)
    a = run_scenario(name, p, tmp_path / "a", progress=False)
    b = run_scenario(name, p, tmp_path / "b", progress=False)
    ra, rb = read_run(a["log"]), read_run(b["log"])
    # the ideal network's log leaves out /network (twin.teleop.run.IDEAL_LAYOUT)
    assert "/network" not in ra.topics
    for tl in TELEOP_LAYOUT.topics:
        if tl.topic in ("/loop/timing", "/network"):  # wall-clock time, not a result
            continue
        sa, sb = ra.series(tl.topic), rb.series(tl.topic)
        assert sa.keys() == sb.keys()
        for key in sa:
            np.testing.assert_array_equal(sa[key], sb[key], err_msg=f"{tl.topic} {key}")
    assert ra.events() == rb.events()
    c = run_scenario(name, scenarios.parameters(name, duration=0.3, seed=1), tmp_path / "c",
                     progress=False)
    fa = ra.series("/slave/wrench")["force"]
    assert not np.array_equal(read_run(c["log"]).series("/slave/wrench")["force"], fa)


def test_log_has_every_topic_and_the_scenario_metadata(tmp_path):
    s = run_scenario("idle", scenarios.parameters("idle", duration=0.2), tmp_path,
                     progress=False)
    run = read_run(s["log"])
    for topic in ("/master/joint_state", "/master/motors", "/master/pose", "/master/wrench_cmd",
                  "/slave/pose_cmd", "/slave/pose_ref", "/slave/pose", "/slave/joint_state",
                  "/slave/wrench", "/closure"):
        assert len(run.series(topic)["t"]) == 200, topic
    assert len(run.tf_series("slave_base", "tool")["t"]) == 20
    meta = run.metadata["scenario"]
    assert meta["scenario"] == "idle" and meta["seed"] == 0 and "mujoco_version" in meta
    t = run.series("/master/pose")["t"]
    np.testing.assert_allclose(np.diff(t), 0.001, atol=1e-9)  # 1 kHz, simulated time
    tf = run.tf_series("master_base", "stylus")
    np.testing.assert_allclose(np.diff(tf["t"]), 0.010, atol=1e-9)  # /tf at 100 Hz
    summary = json.loads((tmp_path / "idle.summary.json").read_text())
    assert summary["ticks"] == 200 and summary["status"] == "completed"


def test_interrupted_run_leaves_a_readable_log(tmp_path, monkeypatch):
    real_step = TeleopLoop.step

    def step(self, n, log=None):  # a block at a time: the interrupt comes after tick 150
        if self.tick_index >= 150:
            raise KeyboardInterrupt
        return real_step(self, min(n, BLOCK_TICKS), log)

    monkeypatch.setattr(TeleopLoop, "step", step)
    with pytest.raises(KeyboardInterrupt):
        run_scenario("idle", scenarios.parameters("idle", duration=1.0), tmp_path,
                     progress=False)
    run = read_run(tmp_path / "idle.mcap")
    assert len(run.series("/master/pose")["t"]) == 150
    assert run.metadata["run_end"]["status"] == "interrupted"
    summary = json.loads((tmp_path / "idle.summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["ticks"] == 150


def test_idle_master_stays_stable_and_comes_to_rest(tmp_path):
    s = run_scenario("idle", scenarios.parameters("idle", duration=2.0), tmp_path,
                     progress=False)
    assert s["master_final_speed_rad_s"] < 1e-3
    assert s["watchdog_trips"] == 0 and s["closure_violation_max_m"] < 1e-5
    p = read_run(s["log"]).series("/master/pose")["pose.position"]
    assert np.linalg.norm(p[-1, :2] - [0.02, 0.02]) < 5e-3  # rests near where it was let go
    assert np.abs(p[-1] - p[-200]).max() < 1e-6  # and stays there


def test_pushing_the_tool_is_felt_at_the_master():
    """A 20 N push on the slave's tool along -z0 (down) with feedback on: the master
    renders force_scale * 20 N along the mapped axis (-z0 maps to -j, down in {B}), and the
    torques the motors really apply (through drives, 13-bit D/A and (B.1)-(B.3), then
    Kt * I) make that wrench: J^T ctrl = wrench_cmd."""
    cfg = LoopConfig(duration=1.0, master=MasterConfig(force_scale=0.02))
    push = Push(force=lambda t: np.array([0.0, 0.0, -20.0]) if t > 0.4 else np.zeros(3))
    loop = TeleopLoop(cfg, _hold_script(DEV.home_pose), push)
    for _ in range(20):
        rows = loop.run(50)
    last = rows[-1]
    c = TELEOP_LAYOUT.column("/master/wrench_cmd", "force")
    w = last[c:c + 6]
    assert w[1] < 0 and abs(w[1] + 0.4) < 0.05 * 0.4  # 0.02 * 20 N down, within 5 %
    assert abs(w[0]) < 0.02 and abs(w[2]) < 0.02
    c = TELEOP_LAYOUT.column("/master/motors", "counts")
    q = loop.encoders.decode(last[c:c + 7].astype(np.int64))  # what the controller decoded
    applied = loop.data.ctrl[loop.master_sim.actuators]
    np.testing.assert_allclose(DEV.jacobian(q).T @ applied, w, atol=2e-3 * 0.4 + 1e-4)


def test_no_force_is_rendered_before_the_tare_and_readings_are_whole_counts():
    """The tare window opens at ``tare_at`` and averages TARE_SAMPLES readings; its last
    sample is still read untared (the tool's weight, ~4 N), so the master renders nothing
    up to and including it, and the slave's feedback from the tick after.  Every reading is
    a whole number of the sensor's counts (FORCE_RESOLUTION, TORQUE_RESOLUTION)."""
    from twin.hardware import FORCE_RESOLUTION, TARE_SAMPLES, TORQUE_RESOLUTION

    cfg = LoopConfig(duration=0.3, master=MasterConfig(force_scale=0.02))
    loop = TeleopLoop(cfg, _hold_script(DEV.home_pose), None)
    rows = np.vstack([loop.run(50).copy() for _ in range(6)])  # run() reuses its buffer
    t = rows[:, 0]
    ft = rows[:, TELEOP_LAYOUT.column("/slave/wrench", "force"):][:, :6]
    w = rows[:, TELEOP_LAYOUT.column("/master/wrench_cmd", "force"):][:, :6]
    first_tared = cfg.tare_at + TARE_SAMPLES * cfg.control_dt  # the window's ticks after
    untared = t < first_tared - 1e-9
    assert np.abs(ft[untared & (t >= cfg.tare_at), 2]).min() > 3.0  # the weight, untared
    assert (w[untared] == 0).all()
    assert np.abs(ft[~untared, :3]).max() < 0.5  # tared: noise (0.05 N) and the arm's motion
    assert np.abs(w[~untared]).max() > 0  # and rendered from then on
    res = np.array([FORCE_RESOLUTION] * 3 + [TORQUE_RESOLUTION] * 3)
    np.testing.assert_array_equal(ft / res, np.round(ft / res))


@pytest.mark.parametrize("args, msg", [
    (["run", "idle", "--set", "nosuch=1"], "nosuch: unknown key"),
    (["run", "idle", "--set", "offset_x=abc"], "offset_x: expected float"),
    (["run", "idle", "--set", "offset_x=0.5"], "offset_x: 0.5 is outside"),
    (["run", "free-motion", "--set", "smoothing=cubic"], "smoothing: 'cubic' is not valid"),
    (["run", "nosuch"], "scenario: 'nosuch' is unknown"),
    (["run", "idle", "--set", "novalue"], "--set: expected key=value"),
    (["run", "idle", "--set", "duration=nan"], "duration: must be a finite number"),
    (["run", "free-motion", "--set", "amp_x=inf"], "amp_x: must be a finite number"),
    (["run", "idle", "--foxglove-rate", "nan"], "--foxglove-rate: expected 0 to 1000"),
    (["run", "idle", "--foxglove-rate", "-1"], "--foxglove-rate: expected 0 to 1000"),
    (["run", "idle", "--foxglove-rate", "1001"], "--foxglove-rate: expected 0 to 1000"),
])
def test_bad_scenario_parameters_exit_2(args, msg, capsys, tmp_path):
    assert cli.main(args + ["--out", str(tmp_path)]) == 2
    assert msg in capsys.readouterr().err


def test_foxglove_rate_sets_the_copies_and_zero_leaves_the_full_rate_rows(tmp_path):
    """--foxglove-rate 50: the poses copied at 50 rows per simulated second, the body frames
    and arrows (every third published row) at 50/3; 0: only /ticks and /events, the same
    rows as at 100."""
    from twin.teleop.run import DERIVED_EVERY

    rows = {}
    for rate in (50, 0, 100):
        out = tmp_path / str(rate)
        assert cli.main(["run", "free-motion", "--duration", "0.6", "--quiet", "--out",
                         str(out), "--foxglove-rate", str(rate)]) == 0
        run = read_run(out / "free-motion.mcap")
        rows[rate] = run.rows()
        if rate == 0:
            assert set(run.channels) == {"/ticks", "/events"}
            continue
        assert len(run.raw("/slave/pose")) == round(0.6 * rate)
        assert len(run.raw("/forces")) == len(run.published(every=DERIVED_EVERY)) == \
            math.ceil(round(0.6 * rate) / DERIVED_EVERY)
    timing = TELEOP_LAYOUT.column("/loop/timing", "controller_s")
    for rate in (50, 0):  # every value of every tick but the wall-clock timing
        a, b = np.delete(rows[rate], timing, axis=1), np.delete(rows[100], timing, axis=1)
        np.testing.assert_array_equal(a, b)


def test_exact_log_flag_keeps_every_bit_and_the_default_rounds(tmp_path):
    """``twin run --exact-log``: the log's rows are the loop's, bit for bit (no resolution);
    the default log's are those rows at twin.log.resolution's resolution."""
    runs = {}
    for flag in ([], ["--exact-log"]):
        out = tmp_path / ("exact" if flag else "default")
        assert cli.main(["run", "free-motion", "--duration", "0.3", "--quiet", "--out",
                         str(out), *flag]) == 0
        runs[bool(flag)] = read_run(out / "free-motion.mcap")
    exact, default = runs[True], runs[False]
    assert exact.resolution is None and default.resolution is not None
    timing = default.layout.column("/loop/timing", "controller_s")
    a = np.delete(default.rows(), timing, axis=1)
    b = np.delete(default.resolution.apply(exact.rows()), timing, axis=1)
    np.testing.assert_array_equal(a.view(np.uint64), b.view(np.uint64))
    assert not np.array_equal(np.delete(exact.rows(), timing, axis=1), a)


def test_unwritable_out_dir_exit_2(capsys, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert cli.main(["run", "idle", "--out", str(blocker / "sub")]) == 2
    assert "--out: cannot write" in capsys.readouterr().err


def test_run_list(capsys):
    assert cli.main(["run", "--list"]) == 0
    out = capsys.readouterr().out
    assert "idle" in out and "free-motion" in out


@pytest.mark.parametrize("module", ["twin.kinematics", "twin.controllers.master",
                                    "twin.controllers.slave", "twin.controllers.mapping",
                                    "twin.hardware", "twin.log"])
def test_layers_below_the_simulation_import_no_simulator(module):
    """Dependencies point one way: kinematics, controllers, hardware and logs import no
    MuJoCo (controllers see counts and readings, never simulator state)."""
    import subprocess
    import sys

    code = f"import sys, {module}; sys.exit(1 if 'mujoco' in sys.modules else 0)"
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


def test_force_feedback_scenario_renders_along_master_x_then_y_then_z(tmp_path):
    """§6.2: pushes on the tool along the axes that map onto master x, y, z are rendered at
    the master along x, then y, then z, at force_scale times the push (here 30 N)."""
    p = scenarios.parameters("force-feedback", ["ramp=0.3", "hold=0.3", "rest=0.2"],
                             duration=4.4)
    s = run_scenario("force-feedback", p, tmp_path, progress=False)
    assert s["watchdog_trips"] == 0
    w = read_run(s["log"], topics=["/master/wrench_cmd"]).series("/master/wrench_cmd")
    period = 2 * 0.3 + 0.3 + 0.2
    for axis in range(3):
        mid = 1.0 + axis * period + 0.3 + 0.15  # the middle of the hold
        k = int(np.argmin(np.abs(w["t"] - mid)))
        f = w["force"][k]
        expect = p["force_scale"] * p["peak_force"]
        assert abs(f[axis] - expect) < 0.05 * expect, (axis, f)
        assert np.abs(np.delete(f, axis)).max() < 0.05 * expect, (axis, f)


def test_contact_scenario_feels_the_table(tmp_path):
    p = scenarios.parameters("contact", ["approach=1.0", "hold=0.5"], duration=2.6)
    s = run_scenario("contact", p, tmp_path, progress=False)
    assert s["watchdog_trips"] == 0 and s["mujoco_warnings"] == 0
    run = read_run(s["log"], topics=["/master/wrench_cmd", "/slave/pose"])
    z = run.series("/slave/pose")["pose.position"][:, 2]
    assert z.min() < p["table_height"] and z.min() > p["table_height"] - 0.002  # touches
    f = run.series("/master/wrench_cmd")
    hold = (f["t"] > 1.2) & (f["t"] < 1.5)
    up = f["force"][hold, 1]  # +j: the table pushes the tool up, the master pushes the hand up
    assert up.min() > 0.1 and up.max() < 1.5


def test_velocity_estimate_during_a_watchdog_trip_is_one_update_per_tick():
    """While the watchdog holds the slave, (5.53)'s derivative filter still gets exactly one
    update per tick (the Python loop called the PD twice per tripped tick, which shrank the
    estimate to 40 %): the estimate equals the backward-Euler recursion on the measured
    (quantised) joint angles of every tick."""
    from twin.teleop.loop import SLAVE_COUNTS_PER_REV

    loop = TeleopLoop(LoopConfig(duration=0.3), _hold_script(DEV.home_pose))
    loop.inject("ft_nan", 0.1, 0.11)  # trips at 0.1 s, re-arms 100 good ticks later
    rows = np.concatenate([loop.run(50).copy() for _ in range(3)] + [loop.run(25).copy()])
    assert loop.watchdog.tripped and loop.watchdog.trips == 1  # t = 0.174: still held
    c = TELEOP_LAYOUT.column("/slave/joint_state", "position")
    step = 2 * math.pi / SLAVE_COUNTS_PER_REV
    theta = np.floor(rows[:, c:c + 6] / step + 0.5) * step
    tf, dt = loop.slave_ctrl.cfg.tau_f, loop.cfg.control_dt
    v = np.zeros(6)
    for k in range(1, len(theta)):
        v = (tf * v + (theta[k] - theta[k - 1])) / (tf + dt)
    np.testing.assert_array_equal(loop.slave_ctrl.velocity_estimate, v)
    assert np.abs(v).max() > 0  # the arm moves: the comparison has something to compare


def test_tf_frames_hold_the_poses_of_their_own_stamp(tmp_path):
    """In the log, a /tf frame equals the pose topic of the same stamp (the Python loop
    wrote /tf after mj_step2: stamped t + 1 ms, holding the poses of t)."""
    s = run_scenario("idle", scenarios.parameters("idle", duration=0.2), tmp_path,
                     progress=False)
    run = read_run(s["log"])
    pose = run.series("/slave/pose")
    tf = run.tf_series("slave_base", "tool")
    k = np.searchsorted(pose["t"], tf["t"])
    np.testing.assert_array_equal(pose["t"][k], tf["t"])
    np.testing.assert_array_equal(pose["pose.position"][k], tf["translation"])
    np.testing.assert_array_equal(pose["pose.orientation"][k], tf["rotation"])


def test_speed_event_counts_set_points_not_ticks():
    """With a set-point every 5 ms, "speed-limited for 20 set-points in a row" fires at the
    20th limited set-point, 95 ms after the first (the Python loop counted ticks: 19 ms)."""
    from twin.scenarios.scripts import hold_still

    T = DEV.home_pose.copy()
    T[0, 3] += 0.04  # the hand holds the stylus off home; scaled 5x the slave must run
    T[1, 3] += 0.03
    loop = TeleopLoop(LoopConfig(duration=1.0, command_period=0.005, position_scale=5.0),
                      hold_still(T))
    limited = []  # (tick time, limited) at each set-point
    for k in range(300):
        loop.run(1)
        if k % 5 == 0:
            limited.append((k * 1e-3, loop.slave_ctrl.speed_limited))
    events = [t for t, _, text in loop.pop_events() if "speed-limited" in text]
    first = next(t for t, f in limited if f)
    run = [f for _, f in limited[limited.index((first, True)):]][:20]
    assert all(run)  # 20 limited set-points in a row from the first one
    assert events and events[0] == pytest.approx(first + 19 * 0.005, abs=1e-9)


def test_mujoco_warnings_are_named_and_counted_across_auto_resets():
    """A NaN state makes MuJoCo warn and reset the data (zeroing its counters); each such
    warning is one event naming its mjtWarning, however many resets came before."""
    loop = TeleopLoop(LoopConfig(duration=0.3), _hold_script(DEV.home_pose))
    loop.run(50)
    for _ in range(2):
        loop.data.qpos[loop.master_sim.motor_qpos[0]] = np.nan
        loop.run(50)
        assert np.all(np.isfinite(loop.data.ctrl))
    texts = [text for _, level, text in loop.pop_events() if text.startswith("simulator")]
    assert len(texts) == 2 and all("mjWARN_BADQPOS" in t for t in texts)
    assert loop.stats["mujoco_warnings"] == 2


def test_a_deadline_must_be_positive():
    with pytest.raises(ValueError, match="deadline: must be a positive time"):
        TeleopLoop(LoopConfig(duration=0.1, deadline=0.0), _hold_script(DEV.home_pose))


def test_the_tick_memo_key_tells_signed_zeros_and_nans_apart():
    """The compiled tick reuses the master's estimate and the slave's IK answer while their
    inputs repeat bit for bit (twin.teleop.kernel.control); its key must not take -0.0 for
    0.0 (atan2 tells them apart) nor a NaN for anything.  That reusing is exact is the parity
    test's to show (tests/test_parity.py: a key that ignored the speed limit's moving
    set-point failed it in idle at tick 236)."""
    from twin.teleop.kernel import _same_bits

    for same in (_same_bits, _same_bits.py_func):
        a = np.array([0.0, 1.0, -2.5])
        assert same(a, a.copy())
        assert not same(np.array([0.0, 1.0]), np.array([-0.0, 1.0]))
        assert not same(np.array([np.nan]), np.array([np.nan]))
        assert not same(np.array([1.0, 2.0]), np.array([1.0, np.nextafter(2.0, 3.0)]))


def _memo_runs(name, overrides, faults=(), ticks=600):
    """Rows of ``ticks`` ticks stepped in 50-tick blocks (the tick's memo reuses answers
    within a block) and one tick per call (``run(1)``: a new scratch each call, so nothing
    is ever reused), with events; same scenario, same seed."""
    out = []
    for block in (50, 1):
        p = scenarios.parameters(name, [f"{k}={v}" for k, v in overrides.items()])
        cfg, script, push = scenarios.get(name).build(p)
        loop = TeleopLoop(cfg, script, push)
        for fault in faults:
            loop.inject(*fault)
        rows = [loop.run(block).copy() for _ in range(ticks // block)]
        out.append((np.concatenate(rows), list(loop.events)))
    return out


@pytest.mark.parametrize("name, overrides, faults, ticks, expect", [
    ("free-motion", {"duration": 1.0, "command_period": 0.003}, (), 600, []),
    ("free-motion", {"duration": 3.0, "position_scale": 5.0}, (), 3000,
     ["speed-limited", "unreachable", "reachable again"]),
    ("contact", {"duration": 1.0, "approach": 0.4, "architecture": "wave",
                 "delay_ms": 100.0}, (), 600, []),
    ("contact", {"duration": 1.0, "approach": 0.4, "architecture": "tdpa", "delay_ms": 50.0,
                 "loss": 0.1, "jitter_ms": 5.0}, (), 600, []),
    ("free-motion", {"duration": 1.0}, (("encoder-stuck", 0.2, 0.3, "A1"),
                                        ("controller-exception", 0.35, 0.4),
                                        ("encoder-jump", 0.45, 0.46, "A4", 40.0)), 600,
     ["encoders disagree", "fault detected: controller-exception", "re-armed"]),
])
def test_the_tick_memo_changes_no_value(name, overrides, faults, ticks, expect):
    """Whole blocks (the memo of the master's estimate and the slave's IK answer on) and
    single ticks (off) give the same bits in every column but the wall-clock timing, and the
    same events: with a set-point every 3 ticks, a slave driven out of reach and speed
    limited, wave and tdpa over a delayed, lossy channel, and injected faults."""
    (a, ev_a), (b, ev_b) = _memo_runs(name, overrides, faults, ticks)
    keep = np.ones(a.shape[1], bool)
    keep[TELEOP_LAYOUT.column("/loop/timing", "controller_s")] = False
    np.testing.assert_array_equal(a[:, keep], b[:, keep])
    assert ev_a == ev_b
    for what in expect:  # the case does reach what it is there for
        assert any(what in text for _, _, text in ev_a), what
