"""The fault matrix: every fault kind in every scenario, a short run each, through
``twin run``'s own path (``run_scenario`` with a scripted fault): detected (the right kind,
within its stated latency), safe (the outputs forced safe from detection to the end, the
slave held: it stops on its path, within 2 mm of the fault-free run's track, and nothing
non-finite reaches an actuator), recovered (the watchdog re-armed, the slave
back on the fault-free track), and the log readable to its end.

A fault that changes nothing the controllers see cannot be detected, and need not be: a
stuck count of a joint that does not move, a dead drive that is commanded no current.  Those
cases must be harmless instead (the slave on the fault-free track throughout)."""

from __future__ import annotations

import numpy as np
import pytest

from twin import scenarios
from twin.log import read_run
from twin.log.ticks import TELEOP_LAYOUT as L
from twin.scenarios.faults import FAULT_KINDS, ParamError, parse_fault
from twin.teleop.loop import DRIVE_CHECK_MIN_A
from twin.teleop.run import run_scenario

START, END, DURATION = 0.6, 0.8, 1.4
SCENARIOS = ["idle", "free-motion", "force-feedback", "contact"]
SPEC = {"encoder-nan": "encoder-nan:A1", "encoder-jump": "encoder-jump:A1=500"}
#: encoder-stuck goes on the waist (A1, A4) that turns most in the window (the closure
#: residual sees a frozen waist; a frozen five-bar motor is the known gap below), drive-fail
#: on the motor that carries the most current: the fault must change what is seen.
#: Detection latency after the fault starts (s): the tick itself, except a stuck count (its
#: error must grow to the closure residual's limit) and a dead drive (checked on its first
#: command above DRIVE_CHECK_MIN_A, counted from then).
LATENCY = {"encoder-stuck": 0.15}
POSE = L.column("/slave/pose", "pose.position")
CMD = L.column("/slave/pose_cmd", "pose.position")
COUNTS = L.column("/master/motors", "counts")
CURRENT = L.column("/master/motors", "current")
EFFORTS = [L.column("/master/joint_state", "effort") + i for i in range(7)] + \
          [L.column("/slave/joint_state", "effort") + i for i in range(6)]


def _run(tmp_path, name, faults=(), duration=DURATION, sets=()):
    p = scenarios.parameters(name, list(sets), duration=duration)
    p["faults"] = [parse_fault(f) for f in faults]
    s = run_scenario(name, p, tmp_path / ("fault" if faults else "free"), progress=False)
    run = read_run(s["log"])
    assert run.complete and not run.truncated and run.status == "completed"
    rows = run.rows()
    assert len(rows) == round(duration / 1e-3)  # readable to its end
    return s, rows, run


@pytest.fixture(scope="module")
def fault_free(tmp_path_factory):
    out = {}
    for n in SCENARIOS:
        s, rows, run = _run(tmp_path_factory.mktemp(n), n)
        assert s["watchdog_trips"] == 0  # no detector fires without a fault
        assert not [e for e in run.events() if "fault detected" in e[2]]
        out[n] = rows
    return out


def _spec(kind, clean, t):
    w = (t >= START) & (t < END)
    if kind == "encoder-stuck":
        c = clean[w][:, COUNTS:COUNTS + 7]
        turn = np.abs(c - c[0]).max(axis=0)
        return f"encoder-stuck:A{1 if turn[0] >= turn[3] else 4}"
    if kind == "drive-fail":
        i = int(np.abs(clean[w][:, CURRENT:CURRENT + 7]).max(axis=0).argmax())
        return f"drive-fail:A{i + 1}"
    return SPEC.get(kind, kind)


def _tracking(rows):
    """Distance of the slave's tool from its command (m), per tick."""
    return np.linalg.norm(rows[:, POSE:POSE + 3] - rows[:, CMD:CMD + 3], axis=1)


