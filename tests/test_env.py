"""twin.env (docs/env.md): the dm_env environment and its Gymnasium adapter pass their
ecosystems' conformance suites; an episode is the loop's own run with the agent as the
side's controller; the rewards are the documented measures; seeding reproduces episodes;
the safety layer catches a bad action."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from absl.testing import absltest
from dm_env import StepType, test_utils

from twin import scenarios
from twin.env import GymTeleopEnv, TeleopEnv
from twin.hardware import DriveBank
from twin.log.ticks import TELEOP_LAYOUT as L
from twin.teleop.loop import TeleopLoop

POSE = L.column("/slave/pose", "pose.position")
CMD = L.column("/slave/pose_cmd", "pose.position")
EFFORT_S = L.column("/slave/joint_state", "effort")
TICKS = 12  # an episode the conformance suite's 20 actions run past (its LAST -> FIRST)


class SlaveConformance(test_utils.EnvironmentTestMixin, absltest.TestCase):
    def make_object_under_test(self):
        return TeleopEnv(ticks=TICKS, seed=1)


class MasterConformance(test_utils.EnvironmentTestMixin, absltest.TestCase):
    def make_object_under_test(self):
        return TeleopEnv("idle", side="master", ticks=TICKS, seed=1)


def _episode(env, action, ticks):
    """Observations (reset's and each step's) and rewards of one episode."""
    obs, rewards = [env.reset().observation], []
    for _ in range(ticks):
        ts = env.step(action(obs[-1]))
        obs.append(ts.observation)
        rewards.append(ts.reward)
    return obs, rewards, ts


def _pd(obs):
    """A joint hold towards the ready pose's readings, N m (any function of the reading)."""
    return np.clip(-50.0 * (obs["q"] - _Q0), -4.0, 4.0)


_Q0 = TeleopEnv(ticks=1).reset().observation["q"]


