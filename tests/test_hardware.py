"""Hardware I/O models (twin.hardware): encoders, drives, motors, the wrist F/T sensor.

Every expected number below is written from the thesis (§4.2.2-4.2.5, Tables 4.1-4.2,
Appendix B (B.1)-(B.3), §6.2.2) or from the stated assumptions of docs/hardware.md, not read
back from the implementation.
"""

import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from twin._jit import njit
from twin.hardware import (
    FORCE_RANGE,
    FORCE_RESOLUTION,
    TORQUE_RANGE,
    TORQUE_RESOLUTION,
    DriveBank,
    EncoderBank,
    ForceTorqueSensor,
    MotorBank,
    RmsCurrentMonitor,
)
from twin.hardware import _kernels as K
from twin.kinematics import HapticMaster

DEG = math.pi / 180.0
STEP_4000 = 2 * math.pi / 4000  # Table 4.2: 4000 counts/rev, 0.09 deg
STEP_1440 = 2 * math.pi / 1440  # Table 4.2: 1440 counts/rev (roll), 0.25 deg
STEPS = np.array([STEP_4000] * 6 + [STEP_1440])
# decode error bound: half a step, plus the 1e-9-count edge tolerance (EDGE_TOLERANCE), plus
# float rounding of the angle itself
HALF_STEP = STEPS * (0.5 + 1e-9) + 1e-15

# Table 4.1 rows in channel order 0..6: (calibration value, angle deg)
TABLE_4_1 = [(1000, 90.0), (-984, 88.56), (628, -56.52), (0, 0.0), (1000, 90.0),
             (984, 88.56), (-628, -56.52)]
A_TO_CHANNEL = [0, 1, 2, 4, 5, 6, 3]
LSB_13_PM5 = 10.0 / 2**13  # our D/A assumption: 13 bits (§4.2.4) over +-5 V
V_TOP = 4095 * LSB_13_PM5  # highest code of a +-5 V, 13-bit converter
SLOPES = np.array([1.1, 5.4, 5.4, 1.1, 5.4, 5.4, 30.0])  # V/A of (B.2), (B.1), (B.3)

angles7 = hnp.arrays(np.float64, 7, elements=st.floats(-7.0, 7.0))
unit = np.ones(7)


@pytest.fixture
def enc():
    return EncoderBank.master()


@pytest.fixture
def drives():
    return DriveBank.master()


@pytest.fixture
def motors():
    return MotorBank.master()


def b_formula(current):
    """(B.1)-(B.3) written out from Appendix B, A-order, on |current|."""
    i = np.abs(np.asarray(current, dtype=float))
    return np.array([2.55 + (i[0] - 0.1) * 1.1, 1.96 + (i[1] - 0.1) * 5.4,
                     1.96 + (i[2] - 0.1) * 5.4, 2.55 + (i[3] - 0.1) * 1.1,
                     1.96 + (i[4] - 0.1) * 5.4, 1.96 + (i[5] - 0.1) * 5.4, 30.0 * i[6]])


# ---------------------------------------------------------------------------------------
# package hygiene


