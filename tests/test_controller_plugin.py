"""Controllers of the user's own (twin.controllers.interface, docs/teleop.md "Your
controller"): what each side sees, the examples' behaviour against the built-in
controllers, the safety layer around a failing controller, and the CLI's errors."""

from __future__ import annotations

import numpy as np
import pytest

from twin import cli, scenarios
from twin.controllers.interface import ControllerSpecError, make, parse_spec
from twin.hardware import DriveBank
from twin.kinematics import HapticMaster
from twin.log import Run
from twin.log.ticks import TELEOP_LAYOUT as L
from twin.report.metrics import tracking
from twin.scenarios.params import ParamError, check_controllers
from twin.teleop.loop import SLAVE_COUNTS_PER_REV, TeleopLoop

EX = "examples.controllers"
STYLUS = L.column("/master/stylus", "pose.position")
COUNTS = L.column("/master/motors", "counts")
CURRENT = L.column("/master/motors", "current")
WCMD = L.column("/master/wrench_cmd", "force")
CMD = L.column("/slave/pose_cmd", "pose.position")
SJ = L.column("/slave/joint_state", "position")
EFFORT_S = L.column("/slave/joint_state", "effort")
FT = L.column("/slave/wrench", "force")
#: What the drives deliver for a zero command (the 13-bit D/A's zero is half a step off).
ZERO_CURRENT = DriveBank.master().command(np.zeros(7)).current


