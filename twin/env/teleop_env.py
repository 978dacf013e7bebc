"""A dm_env environment of one side of the twin: :class:`TeleopEnv`.

The agent is the controller of one side (docs/teleop.md, "Your controller"): it sees what
that side's controller sees and returns what it writes; the other side is the built-in
controller (or one given), the operator is the scenario's script.  One step is one tick
of the loop (1 ms of simulated time), cut at the controller interface
(``TeleopLoop.begin_tick`` / ``end_tick``).  Spaces, units, frames, the rewards and the
seeding are in docs/env.md.

This module defines no numba kernel (twin/env is outside the numba cache's key,
twin/_jit.py ``_NOT_COMPILED_DIRS``): it runs the loop's compiled halves from Python.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path

import dm_env
import numpy as np
from dm_env import specs
from numpy.typing import ArrayLike

from twin import scenarios
from twin.hardware import DriveBank
from twin.log.ticks import TELEOP_LAYOUT as _L
from twin.teleop.loop import TeleopLoop

SIDES = ("master", "slave")
#: Selectable rewards (docs/env.md, "Reward"); None (0 every step) is allowed too.
REWARDS = ("tracking", "force")
#: The reward each side gets unless ``reward=`` says otherwise.
DEFAULT_REWARD = {"slave": "tracking", "master": "force"}

#: A controller of the other side: a spec ``PKG.MOD:NAME``, a class, an instance with
#: ``step`` (or ``__call__``), or a function (twin.controllers.interface).
ControllerLike = str | type | Callable[..., ArrayLike]

_EFFORT_M = _L.column("/master/joint_state", "effort")
_F64 = np.float64


def _observation_spec(side: str) -> dict[str, specs.Array]:
    """The named arrays a controller of ``side`` is called with (twin.controllers.interface):
    unbounded, since a reading may be NaN (a faulty sample), as the interface passes it."""
    if side == "master":
        shapes = {"t": (), "counts": (7,), "wrench": (6,)}
    else:
        shapes = {"t": (), "T_cmd": (4, 4), "q": (6,), "ft": (6,)}
    return {k: specs.Array(s, _F64, name=k) for k, s in shapes.items()}


def _observation(loop: TeleopLoop, side: str) -> dict[str, np.ndarray]:
    if side == "master":
        t, counts, wrench = loop.master_observation()
        return {"t": np.array(t), "counts": counts, "wrench": wrench}
    t, T_cmd, q, ft = loop.slave_observation()
    return {"t": np.array(t), "T_cmd": T_cmd, "q": q, "ft": ft}


class TeleopEnv(dm_env.Environment):
    """One side of the twin as a ``dm_env.Environment`` (one step = one 1 ms tick).

    Args:
        scenario: a scenario of ``twin run --list`` (default ``free-motion``).
        params: overrides of its parameters, ``{"amp_x": 0.02}`` or ``["amp_x=0.02"]``
            (validated as ``--set`` is: ``twin.scenarios.parameters``; bad ones raise
            ``twin.scenarios.ParamError`` naming the key).
        side: the side the agent controls, ``"slave"`` (action: 6 joint torques, N m) or
            ``"master"`` (action: 7 motor currents, A).
        seed: seeds the episodes: the k-th episode after construction runs the loop with
            the k-th seed drawn from ``numpy.random.default_rng(seed)``; None: the
            scenario's ``seed`` parameter seeds that generator.
        ticks: episode length in ticks; None: the scenario's ``duration`` / 1 ms.
        other: a controller of the other side (a spec ``PKG.MOD:NAME``, class, instance or
            function; docs/teleop.md), None: the built-in one.
        reward: ``"tracking"``, ``"force"`` or None (0); default: tracking for the slave,
            force for the master (docs/env.md, "Reward").
        log_dir: if given, each episode is logged as ``twin run`` logs a run, to
            ``log_dir/SCENARIO-NNNN.mcap`` (NNNN the episode's number from 0; the log's
            rows are the episode's ticks, its events the loop's: ``loop.events`` is then
            emptied as they are written); None: no log.
    """

    def __init__(self, scenario: str = "free-motion",
                 params: Mapping[str, object] | Iterable[str] | None = None,
                 side: str = "slave", seed: int | None = None, ticks: int | None = None,
                 other: ControllerLike | None = None, reward: str | None = "default",
                 log_dir: str | os.PathLike | None = None) -> None:
        if side not in SIDES:
            raise ValueError(f"side: {side!r} is unknown; choose master or slave")
        if reward == "default":
            reward = DEFAULT_REWARD[side]
        if reward is not None and reward not in REWARDS:
            raise ValueError(f"reward: {reward!r} is unknown; choose one of {REWARDS} or None")
        self.scenario = sc = scenarios.get(scenario)
        if isinstance(params, Mapping):
            self.params = scenarios.parameters(scenario, seed=seed)
            for key, value in params.items():
                if key not in sc.schema:
                    raise scenarios.ParamError(f"{key}: unknown key; valid keys: "
                                               f"{sorted(sc.schema)}")
                self.params[key] = sc.schema[key].check(key, value)
            if seed is not None:  # the argument wins over a seed in params
                self.params["seed"] = sc.schema["seed"].check("seed", seed)
        else:
            self.params = scenarios.parameters(scenario, params, seed=seed)
        cfg, _, _ = self.scenario.build(self.params)
        if ticks is None:
            ticks = round(cfg.duration / cfg.control_dt)
        elif isinstance(ticks, bool) or not isinstance(ticks, int) or ticks < 1:
            raise ValueError(f"ticks: must be a whole number >= 1, got {ticks!r}")
        if isinstance(other, str):  # a bad spec is named now, not at the first reset
            from twin.controllers.interface import check

            check([s for s in SIDES if s != side][0], other, where="other")
        self.side, self.other, self.reward_kind, self.ticks = side, other, reward, ticks
        self.control_dt = cfg.control_dt
        self._seeds = np.random.default_rng(self.params["seed"])
        self._action_spec = self._bounds()
        self._obs_spec = _observation_spec(side)
        self.loop: TeleopLoop | None = None
        self.log_dir = None if log_dir is None else Path(log_dir)
        self._log = None
        self.episodes = 0  # episodes begun
        self._action = None
        self._k = 0
        self._reset_next = True

    # -- specs --------------------------------------------------------------------------------
    def _bounds(self) -> specs.BoundedArray:
        if self.side == "master":
            # the largest current each drive delivers (the 13-bit D/A's +-5 V through
            # (B.1)-(B.3), capped at the motor's peak current: twin/hardware/drives.py)
            hi = np.asarray(DriveBank.master().max_current, dtype=_F64)
            return specs.BoundedArray((7,), _F64, -hi, hi, name="currents")
        # the slave actuators' ctrlrange (models/crs_a465.xml; MuJoCo clamps to it)
        from twin.sim.scene import Scene

        cfg, script, _ = self.scenario.build(self.params)
        scene = Scene.load(cfg.table, hand_mass=cfg.grip.hand_mass if script else 0.0)
        lo, hi = scene.model.actuator_ctrlrange[scene.slave.actuators].T.astype(_F64)
        return specs.BoundedArray((6,), _F64, lo.copy(), hi.copy(), name="torques")

    def action_spec(self) -> specs.BoundedArray:
        return self._action_spec

    def observation_spec(self) -> dict[str, specs.Array]:
        return self._obs_spec

    def reward_spec(self) -> specs.Array:
        return specs.Array((), _F64, name="reward")

    def discount_spec(self) -> specs.BoundedArray:
        return specs.BoundedArray((), _F64, 0.0, 1.0, name="discount")

    # -- episodes -----------------------------------------------------------------------------
    def reset(self, episode_seed: int | None = None) -> dm_env.TimeStep:
        """A new episode: a fresh loop, seeded by ``episode_seed`` (0..2**31-1) or else by
        the next seed of the environment's generator; its first tick opened."""
        if episode_seed is None:
            episode_seed = int(self._seeds.integers(0, 2**31 - 1))
        p = dict(self.params, seed=self.scenario.schema["seed"].check("seed", episode_seed))
        cfg, script, push = self.scenario.build(p)
        users = {self.side: self._policy()}
        if self.other is not None:
            users[[s for s in SIDES if s != self.side][0]] = self.other
        self._close_log("interrupted", "reset before the episode's end")
        self.loop = loop = TeleopLoop(cfg, script, push, controllers=users)
        for f in p.get("faults", []):  # scripted faults, as twin run injects them
            loop.inject(f["kind"], f["start"], f["end"], channel=f["channel"],
                        value=f.get("value") or 0.0)
        self._k = 0
        self._reset_next = False
        if self.log_dir is not None:
            self._open_log(p)
        self.episodes += 1
        loop.begin_tick()
        self._tau_render = loop.renderer_torques.tolist()
        return dm_env.restart(_observation(loop, self.side))

    def _policy(self):
        """The agent's action of this tick as the loop's user controller of the side, so
        that the safety layer checks it as it checks any controller's (its events name it
        ``TeleopEnv.step``)."""
        def action(*obs):
            return self._action

        action.__name__ = "TeleopEnv.step"
        return action

    def step(self, action: ArrayLike) -> dm_env.TimeStep:
        """Close the open tick with ``action`` (the side's command), open the next one.

        A non-finite action is caught by the safety layer as a user controller's bad value
        is (no command this tick, the watchdog trips, an error event in ``loop.events``);
        an action of another shape raises ValueError."""
        if self._reset_next:
            return self.reset()
        a = np.asarray(action, dtype=_F64)
        if a.shape != self._action_spec.shape:
            raise ValueError(f"action: shape {a.shape}, expected {self._action_spec.shape}")
        loop = self.loop
        self._action = a
        last = self._k + 1 >= self.ticks
        row = loop.advance(loop.ask(), self._write if self._log is not None else None,
                           split=last and self._log is not None)
        e = row[_EFFORT_M:_EFFORT_M + 7].tolist()
        force_err = math.sqrt(sum((x - y) ** 2 for x, y in zip(e, self._tau_render, strict=True)))
        self._tau_render = loop.renderer_torques.tolist()
        obs = _observation(loop, self.side)
        if self.reward_kind == "tracking":
            reward = -self.tracking_error()
        elif self.reward_kind == "force":
            reward = -force_err
        else:
            reward = 0.0
        self._k += 1
        if last:
            self._reset_next = True
            self._close_log("completed")
            return dm_env.truncation(np.float64(reward), obs)
        return dm_env.transition(np.float64(reward), obs)

    @property
    def renderer_torques(self) -> np.ndarray:
        """(7,) the built-in renderer's motor torques on the open tick (N m, A1..A7): what
        the ``force`` reward compares the delivered torques with; ``/ loop.motors.kt`` are
        the currents it would command (not an observation: the real master's computer
        has no second renderer)."""
        return np.array(self._tau_render)

    def tracking_error(self) -> float:
        """The slave tool point's distance to its pose command on the open tick (m): the
        simulated tool position in the slave base {0} (``/slave/pose``) against the
        command's (``/slave/pose_cmd``), as the row of this tick will record them."""
        loop = self.loop
        d, s = loop.data, loop.slave_sim
        R = d.site_xmat[s.site_base].tolist()  # row-major 3x3
        b, p = d.site_xpos[s.site_base].tolist(), d.site_xpos[s.site_tool].tolist()
        cmd = loop.pose_command()  # T_cmd row-major
        w = [p[i] - b[i] for i in range(3)]
        err2 = 0.0
        for i in range(3):  # (R^T w)_i - p_cmd_i, in plain floats: a few us, not numpy's 40
            e = R[i] * w[0] + R[3 + i] * w[1] + R[6 + i] * w[2] - cmd[4 * i + 3]
            err2 += e * e
        err = math.sqrt(err2)
        return err if math.isfinite(err) else math.inf

    # -- the optional log ---------------------------------------------------------------------
    def _open_log(self, p: dict) -> None:
        from twin.log import RunLogger
        from twin.log.resolution import teleop_resolution
        from twin.teleop.loop import TF_FRAMES, static_frames

        name = self.scenario.name
        meta = {"scenario": name, "seed": p["seed"], "parameters": p,
                "env": {"side": self.side, "episode": self.episodes, "ticks": self.ticks,
                        "reward": self.reward_kind}}
        self._log = RunLogger(self.log_dir / f"{name}-{self.episodes:04d}.mcap", meta,
                              resolution=teleop_resolution(),  # as twin run writes its logs
                              static_frames=static_frames(self.loop), tf_frames=TF_FRAMES,
                              handle_signals=False)  # the caller's program owns its signals

    def _write(self, k: int, block_end: bool) -> None:
        """The rows of the block up to tick ``k`` (closed) and their events to the log."""
        self._log.write_block(self.loop.rows[:k + 1], self.loop.pop_events())

    def _close_log(self, status: str, reason: str = "") -> None:
        if self._log is not None:
            done = self.loop.block_ticks_closed if self.loop is not None else 0
            if status != "completed" and done:  # the closed ticks of the unfinished block
                rows = self.loop.rows[:done]
                ev = [e for e in self.loop.pop_events() if e[0] <= rows[-1, 0]]
                self._log.write_block(rows, ev)
            self._log.close(status, reason)
            self._log = None

    def close(self) -> None:
        self._close_log("interrupted", "environment closed before the episode's end")
        self.loop = None