def test_hardware_imports_no_simulator():
    code = ("import sys, twin.hardware; "
            "print(any(m == 'mujoco' or m.startswith('mujoco.') for m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "False"


# ---------------------------------------------------------------------------------------
# encoders (§4.2.5, Tables 4.1, 4.2)


def test_encoder_resolution_is_table_4_2(enc):
    assert enc.counts_per_rev.tolist() == [4000] * 6 + [1440]
    np.testing.assert_allclose(np.degrees(enc.step), [0.09] * 6 + [0.25], rtol=1e-14)


def test_encoder_channels_are_table_4_1(enc):
    assert enc.channel.tolist() == A_TO_CHANNEL
    assert enc.by_channel(np.array(enc.names)).tolist() == [
        "top waist", "top shoulder 1", "top shoulder 2", "roll", "bottom waist",
        "bottom shoulder 1", "bottom shoulder 2"]
    x = np.arange(7) * 10
    assert enc.from_channels(enc.by_channel(x)).tolist() == x.tolist()
    assert enc.by_channel(x)[3] == 60  # the roll A7 is on channel 3


def test_table_4_1_values_are_whole_steps_of_their_angles(enc):
    """Our reading of Table 4.1: value = sign * angle / 0.09 deg, sign = counting direction."""
    for value, angle in TABLE_4_1:
        assert abs(angle) / 0.09 == pytest.approx(round(abs(angle) / 0.09), abs=1e-9)
        assert abs(value) == round(abs(angle) / 0.09)
    np.testing.assert_allclose(enc.by_channel(np.degrees(enc.calibration_angles)),
                               [a for _, a in TABLE_4_1], rtol=0, atol=1e-12)
    assert enc.by_channel(enc.preset).tolist() == [v for v, _ in TABLE_4_1]
    # A1 +, A2 (-984 at +88.56) -, A3 (628 at -56.52) -, A4 +, A5 +, A6 (-628 at -56.52) +,
    # A7 (0 at 0) assumed +
    assert enc.sign.tolist() == [1, -1, -1, 1, 1, 1, 1]


def test_reading_at_the_calibration_posture_gives_table_4_1(enc):
    counts = enc.read(np.radians([90.0, 88.56, -56.52, 90.0, 88.56, -56.52, 0.0]))
    assert counts.dtype == np.int64
    assert enc.by_channel(counts).tolist() == [v for v, _ in TABLE_4_1]


def test_calibration_posture_is_an_assembled_configuration_of_the_master(enc):
    dev = HapticMaster()
    T = dev.forward(enc.calibration_angles)
    assert np.isfinite(T).all()
    np.testing.assert_allclose(dev.inverse(T), enc.calibration_angles, atol=1e-9)


def test_counter_floors_to_the_bin_in_the_counting_direction(enc):
    a = np.zeros(7)
    a[0] = 2.3 * STEP_4000   # +1 channel: bin 2
    a[1] = 2.3 * STEP_4000   # -1 channel: -2.3 steps -> bin -3 (floor, not truncation)
    a[3] = -0.2 * STEP_4000  # +1: bin -1
    a[6] = 0.7 * STEP_1440   # roll: bin 0
    assert enc.read(a).tolist() == [2, -3, 0, -1, 0, 0, 0]


def test_whole_step_angles_land_in_their_own_bin(enc):
    """An angle on an edge (like Table 4.1's 88.56 deg = 984 steps) is in the bin above it,
    although its radian value often rounds a hair below (1250 of these 8001 would)."""
    c = np.arange(-4000, 4001)
    A = np.empty((c.size, 7))
    A[:, :6] = np.radians(np.round(c * 0.09, 2))[:, None]
    A[:, 6] = np.radians(c * 0.25)
    counts = enc.read(A)
    assert (counts == enc.sign * c[:, None]).all()
    for k in (0, 999, 4000):  # the one-sample path too
        assert enc.read(A[k]).tolist() == (enc.sign * c[k]).tolist()


def test_positive_kinematic_motion_decodes_positive_on_every_channel(enc):
    for k in range(7):
        a = np.zeros(7)
        a[k] = 10.3 * STEPS[k]
        decoded = enc.decode(enc.read(a))
        assert decoded[k] == pytest.approx(10.5 * STEPS[k], rel=1e-12)
        assert (enc.read(a)[k] > 0) == (enc.sign[k] > 0)


@settings(max_examples=300, deadline=None)
@given(angles7)
@example(np.full(7, 1e-12))  # just past the zero edge: on -1 channels inside the tolerance
@example(np.radians([90.0, 88.56, -56.52, 90.0, 88.56, -56.52, 0.0]))
def test_decode_of_read_is_within_half_a_step(a):
    enc = EncoderBank.master()
    err = enc.decode(enc.read(a)) - a
    assert (np.abs(err) <= HALF_STEP).all()


@settings(max_examples=300, deadline=None)
@given(hnp.arrays(np.int64, 7, elements=st.integers(-2**22, 2**22)))
def test_read_of_decode_returns_the_counts(c):
    enc = EncoderBank.master()
    assert enc.read(enc.decode(c)).tolist() == c.tolist()


@settings(max_examples=100, deadline=None)
@given(hnp.arrays(np.float64, (5, 7), elements=st.floats(-7.0, 7.0)))
def test_encoder_batch_matches_one_sample_calls(A):
    enc = EncoderBank.master()
    batch = enc.read(A)
    assert batch.shape == (5, 7)
    assert batch.tolist() == [enc.read(a).tolist() for a in A]
    np.testing.assert_array_equal(enc.decode(batch), np.stack([enc.decode(c) for c in batch]))


def test_power_up_counts_from_zero_until_calibrated():
    a0 = np.radians([80.0, 150.0, 20.0, 85.0, 140.0, 25.0, -30.0])
    enc = EncoderBank.master(power_up_angles=a0)
    assert not enc.calibrated
    assert enc.read(a0).tolist() == [0] * 7
    moved = a0 + 100 * STEPS
    assert enc.read(moved).tolist() == (100 * enc.sign).tolist()
    # uncalibrated, the decoded angle is relative to the power-up posture
    np.testing.assert_allclose(enc.decode(enc.read(moved)), (100 + 0.5 * enc.sign) * STEPS,
                               rtol=1e-12)
    enc.calibrate(enc.calibration_angles)
    assert enc.calibrated
    assert enc.offset.tolist() == [0] * 7
    rng = np.random.default_rng(7)
    for a in rng.uniform(-3, 3, (50, 7)):
        assert (np.abs(enc.decode(enc.read(a)) - a) <= HALF_STEP).all()


def test_calibrating_off_the_posture_leaves_a_constant_error():
    enc = EncoderBank.master(power_up_angles=np.zeros(7))
    delta = 3.0 * STEPS  # the joints stood three counts past the tabulated posture
    enc.calibrate(enc.calibration_angles + delta)
    a = np.radians([70.0, 120.0, 10.0, 100.0, 130.0, 40.0, 5.0])
    err = enc.decode(enc.read(a)) - a
    assert (np.abs(err + delta) <= HALF_STEP).all()


def test_encoder_rejects_bad_input(enc):
    with pytest.raises(ValueError, match="^angles: contains NaN"):
        enc.read([0, 0, math.nan, 0, 0, 0, 0])
    with pytest.raises(ValueError, match="^angles: expected shape"):
        enc.read(np.zeros(6))
    with pytest.raises(ValueError, match="^angles: beyond the 24-bit counter"):
        enc.read(np.full(7, 2**23 * STEP_4000 + 1.0))
    with pytest.raises(ValueError, match="^counts: must be whole numbers"):
        enc.decode([0.5, 0, 0, 0, 0, 0, 0])
    with pytest.raises(ValueError, match="^counts: contains NaN"):
        enc.decode([math.inf, 0, 0, 0, 0, 0, 0])
    with pytest.raises(ValueError, match="^power_up_angles: expected shape"):
        EncoderBank.master(power_up_angles=np.zeros((2, 7)))
    with pytest.raises(ValueError, match="^sign: every entry"):
        EncoderBank(sign=[1, 0, 1, 1, 1, 1, 1])


# ---------------------------------------------------------------------------------------
# motors (§4.2.2, §4.2.3, Table 4.2)


def test_motor_ratings_are_table_4_2(motors):
    w, s, r = (0, 3), (1, 2, 4, 5), (6,)
    for idx, kt, cont, stall in ((w, 0.250, 0.302, 1.360), (s, 0.144, 0.105, 0.394),
                                 (r, 0.009, 0.00154, 0.00324)):
        for k in idx:
            assert motors.kt[k] == kt
            assert motors.continuous_torque[k] == cont
            assert motors.stall_torque[k] == stall
    assert motors.types == ("F 2260", "RE 35", "RE 35", "F 2260", "RE 35", "RE 35", "RE 10")


def test_peak_currents_are_section_4_2_3_and_stall_over_kt(motors):
    np.testing.assert_array_equal(motors.peak_current, [5.42, 2.74, 2.74, 5.42, 2.74, 2.74, 0.36])
    stall_over_kt = motors.stall_torque / motors.kt
    assert round(stall_over_kt[1], 2) == 2.74  # 0.394 / 0.144 = 2.736
    assert stall_over_kt[6] == pytest.approx(0.36, rel=1e-12)  # 3.24 / 9
    # erratum: the waist's 1360 mN m / 250 mN m/A is 5.44 A, not the 5.42 A of §4.2.3
    assert stall_over_kt[0] == pytest.approx(5.44, rel=1e-12)


def test_continuous_current_is_continuous_torque_over_kt(motors):
    np.testing.assert_allclose(motors.continuous_current,
                               [1.208, 0.105 / 0.144, 0.105 / 0.144, 1.208, 0.105 / 0.144,
                                0.105 / 0.144, 0.00154 / 0.009], rtol=1e-14)
    assert round(motors.continuous_current[1], 4) == 0.7292


def test_torque_is_kt_times_current(motors):
    tau = motors.torque([1.0, -1.0, 0.5, 2.0, 0.0, 0.25, 0.1])
    np.testing.assert_allclose(tau, [0.250, -0.144, 0.072, 0.5, 0.0, 0.036, 0.0009], rtol=1e-14)
    np.testing.assert_allclose(motors.torque(motors.peak_current),
                               [1.355, 0.39456, 0.39456, 1.355, 0.39456, 0.39456, 0.00324],
                               rtol=1e-12)
    i = np.array([0.3, -0.2, 0.1, 1.0, 0.05, -0.4, 0.01])
    np.testing.assert_allclose(motors.current_for_torque(motors.torque(i)), i, rtol=1e-15)
    batch = np.stack([i, 2 * i])
    np.testing.assert_array_equal(motors.torque(batch)[1], motors.torque(2 * i))


def test_motor_rejects_non_finite(motors):
    with pytest.raises(ValueError, match="^current: contains NaN"):
        motors.torque([0, 0, 0, math.nan, 0, 0, 0])
    with pytest.raises(ValueError, match="^torque: contains NaN"):
        motors.current_for_torque([0, 0, 0, 0, 0, 0, -math.inf])


def test_rms_monitor_follows_the_first_order_closed_form(motors):
    tau, dt = 20.0, 1e-3
    mon = motors.rms_monitor(tau)
    i = np.array([2.0, 0.5, 0.0, 1.0, 1.5, 0.0, 0.1])
    n_steps = 10_000  # 10 s
    for _ in range(n_steps):
        over = mon.update(i, dt)
    expected = np.abs(i) * math.sqrt(1 - math.exp(-n_steps * dt / tau))
    np.testing.assert_allclose(mon.rms, expected, rtol=1e-9)
    # 2.0 A waist: crosses 1.208 A at t* = -tau ln(1 - (1.208/2)^2) = 9.08 s < 10 s;
    # 1.5 A shoulder: crosses 0.729 A at 5.22 s
    assert over.tolist() == [True, False, False, False, True, False, False]


def test_rms_monitor_flags_at_the_crossing_time(motors):
    tau, dt, i_w = 20.0, 1e-3, 2.0
    mon = motors.rms_monitor(tau)
    t_star = -tau * math.log(1 - (1.208 / i_w) ** 2)
    current = np.array([i_w, 0, 0, 0, 0, 0, 0])
    k = 0
    while not mon.update(current, dt)[0]:
        k += 1
    assert abs(k * dt - t_star) <= dt
    for _ in range(200_000):  # 200 s at rest: the estimate decays below the rating again
        over = mon.update(np.zeros(7), dt)
    assert not over.any()


def test_rms_monitor_rejects_bad_input():
    with pytest.raises(ValueError, match="^time_constant: every entry must be > 0"):
        RmsCurrentMonitor(np.ones(7), 0.0)
    mon = RmsCurrentMonitor(np.ones(7), 5.0)
    with pytest.raises(ValueError, match="^dt: must be > 0"):
        mon.update(np.zeros(7), 0.0)
    with pytest.raises(ValueError, match="^current: contains NaN"):
        mon.update(np.full(7, math.nan), 1e-3)


# ---------------------------------------------------------------------------------------
# drives (§4.2.3, §4.2.4, Appendix B)


def test_ideal_voltage_is_appendix_b(drives):
    i = np.array([0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1])
    np.testing.assert_allclose(drives.ideal_voltage(i), [2.55, 1.96, 1.96, 2.55, 1.96, 1.96, 3.0],
                               rtol=1e-14)
    i = np.array([1.0, 0.5, -0.5, 2.0, 0.3, 0.2, 0.15])
    np.testing.assert_allclose(drives.ideal_voltage(i), b_formula(i), rtol=1e-14)
    # the peak currents of §4.2.3 need 8.402 V (waist), 16.216 V (shoulder), 10.8 V (roll)
    peak = [5.42, 2.74, 2.74, 5.42, 2.74, 2.74, 0.36]
    np.testing.assert_allclose(drives.ideal_voltage(peak),
                               [8.402, 16.216, 16.216, 8.402, 16.216, 16.216, 10.8], rtol=1e-12)


def test_dac_is_13_bits_over_plus_minus_5_volts(drives):
    assert drives.lsb == LSB_13_PM5
    assert drives.code_max == 4095
    assert drives.v_max == V_TOP
    np.testing.assert_allclose(drives.zero_current_voltage, [2.44, 1.42, 1.42, 2.44, 1.42, 1.42,
                                                             0.0], atol=1e-12)


def test_reachable_currents_under_the_dac_assumption(drives, motors):
    waist, shoulder, roll = 0.1 + (V_TOP - 2.55) / 1.1, 0.1 + (V_TOP - 1.96) / 5.4, V_TOP / 30
    reach = np.array([waist, shoulder, shoulder, waist, shoulder, shoulder, roll])
    np.testing.assert_allclose(drives.max_current, reach, rtol=1e-12)
    np.testing.assert_allclose(drives.max_current[:2], [2.326163, 0.662737], atol=1e-6)
    cmd = drives.command(-np.array(motors.peak_current))
    assert cmd.saturated.all()
    assert (cmd.voltage == V_TOP).all()
    assert cmd.direction.tolist() == [-1] * 7
    np.testing.assert_allclose(cmd.current, -reach, rtol=1e-12)
    tau = motors.torque(np.abs(cmd.current))
    np.testing.assert_allclose(tau, [0.58154, 0.095434, 0.095434, 0.58154, 0.095434, 0.095434,
                                     0.0014996], rtol=1e-4)
    # the finding: shoulders and roll cannot even reach their continuous torque
    assert (tau[[1, 2, 4, 5, 6]] < motors.continuous_torque[[1, 2, 4, 5, 6]]).all()
    assert (tau[[0, 3]] > motors.continuous_torque[[0, 3]]).all()


@settings(max_examples=400, deadline=None)
@given(hnp.arrays(np.float64, 7, elements=st.floats(-1.0, 1.0)))
def test_command_quantises_b1_b3_within_half_an_lsb(frac):
    drives = DriveBank.master()
    current = frac * (drives.max_current - 1e-6)  # below saturation
    cmd = drives.command(current)
    assert not cmd.saturated.any()
    codes = np.round(cmd.voltage / LSB_13_PM5)
    np.testing.assert_array_equal(cmd.voltage, codes * LSB_13_PM5)
    np.testing.assert_array_equal(cmd.code, codes)
    assert (cmd.voltage >= 0).all()
    assert (np.abs(cmd.voltage - b_formula(current)) <= LSB_13_PM5 / 2 + 1e-12).all()
    # the drive delivers the desired current, within one half D/A step through the slope
    assert (np.abs(cmd.current - current) <= LSB_13_PM5 / (2 * SLOPES) + 1e-12).all()
    nonzero = cmd.current != 0
    assert (np.sign(cmd.current[nonzero]) == cmd.direction[nonzero]).all()
    assert (cmd.direction == np.where(current < 0, -1, 1)).all()


def test_small_currents_extrapolate_the_fit_by_default(drives):
    i = np.array([0.05, 0.02, -0.05, 0.0, 0.08, 0.001, 0.05])
    cmd = drives.command(i)
    np.testing.assert_allclose(cmd.voltage, b_formula(i), atol=LSB_13_PM5 / 2 + 1e-12)
    assert (np.abs(cmd.current - i) <= LSB_13_PM5 / (2 * SLOPES) + 1e-12).all()
    # zero current commands the zero-current voltage of the line (2.44 V waist) and the
    # drive delivers no more than half a D/A step's worth
    assert cmd.voltage[3] == pytest.approx(2.44, abs=LSB_13_PM5 / 2)
    assert abs(cmd.current[3]) <= LSB_13_PM5 / 2 / 1.1


def test_deadband_policy_renders_nothing_below_the_fit():
    drives = DriveBank.master(low_current="deadband")
    i = np.array([0.099, -0.05, 0.1, 0.0999, 0.5, 0.0, 0.05])
    cmd = drives.command(i)
    assert cmd.voltage.tolist()[:2] == [0.0, 0.0]
    assert cmd.current[[0, 1, 3, 5]].tolist() == [0.0, 0.0, 0.0, 0.0]
    assert cmd.voltage[2] == pytest.approx(1.96, abs=LSB_13_PM5 / 2)
    assert cmd.current[4] == pytest.approx(0.5, abs=LSB_13_PM5 / (2 * 5.4))
    assert cmd.current[6] == pytest.approx(0.05, abs=LSB_13_PM5 / 60)  # (B.3): no deadband
    # thresholds in torque: 0.1 A x Kt
    motors = MotorBank.master()
    np.testing.assert_allclose(motors.torque(drives.i_start)[:2], [0.025, 0.0144], rtol=1e-14)


def test_command_saturates_only_the_channels_beyond_the_top_code(drives):
    i = np.array([2.0, 0.7, 0.5, 3.0, -1e300, 0.0, 0.2])
    cmd = drives.command(i)
    assert cmd.saturated.tolist() == [False, True, False, True, True, False, True]
    assert np.isfinite(cmd.current).all()
    assert cmd.current[4] == pytest.approx(-drives.max_current[4], rel=1e-12)


@settings(max_examples=200, deadline=None)
@given(hnp.arrays(np.float64, (4, 7), elements=st.floats(-10.0, 10.0)))
def test_command_batch_matches_one_sample_calls(currents):
    for policy, span in (("extrapolate", 5.0), ("deadband", 5.0), ("extrapolate", 10.0)):
        drives = DriveBank.master(low_current=policy, dac_range=(-span, span))
        batch = drives.command(currents)
        singles = [drives.command(i) for i in currents]
        for name in ("voltage", "code", "direction", "current", "saturated"):
            np.testing.assert_array_equal(getattr(batch, name),
                                          np.stack([getattr(s, name) for s in singles]))


def test_command_record_unpacks_in_field_order(drives):
    v, c, d, i, s = drives.command(np.full(7, 0.3))
    assert v.shape == c.shape == d.shape == i.shape == s.shape == (7,)
    assert c.dtype == np.int64 and d.dtype == np.int64 and s.dtype == np.bool_


def test_current_limit_caps_a_wider_dac_range_at_the_peak_currents(motors):
    """With a +-10 V D/A (not our assumption) the waist line would ask for 6.87 A, more than
    the 5.42 A a stalled F 2260 draws (§4.2.3): the drive delivers the peak and flags it."""
    drives = DriveBank.master(dac_range=(-10.0, 10.0))
    v_top = 4095 * 20.0 / 8192
    np.testing.assert_allclose(drives.max_current,
                               [5.42, 0.1 + (v_top - 1.96) / 5.4, 0.1 + (v_top - 1.96) / 5.4,
                                5.42, 0.1 + (v_top - 1.96) / 5.4, 0.1 + (v_top - 1.96) / 5.4,
                                v_top / 30], rtol=1e-12)
    cmd = drives.command([6.0, 1.0, 0, -5.5, 0, 0, 0.2])
    assert cmd.saturated.tolist() == [True, False, False, True, False, False, False]
    assert cmd.current[0] == 5.42 and cmd.current[3] == -5.42
    assert cmd.voltage[0] == pytest.approx(2.55 + (6.0 - 0.1) * 1.1, abs=20.0 / 8192 / 2)
    assert DriveBank().current_limit is None  # the bare constructor: no limit but the D/A


def test_twelve_bit_option_doubles_the_step():
    drives = DriveBank.master(dac_bits=12)
    assert drives.lsb == 10.0 / 4096
    assert drives.code_max == 2047


def test_drive_rejects_bad_input(drives):
    with pytest.raises(ValueError, match="^current: contains NaN"):
        drives.command([0, 0, 0, 0, math.nan, 0, 0])
    with pytest.raises(ValueError, match="^current: contains NaN"):
        drives.command([0, 0, 0, 0, 0, math.inf, 0])
    with pytest.raises(ValueError, match="^current: expected shape"):
        drives.command([0.1, 0.2])
    with pytest.raises(ValueError, match="^current: expected a numeric"):
        drives.command(["a"] * 7)
    with pytest.raises(ValueError, match="^low_current: 'off' is not valid"):
        DriveBank.master(low_current="off")
    with pytest.raises(ValueError, match="^dac_range: expected low <= 0 < high"):
        DriveBank.master(dac_range=(1.0, 10.0))
    with pytest.raises(ValueError, match="^dac_bits: expected an integer"):
        DriveBank.master(dac_bits=13.0)


# ---------------------------------------------------------------------------------------
# the wrist force/torque sensor (§6.2.2)


TOOL_WEIGHT = np.array([0.0, 0.0, -9.81 * 0.4, 0.0, 0.02, 0.0])  # synthetic 0.4 kg tool


def test_ft_range_is_65_newton():
    s = ForceTorqueSensor.slave()
    assert s.range.tolist() == [65.0, 65.0, 65.0, 5.0, 5.0, 5.0]


def test_ft_reads_the_negated_simulator_wrench():
    s = ForceTorqueSensor.slave()
    at_rest = -TOOL_WEIGHT  # MuJoCo: the arm holds the tool up
    r = s.read(at_rest, 0.0)
    np.testing.assert_array_equal(r.wrench, TOOL_WEIGHT)  # the sensor feels the weight
    s.tare(samples=r.wrench)
    np.testing.assert_array_equal(s.read(at_rest, 0.001).wrench, np.zeros(6))
    push = np.array([3.0, -2.0, 5.0, 0.1, -0.2, 0.05])  # external load applied to the tool
    raw = -TOOL_WEIGHT - push  # what the simulator's sensor then gives
    np.testing.assert_allclose(s.read(raw, 0.002).wrench, push, rtol=0, atol=1e-15)
    assert not s.read(raw, 0.003).saturated.any()


def test_ft_saturates_on_the_total_load_with_a_flag():
    s = ForceTorqueSensor.slave()
    s.tare(samples=s.read(-TOOL_WEIGHT, 0.0).wrench)
    # 62 N down on the tool: 62 + 3.92 N of weight on the transducer > 65 N
    r = s.read(-TOOL_WEIGHT - np.array([0, 0, -62.0, 0, 0, 0]), 0.001)
    assert r.saturated.tolist() == [False, False, True, False, False, False]
    assert r.wrench[2] == pytest.approx(-65.0 - TOOL_WEIGHT[2], abs=1e-12)  # = -61.08 N
    r = s.read(np.array([80.0, -70.0, 0, 6.0, 0, -5.5]), 0.002)
    assert r.saturated.tolist() == [True, True, False, True, False, True]
    assert r.wrench[0] == pytest.approx(-65.0 - 0.0, abs=1e-12)
    assert r.wrench[1] == pytest.approx(65.0, abs=1e-12)
    assert r.wrench[3] == pytest.approx(-5.0, abs=1e-12)


def test_ft_noise_is_seeded_and_has_the_set_spread():
    std = np.array([0.05, 0.05, 0.08, 0.002, 0.002, 0.003])
    a = ForceTorqueSensor.slave(noise_std=std, rng=np.random.default_rng(42))
    b = ForceTorqueSensor.slave(noise_std=std, rng=np.random.default_rng(42))
    n = 20_000
    ra = np.array([a.read(np.zeros(6), k * 1e-3).wrench for k in range(n)])
    rb = np.array([b.read(np.zeros(6), k * 1e-3).wrench for k in range(n)])
    np.testing.assert_array_equal(ra, rb)
    # sample mean and std within 5 standard errors of their expected values
    assert (np.abs(ra.mean(axis=0)) <= 5 * std / math.sqrt(n)).all()
    assert (np.abs(ra.std(axis=0) / std - 1) <= 5 / math.sqrt(2 * n)).all()


def test_ft_tare_over_the_next_samples():
    std = np.full(6, 0.05)
    s = ForceTorqueSensor.slave(noise_std=std, bias=[0.5, -0.3, 0.2, 0.01, 0.0, -0.02],
                                rng=np.random.default_rng(3))
    s.tare(50)
    window = []
    for k in range(50):
        assert s.taring
        window.append(s.read(-TOOL_WEIGHT, k * 1e-3).wrench)
    assert not s.taring
    np.testing.assert_allclose(s.offset, np.mean(window, axis=0), rtol=1e-12)
    after = np.array([s.read(-TOOL_WEIGHT, 0.05 + k * 1e-3).wrench for k in range(2000)])
    # residual offset: the window mean's error, std / sqrt(50); 5 of those
    assert (np.abs(after.mean(axis=0)) <= 5 * std / math.sqrt(50) + 5 * std / math.sqrt(2000)
            ).all()


def test_ft_tare_again_replaces_the_offset():
    s = ForceTorqueSensor.slave()
    s.tare(samples=s.read(-TOOL_WEIGHT, 0.0).wrench)
    load = np.array([1.0, 2.0, -3.0, 0.1, 0.0, -0.1])  # e.g. a second tool, held still
    assert s.read(-TOOL_WEIGHT - load, 0.001).wrench == pytest.approx(load, abs=1e-14)
    s.tare(3)
    for k in range(3):
        s.read(-TOOL_WEIGHT - load, 0.002 + k * 1e-3)
    np.testing.assert_allclose(s.offset, TOOL_WEIGHT + load, atol=1e-14)
    assert s.read(-TOOL_WEIGHT - load, 0.01).wrench == pytest.approx(np.zeros(6), abs=1e-14)
    s.tare(10)  # an open window is cancelled by an immediate tare
    s.tare(samples=np.array([[0.5, 0, 0, 0, 0, 0], [1.5, 0, 0, 0, 0, 0]]))
    assert not s.taring
    assert s.read(-TOOL_WEIGHT - load, 0.02).wrench[0] == pytest.approx(-1.0, abs=1e-14)


def test_ft_tare_leaves_the_drift_since_the_tare():
    drift = np.array([0.01, 0.0, -0.02, 0.0, 0.001, 0.0])  # per second
    bias = np.array([0.4, 0.1, 0.0, 0.0, 0.0, 0.03])
    s = ForceTorqueSensor.slave(bias=bias, drift=drift)
    np.testing.assert_allclose(s.read(-TOOL_WEIGHT, 10.0).wrench, TOOL_WEIGHT + bias + 10 * drift,
                               atol=1e-15)
    s.tare(1)
    s.read(-TOOL_WEIGHT, 10.0)
    np.testing.assert_allclose(s.read(-TOOL_WEIGHT, 70.0).wrench, 60 * drift, atol=1e-14)
    s.clear_tare()
    np.testing.assert_allclose(s.read(-TOOL_WEIGHT, 0.0).wrench, TOOL_WEIGHT + bias, atol=1e-15)


def _quantised_and_ideal(seed: int):
    std = np.array([0.05, 0.05, 0.05, 5e-4, 5e-4, 5e-4])
    bias = np.array([0.2, 0.2, 0.2, 0.0, 0.0, 0.0])
    kw = dict(noise_std=std, bias=bias)
    q = ForceTorqueSensor.slave(**kw, rng=np.random.default_rng(seed),
                                force_resolution=FORCE_RESOLUTION,
                                torque_resolution=TORQUE_RESOLUTION)
    c = ForceTorqueSensor.slave(**kw, rng=np.random.default_rng(seed))
    return q, c


def test_ft_resolution_gives_whole_counts_within_half_a_step_of_the_ideal_reading():
    res = np.array([FORCE_RESOLUTION] * 3 + [TORQUE_RESOLUTION] * 3)
    # the ranges are whole numbers of counts, so a clipped reading is a whole count too
    assert FORCE_RANGE / FORCE_RESOLUTION == 33280 and TORQUE_RANGE / TORQUE_RESOLUTION == 40960
    q, c = _quantised_and_ideal(5)
    rng = np.random.default_rng(0)
    loads = rng.uniform(-3, 3, (400, 6)) * np.array([1, 1, 1, 0.05, 0.05, 0.05])
    q.tare(100)
    c.tare(100)
    for k, load in enumerate(loads):
        rq = q.read(-TOOL_WEIGHT - load, k * 1e-3).wrench
        rc = c.read(-TOOL_WEIGHT - load, k * 1e-3).wrench  # the same noise draws
        counts = rq / res
        np.testing.assert_array_equal(counts, np.round(counts))  # exact binary fractions
        # half a step for the sample; after the tare, the offset differs by up to one more
        # step (the window's mean of rounded samples, half a step, rounded again, half)
        assert (np.abs(rq - rc) <= (1.5 if k >= 100 else 0.5) * res + 1e-12).all()
    counts = q.offset / res
    np.testing.assert_array_equal(counts, np.round(counts))
    q.tare(samples=loads[:3])  # added at once: still whole counts
    np.testing.assert_array_equal(q.offset / res, np.round(q.offset / res))
    big = q.read(-TOOL_WEIGHT - np.array([100.0, 0, 0, 0, 0, 9.0]), 1.0)
    assert big.saturated[[0, 5]].all()
    assert (big.wrench[[0, 5]] + q.offset[[0, 5]] == [FORCE_RANGE, TORQUE_RANGE]).all()


def test_ft_without_resolution_is_continuous():
    s = ForceTorqueSensor.slave()
    assert (s.resolution == 0).all()
    load = np.array([0.1234567, 0, 0, 0, 0, 0.0012345])
    assert s.read(-TOOL_WEIGHT - load, 0.0).wrench[[0, 5]] == pytest.approx(
        (TOOL_WEIGHT + load)[[0, 5]], abs=1e-15)
    with pytest.raises(ValueError, match="^force_resolution"):
        ForceTorqueSensor(force_resolution=-1e-3)
    with pytest.raises(ValueError, match="^torque_resolution: 9 is coarser than the range 5"):
        ForceTorqueSensor(torque_resolution=9.0)


def test_ft_rejects_bad_input():
    with pytest.raises(ValueError, match="^rng: a numpy.random.Generator is required"):
        ForceTorqueSensor(noise_std=0.1)
    with pytest.raises(ValueError, match="^rng: expected a numpy.random.Generator"):
        ForceTorqueSensor(noise_std=0.1, rng=42)
    s = ForceTorqueSensor.slave()
    with pytest.raises(ValueError, match="^raw_wrench: contains NaN"):
        s.read([0, 0, math.nan, 0, 0, 0], 0.0)
    with pytest.raises(ValueError, match="^raw_wrench: expected shape"):
        s.read(np.zeros(3), 0.0)
    with pytest.raises(ValueError, match="^t: must be finite"):
        s.read(np.zeros(6), math.nan)
    with pytest.raises(ValueError, match="^n: expected a positive number"):
        s.tare(0)
    with pytest.raises(ValueError, match="^samples: expected at least one"):
        s.tare(samples=np.zeros((0, 6)))
    with pytest.raises(ValueError, match="^force_range: every entry must be > 0"):
        ForceTorqueSensor(force_range=-65.0)


# ---------------------------------------------------------------------------------------
# parity with the pre-kernel implementation (tests/golden/hardware_reference.npz)


def _load_recorder():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).parent / "golden" / "record_hardware.py"
    spec = importlib.util.spec_from_file_location("record_hardware", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_models_reproduce_the_pre_kernel_reference_bit_for_bit():
    """Every value recorded from commit 563e1c4 (seeded inputs through every model, single
    and batch paths) comes out identical, byte for byte (signed zeros included)."""
    rec = _load_recorder()
    ref = np.load(rec.OUT)
    new = rec.record()
    assert sorted(new) == sorted(ref.files)
    for key in ref.files:
        a, b = np.asarray(new[key]), ref[key]
        assert a.dtype == b.dtype and a.shape == b.shape, key
        if a.tobytes() != b.tobytes():
            np.testing.assert_array_equal(a, b, err_msg=key)
            raise AssertionError(f"{key}: equal values but different bytes (signed zeros?)")


# ---------------------------------------------------------------------------------------
# the kernels (twin.hardware._kernels) as a compiled control loop calls them


@njit(cache=False)
def _compiled_ticks(enc_p, enc_s, angles, drv_p, kt, rms_p, rms_s, dt, ft_p, ft_s, raw, t,
                    noise, counts, decoded, current, torque, wrench, ft_sat, drv_sat, over):
    """The per-tick sensing and drive path as a compiled loop would run it, one row a tick."""
    v = np.empty(angles.shape[1])
    code = np.empty(angles.shape[1], dtype=np.int64)
    direction = np.empty(angles.shape[1], dtype=np.int64)
    desired = np.empty(angles.shape[1])
    for k in range(angles.shape[0]):
        if K.encoder_read(enc_p, enc_s, angles[k], counts[k]) < 0:
            return -1
        K.encoder_decode(enc_p, counts[k], decoded[k])
        for j in range(desired.shape[0]):
            desired[j] = 3.0 * decoded[k, j]  # any controller
        K.drive_command(drv_p, desired, v, code, direction, current[k], drv_sat[k])
        K.motor_torque(kt, current[k], torque[k])
        K.rms_update(rms_p, rms_s, current[k], dt, over[k])
        K.ft_read(ft_p, ft_s, raw[k], t[k], noise[k], wrench[k], ft_sat[k])
    return 0


def test_compiled_loop_on_the_kernels_matches_the_python_api_and_its_state():
    """A compiled loop calling the kernels on the objects' arrays gives the Python methods'
    results bit for bit, and afterwards the objects' properties tell its state; the noise it
    pre-draws in one block from the same Generator is the stream ``read`` draws per call."""
    n, dt = 400, 1e-3
    rng = np.random.default_rng(11)
    angles = rng.uniform(-1.0, 1.0, (n, 7))
    raw = -TOOL_WEIGHT + rng.normal(0.0, 30.0, (n, 6))  # some beyond the range
    t = 2.0 + dt * np.arange(n)
    std, bias, drift = np.full(6, 0.05), np.full(6, 0.2), np.full(6, 0.01)

    def devices():
        q0 = np.full(7, 0.3)
        return (EncoderBank.master(power_up_angles=q0), DriveBank.master(),
                MotorBank.master().rms_monitor(0.05),
                ForceTorqueSensor.slave(noise_std=std, bias=bias, drift=drift,
                                        rng=np.random.default_rng(5)))

    enc, drives, rms, ft = devices()
    motors = MotorBank.master()
    ft.tare(50)
    py = {key: [] for key in ("counts", "decoded", "current", "torque", "wrench", "ft_sat",
                              "drv_sat", "over")}
    for k in range(n):
        c = enc.read(angles[k])
        q = enc.decode(c)
        cmd = drives.command(3.0 * q)
        r = ft.read(raw[k], float(t[k]))
        for key, val in (("counts", c), ("decoded", q), ("current", cmd.current),
                         ("torque", motors.torque(cmd.current)), ("wrench", r.wrench),
                         ("ft_sat", r.saturated), ("drv_sat", cmd.saturated),
                         ("over", rms.update(cmd.current, dt))):
            py[key].append(val)

    enc2, drives2, rms2, ft2 = devices()
    ft2.tare(50)
    assert ft2.noisy
    noise = ft2.rng.standard_normal((n, 6))  # one block instead of n calls
    out = {key: np.empty_like(np.array(val)) for key, val in py.items()}
    status = _compiled_ticks(enc2.kernel_params, enc2.kernel_state, angles,
                             drives2.kernel_params, motors.kernel_params, rms2.kernel_params,
                             rms2.kernel_state, dt, ft2.kernel_params, ft2.kernel_state, raw, t,
                             noise, out["counts"], out["decoded"], out["current"],
                             out["torque"], out["wrench"], out["ft_sat"], out["drv_sat"],
                             out["over"])
    assert status == 0
    for key, val in py.items():
        np.testing.assert_array_equal(out[key], np.array(val), err_msg=key)
    assert out["ft_sat"].any() and out["drv_sat"].any() and out["over"].any()
    # the objects' state after the compiled ticks
    np.testing.assert_array_equal(ft2.offset, ft.offset)
    assert not ft2.taring and np.abs(ft2.offset).max() > 0
    np.testing.assert_array_equal(rms2.rms, rms.rms)
    np.testing.assert_array_equal(rms2.over, rms.over)
    np.testing.assert_array_equal(enc2.offset, enc.offset)
    assert not enc2.calibrated
    # both Generators are at the same point of their stream
    assert ft2.rng.standard_normal() == ft.rng.standard_normal()


def test_kernel_return_values_count_the_flags():
    drives = DriveBank.master()
    i = np.array([2.0, 0.7, 0.5, 3.0, -1e300, 0.0, 0.2])  # waist 3 A and shoulder 0.7 A clip
    out = [np.empty(7), np.empty(7, np.int64), np.empty(7, np.int64), np.empty(7),
           np.empty(7, np.bool_)]
    assert K.drive_command(drives.kernel_params, i, *out) == 4
    assert out[4].tolist() == [False, True, False, True, True, False, True]
    assert K.drive_command(drives.kernel_params, np.full(7, np.nan), *out) == K.ERR_NONFINITE
    ft = ForceTorqueSensor.slave()
    w, s = np.empty(6), np.empty(6, np.bool_)
    n_sat = K.ft_read(ft.kernel_params, ft.kernel_state, np.array([80.0, 0, 0, 0, 6.0, 0]), 0.0,
                      np.zeros(6), w, s)
    assert n_sat == 2 and s.tolist() == [True, False, False, False, True, False]
    assert K.ft_read(ft.kernel_params, ft.kernel_state, np.zeros(6), math.inf, np.zeros(6), w,
                     s) == K.ERR_ARGUMENT
    rms = MotorBank.master().rms_monitor(1.0, start_rms=[2.0, 0, 0, 0, 1.0, 0, 0])
    over = np.empty(7, np.bool_)
    # 2.0 A > 1.208 A (waist), 1.0 A > 0.729 A (shoulder)
    assert K.rms_update(rms.kernel_params, rms.kernel_state, np.zeros(7), 1e-6, over) == 2
    assert K.rms_update(rms.kernel_params, rms.kernel_state, np.zeros(7), 0.0, over) == \
        K.ERR_ARGUMENT


def test_a_rejected_call_leaves_the_device_state_unchanged():
    enc = EncoderBank.master(power_up_angles=np.full(7, 0.2))
    before = enc.kernel_state.copy()
    bad = np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6, math.nan])  # NaN after six good angles
    with pytest.raises(ValueError, match="^angles: contains NaN"):
        enc.calibrate(bad)
    with pytest.raises(ValueError, match="^power_up_angles: beyond the 24-bit counter"):
        enc.power_up(np.array([0.1] * 6 + [1e9]))
    np.testing.assert_array_equal(enc.kernel_state, before)
    rms = MotorBank.master().rms_monitor(1.0, start_rms=0.5)
    ms = rms.kernel_state.copy()
    with pytest.raises(ValueError, match="^current: contains NaN"):
        rms.update(np.array([1.0] * 6 + [math.inf]), 1e-3)
    np.testing.assert_array_equal(rms.kernel_state, ms)
    ft = ForceTorqueSensor.slave()
    ft.tare(5)
    ft.read(np.ones(6), 0.0)
    state = ft.kernel_state.copy()
    with pytest.raises(ValueError, match="^raw_wrench: contains NaN"):
        ft.read(np.array([1.0] * 5 + [math.nan]), 0.001)
    np.testing.assert_array_equal(ft.kernel_state, state)
    assert ft.taring


