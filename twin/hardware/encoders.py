"""The master's seven optical incremental encoders and their quadrature counters (§4.2.5).

US Digital E2 (shoulders, RE 35) and E6D (waists, F 2260), 1000 lines/rev, and E4 (roll,
RE 10), 360 lines/rev, decoded in quadrature (x4) by the MultiQ-3's hardware counters
(§4.2.4): 4000 and 1440 counts/rev (Table 4.2).  The motors are direct drive (§4.2.2), so the
encoder shaft angle is the motor angle A_k of ``twin.kinematics.HapticMaster``.

Everything here is in motor order A1..A7 = [top waist, top shoulder 1, top shoulder 2,
bottom waist, bottom shoulder 1, bottom shoulder 2, roll] (§6.2); ``EncoderBank.channel`` gives
the MultiQ-3 encoder input of each (Table 4.1: channel 3 is the roll).

Our reading of Table 4.1 (the thesis does not spell it out; docs/hardware.md):

* "calibration value" is the counter preset loaded while the joint stands at the tabulated
  "angle" (the calibration posture).  Every value is exactly angle / 0.09 deg, the step of
  4000 counts/rev: 1000 <-> 90 deg, 984 <-> 88.56 deg, 628 <-> 56.52 deg.
* the sign of value/angle is the counting direction of the encoder relative to the kinematic
  direction (+1: counts up as A_k grows).  The decoder multiplies by it, so that "the measured
  values are positive for the positive directions defined in the kinematic equations".
  A7 is tabulated as 0 at 0 deg, which fixes no sign: +1 is assumed.

Counter model: the disc has an edge every ``step`` of ``sign * angle``, one of them at the
kinematic zero; the counter adds one per edge crossed.  So once calibrated, the raw count is
``floor(sign * angle / step)`` (the bin the angle is in), and before calibration it is that
minus the bin at power-up (the counter starts at 0 wherever the joint is).

The arithmetic runs in the kernels ``encoder_read``, ``encoder_decode``, ``encoder_power_up``
and ``encoder_calibrate`` of ``twin.hardware._kernels`` on ``EncoderBank.kernel_params``
(rows k = sign * counts_per_rev / 2 pi, s = sign * step, preset) and
``EncoderBank.kernel_state`` (int64: the n counter offsets, then the calibrated flag).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from twin._types import AnyArray, ArrayLike, FloatArray, IntArray

from . import _kernels as _k
from . import _validate as _v

# the counter range and the edge tolerance are the kernels' constants, re-exported here
from ._kernels import COUNTER_LIMIT, EDGE_TOLERANCE  # noqa: F401

#: Motor names, A1..A7 (§6.2, Figure 6.14).
MOTOR_NAMES = ("top waist", "top shoulder 1", "top shoulder 2", "bottom waist",
               "bottom shoulder 1", "bottom shoulder 2", "roll")

#: Counts per revolution, A-order: 1000 lines x 4 (E2, E6D), 360 lines x 4 (E4); Table 4.2.
MASTER_COUNTS_PER_REV = (4000, 4000, 4000, 4000, 4000, 4000, 1440)

#: Counter preset at the calibration posture ("calibration value", Table 4.1), A-order.
MASTER_PRESET = (1000, -984, 628, 1000, 984, -628, 0)

#: The tabulated calibration posture (deg, Table 4.1), A-order.
MASTER_CALIBRATION_DEG = (90.0, 88.56, -56.52, 90.0, 88.56, -56.52, 0.0)

#: Counting direction relative to the kinematic direction: sign(preset / angle) of
#: Table 4.1; A7 (0 counts at 0 deg) assumed +1.
MASTER_SIGN = (1, -1, -1, 1, 1, 1, 1)

#: MultiQ-3 encoder input of each motor (Table 4.1 "Encoder channel"), A-order.
MASTER_CHANNEL = (0, 1, 2, 4, 5, 6, 3)

class EncoderBank:
    """A bank of incremental encoders on quadrature counters (default: the master's seven).

    Args:
        counts_per_rev: counts per revolution of each encoder (after x4 decoding).
        sign: counting direction of each, +1 or -1, relative to the kinematic angle.
        preset: counter value loaded by :meth:`calibrate` (Table 4.1 "calibration value").
        channel: counter input of each (a permutation of 0..n-1).
        names: a label per encoder.
        power_up_angles: if given, the (true) angles (rad) at power-up: each counter then
            starts at 0 there and the bank is uncalibrated until :meth:`calibrate`.  If
            ``None`` (default) the bank starts calibrated: counter zero at the kinematic zero.

    Attributes:
        n: number of encoders.
        step: rad per count of each encoder (> 0).
        calibration_angles: the posture (rad) at which ``preset`` is loaded,
            ``sign * preset * step``; for the master, Table 4.1's angles.
        calibrated: whether the counters have been preset at the calibration posture
            (or were constructed calibrated).
        kernel_params: the kernels' constants, float64 (3, n), read-only (``_kernels``).
        kernel_state: the kernels' state, int64 (n + 1,): offsets, calibrated flag.
    """

    def __init__(self, *, counts_per_rev: ArrayLike = MASTER_COUNTS_PER_REV,
                 sign: ArrayLike = MASTER_SIGN, preset: ArrayLike = MASTER_PRESET,
                 channel: ArrayLike = MASTER_CHANNEL, names: Sequence[str] = MOTOR_NAMES,
                 power_up_angles: ArrayLike | None = None) -> None:
        cpr = _v.spec("counts_per_rev", counts_per_rev, positive=True)
        n = cpr.size
        if not all(float(c).is_integer() for c in cpr):
            raise ValueError(f"counts_per_rev: must be whole numbers, got {cpr.tolist()}")
        sgn = _v.spec("sign", sign, n)
        if not np.isin(sgn, (-1.0, 1.0)).all():
            raise ValueError(f"sign: every entry must be +1 or -1, got {sgn.tolist()}")
        pre = _v.spec("preset", preset, n)
        if not all(float(p).is_integer() for p in pre):
            raise ValueError(f"preset: must be whole numbers of counts, got {pre.tolist()}")
        if not ((pre >= -COUNTER_LIMIT) & (pre < COUNTER_LIMIT)).all():
            raise ValueError("preset: beyond the 24-bit counter range (+-2**23 counts)")
        ch = _v.spec("channel", channel, n)
        if sorted(ch.tolist()) != list(range(n)):
            raise ValueError(f"channel: must be a permutation of 0..{n - 1}, got {ch.tolist()}")
        names = tuple(str(s) for s in names)
        if len(names) != n:
            raise ValueError(f"names: expected {n} labels, got {len(names)}")
        self.n = n
        self.names = names
        self.counts_per_rev = _v.frozen(cpr, np.int64)
        self.sign = _v.frozen(sgn, np.int64)
        self.preset = _v.frozen(pre, np.int64)
        self.channel = _v.frozen(ch, np.int64)
        self.step = _v.frozen(2.0 * math.pi / cpr)
        self.calibration_angles = _v.frozen(sgn * pre * self.step)
        #: Constants of the kernels, float64 (3, n): rows ``_kernels.ENC_K`` (counts per rad
        #: including the counting direction), ``ENC_S`` (rad per count likewise) and
        #: ``ENC_PRESET`` (the counter presets).  Read-only.
        self.kernel_params = _v.frozen([sgn * cpr / (2.0 * math.pi), sgn * self.step, pre])
        #: State of the kernels, int64 (n + 1,): the counter offsets (the count at the
        #: kinematic zero's bin), then the calibrated flag (1 or 0).  Mutated in place.
        self.kernel_state = np.zeros(n + 1, dtype=np.int64)
        self.kernel_state[n] = 1
        self._shape = (n,)
        self._inv_channel = _v.frozen(np.argsort(ch), np.int64)
        if power_up_angles is not None:
            self.power_up(power_up_angles)

    @classmethod
    def master(cls, *, power_up_angles: ArrayLike | None = None) -> EncoderBank:
        """The seven encoders of the prototype (Tables 4.1, 4.2), A-order."""
        return cls(power_up_angles=power_up_angles)

    def __repr__(self) -> str:
        return (f"EncoderBank(n={self.n}, counts_per_rev={self.counts_per_rev.tolist()}, "
                f"calibrated={self.calibrated})")

    @property
    def offset(self) -> IntArray:
        """Counter value at the kinematic zero's bin (0 when calibrated exactly)."""
        return _v.frozen(self.kernel_state[:self.n], np.int64)

    @property
    def calibrated(self) -> bool:
        """Whether the counters have been preset at the calibration posture (or the bank was
        constructed calibrated)."""
        return bool(self.kernel_state[self.n])

    # -- the physical counter ------------------------------------------------------------
    def read(self, angles: ArrayLike) -> IntArray:
        """Counter values for the true motor angles (what the MultiQ-3 reports).

        Args:
            angles: motor angles A1..An (rad), shape ``(n,)`` or ``(..., n)``.

        Returns:
            int64 counts of the same shape, A-order (``by_channel`` reorders them).

        Raises:
            ValueError: wrong shape, non-finite angles, or beyond the counter range.
        """
        if not (type(angles) is np.ndarray and angles.dtype is _v.F64
                and angles.shape == self._shape):
            angles = _v.array("angles", angles, self.n)
        counts = np.empty(angles.shape, dtype=np.int64)
        if angles.ndim == 1:
            status = _k.encoder_read(self.kernel_params, self.kernel_state, angles, counts)
        else:
            status = _k.encoder_read_rows(self.kernel_params, self.kernel_state,
                                          _v.rows(angles, self.n), counts.reshape(-1, self.n))
        if status < 0:
            _v.raise_for("angles", status)
        return counts

    def power_up(self, angles: ArrayLike) -> None:
        """Power-cycle the counters with the joints at ``angles`` (rad): they read 0 there.

        The bank is uncalibrated afterwards: decoded angles are relative to this posture
        (plus half a step) until :meth:`calibrate`.
        """
        a = _v.one("power_up_angles", angles, self.n)
        status = _k.encoder_power_up(self.kernel_params, self.kernel_state, a)
        if status < 0:
            _v.raise_for("power_up_angles", status)

    def calibrate(self, angles: ArrayLike) -> None:
        """Load the presets with the joints at ``angles`` (rad), the true calibration posture.

        The software assumes the joints stand exactly at ``calibration_angles``; if ``angles``
        differ, the bank keeps that error (as the real one would).

        Args:
            angles: true motor angles (rad) at the moment of calibration, shape ``(n,)``.
        """
        a = _v.one("angles", angles, self.n)
        status = _k.encoder_calibrate(self.kernel_params, self.kernel_state, a)
        if status < 0:
            _v.raise_for("angles", status)

    # -- the software side ---------------------------------------------------------------
    def decode(self, counts: ArrayLike) -> FloatArray:
        """Motor angles (rad) from counter values: the centre of the counted bin.

        ``angle = sign * (counts + 0.5) * step``, so for a calibrated bank the error against
        the true angle lies in [-step/2, +step/2).

        Args:
            counts: whole-number counts, shape ``(n,)`` or ``(..., n)``, A-order.

        Raises:
            ValueError: wrong shape, non-finite or non-integer counts.
        """
        if not (type(counts) is np.ndarray and counts.dtype.kind in "iu"
                and counts.shape[-1:] == self._shape):  # integers are whole and finite
            counts = _v.array("counts", counts, self.n)
        angles = np.empty(counts.shape)
        if counts.ndim == 1:
            status = _k.encoder_decode(self.kernel_params, counts, angles)
        else:
            status = _k.encoder_decode_rows(self.kernel_params, _v.rows(counts, self.n),
                                            angles.reshape(-1, self.n))
        if status < 0:
            _v.raise_for("counts", status)
        return angles

    def quantize(self, angles: ArrayLike) -> FloatArray:
        """``decode(read(angles))``: the angle the control software sees (rad)."""
        return self.decode(self.read(angles))

    # -- channel order -------------------------------------------------------------------
    def by_channel(self, values: ArrayLike) -> AnyArray:
        """Reorder A-order values (..., n) into counter-channel order 0..n-1."""
        arr = np.asarray(values)
        if arr.ndim == 0 or arr.shape[-1] != self.n:
            raise ValueError(f"values: expected shape (..., {self.n}), got {arr.shape}")
        return arr[..., self._inv_channel]

    def from_channels(self, values: ArrayLike) -> AnyArray:
        """Reorder channel-order values (..., n) into A-order (inverse of ``by_channel``)."""
        arr = np.asarray(values)
        if arr.ndim == 0 or arr.shape[-1] != self.n:
            raise ValueError(f"values: expected shape (..., {self.n}), got {arr.shape}")
        return arr[..., self.channel]
