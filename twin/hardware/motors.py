"""The master's seven brushed DC motors: torque constant and ratings (§4.2.2, Table 4.2).

A-order A1..A7 = [top waist, top shoulder 1, top shoulder 2, bottom waist, bottom shoulder 1,
bottom shoulder 2, roll] (§6.2).  Direct drive (§4.2.2): the motor torque is the joint torque.

=========  ==================  =====  ==========  =====  ======  ============
motors     maxon type          power  continuous  stall  Kt      peak current
=========  ==================  =====  ==========  =====  ======  ============
A1, A4     F 2260 (phi 60 mm)  80 W   302 mN m    1360   250     5.42 A
A2,3,5,6   RE 35 (graphite)    90 W   105 mN m    394    144     2.74 A
A7         RE 10               1.5 W  1.54 mN m   3.24   9       0.36 A
=========  ==================  =====  ==========  =====  ======  ============

Torques and Kt from Table 4.2 (stall in mN m, Kt in mN m/A); peak currents as stated in
§4.2.3 (stall / Kt: 2.736, 5.44, 0.36 A; the waist's 5.42 A does not match 1360 / 250,
see docs/hardware.md).  The continuous current is continuous torque / Kt.

The arithmetic runs in the kernels ``motor_torque``, ``motor_current_for_torque``,
``rms_update`` and ``rms_over`` of ``twin.hardware._kernels``: on ``MotorBank.kernel_params``
(kt), and on ``RmsCurrentMonitor.kernel_params`` (rows tau, continuous current squared) and
``RmsCurrentMonitor.kernel_state`` (the mean square currents).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from twin._types import ArrayLike, BoolArray, FloatArray

from . import _kernels as _k
from . import _validate as _v
from .encoders import MOTOR_NAMES

#: maxon type of each motor, A-order (§4.2.2).
MASTER_TYPES = ("F 2260", "RE 35", "RE 35", "F 2260", "RE 35", "RE 35", "RE 10")

_WAIST = dict(kt=0.250, continuous=0.302, stall=1.360, peak=5.42)
_SHOULDER = dict(kt=0.144, continuous=0.105, stall=0.394, peak=2.74)
_ROLL = dict(kt=0.009, continuous=0.00154, stall=0.00324, peak=0.36)
_MASTER = (_WAIST, _SHOULDER, _SHOULDER, _WAIST, _SHOULDER, _SHOULDER, _ROLL)

#: Peak currents (A), A-order, as stated in §4.2.3 ("peak currents of 0.36, 2.74, 5.42 A").
MASTER_PEAK_CURRENT = tuple(m["peak"] for m in _MASTER)


class MotorBank:
    """Torque constants and ratings of a set of DC motors (default: the master's seven).

    ``torque = kt * current`` exactly, in both directions; limits are not applied here
    (the drive saturates, :class:`twin.hardware.DriveBank`; :class:`RmsCurrentMonitor`
    watches the continuous rating).

    Args:
        kt: torque constant of each motor (N m/A).
        continuous_torque: maximum continuous torque (N m).
        stall_torque: stall torque (N m).
        peak_current: peak (stall) current (A).
        names: a label per motor.
        types: the motor type per motor.

    Attributes:
        continuous_current: ``continuous_torque / kt`` (A).
    """

    def __init__(self, *, kt: ArrayLike = tuple(m["kt"] for m in _MASTER),
                 continuous_torque: ArrayLike = tuple(m["continuous"] for m in _MASTER),
                 stall_torque: ArrayLike = tuple(m["stall"] for m in _MASTER),
                 peak_current: ArrayLike = MASTER_PEAK_CURRENT,
                 names: Sequence[str] = MOTOR_NAMES, types: Sequence[str] = MASTER_TYPES
                 ) -> None:
        self.kt = _v.spec("kt", kt, positive=True)
        n = self.n = self.kt.size
        self.continuous_torque = _v.spec("continuous_torque", continuous_torque, n,
                                         positive=True)
        self.stall_torque = _v.spec("stall_torque", stall_torque, n, positive=True)
        self.peak_current = _v.spec("peak_current", peak_current, n, positive=True)
        self.continuous_current = _v.frozen(self.continuous_torque / self.kt)
        self.names = tuple(str(s) for s in names)
        self.types = tuple(str(s) for s in types)
        if len(self.names) != n or len(self.types) != n:
            raise ValueError(f"names, types: expected {n} labels each")
        #: Constants of the kernels: the torque constants ``kt`` (N m/A), float64 (n,).
        self.kernel_params = self.kt
        self._shape = (n,)

    @classmethod
    def master(cls) -> MotorBank:
        """The prototype's seven maxon motors (Table 4.2, §4.2.3), A-order."""
        return cls()

    def __repr__(self) -> str:
        return f"MotorBank(types={list(self.types)})"

    def torque(self, current: ArrayLike) -> FloatArray:
        """Motor torques (N m) of armature currents (A), ``kt * current``.

        Args:
            current: signed currents, shape ``(n,)`` or ``(..., n)``.

        Raises:
            ValueError: wrong shape or non-finite currents.
        """
        if not (type(current) is np.ndarray and current.dtype is _v.F64
                and current.shape == self._shape):
            current = _v.array("current", current, self.n)
        tau = np.empty(current.shape)
        if current.ndim == 1:
            status = _k.motor_torque(self.kt, current, tau)
        else:
            status = _k.motor_torque_rows(self.kt, _v.rows(current, self.n),
                                          tau.reshape(-1, self.n))
        if status < 0:
            _v.raise_for("current", status)
        return tau

    def current_for_torque(self, torque: ArrayLike) -> FloatArray:
        """Armature currents (A) that produce ``torque`` (N m), ``torque / kt``.

        Raises:
            ValueError: wrong shape or non-finite torques.
        """
        if not (type(torque) is np.ndarray and torque.dtype is _v.F64
                and torque.shape == self._shape):
            torque = _v.array("torque", torque, self.n)
        i = np.empty(torque.shape)
        if torque.ndim == 1:
            status = _k.motor_current_for_torque(self.kt, torque, i)
        else:
            status = _k.motor_current_for_torque_rows(self.kt, _v.rows(torque, self.n),
                                                      i.reshape(-1, self.n))
        if status < 0:
            _v.raise_for("torque", status)
        return i

    def rms_monitor(self, time_constant: ArrayLike, *,
                    start_rms: ArrayLike = 0.0) -> RmsCurrentMonitor:
        """A :class:`RmsCurrentMonitor` on these motors' continuous currents."""
        return RmsCurrentMonitor(self.continuous_current, time_constant, start_rms=start_rms)


class RmsCurrentMonitor:
    """First-order estimate of the RMS current of each motor, flagged against its rating.

    The mean square current is low-pass filtered with the thermal time constant ``tau``:
    ``ms' = (i**2 - ms) / tau``, discretised exactly for a current held over each step
    (``ms += (i**2 - ms) * (1 - exp(-dt / tau))``).  A motor is ``over`` its continuous
    rating while ``sqrt(ms) > continuous_current``.  This is a stand-in for the winding's
    thermal model (a single time constant; no ambient or housing dynamics); it does not
    limit anything.

    Args:
        continuous_current: the rating of each motor (A), e.g. ``MotorBank.continuous_current``.
        time_constant: tau (s), a scalar or one per motor.  Not in the thesis: use the
            winding's thermal time constant from the maxon datasheet of the actual winding.
        start_rms: initial RMS estimate (A), scalar or one per motor.
    """

    def __init__(self, continuous_current: ArrayLike, time_constant: ArrayLike, *,
                 start_rms: ArrayLike = 0.0) -> None:
        self.continuous_current = _v.spec("continuous_current", continuous_current,
                                          positive=True)
        n = self.n = self.continuous_current.size
        self.time_constant = _v.spec("time_constant", time_constant, n, positive=True)
        start = _v.spec("start_rms", start_rms, n, nonnegative=True)
        #: Constants of the kernels, float64 (2, n), read-only: rows ``_kernels.RMS_TAU``
        #: (tau, s) and ``RMS_LIM2`` (continuous current squared, A**2).
        self.kernel_params = _v.frozen([self.time_constant, self.continuous_current**2])
        #: State of the kernels, float64 (n,): the mean square currents (A**2).
        self.kernel_state = start**2
        self._shape = (n,)
        self._dt = None  # the last step validated

    @property
    def rms(self) -> FloatArray:
        """Current RMS estimate of each motor (A)."""
        return np.sqrt(self.kernel_state)

    @property
    def over(self) -> BoolArray:
        """Whether each motor's RMS estimate exceeds its continuous current."""
        over = np.empty(self.n, dtype=np.bool_)
        _k.rms_over(self.kernel_params, self.kernel_state, over)
        return over

    def update(self, current: ArrayLike, dt: float) -> BoolArray:
        """Account for ``current`` (A, signed, shape ``(n,)``) held for ``dt`` seconds.

        Returns:
            bool array: the motors over their continuous rating after this step.

        Raises:
            ValueError: wrong shape or non-finite current, or ``dt`` not > 0.
        """
        if not (type(current) is np.ndarray and current.dtype is _v.F64
                and current.shape == self._shape):
            current = _v.one("current", current, self.n)
        if dt != self._dt:  # checked once per step size (fixed at 1 kHz)
            if not np.isfinite(current).all():  # the current's error comes first
                _v.raise_for("current", _k.ERR_NONFINITE)
            self._dt = _v.finite_scalar("dt", dt, positive=True)
        over = np.empty(self.n, dtype=np.bool_)
        status = _k.rms_update(self.kernel_params, self.kernel_state, current, self._dt, over)
        if status < 0:
            _v.raise_for("current", status)
        return over
