"""Every model file compiles without warnings and steps 5 s under deterministic
pseudo-random actuation without a MuJoCo warning (menagerie's smoke test); the exported
scene equals the composed one."""

import mujoco
import numpy as np
import pytest

from twin.sim import crosscheck, scene
from twin.sim.models import load_model, model_path

MODELS = crosscheck.model_names()  # every models/*.xml


def test_the_model_files_are_the_known_ones():
    """A new model file joins every test below by itself; this lists what there is."""
    assert {"haptic6dof", "crs_a465", "scene"} <= set(MODELS)


@pytest.mark.parametrize("name", MODELS)
def test_every_model_file_steps_5_s_without_warnings(name):
    assert crosscheck.step_model(name, seconds=5.0, seed=3) == 0


@pytest.mark.parametrize("name", MODELS)
def test_same_seed_same_trajectory(name):
    def run():
        m = load_model(model_path(name))
        d = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, d, 0)
        rng = np.random.default_rng(7)
        lo, hi = m.actuator_ctrlrange.T
        for _ in range(300):
            d.ctrl[:] = 0.05 * rng.uniform(lo, hi)
            mujoco.mj_step(m, d)
        return d.qpos.copy()

    np.testing.assert_array_equal(run(), run())


def test_exported_scene_is_the_composed_one():
    assert model_path("scene").read_text() == scene.scene_xml()


def test_scene_home_and_table():
    s = scene.Scene.load()
    assert s.master.closure_violation().max() < 1e-12
    tool = s.data.site_xpos[s.slave.site_tool]
    top = s.data.geom_xpos[s.table_geom][2] + s.model.geom_size[s.table_geom][2]
    assert top == pytest.approx(scene.TableSpec().height, abs=1e-12)
    assert 0.0 < tool[2] - top < 0.15  # the ready tool point hovers above the surface
    moved = scene.Scene.load(scene.TableSpec(height=0.25, x=0.5))
    g = moved.table_geom
    assert moved.data.geom_xpos[g][2] + moved.model.geom_size[g][2] == pytest.approx(0.25)
    assert [moved.model.camera(i).name for i in range(moved.model.ncam)] == [
        "overview", "master_closeup", "slave_closeup"]


@pytest.mark.parametrize("kw, match", [(dict(height=2.0), "table height"),
                                       (dict(x=-1.0), "table x")])
def test_bad_table_is_rejected(kw, match):
    with pytest.raises(ValueError, match=match):
        scene.compile_scene(scene.TableSpec(**kw))


def _step_time(s, steps=200):
    """MuJoCo's timed step time after ``steps`` steps of scene ``s`` under a constant push,
    and the state they reach."""
    d = s.data
    d.qfrc_applied[:] = 0.5 * np.arange(s.model.nv) / s.model.nv  # some motion
    for _ in range(steps):
        mujoco.mj_step(s.model, d)
    state = np.concatenate([d.qpos, d.qvel, d.qacc, d.sensordata])
    return d.timer[mujoco.mjtTimer.mjTIMER_STEP].duration, state


def test_the_scene_steps_without_mujocos_profiler_timers_and_the_same_physics():
    """Loading a twin scene switches MuJoCo's profiler timers off (the mujoco package's
    ``mjcb_time``: 4 % of a step, read by nothing in the twin), though they were on:
    ``d.timer``'s times stay at zero; ``profiler_timers(True)`` brings back the package's
    timer; the physics is the same bits either way."""
    from twin.sim._mjc import _timer_slot, profiler_timers

    was_on = _timer_slot().value is not None
    try:
        profiler_timers(True)
        off_time, off_state = _step_time(scene.Scene.load(hand_mass=0.3))
        s = scene.Scene.load(hand_mass=0.3)
        profiler_timers(True)
        on_time, on_state = _step_time(s)
    finally:
        profiler_timers(was_on)
    assert off_time == 0.0 and on_time > 0.0
    assert np.array_equal(off_state, on_state) and np.abs(off_state[:19]).max() > 0


def test_a_timer_of_the_users_own_is_left_alone():
    """A timer set with ``mujoco.set_mjcb_time`` is neither cleared by loading a scene nor
    replaced by ``profiler_timers``: MuJoCo's step times come from it."""
    from twin.sim._mjc import _timer_slot, profiler_timers

    was_on = _timer_slot().value is not None
    clock = iter(range(0, 10**9, 2))  # 2 "seconds" a call
    try:
        mujoco.set_mjcb_time(lambda: float(next(clock)))
        s = scene.Scene.load()
        profiler_timers(True)
        profiler_timers(False)
        assert _timer_slot().value is not None  # MuJoCo's own slot, not the bindings' record
        step_time, _ = _step_time(s, steps=3)
    finally:
        mujoco.set_mjcb_time(None)
        profiler_timers(was_on)
    # the fake clock's whole seconds (a real clock's would be microseconds), two a read
    assert step_time >= 3 * 2.0 and step_time % 2.0 == 0.0
