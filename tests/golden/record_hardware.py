"""Record the parity reference of the device I/O models (tests/test_hardware.py).

``tests/golden/hardware_reference.npz`` was recorded from the pre-kernel implementation of
``twin.hardware`` at commit 563e1c4 (Python floats per sample, numpy per batch), before the
models became numba kernels.  It holds seeded random inputs and what that implementation
returned for them: encoder read/decode (calibrated, after ``power_up`` and after an
off-posture ``calibrate``), drive commands over the whole current range on both
``low_current`` policies (saturation at the top D/A code and at the current limit), motor
torques, RMS-monitor sequences (with a change of ``dt``) and F/T read sequences with noise,
bias, drift, clipping, tare windows and immediate tares.  The parity test asserts that the
kernels reproduce every value bit for bit.

Re-record only when a change of behaviour is intended, and say in the commit what changed
and why.  To reproduce the file from the old implementation, run this script against a
checkout of it (the script itself is not part of that commit)::

    mkdir /tmp/hw563 && git archive 563e1c4 twin | tar -x -C /tmp/hw563
    python tests/golden/record_hardware.py --source /tmp/hw563

Every per-sample result is also recorded through the batch path where the old code had one,
and the script asserts that both paths agreed, so the reference is one array per quantity.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent
OUT = HERE / "hardware_reference.npz"

#: Seed of every random input (any fixed value; this one is the recording date).
SEED = 20261217

#: Drive configurations: (name, DriveBank.master keyword arguments).  Both policies, the
#: assumed +-5 V 13-bit D/A and a +-10 V one (where the waists reach the current limit).
DRIVE_CONFIGS = (
    ("extrapolate_5v", dict(low_current="extrapolate")),
    ("deadband_5v", dict(low_current="deadband")),
    ("extrapolate_10v", dict(low_current="extrapolate", dac_range=(-10.0, 10.0))),
    ("deadband_10v_12bit", dict(low_current="deadband", dac_range=(-10.0, 10.0), dac_bits=12)),
)

#: F/T script: sample index -> action before that sample's read.
FT_ACTIONS = {10: ("tare", 50), 110: ("samples", 3), 150: ("tare", 7), 153: ("clear", None),
              180: ("tare", 20), 220: ("samples", 1), 240: ("tare", 1)}
FT_SAMPLES = 300


def encoder_inputs(rng) -> np.ndarray:
    """Angles (rad, (m, 7)): random, on whole decimal-degree steps, and next to edges."""
    step = 2 * np.pi / np.array([4000.0] * 6 + [1440.0])
    k = np.arange(-4000, 4001, 101)
    whole = np.empty((k.size, 7))
    whole[:, :6] = np.radians(np.round(k * 0.09, 2))[:, None]
    whole[:, 6] = np.radians(k * 0.25)
    j = rng.integers(-3000, 3000, (40, 7))
    near = (j + rng.choice([-1e-9, -2e-10, 0.0, 3e-10, 1e-6], (40, 7))) * step
    return np.concatenate([rng.uniform(-7.0, 7.0, (60, 7)), whole, near])


def drive_inputs(rng) -> np.ndarray:
    """Desired currents (A, (m, 7)): a sweep past the peak currents, edge values, random."""
    peak = np.array([5.42, 2.74, 2.74, 5.42, 2.74, 2.74, 0.36])
    sweep = np.linspace(-1.3, 1.3, 161)[:, None] * peak
    i0 = np.array([0.1] * 6 + [0.0])
    special = np.array([np.zeros(7), np.full(7, -0.0), i0, -i0, i0 - 1e-12, -(i0 - 1e-12),
                        i0 + 1e-12, np.full(7, 1e-300), np.full(7, 1e300), np.full(7, -1e300),
                        peak, -peak, 0.999 * peak])
    return np.concatenate([sweep, special, rng.uniform(-8.0, 8.0, (40, 7))])


def record() -> dict[str, np.ndarray]:
    """Run the scripted inputs through ``twin.hardware`` and return the arrays to store."""
    from twin.hardware import DriveBank, EncoderBank, ForceTorqueSensor, MotorBank

    rng = np.random.default_rng(SEED)
    out: dict[str, np.ndarray] = {}

    # -- encoders ---------------------------------------------------------------------------
    A = encoder_inputs(rng)
    out["enc_angles"] = A
    enc = EncoderBank.master()

    def read_both(bank, angles):
        batch = bank.read(angles)
        single = np.array([bank.read(a) for a in angles])
        assert (batch == single).all()
        return batch

    def decode_both(bank, counts):
        batch = bank.decode(counts)
        single = np.array([bank.decode(c) for c in counts])
        floats = bank.decode(counts.astype(np.float64))
        assert (batch == single).all() and (batch == floats).all()
        return batch

    out["enc_cal_counts"] = c = read_both(enc, A)
    out["enc_cal_decoded"] = decode_both(enc, c)
    C = rng.integers(-2**22, 2**22, (100, 7))
    out["enc_counts_in"] = C
    out["enc_decoded_in"] = decode_both(enc, C)
    q0 = rng.uniform(-3.0, 3.0, 7)
    out["enc_power_up_angles"] = q0
    enc = EncoderBank.master(power_up_angles=q0)
    out["enc_pu_offset"] = enc.offset
    out["enc_pu_counts"] = c = read_both(enc, A)
    out["enc_pu_decoded"] = decode_both(enc, c)
    q_cal = enc.calibration_angles + rng.uniform(-5.0, 5.0, 7) * enc.step
    out["enc_calibrate_angles"] = q_cal
    enc.calibrate(q_cal)
    out["enc_cal2_offset"] = enc.offset
    out["enc_cal2_counts"] = c = read_both(enc, A)
    out["enc_cal2_decoded"] = decode_both(enc, c)

    # -- drives and motors ------------------------------------------------------------------
    current = drive_inputs(rng)
    out["drive_current_in"] = current
    voltage_in = rng.uniform(-1.0, 12.0, (40, 7))
    out["drive_voltage_in"] = voltage_in
    fields = ("voltage", "code", "direction", "current", "saturated")
    for name, kw in DRIVE_CONFIGS:
        drives = DriveBank.master(**kw)
        batch = drives.command(current)
        singles = [drives.command(i) for i in current]
        for f in fields:
            b = getattr(batch, f)
            assert (b == np.stack([getattr(s, f) for s in singles])).all(), (name, f)
            out[f"drive_{name}_{f}"] = b
        if name.endswith("_5v"):  # the D/A does not enter the ideal voltage
            out[f"drive_{name}_ideal_voltage"] = drives.ideal_voltage(current)
        out[f"drive_{name}_current_for_voltage"] = drives.current_for_voltage(voltage_in)
        out[f"drive_{name}_max_current"] = drives.max_current
        out[f"drive_{name}_zero_current_voltage"] = drives.zero_current_voltage
    motors = MotorBank.master()
    out["motor_torque"] = tau = motors.torque(current)
    assert (tau == np.array([motors.torque(i) for i in current])).all()
    out["motor_current_for_torque"] = motors.current_for_torque(tau)

    # -- RMS current monitor ------------------------------------------------------------------
    n_rms = 300
    rms_current = rng.uniform(-3.0, 3.0, (n_rms, 7)) * np.array([1.0] * 6 + [0.1])
    k = np.arange(n_rms)
    rms_dt = np.where(k < 150, 1e-3, np.where(k < 225, 2e-3, 1e-3))  # a change of step
    out["rms_current_in"], out["rms_dt_in"] = rms_current, rms_dt
    out["rms_tau"] = tau_rms = np.array([20.0, 20.0, 5.0, 30.0, 1.0, 0.05, 0.5])
    out["rms_start"] = start = np.array([0.0, 0.5, 0.0, 2.0, 0.7, 0.0, 0.1])
    mon = motors.rms_monitor(tau_rms, start_rms=start)
    ms, over_ret, over_prop = [], [], []
    for i, dt in zip(rms_current, rms_dt, strict=True):
        over_ret.append(mon.update(i, float(dt)))
        # the mean squares: a list in the old implementation, the kernel state in the new
        ms.append(np.array(mon._ms) if hasattr(mon, "_ms") else mon.kernel_state.copy())
        assert (mon.rms == np.sqrt(ms[-1])).all()
        over_prop.append(mon.over)
    out["rms_ms"] = np.array(ms)
    out["rms_over"] = np.array(over_ret)
    assert (out["rms_over"] == np.array(over_prop)).all()

    # -- F/T sensor -------------------------------------------------------------------------
    weight = np.array([0.0, 0.0, -9.81 * 0.4, 0.0, 0.02, 0.0])
    raw = -weight + rng.normal(0.0, 1.0, (FT_SAMPLES, 6)) * np.array([8.0] * 3 + [0.6] * 3)
    raw[60:70] += np.array([0.0, 0.0, 70.0, 0.0, -6.0, 0.0])  # beyond +-65 N, +-5 N m
    raw[260:265] -= np.array([90.0, 0.0, 0.0, 0.0, 0.0, 7.0])
    out["ft_raw_in"] = raw
    out["ft_t_in"] = t = 3.0 + 1e-3 * np.arange(FT_SAMPLES)
    std = np.array([0.05, 0.05, 0.08, 0.002, 0.002, 0.003])
    bias = np.array([0.5, -0.3, 0.2, 0.01, 0.0, -0.02])
    drift = np.array([0.01, 0.0, -0.02, 0.0, 0.001, 0.0])
    out["ft_noise_std"], out["ft_bias"], out["ft_drift"] = std, bias, drift
    for name, kw in (("noisy", dict(noise_std=std, bias=bias, drift=drift,
                                    rng=np.random.default_rng(5))),
                     ("ideal", dict(bias=bias, drift=drift))):
        s = ForceTorqueSensor.slave(**kw)
        wrench, sat, offset, taring = [], [], [], []
        for k in range(FT_SAMPLES):
            act, arg = FT_ACTIONS.get(k, (None, None))
            if act == "tare":
                s.tare(arg)
            elif act == "samples":
                s.tare(samples=np.array(wrench[-arg:]))
            elif act == "clear":
                s.clear_tare()
            r = s.read(raw[k], float(t[k]))
            wrench.append(r.wrench)
            sat.append(r.saturated)
            offset.append(s.offset)
            taring.append(s.taring)
        out[f"ft_{name}_wrench"], out[f"ft_{name}_saturated"] = np.array(wrench), np.array(sat)
        out[f"ft_{name}_offset"], out[f"ft_{name}_taring"] = np.array(offset), np.array(taring)
    return out


def main(argv=None) -> int:
    """Record and write the reference file (``--source DIR``: import twin from DIR)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--source", type=Path, help="checkout whose twin package to record")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    if args.source is not None:
        sys.path.insert(0, str(args.source.resolve()))
    import twin

    print(f"recording twin.hardware from {Path(twin.__file__).parent}")
    arrays = record()
    np.savez_compressed(args.out, **arrays)
    size = args.out.stat().st_size
    print(f"{args.out}: {len(arrays)} arrays, {size / 1024:.1f} KiB")
    assert all(np.isfinite(v).all() for v in arrays.values() if v.dtype.kind == "f"), \
        "a reference value is not finite"
    return 0 if size < 200_000 else 1


if __name__ == "__main__":
    sys.exit(main())
