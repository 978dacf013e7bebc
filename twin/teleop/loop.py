"""The coupled teleoperation loop: one process, physics and control at 1 kHz, one scene.

:class:`TeleopLoop` builds the scene, the device models, the controllers and the operator,
and runs them in blocks of ticks compiled as one kernel (:func:`twin.teleop.kernel.run_blocks`:
``mj_step1`` -> sense -> control -> guard -> actuate -> record -> ``mj_step2`` per tick).
Python runs once per call of up to ``RUN_TICKS`` ticks (20 blocks): it evaluates the
operator's script (a ``time_only`` script 20 blocks at a time) and the pushes for the
call's times, draws the F/T noise, and turns the kernel's event codes into text.  A
``RunLogger`` given to :meth:`TeleopLoop.run` takes each block from the kernel itself
(twin.log.handoff); a block with events ends the kernel's call, and Python logs it with
them.  With a
controller of the user's own for a side (``controllers=``; twin.controllers.interface),
the loop runs tick by tick instead: the tick's two compiled halves (``kernel.tick_open``,
``kernel.tick_close``) with that controller called from Python between them.

The kernel sees everything as arrays that the Python objects own (``kernel_state`` /
``kernel_params`` of the encoders, drives, motors, F/T sensor, watchdog and controllers),
so those objects tell the truth after a block (``loop.watchdog.tripped``,
``loop.slave_ctrl.q_cmd``, ...).  Argument groups of the kernel, built once here:

* ``mjb``: MuJoCo's buffers, in place: qpos, qvel, ctrl, xfrc_applied, site_xpos,
  site_xmat, xipos, sensordata, body_mass, body_inertia, warning counters, xpos, xmat,
  eq_data.
* ``idx``: master motor qpos, dof, actuators; slave qpos, dof, actuators; F/T sensordata
  addresses; ``ints`` (stylus body, hand body, master base site, stylus site, tool body,
  tool site, slave base site, handle site); the master's connect ids and their bodies.
* ``dev``: encoder params/state, drive params, Kt, RMS params/state, F/T params/state.
* ``ctl``: master geometry, render params, torque limit, last pose; the map (R_map, home,
  ready); the F/T calibration (R_6_ft, p_6_ft); CRS geometry, limits, weights; slave
  params/state; the sigmoid's params/start/goal/scalars.
* ``gsd``: the slave gravity model's chain, copied out of the model (twin.sim.gravity).
* ``op``: operator params, per-tick hand targets, twists and activity of the block,
  scratch, last grip wrench; ``push``: per-tick push forces of the block.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from twin.controllers.mapping import TeleopMap
from twin.controllers.master import MasterConfig, MasterController
from twin.controllers.slave import SlaveConfig, SlaveController
from twin.hardware import (
    FORCE_RESOLUTION,
    TORQUE_RESOLUTION,
    DriveBank,
    EncoderBank,
    ForceTorqueSensor,
    MotorBank,
)
from twin.hardware.ft_sensor import TARE_SAMPLES
from twin.log.handoff import HS_SIZE
from twin.log.ticks import TELEOP_LAYOUT
from twin.network import NetworkConfig
from twin.network.config import stylus_axis_0
from twin.scenarios.faults import FAULT_KINDS as _TAKES_CHANNEL
from twin.sim._mjc import MJ, cycle_seconds
from twin.sim.gravity import MasterGravity, SlaveGravity
from twin.sim.operator import Grip, Operator, Script, operator_scratch
from twin.sim.scene import Scene, TableSpec

from . import kernel as K
from .safety import Watchdog, rearm_event, trip_event

#: Slave joint encoder resolution (rad per count), an ESTIMATE: the CRS A465's joint angles
#: are read by incremental encoders on geared servos; 1000 lines x 4 (quadrature) x 100:1
#: gives 400,000 counts per joint revolution.
SLAVE_COUNTS_PER_REV = 400_000

#: Consecutive speed-limited set-points before an event is logged (20 ms at 1 kHz).
SPEED_EVENT_TICKS = 20

#: Ticks per block: the log's unit of loss (a killed run loses at most two blocks, 100 ms).
BLOCK_TICKS = 50
NOISE_ROWS = 20 * BLOCK_TICKS  # F/T noise rows drawn at once
AHEAD_BLOCKS = 20  # blocks of a time-only script evaluated at once (_ahead_inputs)
#: Ticks of one :meth:`TeleopLoop.run` with the built-in controllers (20 blocks): the Python
#: around a kernel's call, cold after it, cost 1.6 us a tick in calls of one block
#: (benchmarks/loop_profile.py; entering and leaving the kernel, the inputs, the hand-over,
#: the events), 0.9 us in calls of 20 with the profile's own clock reads (docs/teleop.md).
RUN_TICKS = AHEAD_BLOCKS * BLOCK_TICKS

MASTER_JOINT_NAMES = ["A1", "A2", "A3", "A4", "A5", "A6", "A7"]
SLAVE_JOINT_NAMES = ["J1", "J2", "J3", "J4", "J5", "J6"]

#: A master joint rate the device does not reach (rad/s), an ESTIMATE: the scenarios turn
#: a motor at 2.4 rad/s, the unpowered master falling (idle without its counterbalance, or
#: held off by the watchdog) at 18; a count step per tick above this rate (64 counts of
#: the 4000-count encoders, 23 of the roll's 1440) is an encoder glitch (``encoder-jump``).
MAX_JOINT_RATE = 100.0

#: Command current (A) above which a drive's delivered current is checked, an ESTIMATE
#: (the thesis describes no current monitor; we assume one read each tick): 5.6 % of the
#: smallest peak current (0.36 A, A7, docs/hardware.md), so that a monitor's offset of a
#: few mA would not raise a false alarm.
DRIVE_CHECK_MIN_A = 0.02

#: Fault kinds (``TeleopLoop.inject``, the ``--fault`` option and a scenario's ``faults``;
#: names and channels from twin.scenarios.faults): kernel code, and whether it takes a motor.
_CODES = {"encoder-nan": K.FAULT_ENCODER_NAN, "encoder-stuck": K.FAULT_ENCODER_STUCK,
          "encoder-jump": K.FAULT_ENCODER_JUMP, "drive-fail": K.FAULT_DRIVE_FAIL,
          "ft-nan": K.FAULT_FT_NAN, "ft-dropout": K.FAULT_FT_DROPOUT,
          "ft-saturate": K.FAULT_FT_SATURATE, "controller-exception": K.FAULT_CONTROLLER_EXCEPTION,
          "deadline-miss": K.FAULT_MISSED_TICK, "master-tau-nan": K.FAULT_MASTER_TAU_NAN}
FAULT_KINDS = {name: (_CODES[name], chan) for name, chan in _TAKES_CHANNEL.items()}
_KIND_NAMES = {code: name for name, (code, _) in FAULT_KINDS.items()}



class BlockSink(Protocol):
    """Where :meth:`TeleopLoop.run` hands its blocks of rows: a ``twin.log.RunLogger`` (which
    also takes them from the compiled kernel, ``kernel_handoff``), a
    ``twin.teleop.run.RowsSink``, or anything with this method (and, optionally, a
    ``layout`` whose width is the columns it takes)."""

    def write_block(self, rows: np.ndarray,
                    events: Sequence[tuple[float, str, str]] = ()) -> None: ...


@dataclass
class Push:
    """An external force on the slave's tool point (world = slave base frame), e.g. a hand
    pressing on the tool beyond the F/T sensor: ``force(t) -> (3,)`` in N; ``batch(ts) ->
    (n, 3)``, if given, evaluates a block of times at once.  A function of the time alone:
    the loop evaluates it for up to a call's 20 blocks at once (and again for the times
    after a call that ended early)."""

    force: Callable[[float], np.ndarray]
    batch: Callable[[np.ndarray], np.ndarray] | None = None


@dataclass
class LoopConfig:
    duration: float = 10.0
    seed: int = 0
    control_dt: float = 0.001
    master: MasterConfig = field(default_factory=MasterConfig)
    slave: SlaveConfig = field(default_factory=SlaveConfig)
    position_scale: float = 1.0
    grip: Grip = field(default_factory=Grip)
    table: TableSpec = field(default_factory=TableSpec)
    ft_noise: float = 0.05  # N (torque noise is this times 0.01 m), estimate of a 65 N sensor
    ft_bias: float = 0.2  # N, constant offset removed by the tare
    #: Step of the F/T readings (N, N m): estimates (twin.hardware.ft_sensor)
    ft_resolution: tuple[float, float] = (FORCE_RESOLUTION, TORQUE_RESOLUTION)
    tare_at: float = 0.05  # s: tare the F/T sensor after this settling time
    command_period: float = 0.001  # s: the slave receives a new set-point this often
    #: Wall-clock budget of one controller tick (s); exceeding it counts as a missed tick
    #: (the watchdog trips).  None: no deadline (headless runs are not real time).
    deadline: float | None = None
    #: The network between the sides (twin.network): the thesis's direct coupling over a
    #: channel that delivers every packet at once unless told otherwise.
    network: NetworkConfig = field(default_factory=NetworkConfig)


def _script_block(script, ts):
    """(T (n, 4, 4), twist (n, 6), active (n,)) of a script over the times ``ts``."""
    batch = getattr(script, "batch", None)
    if batch is not None:
        return batch(ts)
    n = len(ts)
    T, tw, act = np.zeros((n, 4, 4)), np.zeros((n, 6)), np.zeros(n)
    for k, t in enumerate(ts.tolist()):
        target = script(t)
        if target is not None:
            T[k], tw[k], act[k] = target[0], target[1], 1.0
    return T, tw, act


class TeleopLoop:
    """Builds the scene, the device models, the controllers and the operator; runs them.

    Args:
        cfg: the loop's configuration.
        script: the operator's hand motion (``twin.scenarios.scripts``), or None (no hand).
        push: an external push on the slave's tool, or None.
        controllers: ``{"master": C, "slave": C}`` (either or both): a controller of that
            side's own instead of the built-in one, C a spec ``PKG.MOD:NAME`` or the class,
            instance or function (``twin.controllers.interface``; docs/teleop.md, "Your
            controller").  The loop then runs tick by tick, calling it from Python.
    """

    def __init__(self, cfg: LoopConfig, script: Script | None = None,
                 push: Push | None = None,
                 controllers: Mapping[str, object] | None = None) -> None:
        self.cfg = cfg
        self.scene = Scene.load(cfg.table, hand_mass=cfg.grip.hand_mass if script else 0.0)
        self.model, self.data = self.scene.model, self.scene.data
        m, d = self.model, self.data
        if cfg.deadline is not None and not (math.isfinite(cfg.deadline) and cfg.deadline > 0):
            raise ValueError(f"deadline: must be a positive time in s or None, got "
                             f"{cfg.deadline!r}")
        if abs(m.opt.timestep - cfg.control_dt) > 1e-12:
            raise ValueError(f"control_dt: {cfg.control_dt} s differs from the scene's "
                             f"physics step {m.opt.timestep} s")
        self.rng = np.random.default_rng(cfg.seed)
        self.master_sim, self.slave_sim = ms, ss = self.scene.master, self.scene.slave
        # Device models (what the controllers see).
        self.encoders = EncoderBank.master()
        self.drives = DriveBank.master()
        self.motors = MotorBank.master()
        noise = [cfg.ft_noise] * 3 + [cfg.ft_noise * 0.01] * 3
        self.ft = ForceTorqueSensor.slave(noise_std=noise, bias=[cfg.ft_bias] * 3 + [0.0] * 3,
                                          rng=self.rng, force_resolution=cfg.ft_resolution[0],
                                          torque_resolution=cfg.ft_resolution[1])
        self.slave_step = 2 * math.pi / SLAVE_COUNTS_PER_REV
        # Controllers.
        self.map = TeleopMap(scale=cfg.position_scale)
        # The counterbalance's mass model is the scene's own (a private MjData of it).
        self.master_gravity = MasterGravity(m, prefix=ms.prefix)
        gravity_m = self.master_gravity if cfg.master.gravity_comp else None
        # The torque each motor can really make through its drive (the D/A range caps it
        # below stall, docs/hardware.md): the renderer scales the whole vector within it.
        reachable = np.minimum(self.motors.stall_torque, self.motors.kt * self.drives.max_current)
        self.master_ctrl = MasterController(self.encoders, reachable, cfg.master,
                                            gravity=gravity_m)
        # The feed-forward's mass model is the scene's own (its arm's bodies, copied).
        self.slave_gravity = SlaveGravity(m, prefix=ss.prefix)
        self.slave_ctrl = SlaveController(cfg.control_dt, cfg.slave,
                                          q0=ss.joint_angles(), gravity=self.slave_gravity
                                          if cfg.slave.gravity_ff else None,
                                          command_period=cfg.command_period)
        self.watchdog = Watchdog()
        self.script = script
        self.operator = Operator(m, d, ms, script, cfg.grip) if script else None
        self.push = push
        # Continuous-rating watch: RMS current over a thermal time constant (an estimate of
        # the order of a winding's, 20 s; the thesis and our data give none).
        self.rms = self.motors.rms_monitor(20.0)
        self._command_every = max(1, round(cfg.command_period / cfg.control_dt))
        self.events: list[tuple[float, str, str]] = []
        self.controller_time: list[np.ndarray] = []
        self._build_kernel_args()
        self._user_controllers(dict(controllers or {}))

    # -- set-up -------------------------------------------------------------------------------
    def _ft_calibration(self):
        """Constant sensor-to-tool geometry, known by calibration (not read each tick)."""
        d, s = self.data, self.slave_sim
        R_tool = d.site_xmat[s.site_tool].reshape(3, 3)
        R_ft = d.site_xmat[s.site_ft].reshape(3, 3)
        p = d.site_xpos[s.site_ft] - d.site_xpos[s.site_tool]
        return np.ascontiguousarray(R_tool.T @ R_ft), np.ascontiguousarray(R_tool.T @ p)

    def _build_kernel_args(self):
        m, d, cfg = self.model, self.data, self.cfg
        ms, ss = self.master_sim, self.slave_sim
        i64 = np.int64
        self._fn = np.array(MJ.table(), dtype=np.uint64)
        self._mjb = (d.qpos, d.qvel, d.ctrl, d.xfrc_applied, d.site_xpos, d.site_xmat, d.xipos,
                     d.sensordata, m.body_mass, m.body_inertia, d.warning.number, d.xpos,
                     d.xmat, m.eq_data)
        tool_body = int(m.site_bodyid[ss.site_tool])
        hand = self.operator.hand_body if self.operator else -1
        ints = np.array([ms.body_stylus, hand, ms.site_base, ms.site_stylus, tool_body,
                         ss.site_tool, ss.site_base, ms.site_handle], dtype=i64)
        eq_ids = np.ascontiguousarray(ms.eq_ids, dtype=i64)
        eq_body = np.ascontiguousarray(np.stack([m.eq_obj1id[eq_ids], m.eq_obj2id[eq_ids]], 1),
                                       dtype=i64)
        ft_adr = np.r_[np.arange(ss.ft_force_adr.start, ss.ft_force_adr.stop),
                       np.arange(ss.ft_torque_adr.start, ss.ft_torque_adr.stop)].astype(i64)
        self._idx = tuple(np.ascontiguousarray(a, dtype=i64) for a in (
            ms.motor_qpos, ms.motor_dof, ms.actuators, ss.qpos_adr, ss.dof_adr, ss.actuators,
            ft_adr)) + (ints, eq_ids, eq_body)
        self._dev = (self.encoders.kernel_params, self.encoders.kernel_state,
                     self.drives.kernel_params, np.ascontiguousarray(self.motors.kt),
                     self.rms.kernel_params, self.rms.kernel_state, self.ft.kernel_params,
                     self.ft.kernel_state)
        mc, sc_, mp, arm = self.master_ctrl, self.slave_ctrl, self.map, self.slave_ctrl.arm
        R_6_ft, p_6_ft = self._ft_calibration()
        sm = sc_.smoother
        self._ctl = (mc.kin.kernel_geometry, mc.kernel_params, mc.limit, mc.kernel_last_pose,
                     mp.R_map, mp.T_master_home, mp.T_slave_ready, R_6_ft, p_6_ft,
                     arm.kernel_geometry, arm.kernel_limits, arm.kernel_weights,
                     sc_.kernel_params, sc_.kernel_state, sm.kernel_params, sm.start, sm.goal,
                     sm.scalars)
        self._gsd = self.slave_gravity.kernel_data
        self._mgd = self.master_gravity.kernel_data
        lp = np.zeros(K.LP_SIZE)
        lp[K.LP_DT] = cfg.control_dt
        lp[K.LP_TARE_AT] = cfg.tare_at
        lp[K.LP_COMMAND_EVERY] = self._command_every
        lp[K.LP_DEADLINE] = -1.0 if cfg.deadline is None else cfg.deadline
        lp[K.LP_SLAVE_STEP] = self.slave_step
        lp[K.LP_RESIDUAL_LIMIT] = cfg.master.residual_limit
        lp[K.LP_SCALE] = self.map.scale
        lp[K.LP_SPEED_EVENT] = SPEED_EVENT_TICKS
        lp[K.LP_TARE_SAMPLES] = TARE_SAMPLES
        lp[K.LP_REARM] = self.watchdog.rearm_ticks
        lp[K.LP_HAS_OPERATOR] = 1.0 if self.operator else 0.0
        lp[K.LP_HAS_PUSH] = 1.0 if self.push else 0.0
        self._lp = lp
        self._ls = np.zeros(K.LS_SIZE)
        self._ls[K.LS_TIME] = d.time
        d.warning.number[:] = 0  # the loop consumes MuJoCo's counters, tick by tick
        self.rows = np.zeros((RUN_TICKS, TELEOP_LAYOUT.width))
        self._ev = np.zeros((4 * BLOCK_TICKS + 16, 4))
        self._noise = np.zeros((0, 6))
        self._noisy = bool(np.any(self.ft.noise_std > 0))
        op_prm = self.operator.kernel_params() if self.operator else np.zeros(8)
        # the operator's own scratch and last grip wrench (the kernel writes them)
        self._op_sc = self.operator.kernel_scratch if self.operator else operator_scratch()
        self._op_wrench = self.operator.wrench_B if self.operator else np.zeros(6)
        self._op_prm = op_prm
        self._faults = np.zeros((8, K.FLT_COLS))
        self._ls[K.LS_LAST_COUNTS:K.LS_LAST_COUNTS + 7] = math.nan  # none read yet
        lp[K.LP_JUMP_COUNTS:K.LP_JUMP_COUNTS + 7] = (MAX_JOINT_RATE * cfg.control_dt
                                                      / np.asarray(self.encoders.step))
        lp[K.LP_DRIVE_MIN] = DRIVE_CHECK_MIN_A
        lp[K.LP_CLOCK_S] = cycle_seconds()  # the controller's time on the TSC, if invariant
        K.clock_since(self._fn, lp, 0.0)  # loaded now, not inside a tick's deadline
        self._steps = np.full(RUN_TICKS, self.model.opt.timestep)
        self._addr = (np.uint64(self.model._address), np.uint64(self.data._address))
        self._no_push = np.zeros((1, 3))
        # no logger: an empty buffer (run_blocks hands nothing over)
        self._no_handoff = (np.zeros((0, 1)), np.zeros(HS_SIZE), np.zeros(3, dtype=np.int64))
        self._ahead: tuple | None = None  # (ts, T, twist, active, script): time-only
        self._ahead_i = 0
        net = cfg.network
        if net.architecture != "direct" and not cfg.master.feedback:
            raise ValueError(f"architecture: {net.architecture} renders the force its ports "
                             "make; it needs the master's feedback on (feedback=true)")
        # the channel's own random stream: the F/T noise's draws stay those of a run without
        rng = np.random.default_rng([cfg.seed, 0x6E6574])
        fb = cfg.master.feedback
        self._net = net.kernel_args(round(cfg.duration / cfg.control_dt) + BLOCK_TICKS,
                                    cfg.control_dt, rng, cfg.master.force_scale if fb else 0.0,
                                    cfg.master.moment_scale if fb else 0.0,
                                    self.map.T_slave_ready, stylus_axis_0(self.map))

    #: Faults :meth:`inject` knows, by name (the old names are kept as aliases).
    FAULTS = {**{k: v[0] for k, v in FAULT_KINDS.items()}, "ft_nan": K.FAULT_FT_NAN,
              "master_tau_nan": K.FAULT_MASTER_TAU_NAN, "missed_tick": K.FAULT_MISSED_TICK}

    def inject(self, fault: str, t_start: float, t_end: float, channel: str | None = None,
               value: float = 0.0) -> None:
        """Inject ``fault`` for ticks with t_start <= t < t_end (s of simulated time).

        Kinds (docs/teleop.md, "Faults"): ``encoder-nan``, ``encoder-stuck``,
        ``encoder-jump`` (``value`` counts), ``drive-fail`` on a motor ``channel`` A1..A7
        (None: all seven); ``ft-nan``, ``ft-dropout``, ``ft-saturate``,
        ``controller-exception``, ``deadline-miss``, ``master-tau-nan``.  The loop must
        detect each, make it safe and recover after it; :meth:`fault_report` says whether
        it did.  At most 8 faults per run."""
        if fault not in self.FAULTS:
            raise ValueError(f"fault: {fault!r} is unknown; choose one of "
                             f"{sorted(FAULT_KINDS)}")
        if not (math.isfinite(t_start) and math.isfinite(t_end) and t_start < t_end):
            raise ValueError(f"t_start, t_end: need finite t_start < t_end, got {t_start}, "
                             f"{t_end}")
        if t_start < self.cfg.control_dt:  # the detectors compare with a good first reading
            raise ValueError(f"t_start: a fault starts after the first tick (>= "
                             f"{self.cfg.control_dt} s), got {t_start}")
        code = self.FAULTS[fault]
        takes_channel = FAULT_KINDS[_KIND_NAMES[code]][1]
        ch = -1
        if channel is not None:
            if not takes_channel:
                raise ValueError(f"channel: {fault} has no channel (got {channel!r})")
            if channel not in MASTER_JOINT_NAMES:
                raise ValueError(f"channel: {channel!r} is not a motor; choose one of "
                                 f"{MASTER_JOINT_NAMES}")
            ch = MASTER_JOINT_NAMES.index(channel)
        if not math.isfinite(value):
            raise ValueError(f"value: must be finite, got {value!r}")
        if code == K.FAULT_ENCODER_JUMP and (value == 0 or value != round(value)):
            raise ValueError(f"value: an encoder jump is a whole number of counts other "
                             f"than 0, got {value!r}")
        free = np.nonzero(self._faults[:, K.FLT_KIND] == 0)[0]
        if not free.size:
            raise ValueError(f"fault: at most {len(self._faults)} injected faults per run")
        self._faults[free[0]] = (code, t_start, t_end, ch, value, math.nan, 0.0, math.nan)

    def fault_report(self) -> list[dict]:
        """Each injected fault: ``kind``, ``channel`` (A1..A7 or None), ``start``, ``end``,
        ``detected_at`` (s, None if never), ``safe`` (detected, and no tick from then to
        its end passed commands to the actuators), ``recovered_at`` (s: the watchdog
        re-armed after its end; None if not yet or never tripped)."""
        out = []
        for kind, t0, t1, ch, value, det, unsafe, rec in self._faults.tolist():
            if kind == 0:
                continue
            name = _KIND_NAMES[int(kind)]
            r = {"kind": name, "channel": MASTER_JOINT_NAMES[int(ch)] if ch >= 0 else None,
                 "start": t0, "end": t1,
                 "detected_at": None if math.isnan(det) else round(det, 9),
                 "safe": bool(not math.isnan(det) and unsafe == 0),
                 "recovered_at": None if math.isnan(rec) else round(rec, 9)}
            if name == "encoder-jump":
                r["value"] = int(value)
            out.append(r)
        return out

    # -- running --------------------------------------------------------------------------------
    @property
    def tick_index(self) -> int:
        return int(self._ls[K.LS_TICK])

    def _block_times(self, n: int) -> np.ndarray:
        """The times of the next n ticks, accumulated as mj_step2 advances d.time."""
        steps = self._steps[:n]
        steps[0] = self._ls[K.LS_TIME]
        ts = np.cumsum(steps)  # sequential sums: t_k+1 = t_k + dt, as mj_step2 adds
        steps[0] = self.model.opt.timestep
        return ts

    def _refill_noise(self, n: int) -> None:
        """At least n rows of F/T noise after the cursor, drawn in order from the run's rng:
        one row per sensor sample, whenever it is taken, as the sensor's own read would."""
        cur = int(self._ls[K.LS_NOISE_CURSOR])
        left = self._noise[cur:]
        if len(left) >= n:
            return
        # drawn 20 blocks at a time: the generator yields the same stream in any chunks
        if self._noisy:
            new = self.rng.standard_normal((NOISE_ROWS, 6))
        else:
            new = np.zeros((NOISE_ROWS, 6))
        self._noise = np.ascontiguousarray(np.concatenate([left, new]))
        self._ls[K.LS_NOISE_CURSOR] = 0.0

    def _script_inputs(self, ts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(T, twist, active) of the operator's script at the times ``ts``, checked."""
        n = len(ts)
        T, tw, act = _script_block(self.script, ts)
        if np.shape(T) != (n, 4, 4) or np.shape(tw) != (n, 6) or np.shape(act) != (n,):
            raise ValueError(f"script: batch() of {n} times must return (T ({n}, 4, 4), "
                             f"twist ({n}, 6), active ({n},)), got shapes "
                             f"{np.shape(T)}, {np.shape(tw)}, {np.shape(act)}")
        return (np.ascontiguousarray(T, dtype=float), np.ascontiguousarray(tw, dtype=float),
                np.ascontiguousarray(act, dtype=float))

    def _ahead_inputs(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The script's (T, twist, active) of the next ``n`` ticks, out of the
        ``AHEAD_BLOCKS`` blocks evaluated at once (a script whose ``time_only`` says its
        batch is a function of each time alone): the Python around a call, cold after a
        compiled block, costs more than the call's work (51 us a block, 16 us warm).  The
        times are the loop's own sequential sums from the chunk's first (``_block_times``),
        so a block's slice holds exactly what a call for the block would give."""
        t_now = self._ls[K.LS_TIME]
        a = self._ahead
        if a is not None and a[4] is self.script:
            i = self._ahead_i
            if not (i < len(a[0]) and a[0][i] == t_now):
                i = int(np.searchsorted(a[0], t_now))
            if i + n <= len(a[0]) and a[0][i] == t_now:
                self._ahead_i = i + n
                return a[1][i:i + n], a[2][i:i + n], a[3][i:i + n]
        steps = np.full(AHEAD_BLOCKS * BLOCK_TICKS, self.model.opt.timestep)
        steps[0] = t_now
        ts = np.cumsum(steps)  # t_k+1 = t_k + dt, as mj_step2 adds (and _block_times)
        self._ahead = (ts, *self._script_inputs(ts), self.script)
        self._ahead_i = n
        return self._ahead[1][:n], self._ahead[2][:n], self._ahead[3][:n]

    def _block_inputs(self, n: int) -> tuple[tuple, np.ndarray]:
        """The operator's (``op``) and the push's inputs of the next ``n`` ticks, and the
        F/T noise they need."""
        # ahead only where the chunk's times are the kernel's (it adds LP_DT to LS_TIME)
        ahead = (self.operator is not None and getattr(self.script, "time_only", False) is True
                 and self._lp[K.LP_DT] == self.model.opt.timestep)
        ts = None if ahead and self.push is None else self._block_times(n)
        if self.operator is not None:
            T, tw, act = self._ahead_inputs(n) if ahead else self._script_inputs(ts)
            op = (self._op_prm, T, tw, act, self._op_sc, self._op_wrench)
        else:
            op = (self._op_prm, np.zeros((1, 4, 4)), np.zeros((1, 6)), np.zeros(1),
                  self._op_sc, self._op_wrench)
        if self.push is not None:
            if self.push.batch is not None:
                push = np.ascontiguousarray(self.push.batch(ts), dtype=float)
            else:
                push = np.array([np.asarray(self.push.force(t), float) for t in ts.tolist()])
            if push.shape != (n, 3):
                raise ValueError(f"push: {n} times must give forces of shape ({n}, 3), got "
                                 f"{push.shape}")
        else:
            push = self._no_push
        self._refill_noise(n)
        return op, push

    @property
    def run_ticks(self) -> int:
        """The most ticks one :meth:`run` takes: ``RUN_TICKS`` with the built-in
        controllers, ``BLOCK_TICKS`` with a controller of the user's own."""
        return BLOCK_TICKS if self._users else RUN_TICKS

    def run(self, n: int = BLOCK_TICKS, log: BlockSink | None = None) -> np.ndarray:
        """Run ``n`` ticks (at most :attr:`run_ticks`) in blocks of ``BLOCK_TICKS``; returns
        their rows (a view, valid until the next call).

        Args:
            n: ticks.
            log: where each block goes with its events, in order, or None (the events are
                then appended to ``self.events``): a ``twin.log.RunLogger`` takes the blocks
                from the compiled kernel itself, one at a time as they are done
                (``RunLogger.kernel_handoff``; the logger's guarantee stands: a killed run
                loses at most two blocks); anything else with ``write_block(rows, events)``
                (``twin.teleop.run.RowsSink``) is handed the blocks after the kernel's call.
                The logged rows are the first ``log.layout.width`` columns of the loop's.
                Events already in ``self.events`` go with the next block that Python
                hands over (a call's last, when the kernel did not).  One thread drives the
                loop and its log.

        With a script that is not ``time_only`` (evaluated once per block, as it may keep
        state), each kernel call runs one block.
        """
        limit = self.run_ticks
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or not 0 < n <= limit:
            raise ValueError(f"n: must be a whole number of ticks in 1..{limit}, got {n!r}")
        if self._users:
            rows = self._run_compiled(n) if self._compiled is not None else self._run_ticks(n)
            if log is not None:
                log.write_block(rows[:, :_log_width(log)], self.pop_events())
            return rows
        width = _log_width(log) if log is not None else 0
        ho = self._no_handoff
        kernel_log = log is not None and hasattr(log, "kernel_handoff")
        # a script that is not time-only is evaluated a block at a time, as it always was
        whole = self.operator is None or getattr(self.script, "time_only", False) is True
        done = 0
        while done < n:
            if kernel_log:
                ho = log.kernel_handoff()  # raises if it is closed or failed
            k = n - done if whole else min(BLOCK_TICKS, n - done)
            op, push = self._block_inputs(k)
            rows = self.rows[done:]
            tick0 = self._ls[K.LS_TICK]
            try:
                ran, handed = K.run_blocks(
                    k, BLOCK_TICKS, self._fn, self._addr[0], self._addr[1], self._lp, self._ls,
                    self._mjb, self._idx, self._dev, self._ctl, self._gsd, self._mgd, op, push,
                    self.watchdog.kernel_state, self._noise, rows, self._ev, self._faults,
                    self._net, ho)
            finally:  # also when a signal's exception comes as the kernel returns
                self.controller_time.append(
                    rows[:int(self._ls[K.LS_TICK] - tick0), _TIMING].copy())
            self._events_to_text()
            if log is not None:  # the blocks the kernel did not hand over; events: the last's
                for b0 in range(handed, ran, BLOCK_TICKS):
                    b1 = min(b0 + BLOCK_TICKS, ran)
                    log.write_block(rows[b0:b1, :width], self.pop_events() if b1 == ran else ())
            done += ran
        return self.rows[:n]

    # -- a controller of the user's own: tick by tick, called from Python ---------------------
    def _user_controllers(self, given: dict) -> None:
        from twin.controllers.interface import make

        unknown = sorted(set(given) - {"master", "slave"})
        if unknown:
            raise ValueError(f"controllers: unknown side {unknown[0]!r}; choose master or "
                             "slave")
        self._users = {side: make(side, c) for side, c in given.items() if c is not None}
        if self._users and self.cfg.network.architecture != "direct":
            raise ValueError(f"controllers: a controller of your own runs with the direct "
                             f"architecture only, not {self.cfg.network.architecture}")
        self._tk = np.zeros(K.TK_SIZE)
        self._xio = np.zeros(K.XIO_SIZE)
        self._block = (None, None, 0, 0)  # op, push, ticks, ticks done
        self._failing = {"master": False, "slave": False}
        self._kt = np.ascontiguousarray(self.motors.kt)
        self._compiled = self._compile_users()

    def _compile_users(self):
        """(addresses, buffers, callbacks) when every controller of the user's own is a
        numba-compiled function that fits the in-kernel call (twin.controllers.compiled),
        else None: the Python path, tick by tick."""
        from twin.controllers.compiled import c_callback, is_compiled

        if not self._users or not all(is_compiled(c.fn) for c in self._users.values()):
            return None
        callbacks = {side: c_callback(side, c.fn) for side, c in self._users.items()}
        if any(cb is None for cb in callbacks.values()):
            return None
        uf = np.array([callbacks[s].address if s in callbacks else 0
                       for s in ("master", "slave")], dtype=np.int64)
        ub = (np.zeros(7), np.zeros(6), np.zeros(7), np.zeros(16), np.zeros(6), np.zeros(6),
              np.zeros(6))
        self._raised: list = []  # the callbacks' exceptions (sys.unraisablehook's args)
        return uf, ub, callbacks  # the callbacks kept alive while the kernel calls them

    @property
    def compiled_controllers(self) -> bool:
        """The controllers of the user's own run inside the compiled block of ticks."""
        return self._compiled is not None

    def _run_compiled(self, n: int) -> np.ndarray:
        """``n`` ticks with compiled controllers called inside the kernel."""
        op, push = self._block_inputs(n)
        uf, ub, _ = self._compiled
        # numba reports a callback's exception through sys.unraisablehook (with the GIL):
        # kept for the event's words, not printed
        hook, sys.unraisablehook = sys.unraisablehook, self._keep_raised
        try:
            K.run_block_user(n, self._fn, self._addr[0], self._addr[1], self._lp, self._ls,
                             self._mjb, self._idx, self._dev, self._ctl, self._gsd, self._mgd,
                             op, push, self.watchdog.kernel_state, self._noise, self.rows,
                             self._ev, self._faults, self._net, self._tk, self._xio, uf, ub)
        finally:
            sys.unraisablehook = hook
        self._events_to_text()
        self._raised.clear()
        self.controller_time.append(self.rows[:n, _TIMING].copy())
        return self.rows[:n]

    def _run_ticks(self, n: int) -> np.ndarray:
        """``n`` ticks with the user's controllers called between the halves of each; the
        close of one tick and the open of the next are one kernel call."""
        self._block = self._block_inputs(n) + (n, 0)
        self.begin_tick()
        for j in range(n):
            self._set_commands(**self.ask())
            op, push, _, k = self._block
            if j < n - 1:
                self._close_open(k, op, push)
            else:
                self._close()
            self._closed()
        self.controller_time.append(self.rows[:n, _TIMING].copy())
        return self.rows[:n]

    def _close_open(self, k: int, op, push) -> None:
        """Close tick ``k`` of the block and open the next in one kernel call."""
        K.tick_close_open(k, self._fn, self._addr[0], self._addr[1], self._lp, self._ls,
                          self._mjb, self._idx, self._dev, self._ctl, self._gsd, self._mgd,
                          op, push, self.watchdog.kernel_state, self._noise, self.rows,
                          self._ev, self._faults, self._tk, self._xio, self._net)

    def advance(self, commands: Mapping[str, object] | None = None,
                between: Callable[[int, bool], None] | None = None,
                split: bool = False) -> np.ndarray:
        """:meth:`end_tick` with ``commands`` (``{"master": currents, "slave": torques}``,
        as :meth:`ask` gives them) then :meth:`begin_tick`, returning the closed tick's row
        (a view of :attr:`rows`).  Within a block of ticks the two are one kernel call
        (``kernel.tick_close_open``); at a block's end (the next block's operator inputs
        are computed between them), or if ``split``, two, with ``between(k, block_end)``
        called between them (``k`` the closed tick's index in :attr:`rows`: a caller
        logging the block takes it there)."""
        commands = dict(commands or {})
        op, push, n, k = self._block
        if split or k >= n - 1:
            row = self.end_tick(**commands)
            if between is not None:
                between(k, k >= n - 1)
            self.begin_tick()
            return row
        self._set_commands(**commands)
        self._close_open(k, op, push)
        self._closed()
        self.controller_time.append(self.rows[k:k + 1, _TIMING].copy())
        return self.rows[k]

    @property
    def block_ticks_closed(self) -> int:
        """Ticks of the current block already closed (their rows are ``rows[:n]``)."""
        return self._block[3]

    @property
    def renderer_torques(self) -> np.ndarray:
        """The built-in master renderer's motor torques on the open tick (7,: N m), before
        any controller of the user's own replaces them (a copy)."""
        return self._tk[K.TK_TAU:K.TK_TAU + 7].copy()

    def pose_command(self) -> list[float]:
        """The slave's pose command on the open tick, 16 floats of the 4x4 in {0}, row-major
        (m): what :meth:`slave_observation` gives as ``T_cmd``, as plain floats (cheaper)."""
        return self._xio[K.XIO_T_CMD:K.XIO_T_CMD + 16].tolist()

    def ask(self) -> dict:
        """The commands of the user's controllers on the open tick (``_FAILED`` for one
        that gave none); a side not asked keeps the built-in command (or hold)."""
        commands = {}
        t = self._tk[K.TK_T]
        for side, c in self._users.items():
            if self._tk[K.TK_RAISED] != 0.0:  # an injected controller-exception
                break
            if side == "slave" and self.watchdog.kernel_state[0] != 0.0:
                continue  # tripped: the safety layer holds the slave, yours not asked
            obs = self.master_observation() if side == "master" else self.slave_observation()
            commands[side] = self._checked(c, obs, t)
        return commands

    def _checked(self, c, obs, t):
        """The command of user controller ``c``, or None (and an event at the first of a
        run of failing ticks) if it raised or returned a wrong shape or a non-finite value."""
        from twin.controllers.interface import ControllerFault

        try:
            out = c(*obs)
        except ControllerFault as exc:
            if not self._failing[c.side]:
                self.events.append((t, "error", f"controller: {c.side} {c.name} {exc}; no "
                                                "command this tick"))
            self._failing[c.side] = True
            return _FAILED
        if self._failing[c.side]:
            self.events.append((t, "info", f"controller: {c.side} {c.name} commands again"))
        self._failing[c.side] = False
        return out

    def begin_tick(self) -> None:
        """``mj_step1``, sense and the built-in control of the next tick
        (``kernel.tick_open``); then :meth:`master_observation` and
        :meth:`slave_observation` are what a controller of each side sees, and
        :meth:`end_tick` finishes the tick with the commands given."""
        op, push, n, k = self._block
        if k >= n:
            self._block = self._block_inputs(BLOCK_TICKS) + (BLOCK_TICKS, 0)
        self._ls[K.LS_EVENTS] = 0.0
        self._ls[K.LS_DROPPED] = 0.0
        K.tick_open(self._fn, self._addr[0], self._addr[1], self._lp, self._ls, self._mjb,
                    self._idx, self._dev, self._ctl, self._gsd, self._mgd,
                    self.watchdog.kernel_state, self._noise, self._ev, self._faults, self._tk,
                    self._xio, self._net)

    def master_observation(self) -> tuple[float, np.ndarray, np.ndarray]:
        """(t (s), counts (7,), wrench at the master in {B} (6,: N, N m)) of this tick."""
        tk, x = self._tk, self._xio
        return (float(tk[K.TK_T]), tk[K.TK_COUNTS:K.TK_COUNTS + 7].copy(),
                x[K.XIO_WRENCH:K.XIO_WRENCH + 6].copy())

    def slave_observation(self) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
        """(t (s), pose command in {0} (4, 4), joint readings (6,: rad), F/T reading in the
        sensor frame (6,: N, N m)) of this tick."""
        tk, x = self._tk, self._xio
        return (float(tk[K.TK_T]), x[K.XIO_T_CMD:K.XIO_T_CMD + 16].reshape(4, 4).copy(),
                tk[K.TK_QS:K.TK_QS + 6].copy(), tk[K.TK_FT:K.TK_FT + 6].copy())

    def end_tick(self, master: np.ndarray | None = None,
                 slave: np.ndarray | None = None) -> np.ndarray:
        """Finish the tick :meth:`begin_tick` began (``kernel.tick_close``) with the master
        currents (7,: A) and/or slave torques (6,: N m) given (None: the built-in one's;
        ``_FAILED``: the controller produced none, the watchdog trips); returns its row."""
        self._set_commands(master, slave)
        k = self._block[3]
        self._close()
        self._closed()
        self.controller_time.append(self.rows[k:k + 1, _TIMING].copy())
        return self.rows[k]

    def _set_commands(self, master=None, slave=None) -> None:
        tk = self._tk
        if master is not None:
            if master is _FAILED:
                tk[K.TK_TAU:K.TK_TAU + 7] = 0.0
            elif tk[K.TK_HELD] != 0.0:  # the reading was rejected: torques off, as built in
                tk[K.TK_TAU:K.TK_TAU + 7] = 0.0
            else:  # an injected master-tau-nan (control() wrote NaN) reaches yours too
                nan = not np.all(np.isfinite(tk[K.TK_TAU:K.TK_TAU + 7]))
                tk[K.TK_TAU:K.TK_TAU + 7] = master * self._kt  # N m, as the kernel's
                if nan:
                    tk[K.TK_TAU:K.TK_TAU + 7] = math.nan
        if slave is not None and slave is not _FAILED:
            tk[K.TK_TAU_S:K.TK_TAU_S + 6] = slave
        # with _FAILED the built-in slave's torques stay: they hold its last good command
        if master is _FAILED or slave is _FAILED:
            tk[K.TK_PRODUCED] = 0.0
            tk[K.TK_RAISED] = 1.0
        elif self._lp[K.LP_DEADLINE] > 0.0 and tk[K.TK_PRODUCED] != 0.0 and \
                K.clock_since(self._fn, self._lp, self._xio[K.XIO_T0]) > self._lp[K.LP_DEADLINE]:
            tk[K.TK_PRODUCED] = 0.0  # your controller made the tick miss its deadline

    def _close(self) -> None:
        op, push, _, k = self._block
        K.tick_close(k, self._fn, self._addr[0], self._addr[1], self._lp, self._ls, self._mjb,
                     self._idx, self._dev, self._ctl, op, push, self.watchdog.kernel_state,
                     self.rows, self._ev, self._faults, self._tk, self._xio, self._net)

    def _closed(self) -> None:
        """After a tick's close: the next tick of the block, the events as text."""
        op, push, n, k = self._block
        self._block = (op, push, n, k + 1)
        self._events_to_text()
        self._ls[K.LS_EVENTS] = 0.0
        self._ls[K.LS_DROPPED] = 0.0

    def step(self, n: int = BLOCK_TICKS, log: BlockSink | None = None) -> np.ndarray:
        """``run(n, log)``: the entry point ``twin run`` drives (a test may wrap it, and
        may run fewer ticks than asked: the caller counts the rows returned)."""
        return self.run(n, log)

    def tick(self) -> None:
        """One tick (a block of one)."""
        self.run(1)

    def _events_to_text(self) -> None:
        n = int(self._ls[K.LS_EVENTS])
        if self._ls[K.LS_DROPPED]:
            self.events.append((float(self._ls[K.LS_TIME]), "warning",
                                f"loop: {int(self._ls[K.LS_DROPPED])} more events in this "
                                "block did not fit its event buffer"))
        if not n:
            return
        for t, code, a, b in self._ev[:n].tolist():
            if code in (K.EV_CONTROLLER_FAILED, K.EV_CONTROLLER_OK):
                self.events.append((t,) + self._controller_event(int(code), int(a), int(b)))
            else:
                self.events.append((t,) + _event_text(int(code), a, b))

    def _keep_raised(self, unraisable) -> None:
        """Each raise's exception, in order, for the block's events (the kernel's event of
        a raise says which; at most two a tick)."""
        if len(self._raised) < 2 * BLOCK_TICKS:
            self._raised.append(unraisable)

    def _controller_event(self, code: int, side_i: int, status: int) -> tuple[str, str]:
        """The Python path's words (``_checked``) for a compiled controller's event."""
        from twin.controllers.compiled import status_text

        side = ("master", "slave")[side_i]
        c = self._users[side]
        if code == K.EV_CONTROLLER_OK:
            return "info", f"controller: {side} {c.name} commands again"
        if status >= 0:
            what = status_text(status, side)
        else:  # a raise: its exception is the block's (-status - 1)th
            i = -status - 1
            exc = self._raised[i].exc_value if i < len(self._raised) else None
            what = (f"raised {type(exc).__name__}: {exc}" if exc is not None  # as the Python path
                    else status_text(0, side))
        return "error", f"controller: {side} {c.name} {what}; no command this tick"

    def pop_events(self) -> list[tuple[float, str, str]]:
        ev, self.events = self.events, []
        return ev

    @property
    def stats(self) -> dict:
        ls = self._ls
        ct = np.concatenate(self.controller_time) if self.controller_time else np.zeros(0)
        return dict(ticks=int(ls[K.LS_TICK]), violation_max=float(ls[K.LS_VIOLATION_MAX]),
                    watchdog_trips=self.watchdog.trips,
                    saturated_ticks=int(ls[K.LS_SATURATED_TICKS]),
                    unreachable_ticks=int(ls[K.LS_UNREACHABLE_TICKS]),
                    rejected_readings=int(ls[K.LS_REJECTED]),
                    mujoco_warnings=int(ls[K.LS_MJ_WARNINGS]),
                    speed_limited_events=int(ls[K.LS_SPEED_EVENTS]),
                    controller_time=ct)


_TIMING = TELEOP_LAYOUT.column("/loop/timing", "controller_s")


def _log_width(log) -> int:
    """The columns of the loop's rows that ``log`` takes (its layout's width, a prefix of
    the loop's; all of them if it has no layout)."""
    layout = getattr(log, "layout", None)
    return TELEOP_LAYOUT.width if layout is None else layout.width
#: A user controller's tick that gave no command (``TeleopLoop.end_tick``).
_FAILED = object()


#: The text that starts the event of the first /slave/wrench sample read under a finished
#: tare (at start-up, or after the tare again that a fault in its window makes: the samples
#: between are untared); twin.report.tare reads it.
FT_TARED_EVENT = "slave: F/T sensor tared"


def _event_text(code: int, a: float, b: float) -> tuple[str, str]:
    """(level, text) of a kernel event code (twin.teleop.kernel.EV_*)."""
    if code == K.EV_FT_SATURATED:
        return "warning", "slave: F/T sensor saturated"
    if code == K.EV_FT_TARED:
        return "info", f"{FT_TARED_EVENT} ({int(a)} samples)"
    if code in (K.EV_WATCHDOG_MISSED, K.EV_WATCHDOG_NONFINITE):
        return trip_event(code == K.EV_WATCHDOG_MISSED)
    if code == K.EV_WATCHDOG_REARMED:
        return rearm_event(int(a))
    if code == K.EV_UNREACHABLE:
        return "warning", "slave: command unreachable, holding the last reachable pose"
    if code == K.EV_REACHABLE:
        return "info", "slave: command reachable again"
    if code == K.EV_SPEED_LIMITED:
        return "warning", f"slave: command speed-limited for {int(a)} set-points in a row"
    if code == K.EV_RMS:
        return "warning", "master: a motor's RMS current exceeds its continuous rating"
    if code == K.EV_DRIVE_SATURATED:
        return "warning", "master: drive saturated"
    if code == K.EV_MUJOCO_WARNING:
        import mujoco

        try:
            name = mujoco.mjtWarning(int(a)).name
        except ValueError:
            name = f"warning {int(a)}"
        return "error", (f"simulator: MuJoCo {name} x{int(b)} this tick (unstable or "
                         "non-finite state)")
    if code == K.EV_FAULT_DETECTED:
        name = _KIND_NAMES.get(int(a), f"kind {int(a)}")
        where = f" on {MASTER_JOINT_NAMES[int(b)]}" if 0 <= int(b) < 7 else ""
        return "error", f"fault detected: {name}{where}"
    if code == K.EV_RESIDUAL:
        return "error", ("master: the encoders disagree (closure residual over its limit): "
                         "reading rejected (a stuck or slipped encoder, or a strained linkage)")
    if code == K.EV_WATCHDOG_FAULT:
        return trip_event(False, "fault detected")
    if code == K.EV_ENCODER:
        return "error", "master: encoder counts could not be read (angle not finite or "\
                        "beyond the 24-bit counter); reading rejected"
    return "error", f"loop: unknown event code {code}"


def static_frames(loop: TeleopLoop) -> list:
    """World -> both base frames (constant), for Foxglove's 3D panel."""
    from twin.sim.master import site_pose

    out = []
    for child, site in (("master_base", loop.master_sim.site_base),
                        ("slave_base", loop.slave_sim.site_base)):
        T = site_pose(loop.data, site)
        out.append(("world", child, T[:3, 3].copy(), _quat(T)))
    return out


#: Dynamic /tf frames and the row topics they come from.
TF_FRAMES = (("master_base", "stylus", "/master/stylus"), ("slave_base", "tool", "/slave/pose"))


def _quat(T):
    """[x, y, z, w] of a rotation (MuJoCo's C routine)."""
    import mujoco

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(T[:3, :3]).ravel())
    return [q[1], q[2], q[3], q[0]]