def _observable(spec, clean, t):
    """Whether the fault changes what the controllers see in the fault-free run's window."""
    w = (t >= START) & (t < END)
    kind, _, rest = spec.partition(":")
    if kind in ("encoder-stuck", "drive-fail"):
        i = int(rest[1]) - 1
        if kind == "encoder-stuck":
            c = clean[w, COUNTS + i]
            return np.abs(c - c[0]).max() > 3  # the joint turns: the frozen count is wrong
        return np.abs(clean[w, CURRENT + i]).max() > DRIVE_CHECK_MIN_A
    return True


@pytest.mark.parametrize("kind", sorted(FAULT_KINDS))
@pytest.mark.parametrize("name", SCENARIOS)
def test_fault_is_detected_made_safe_and_recovered(tmp_path, fault_free, name, kind):
    clean = fault_free[name]
    spec = _spec(kind, clean, clean[:, 0])
    if not _observable(spec, clean, clean[:, 0]):
        pytest.skip(f"{spec} changes nothing the controllers see in {name}'s window "
                    f"(the joint does not turn / the motor carries no current)")
    summary, rows, run = _run(tmp_path, name, [f"{spec}@{START}-{END}"])
    t = rows[:, 0]
    assert np.isfinite(rows[:, EFFORTS]).all()  # nothing non-finite reached an actuator
    (f,) = summary["faults"]
    assert f["detected_at"] is not None, f"{kind} not detected in {name}"
    # the first detection event names the kind (a rejected reading for a stuck count)
    first_ev = next(e for e in run.events() if e[0] >= START - 1e-9 and (
        "fault detected" in e[2] or "encoders disagree" in e[2]))
    if kind == "encoder-stuck":
        assert "encoders disagree" in first_ev[2]
    else:
        assert first_ev[2].startswith(f"fault detected: {kind}"), first_ev
    first = START
    if kind == "drive-fail":  # from its first command above the check's threshold
        i = int(spec.split(":")[1][1]) - 1
        w = (t >= START) & (np.abs(clean[:, CURRENT + i]) > DRIVE_CHECK_MIN_A)
        first = t[np.argmax(w)]
    assert START - 1e-9 <= f["detected_at"] <= first + LATENCY.get(kind, 0.0015)
    assert f["safe"]
    # held: the slave stops on its path, never leaves the fault-free run's track by 2 mm
    held = rows[(t >= f["detected_at"]) & (t < END), POSE:POSE + 3]
    track = clean[(t >= START - 0.1) & (t < END + 0.1), POSE:POSE + 3]
    off = np.linalg.norm(held[:, None, :] - track[None, :, :], axis=2).min(axis=1)
    assert off.max() < 2e-3
    assert f["recovered_at"] is not None and END <= f["recovered_at"] <= END + 0.15
    from twin.report import compute_metrics

    assert compute_metrics(summary["log"])["tracking"] is not None  # the report reads it
    # tracking again within 0.5 s: the slave on its command as closely as without the
    # fault (the master itself may be elsewhere now: idle's is not held by a hand)
    back = t >= END + 0.5
    assert _tracking(rows)[back].max() < _tracking(clean)[back].max() + 1e-3


def test_a_stuck_count_shows_only_in_the_one_redundant_dof():
    """Known gap, kept visible: the seven encoders over-determine the stylus's six DOF by
    one, so a frozen count is seen only through the part of its error along that DOF.  A
    frozen waist (A1, A4) shows within 14 ms of free motion; a frozen five-bar motor (A2,
    A3, A5, A6) moves the estimate mostly in the unseen directions."""
    from twin.teleop.loop import TeleopLoop

    p = scenarios.parameters("free-motion", duration=1.0)
    cfg, script, push = scenarios.get("free-motion").build(p)
    for channel in ("A2", None):  # a five-bar motor; all seven at once
        loop = TeleopLoop(cfg, script, push)
        loop.inject("encoder-stuck", 0.4, 0.6, channel=channel)
        for _ in range(20):
            loop.run(50)
        (f,) = loop.fault_report()
        assert f["detected_at"] is not None and f["detected_at"] < 0.45, (channel, f)