def test_kernel_params_are_read_only():
    for obj in (EncoderBank.master(), DriveBank.master(), MotorBank.master(),
                MotorBank.master().rms_monitor(20.0), ForceTorqueSensor.slave()):
        assert not obj.kernel_params.flags.writeable
    assert DriveBank.master().kernel_params.shape == (K.DRV_ROWS, 7)
    assert ForceTorqueSensor.slave().kernel_state.shape == (K.FT_STATE_SIZE,)


def test_the_counter_range_applies_to_the_count_on_every_path():
    """A count beyond the 24-bit counter is a ValueError also where the angle times the
    resolution overflows a float (it was an OverflowError before the kernels), and the range
    is that of the count, not of the bin: a bank powered up 3000 turns out reads 0 there in
    one-sample and batch calls alike.  A preset the counter cannot hold is refused."""
    enc = EncoderBank.master()
    for a in (1e308, -1e308):
        with pytest.raises(ValueError, match="^angles: beyond the 24-bit counter"):
            enc.read(np.full(7, a))
        with pytest.raises(ValueError, match="^angles: beyond the 24-bit counter"):
            enc.read(np.full((2, 7), a))
    far = np.full(7, 3000 * 2 * math.pi)  # 12e6 counts at 4000 counts/rev > 2**23
    with pytest.raises(ValueError, match="^angles: beyond the 24-bit counter"):
        enc.read(far)
    enc = EncoderBank.master(power_up_angles=far - 1000 * 2 * math.pi)
    assert enc.read(far - 1000 * 2 * math.pi).tolist() == [0] * 7
    moved = far + 1e-3  # 2000 turns from power-up: 8e6 counts < 2**23
    assert enc.read(moved[None, :]).tolist() == [enc.read(moved).tolist()]
    with pytest.raises(ValueError, match="^preset: beyond the 24-bit counter"):
        EncoderBank(preset=[2**23, 0, 0, 0, 0, 0, 0])