def _run(name, duration, controllers=None, **overrides):
    """Rows (n, width) and the loop of ``duration`` s of scenario ``name``."""
    p = scenarios.parameters(name, [f"{k}={v}" for k, v in overrides.items()],
                             duration=duration)
    cfg, script, push = scenarios.get(name).build(p)
    loop = TeleopLoop(cfg, script, push, controllers=controllers)
    rows = [loop.run(50).copy() for _ in range(round(duration / cfg.control_dt) // 50)]
    return np.concatenate(rows), loop


def _tracking(rows, loop):
    return tracking(Run.from_rows(rows, {"scenario": {}, "run_end": {}}, loop.events))[0]


@pytest.fixture(scope="module")
def free_motion():
    """Free motion's x translation (2 s): the built-in PD, the PD example, computed torque."""
    out = {}
    for key, ctl in (("builtin", None), ("pd", f"{EX}.joint_pd:Controller"),
                     ("ct", f"{EX}.computed_torque:Controller")):
        rows, loop = _run("free-motion", 2.0, {"slave": ctl} if ctl else None)
        assert loop.stats["watchdog_trips"] == 0
        out[key] = _tracking(rows, loop)
    return out


def test_the_pd_example_tracks_as_the_built_in_pd(free_motion):
    # the same law, gains and gravity model, written from scratch: within 5 % of the RMS
    # error and 2 ms of the lag (the built-in adds a speed limit the motion never reaches)
    b, pd = free_motion["builtin"], free_motion["pd"]
    assert abs(pd["position_rms_total_m"] - b["position_rms_total_m"]) \
        <= 0.05 * b["position_rms_total_m"]
    assert abs(pd["lag_ms"] - b["lag_ms"]) <= 2.0


def test_computed_torque_tracks_better_than_the_built_in_pd(free_motion):
    # the PD's lag of 2 zeta / omega = 17.5 ms goes with the target rate fed forward
    b, ct = free_motion["builtin"], free_motion["ct"]
    assert b["lag_ms"] >= 15.0
    assert ct["lag_ms"] <= 0.5 * b["lag_ms"]
    assert ct["position_rms_total_m"] <= 0.5 * b["position_rms_total_m"]
    assert ct["orientation_rms_deg"] <= b["orientation_rms_deg"]


def test_the_spring_renderer_pulls_the_released_stylus_home():
    home = HapticMaster().home_pose[:3, 3]
    ends = {}
    for key, ctl in (("builtin", None), ("spring", {"master": f"{EX}.spring_home:Controller"})):
        rows, loop = _run("idle", 1.5, ctl)  # held 28 mm off home, let go at 0.5 s
        d = np.linalg.norm(rows[:, STYLUS:STYLUS + 3] - home, axis=1)
        assert d[499] > 0.02  # the operator held it off home against the spring
        ends[key] = d[-1]
    assert ends["builtin"] > 0.025  # the counterbalanced stylus rests where it was let go
    assert ends["spring"] < 0.2 * ends["builtin"]


class _Recorder:
    """A controller of either side that keeps what it saw and returns zeros."""

    def __init__(self, n):
        self.n, self.seen = n, []

    def __call__(self, *obs):
        self.seen.append([np.array(o, float) for o in obs])
        return np.zeros(self.n)


def test_what_each_side_sees_is_what_the_log_records():
    m = _Recorder(7)  # the master's side yours (zero currents), the slave built in
    rows, loop = _run("force-feedback", 1.5, {"master": m})
    assert np.array_equal([o[0] for o in m.seen], rows[:, 0])
    assert np.array_equal([o[1] for o in m.seen], rows[:, COUNTS:COUNTS + 7])
    # the wrench the master receives ({B}, at the stylus) is what the built-in renderer
    # scales: the logged rendered wrench is force_scale times it, where not limited
    w = np.array([o[2] for o in m.seen])
    scale = scenarios.parameters("force-feedback")["force_scale"]
    pushed = np.abs(w[:, :3]).max(axis=1) > 5.0  # N: the push is on (1 s to its peak)
    assert pushed.sum() > 50
    np.testing.assert_allclose(scale * w[pushed, :3], rows[pushed, WCMD:WCMD + 3], atol=1e-12)
    assert np.array_equal(rows[:, CURRENT:CURRENT + 7],  # the zero currents applied
                          np.tile(ZERO_CURRENT, (len(rows), 1)))
    s = _Recorder(6)  # the slave's side yours (zero torques: the arm sags), the master built in
    rows, loop = _run("free-motion", 0.3, {"slave": s})
    # asked on every tick but those the watchdog holds the slave on (the sagging arm
    # overloads the F/T sensor: a trip)
    k = np.searchsorted(rows[:, 0], [o[0] for o in s.seen])
    assert np.array_equal(rows[k, 0], [o[0] for o in s.seen]) and len(k) > 100
    assert np.array_equal([o[3] for o in s.seen], rows[k, FT:FT + 6])  # sensor frame
    assert np.array_equal([o[1][:3, 3] for o in s.seen], rows[k, CMD:CMD + 3])
    step = 2 * np.pi / SLAVE_COUNTS_PER_REV  # joint readings: the angles, quantised
    assert np.abs(np.array([o[2] for o in s.seen]) - rows[k, SJ:SJ + 6]).max() <= step / 2
    assert np.all(rows[k, EFFORT_S:EFFORT_S + 6] == 0.0)


class _FailsAfter:
    """Returns the built-in-free zero command, then fails from ``t_fail`` on, by ``how``."""

    def __init__(self, n, t_fail, how):
        self.n, self.t_fail, self.how = n, t_fail, how

    def __call__(self, t, *obs):
        if t < self.t_fail:
            return np.zeros(self.n) if self.n == 7 else None
        if self.how == "raise":
            raise RuntimeError("boom")
        return np.zeros(self.n + 1) if self.how == "shape" else np.full(self.n, np.nan)


@pytest.mark.parametrize("how, text", [("raise", "raised RuntimeError: boom"),
                                       ("shape", "returned shape (8,), expected (7,)"),
                                       ("nan", "returned a non-finite value")])
def test_a_failing_master_controller_trips_the_watchdog_and_the_run_goes_on(how, text):
    rows, loop = _run("idle", 0.6, {"master": _FailsAfter(7, 0.3, how)}, release_at=1.0)
    assert len(rows) == 600 and loop.stats["watchdog_trips"] >= 1
    after = rows[:, 0] >= 0.3
    assert np.all(rows[after, CURRENT:CURRENT + 7] == ZERO_CURRENT)  # zeroed
    assert np.all(np.isfinite(rows))
    ours = [e for e in loop.events if e[2].startswith("controller: master")]
    assert ours[0][0] == pytest.approx(0.3, abs=1e-9) and text in ours[0][2]
    assert len(ours) == 1  # once per run of failing ticks, not every tick
    assert any("watchdog" in e[2] and e[0] >= 0.3 for e in loop.events)


def test_a_raising_slave_controller_leaves_the_slave_held_by_the_safety_layer():
    class Raises:
        def step(self, t, T_cmd, q, ft):
            raise ValueError("no model")

    rows, loop = _run("free-motion", 0.5, {"slave": Raises})
    assert loop.stats["watchdog_trips"] >= 1
    assert any("controller: slave" in e[2] and "ValueError: no model" in e[2]
               for e in loop.events)
    # the hold servo (the built-in PD on the last good command) keeps the arm where it was:
    # the tool within 1 mm of the command it started from, the torques finite and bounded
    q = rows[:, SJ:SJ + 6]
    assert np.abs(q - q[0]).max() < 0.01
    assert np.all(np.isfinite(rows[:, EFFORT_S:EFFORT_S + 6]))


def test_bad_controller_specs_are_one_line_errors():
    with pytest.raises(ControllerSpecError, match="expected master=PKG.MOD:NAME"):
        parse_spec("arm=examples.controllers.joint_pd:Controller")
    with pytest.raises(ControllerSpecError, match="slave: expected PKG.MOD:NAME"):
        parse_spec("slave=examples.controllers.joint_pd")
    with pytest.raises(ControllerSpecError, match="no module 'nosuch'"):
        make("slave", "nosuch.mod:X")
    with pytest.raises(ControllerSpecError, match="has no 'Nope'"):
        make("slave", f"{EX}.joint_pd:Nope")
    with pytest.raises(ControllerSpecError, match="neither a class"):
        make("slave", f"{EX}.joint_pd:DT")
    with pytest.raises(ParamError, match="controllers.arm: unknown side"):
        check_controllers({"arm": "a.b:C"}, "x.toml")
    with pytest.raises(ParamError, match="controllers.slave: expected"):
        check_controllers({"slave": 3}, "x.toml")


@pytest.mark.parametrize("spec, text", [
    ("slave=nosuch.mod:X", "--controller: no module 'nosuch'"),
    (f"slave={EX}.joint_pd:Nope", f"--controller: module '{EX}.joint_pd' has no 'Nope'"),
    ("elbow=a.b:C", "--controller: expected master=PKG.MOD:NAME"),
    ("slave=a.b", "--controller: slave: expected PKG.MOD:NAME")])
def test_twin_run_with_a_bad_controller_exits_2_naming_it(spec, text, capsys, tmp_path):
    out = tmp_path / "runs"
    code = cli.main(["run", "free-motion", "--duration", "0.1", "--out", str(out), "--quiet",
                     "--controller", spec])
    err = capsys.readouterr().err
    assert code == 2 and text in err and len(err.strip().splitlines()) == 1
    assert not out.exists()  # refused before anything was made


def test_twin_run_with_the_computed_torque_controller(capsys, tmp_path):
    import json

    from twin.log import read_run

    code = cli.main(["run", "free-motion", "--duration", "1.0", "--out", str(tmp_path),
                     "--quiet", "--controller", f"slave={EX}.computed_torque:Controller"])
    assert code == 0
    s = json.loads((tmp_path / "free-motion.summary.json").read_text())
    assert s["parameters"]["controllers"] == {"slave": f"{EX}.computed_torque:Controller"}
    # the log is computed torque's: no PD lag (the built-in's is 17.5 ms)
    assert tracking(read_run(tmp_path / "free-motion.mcap"))[0]["lag_ms"] <= 5.0


def test_a_numba_compiled_function_is_a_controller():
    import numba

    @numba.njit
    def constant(t, T_cmd, q, ft):
        return np.full(6, 0.5)  # N m

    rows, loop = _run("free-motion", 0.05, {"slave": constant})
    assert np.all(rows[:, EFFORT_S:EFFORT_S + 6] == 0.5)


def test_your_controller_counts_in_the_tick_deadline():
    """A Python controller runs between the tick's halves, and its time counts against the
    tick's deadline on the clock the kernels read: a controller that takes 100 ms on the
    ticks of t = 20-24 ms misses a 50 ms deadline there, and only there (the Python side's
    check: the kernel's own ran before the controller did)."""
    import dataclasses
    import time

    class SlowAt20ms:
        def __call__(self, t, *obs):
            if 0.0195 < t < 0.0245:
                time.sleep(0.1)
            return np.zeros(7)

    cfg, script, push = scenarios.get("idle").build(
        scenarios.parameters("idle", ["release_at=1.0"], duration=0.1))
    loop = TeleopLoop(dataclasses.replace(cfg, deadline=0.05), script, push,
                      controllers={"master": SlowAt20ms()})
    loop.run(50)
    missed = [e for e in loop.events if "deadline-miss" in e[2]]
    assert loop.stats["watchdog_trips"] == 1
    assert missed and missed[0][0] == pytest.approx(0.02, abs=1e-9)
    ct = loop.stats["controller_time"]
    slow = np.zeros(50, dtype=bool)
    slow[20:25] = True
    assert np.all(ct[slow] > 0.1) and np.all(ct[~slow][1:] < 0.05)  # tick 0 may load kernels