test_a_stuck_count_shows_only_in_the_one_redundant_dof = pytest.mark.xfail(
    strict=True, reason="a frozen five-bar motor, or all seven counts frozen together, is "
    "not seen by the closure residual (docs/teleop.md, Faults)")(
    test_a_stuck_count_shows_only_in_the_one_redundant_dof)


def test_long_fault_of_the_idle_master_recovers(tmp_path):
    """The watchdog holds the unpowered idle master off for 1.6 s: it falls and flails (up
    to 18 rad/s) without a false encoder detection keeping it off after the fault."""
    s, rows, run = _run(tmp_path, "idle", ["ft-nan@0.2-1.8"], duration=2.5)
    (f,) = s["faults"]
    assert f["detected_at"] == pytest.approx(0.2) and f["safe"]
    assert f["recovered_at"] is not None and 1.8 <= f["recovered_at"] <= 1.95
    assert not [e for e in run.events() if "fault detected: encoder" in e[2]]


def test_saturation_in_the_tare_window_is_tared_again(tmp_path):
    """Clipped samples inside the tare window (50-150 ms) would bias every later reading:
    the sensor is tared again after the fault, and reads as without it at rest."""
    _, clean, _ = _run(tmp_path / "a", "force-feedback", duration=0.6)
    s, rows, _ = _run(tmp_path / "b", "force-feedback", ["ft-saturate@0.06-0.1"], duration=0.6)
    ft = L.column("/slave/wrench", "force")
    late = rows[:, 0] >= 0.4  # after the new tare, before the first push
    # the same offset: a tare over clipped (65 N) samples would be tens of N off.  Means,
    # not samples: either run's slave may dither by a master count (0.28 mm of command,
    # +-0.6 N of inertial load on the sensor) where the other does not
    # (a single untared tick rendered is test_no_untared_sample_is_rendered_or_reported...)
    offset = (rows[late, ft:ft + 6] - clean[late, ft:ft + 6]).mean(axis=0)
    assert np.abs(offset[:3]).max() < 0.05 and np.abs(offset[3:]).max() < 0.005  # N, N m
    assert s["faults"][0]["detected_at"] == pytest.approx(0.06)


@pytest.mark.parametrize("fault, first_tared", [
    ("ft-dropout@0.15-0.2", 0.2),  # the window's last (untared) sample repeated until 0.2
    ("ft-saturate@0.1-0.3", 0.4),  # clipped samples in the window: tared again 0.3-0.4
])
def test_no_untared_sample_is_rendered_or_reported_as_tared(fault, first_tared, tmp_path):
    """The rendered force and the report's F/T metrics start at the first sample read
    under a good tare: not at a repeated untared one, nor under an offset taken over
    clipped samples (that one tares again, and the log's tare event says when)."""
    from twin.report import compute_metrics
    from twin.teleop.loop import FT_TARED_EVENT

    s, rows, run = _run(tmp_path, "force-feedback", [fault], duration=0.6)
    t = rows[:, 0]
    (ev,) = [e for e in run.events() if e[2].startswith(FT_TARED_EVENT)]
    assert ev[0] == pytest.approx(first_tared, abs=1.5e-3)
    wc = L.column("/master/wrench_cmd", "force")
    assert (rows[t < ev[0] - 1e-9, wc:wc + 3] == 0).all()
    ft = L.column("/slave/wrench", "force")
    after = t >= ev[0] - 1e-9
    assert np.abs(rows[after, ft:ft + 3]).max() < 1.0  # tared, at rest before the push: N
    m = compute_metrics(s["log"])
    assert m["ft_tare"]["t_s"] == ev[0] and m["ft_tare"]["excluded_samples"] == (~after).sum()