def test_an_episode_is_the_loops_own_run_with_that_controller():
    # 120 ticks cross two blocks of 50 (the fused close-open and the block's end)
    env = TeleopEnv(ticks=120, seed=7)
    obs, _, last = _episode(env, _pd, 120)
    assert last.step_type is StepType.LAST and last.discount == 1.0
    seen = []

    def ctl(t, T_cmd, q, ft):
        seen.append((t, T_cmd, q, ft))
        return _pd({"q": q})

    p = dict(env.params, seed=env.loop.cfg.seed)
    cfg, script, push = scenarios.get("free-motion").build(p)
    loop = TeleopLoop(cfg, script, push, controllers={"slave": ctl})
    for _ in range(120 // 40):
        loop.run(40)
    assert len(seen) == 120
    for o, (t, T_cmd, q, ft) in zip(obs[:120], seen, strict=True):
        assert float(o["t"]) == t
        np.testing.assert_array_equal(o["T_cmd"], T_cmd)
        np.testing.assert_array_equal(o["q"], q)
        np.testing.assert_array_equal(o["ft"], ft)
    np.testing.assert_array_equal(env.loop.data.qpos, loop.data.qpos)


def test_the_slave_reward_is_minus_the_tool_position_error_after_the_action():
    env = TeleopEnv(ticks=60, seed=2)
    env.reset()
    rewards, rows = [], []
    for k in range(60):
        rewards.append(env.step(_pd(_obs(env))).reward)
        rows.append(env.loop.rows[k % 50].copy())  # the row of tick k, just closed
    rows = np.array(rows)
    err = np.linalg.norm(rows[:, POSE:POSE + 3] - rows[:, CMD:CMD + 3], axis=1)
    # step k's reward: the tool against the command at tick k+1, once the action acted
    np.testing.assert_allclose(-np.array(rewards[:-1]), err[1:], rtol=1e-9, atol=1e-15)
    assert np.all(err[1:] > 0)


def _obs(env):
    t, T_cmd, q, ft = env.loop.slave_observation()
    return {"q": q}


def test_the_master_reward_is_minus_the_torque_error_to_the_built_in_renderer():
    # force-feedback: the push on the tool starts at 1 s; from then the renderer's torques
    # are the felt wrench's.  The drives deliver quantised currents (13-bit D/A).
    env = TeleopEnv("force-feedback", {"ramp": 0.05}, side="master", ticks=1100, seed=0)
    env.reset()
    drives, kt = DriveBank.master(), env.loop.motors.kt
    for _ in range(1030):  # the built-in renderer's currents, to the push
        env.step(env.renderer_torques / kt)
    gaps_builtin, gaps_zero = [], []
    for k in range(30):
        tau = env.renderer_torques
        assert np.linalg.norm(tau) > 1e-3
        action = tau / kt if k % 2 == 0 else np.zeros(7)
        r = env.step(action).reward
        delivered = kt * drives.command(action).current
        np.testing.assert_allclose(-r, np.linalg.norm(delivered - tau), rtol=1e-9,
                                   atol=1e-12)
        (gaps_builtin if k % 2 == 0 else gaps_zero).append(-r)
    # the renderer's own currents score far better than none
    assert max(gaps_builtin) < 0.1 * min(gaps_zero)


def test_identical_seeds_give_identical_episodes_and_others_differ():
    runs = []
    for seed in (3, 3, 4):
        env = TeleopEnv(ticks=40, seed=seed)
        runs.append([_episode(env, _pd, 40) for _ in range(2)])
    (a1, a2), (b1, b2), (c1, _) = runs
    for x, y in ((a1, b1), (a2, b2)):
        assert x[1] == y[1]
        for ox, oy in zip(x[0], y[0], strict=True):
            for key in ox:
                np.testing.assert_array_equal(ox[key], oy[key])
    # the F/T noise is the seed's: another seed, or the next episode, reads other noise
    ft = [np.array([o["ft"] for o in run[0]]) for run in (a1, a2, c1)]
    assert not np.array_equal(ft[0], ft[1]) and not np.array_equal(ft[0], ft[2])


def test_a_nan_action_is_caught_by_the_safety_layer():
    env = TeleopEnv(ticks=80, seed=0)
    env.reset()
    for _ in range(20):
        env.step(_pd(_obs(env)))
    bad = _pd(_obs(env))
    bad[2] = np.nan
    env.step(bad)
    loop = env.loop
    assert loop.watchdog.trips == 1
    assert any(lvl == "error" and "controller: slave TeleopEnv.step returned a non-finite" in text
               for _, lvl, text in loop.events)
    row = loop.rows[20]
    assert np.all(np.isfinite(row[EFFORT_S:EFFORT_S + 6]))  # the hold's torques, not NaN
    assert np.all(np.isfinite(loop.data.ctrl))


def test_bad_arguments_and_actions_are_named():
    with pytest.raises(ValueError, match="side"):
        TeleopEnv(side="left")
    with pytest.raises(scenarios.ParamError, match="amp_w"):
        TeleopEnv(params={"amp_w": 0.01})
    with pytest.raises(scenarios.ParamError, match="amp_x"):
        TeleopEnv(params=["amp_x=9"])  # outside its range
    with pytest.raises(ValueError, match="ticks"):
        TeleopEnv(ticks=0)
    with pytest.raises(ValueError, match="other: no module 'mylab'"):
        TeleopEnv(other="mylab.ctl:Renderer")
    env = TeleopEnv(ticks=5)
    env.reset()
    with pytest.raises(ValueError, match="action"):
        env.step(np.zeros(7))


def test_the_episode_length_is_the_scenarios_duration():
    env = TeleopEnv(params={"duration": 0.03})
    _, rewards, last = _episode(env, lambda o: np.zeros(6), 30)
    assert last.last() and len(rewards) == 30
    assert float(last.observation["t"]) == pytest.approx(0.030, abs=1e-9)


def test_the_gymnasium_adapter_passes_check_env():
    from gymnasium.utils.env_checker import check_env

    for side, scenario in (("slave", "free-motion"), ("master", "idle")):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            check_env(GymTeleopEnv(scenario=scenario, side=side, ticks=20))
        # only the documented warnings: physical (not normalised) action units, unbounded
        # observations, no render modes (docs/env.md)
        texts = [str(w.message) for w in caught]
        assert all("normalized" in t or "infinity" in t or "render" in t for t in texts), texts


def test_gymnasium_reset_seed_reproduces_an_episode():
    env = GymTeleopEnv(ticks=15)
    eps = []
    for seed in (11, 11, 12):
        obs, _ = env.reset(seed=seed)
        seq = [obs["ft"]]
        for _ in range(15):
            obs, r, term, trunc, _ = env.step(np.zeros(6))
            seq += [obs["ft"], np.array([r])]
        assert trunc and not term
        eps.append(np.concatenate(seq))
    np.testing.assert_array_equal(eps[0], eps[1])
    assert not np.array_equal(eps[0], eps[2])
    # GymTeleopEnv(seed=s) seeds its first episode as reset(seed=s) does
    obs, _ = GymTeleopEnv(seed=11, ticks=15).reset()
    np.testing.assert_array_equal(obs["ft"], eps[0][:6])


def test_the_other_side_can_be_a_given_controller():
    calls = []

    def still(t, counts, wrench):  # a master that commands no current
        calls.append(t)
        return np.zeros(7)

    env = TeleopEnv(ticks=20, other=still)
    _episode(env, _pd, 20)
    assert len(calls) == 20
    current = L.column("/master/motors", "current")
    zero = DriveBank.master().command(np.zeros(7)).current  # the D/A's zero code's current
    np.testing.assert_array_equal(env.loop.rows[:20, current:current + 7],
                                  np.tile(zero, (20, 1)))


def test_an_episode_logged_is_its_ticks_and_events(tmp_path):
    from twin.log import read_run

    env = TeleopEnv(ticks=160, seed=5, log_dir=tmp_path)
    env.reset()
    rows = []
    for k in range(160):
        ts = env.step(_pd(_obs(env)))
        rows.append(env.loop.rows[k % 50].copy())
    assert ts.last()
    env.reset()  # the second episode's log, cut by close: interrupted
    for _ in range(10):
        env.step(_pd(_obs(env)))
    env.close()
    run = read_run(tmp_path / "free-motion-0000.mcap")
    assert run.status == "completed"
    # 3 blocks and 10 ticks, at twin run's resolution
    from twin.log.resolution import teleop_resolution

    assert run.resolution.to_json() == teleop_resolution().to_json()
    want = teleop_resolution().apply(np.array(rows))
    np.testing.assert_array_equal(run.rows().view(np.uint64), want.view(np.uint64))
    assert not np.array_equal(run.rows(), np.array(rows))
    assert any("F/T sensor tared" in text for _, _, text in run.events())  # at 0.15 s
    assert run.metadata["scenario"]["env"]["side"] == "slave"
    cut = read_run(tmp_path / "free-motion-0001.mcap")
    assert cut.status == "interrupted" and len(cut.rows()) == 10  # the ticks closed