def test_a_held_glitch_keeps_the_master_off_until_it_jumps_back(tmp_path):
    """A 500-count glitch on a waist lasting 0.3 s: detected at once and latched (no re-arm
    while the count is off), recovered after the count jumps back."""
    s, rows, run = _run(tmp_path, "free-motion", ["encoder-jump:A4=-500@0.5-0.8"])
    (f,) = s["faults"]
    assert f["detected_at"] == pytest.approx(0.5) and f["safe"]
    assert 0.8 <= f["recovered_at"] <= 0.95
    assert not [e for e in run.events() if "re-armed" in e[2] and 0.5 < e[0] < 0.8]


def test_faults_start_after_the_first_tick():
    from twin.teleop.loop import LoopConfig, TeleopLoop

    loop = TeleopLoop(LoopConfig(duration=0.1))
    with pytest.raises(ValueError, match="t_start: a fault starts after the first tick"):
        loop.inject("ft-nan", 0.0, 0.05)
    with pytest.raises(ParamError, match="after the first tick"):
        parse_fault("ft-nan@0-0.05")


@pytest.mark.parametrize("spec, message", [
    ("encoder-stuck:A9@0.1-0.2", "channel 'A9' is not a motor"),
    ("ft-nan:A1@0.1-0.2", "ft-nan has no channel"),
    ("encoder-jump:A1@0.1-0.2", "encoder-jump needs =COUNTS"),
    ("encoder-jump:A1=0.5@0.1-0.2", "encoder-jump needs =COUNTS"),
    ("ft-nan=3@0.1-0.2", "ft-nan takes no value"),
    ("ft-nan@0.2-0.1", "start 0.2 must be before end 0.1"),
    ("ft-nan@x-0.1", "START-END must be two times"),
    ("ft-nan@1e-3-1e-2", None),
    ("warp-drive@0.1-0.2", "kind 'warp-drive' is unknown"),
    ("encoder-nan:@0.1-0.2", "CHANNEL after ':' is empty"),
    ("ft-nan", "expected KIND[:CHANNEL][=VALUE]@START-END"),
])
def test_bad_fault_specs_are_one_line_errors(spec, message):
    if message is None:  # exponent times parse
        assert parse_fault(spec)["start"] == 1e-3
        return
    with pytest.raises(ParamError, match=message.replace("[", r"\[").replace("]", r"\]")):
        parse_fault(spec)


def test_fault_specs_parse_to_the_loop_s_faults():
    assert parse_fault("encoder-jump:A3=500@0.2-0.21") == {
        "kind": "encoder-jump", "channel": "A3", "start": 0.2, "end": 0.21, "value": 500}
    assert parse_fault("ft-dropout@1-1.5")["channel"] is None
    assert parse_fault("drive-fail@0.1-1")["channel"] is None  # all seven


def test_a_scenario_file_s_faults_table():
    from twin.scenarios.faults import faults_from_table

    table = [{"kind": "encoder-stuck", "channel": "A2", "start": 0.2, "end": 0.4},
             {"kind": "ft-dropout", "start": 1, "end": 1.5}]
    assert faults_from_table(table, "x.toml") == [
        {"kind": "encoder-stuck", "channel": "A2", "start": 0.2, "end": 0.4, "value": None},
        {"kind": "ft-dropout", "channel": None, "start": 1.0, "end": 1.5, "value": None}]
    with pytest.raises(ParamError, match=r"x.toml: faults\[0\]: unknown keys \['when'\]"):
        faults_from_table([{"kind": "ft-nan", "start": 0, "end": 1, "when": 2}], "x.toml")
    with pytest.raises(ParamError, match=r"faults\[0\]: missing key 'end'"):
        faults_from_table([{"kind": "ft-nan", "start": 0}], "x.toml")
    with pytest.raises(ParamError, match="array of tables"):
        faults_from_table({"kind": "ft-nan"}, "x.toml")
